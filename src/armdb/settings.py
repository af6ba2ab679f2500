"""Scene options: the one table of every option a scene's ``options:`` (or an ``armdb
query`` flag) may set, for the planners and the trajectory stage, with their kinds,
defaults, bounds and docs; ``check_option`` and ``resolve_options`` validate them. The
trajectory stage's defaults are declared here too, and armdb.traj imports them."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import SceneError

# trajectory defaults (armdb.traj)
OBJECTIVES = ("time", "jerk", "energy", "work")    # NSGA-II objectives it knows
DEFAULT_POP = 40                                   # NSGA-II population
DEFAULT_GENERATIONS = 60                           # at most; the run usually stops earlier:
DEFAULT_STOP_WINDOW = 10       # stop when the front's hypervolume grew by at most
DEFAULT_STOP_TOL = 1e-3        #   this fraction over the last DEFAULT_STOP_WINDOW generations
NSGA2_IMPLEMENTATIONS = ("armdb", "pymoo")
EVALUATIONS = ("cpp", "numpy")
DEFAULT_SLACK = 1.2            # default T = slack x the shortest feasible chord-length T
MAX_DT = 0.005                 # longest sample period (s) of a written trajectory


@dataclass(frozen=True)
class OptionSpec:
    """One scene option. kind: "float", "int", "bool", "str", "int_or_none",
    "float_or_none", "str_list" (distinct names among ``choices``, at least one) or
    "float_list_or_none" (a list of numbers, each within the bounds)."""

    kind: str
    default: object
    doc: str
    lo: float | None = None          # inclusive bounds for numbers
    hi: float | None = None
    choices: tuple = ()
    gt: float | None = None          # exclusive lower bound for numbers


# What the path planners read.
_PLANNER_SPECS: dict[str, OptionSpec] = {
    "e1": OptionSpec("float", 1.0, "Eq. (4) weight of the surrogate cost G (colliding (q4,q5) pairs summed along the path)", 0.0),
    "e2": OptionSpec("float", 2.0, "Eq. (4) weight of Steps, the path length in grid steps (1, sqrt 2, sqrt 3 per move)", 0.0),
    "qnum_std": OptionSpec("int_or_none", None, "points whose surrogate value (the (q4,q5) pairs the obstacles "
                           "block) exceeds it are excluded from Step 2; default: half of the pairs (82 of 165 for "
                           "arm5 at step 20)", 0),
    "merge_runs": OptionSpec("bool", True, "merge straight runs through zero-cost points (paper Step 2)"),
    "wrist_clearance": OptionSpec("float", 2.0, "Step 3: distances to the nearest obstacle square above this "
                                  "(grid units) count as safe; then the wrist heads for the goal", 0.0),
    "ik_phi_samples": OptionSpec("int", 36, "Step 1: samples of the approach pitch q2+q3+q4 over a full turn", 4, 3600),
    "check_step_deg": OptionSpec("float", 1.0, "exact edge checks sample every joint at most this often (deg)", 0.01, 1.0),
    "margin": OptionSpec("float", 0.0, "safety margin (m): obstacles are planned and checked grown by it (radii "
                         "+ margin, box edges and cylinder heights + 2 x margin); clearance is reported to the "
                         "obstacles as given", 0.0, 1.0),
    "max_rounds": OptionSpec("int", 100, "rounds of search + lazy exact validation before giving up", 1, 10000),
    "rrt_iterations": OptionSpec("int_or_none", None, "RRT baseline: expansion attempts per round; default: one per "
                                 "25 grid configurations, at least 20000 (21879 for arm5 at step 20, 582813 at "
                                 "step 10)", 1, 10 ** 8),
    "rrt_goal_bias": OptionSpec("float", 0.1, "RRT baseline: probability of sampling the goal", 0.0, 1.0),
    "rrt_step": OptionSpec("str", "axis", "RRT baseline: 'axis' moves one joint per step (paper Table 5), "
                           "'diagonal' moves every joint one step toward the sample", choices=("axis", "diagonal")),
    "ompl_time": OptionSpec("float", 5.0, "OMPL RRTConnect baseline (--planner ompl): time limit (s)", gt=0.0,
                            hi=3600.0),
    "ompl_simplify": OptionSpec("bool", False, "OMPL RRTConnect baseline: shortcut the path with OMPL's simplifier"),
    "limit_points": OptionSpec("str", "auto", "grid points with a joint at its limit: 'allow' them on the path, "
                               "'avoid' them (a smooth trajectory through a waypoint at a limit overshoots it), "
                               "'auto': allow them, and when no trajectory fits the path, plan again avoiding them",
                               choices=("auto", "allow", "avoid")),
}

# What the trajectory stage reads (armdb.traj.settings.trajectory_kwargs).
_TRAJECTORY_SPECS: dict[str, OptionSpec] = {
    "optimize": OptionSpec("bool", True, "trajectory: reshape the knot intervals with NSGA-II "
                           "(false: the chord-length allocation)"),
    "objectives": OptionSpec("str_list", ("jerk", "energy"), "trajectory: NSGA-II objectives; jerk = f1, "
                             "energy = f2 (RMS acceleration), time = the duration, work = mechanical energy",
                             choices=OBJECTIVES),
    "weights": OptionSpec("float_list_or_none", None, "trajectory: one weight per objective to choose from "
                          "the Pareto front (default: its knee point)", lo=0.0),
    "duration": OptionSpec("float_or_none", None, "trajectory: duration T (s); default: slack x the shortest "
                           "chord-length T within the limits", gt=0.0, hi=3600.0),
    "slack": OptionSpec("float", DEFAULT_SLACK, "trajectory: default duration = slack x the shortest feasible one",
                        1.0, 100.0),
    "pop_size": OptionSpec("int", DEFAULT_POP, "trajectory: NSGA-II population size", 4, 10000),
    "generations": OptionSpec("int", DEFAULT_GENERATIONS, "trajectory: NSGA-II generations", 1, 100000),
    "stop_window": OptionSpec("int", DEFAULT_STOP_WINDOW, "trajectory: end NSGA-II early when the Pareto front's "
                              "hypervolume grew by at most stop_tol (relative) over this many generations; 0: run "
                              "every generation", 0, 100000),
    "stop_tol": OptionSpec("float", DEFAULT_STOP_TOL, "trajectory: relative hypervolume gain below which the front "
                           "counts as stagnant (see stop_window)", 0.0, 1.0),
    "warm_start": OptionSpec("bool", True, "trajectory: seed NSGA-II's first population with the chord-length, "
                             "centripetal and uniform allocations and perturbations of each (false: the chord-length "
                             "one, its perturbations and random ones)"),
    "nsga2": OptionSpec("str", "armdb", "trajectory: NSGA-II implementation: 'armdb' (armdb.traj.nsga2) or 'pymoo' "
                        "(pymoo's NSGA2; same operators, slower per generation)", choices=NSGA2_IMPLEMENTATIONS),
    "evaluation": OptionSpec("str", "cpp", "trajectory: NSGA-II population evaluation: 'cpp' (the C++ core) or "
                             "'numpy' (the reference)", choices=EVALUATIONS),
    "repair_first": OptionSpec("bool", False, "trajectory: when the chord-length fit collides (probed on samples "
                               "2 deg apart), subdivide the path before running NSGA-II on it"),
    "dt": OptionSpec("float", MAX_DT, "trajectory: sample period (s) of the written trajectory", gt=0.0, hi=MAX_DT),
    "repair_rounds": OptionSpec("int", 4, "trajectory: rounds of waypoint subdivision when the fitted spline "
                                "collides or leaves a joint range", 0, 50),
}

OPTION_SPECS: dict[str, OptionSpec] = {**_PLANNER_SPECS, **_TRAJECTORY_SPECS}
PLANNER_OPTIONS = frozenset(_PLANNER_SPECS)      # what the path planners read (the rest: later stages)


def default_options() -> dict:
    return {k: s.default for k, s in OPTION_SPECS.items()}


def check_option(name: str, value, where: str = "options", label: str | None = None):
    """Validate one option value; returns it normalised. Raises SceneError naming it as
    ``{where}.{name}`` (or ``label`` when given, e.g. a command-line flag)."""
    spec = OPTION_SPECS.get(name)
    if spec is None:
        raise SceneError(f"{label or f'{where}.{name}'}: unknown option (known: {', '.join(sorted(OPTION_SPECS))})")
    try:
        return _option_value(spec, value)
    except ValueError as e:
        raise SceneError(f"{label or f'{where}.{name}'}: {e}") from None


def _option_value(spec: OptionSpec, value):
    k = spec.kind
    if k == "bool":
        if not isinstance(value, bool):
            raise ValueError("must be true or false")
        return value
    if k == "str":
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise ValueError(f"must be one of {', '.join(spec.choices)}")
        return value
    if k == "str_list":
        if isinstance(value, str):
            value = [value]
        ok = isinstance(value, (list, tuple)) and len(value) > 0 and all(isinstance(v, str) for v in value)
        if not ok or any(v not in spec.choices for v in value) or len(set(value)) != len(value):
            raise ValueError(f"must be a list of distinct names among {', '.join(spec.choices)}")
        return list(value)
    if k in ("int_or_none", "float_or_none", "float_list_or_none") and value is None:
        return None
    if k == "float_list_or_none":
        if not isinstance(value, (list, tuple)) or len(value) == 0:
            raise ValueError("must be a list of numbers")
        return [_number_value(spec, "float", v) for v in value]
    return _number_value(spec, "int" if k in ("int", "int_or_none") else "float", value)


def _number_value(spec: OptionSpec, kind: str, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError("must be a number")
    if not math.isfinite(value):
        raise ValueError("must be a finite number")
    if kind == "int":
        if float(value) != int(value):
            raise ValueError("must be an integer")
        value = int(value)
    else:
        value = float(value)
    if spec.gt is not None and value <= spec.gt:
        raise ValueError(f"must be > {spec.gt:g}")
    if spec.lo is not None and value < spec.lo:
        raise ValueError(f"must be >= {spec.lo:g}")
    if spec.hi is not None and value > spec.hi:
        raise ValueError(f"must be <= {spec.hi:g}")
    return value


def resolve_options(*layers: dict | None, where: str = "options") -> dict:
    """Defaults overlaid with each layer in turn (later wins), every value checked."""
    out = default_options()
    for layer in layers:
        for k, v in (layer or {}).items():
            out[k] = check_option(k, v, where)
    return out
