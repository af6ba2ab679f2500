"""Typed settings per stage: frozen dataclasses with units in their field names (plain
structs, like VAMP's RRTCSettings or ruckig's InputParameter).

A field that a scene may set carries its scene option in its metadata (``option(...)``):
the name in the scene file's ``options:`` (and ``armdb query --option KEY=VALUE``), its
kind, default, bounds and doc, in the file's units. Degrees stay in files: a field that
holds radians is declared with ``unit="deg"`` and converted once, when the settings are
built. ``Settings.build(scene.options, overrides, where=...)`` checks every value once
(unknown keys are an error naming the key) and makes one instance of each stage's class;
``OPTION_SPECS``, ``--list-options`` and ``--option`` are generated from these fields.

Stages: ``CheckSettings`` (exact checks), ``IKSettings`` (Step 1), ``SearchSettings`` (what
the pipeline's search stage does for every planner), one class per planner
(``SplitSettings``, ``RRTSettings``, ``OMPLSettings``, ``AORRTCSettings``; armdb.plan.registry
says which planner reads which), ``ShortcutSettings`` (the grid planners' paths shortened)
and ``TrajectorySettings``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, field, fields

import numpy as np

from .errors import ArmdbError, SceneError

# 1 cm: MoveIt's own padding defaults are 0 (planning_scene_monitor: default_robot_padding,
# default_object_padding); 1 cm is the padding its users commonly set and the
# default_robot_padding of its predecessor, arm_navigation (README, "Safety margin").
DEFAULT_MARGIN_M = 0.01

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


class SettingsError(ArmdbError):
    """A settings field out of its bounds (``key``: the scene option that sets it)."""

    def __init__(self, cls: str, name: str, key: str, reason: str):
        super().__init__(f"{cls}.{name}: {reason}")
        self.key, self.reason = key, reason


@dataclass(frozen=True)
class OptionSpec:
    """One scene option. kind: "float", "int", "bool", "str", "int_or_none",
    "float_or_none", "str_list" (distinct names among ``choices``, at least one) or
    "float_list_or_none" (a list of numbers, each within the bounds). Default and bounds
    in the file's units; unit "deg": the settings field holds radians."""

    key: str
    kind: str
    default: object
    doc: str
    lo: float | None = None          # inclusive bounds for numbers
    hi: float | None = None
    choices: tuple = ()
    gt: float | None = None          # exclusive lower bound for numbers
    unit: str | None = None

    def check(self, value):
        """The value normalised (file units); ValueError naming what is wrong."""
        return _option_value(self, value)

    def to_field(self, value):
        """A checked file value as the settings field holds it (radians, tuples)."""
        if isinstance(value, list):
            value = tuple(value)
        if self.unit == "deg" and value is not None:
            value = float(np.radians(value))
        return value

    def in_field_units(self) -> "OptionSpec":
        if self.unit != "deg":
            return self
        r = (lambda x: None if x is None else float(np.radians(x)))
        return dataclasses.replace(self, lo=r(self.lo), hi=r(self.hi), gt=r(self.gt), unit=None)


def option(spec: OptionSpec):
    """A settings field set by the scene option ``spec``."""
    return field(default=spec.to_field(spec.default), metadata={"option": spec})


@functools.cache
def _option_fields(cls) -> tuple:
    """(field name, its OptionSpec, that spec in the field's units, the field's default) of
    a settings class; the defaults are checked here, once."""
    out = tuple((f.name, f.metadata["option"], f.metadata["option"].in_field_units(), f.default)
                for f in fields(cls) if "option" in f.metadata)
    for name, spec, in_field, default in out:
        in_field.check(list(default) if isinstance(default, tuple) else default)
    return out


class _Stage:
    """Checks every option field on construction (direct construction too)."""

    def __post_init__(self):
        for name, spec, in_field, default in _option_fields(type(self)):
            value = getattr(self, name)
            if value is default or (type(value) is type(default) and value == default):
                continue                             # checked with the class
            try:
                value = in_field.check(list(value) if isinstance(value, tuple) else value)
            except ValueError as e:
                raise SettingsError(type(self).__name__, name, spec.key, str(e)) from None
            object.__setattr__(self, name, in_field.to_field(value))
        self._cross_check()

    def _cross_check(self):
        pass


# -- the stages ------------------------------------------------------------------------------

_MAX_ROUNDS = OptionSpec("max_rounds", "int", 100, "rounds of search + lazy exact validation before giving up",
                         1, 10000)


@dataclass(frozen=True)
class SplitSettings(_Stage):
    """The 3-2 split planner (paper Steps 2 and 3)."""

    e1: float = option(OptionSpec("e1", "float", 1.0, "Eq. (4) weight of the surrogate cost G (colliding (q4,q5) "
                                  "pairs summed along the path)", 0.0))
    e2: float = option(OptionSpec("e2", "float", 2.0, "Eq. (4) weight of Steps, the path length in grid steps "
                                  "(1, sqrt 2, sqrt 3 per move)", 0.0))
    qnum_std: int | None = option(OptionSpec(
        "qnum_std", "int_or_none", None, "points whose surrogate value (the (q4,q5) pairs the obstacles block) "
        "exceeds it are excluded from Step 2; default: half of the pairs (82 of 165 for arm5 at step 20)", 0))
    merge_runs: bool = option(OptionSpec("merge_runs", "bool", True,
                                         "merge straight runs through zero-cost points (paper Step 2)"))
    wrist_clearance: float = option(OptionSpec(
        "wrist_clearance", "float", 2.0, "Step 3: distances to the nearest obstacle square above this (grid "
        "units) count as safe; then the wrist heads for the goal", 0.0))
    validation_rounds: int = option(_MAX_ROUNDS)


@dataclass(frozen=True)
class IKSettings(_Stage):
    """Step 1: start and goal configurations."""

    phi_samples: int = option(OptionSpec("ik_phi_samples", "int", 36, "Step 1: samples of the approach pitch "
                                         "q2+q3+q4 over a full turn", 4, 3600))


@dataclass(frozen=True)
class CheckSettings(_Stage):
    """Exact collision checks of configurations and straight motions."""

    mode: str = option(OptionSpec(
        "collision_check", "str", "certified", "exact checks of edges and trajectories: 'certified' (conservative "
        "advancement: every point of the motion keeps the margin from the obstacles as given and does not touch "
        "itself or the floor) or 'sampled' (the obstacles grown by the margin, checked at samples check_step_deg "
        "apart; nothing between them is checked)", choices=("certified", "sampled")))
    step_rad: float = option(OptionSpec("check_step_deg", "float", 1.0, "collision_check sampled: exact edge checks "
                                        "sample every joint at most this often (deg)", 0.01, 1.0, unit="deg"))
    margin_m: float = option(OptionSpec(
        "margin", "float", DEFAULT_MARGIN_M, "safety margin (m) from every obstacle: the database extraction uses "
        "the obstacles grown by it (radii + margin, box edges and cylinder heights + 2 x margin), certified motions "
        "and configurations keep it from the obstacles as given, and clearance is reported to those; 0 plans to "
        "contact (README: the default)", 0.0, 1.0))


@dataclass(frozen=True)
class RRTSettings(_Stage):
    """The grid RRT baseline (paper Algorithm 2)."""

    iterations: int | None = option(OptionSpec(
        "rrt_iterations", "int_or_none", None, "RRT baseline: expansion attempts per round; default: one per 25 "
        "grid configurations, at least 20000 (21879 for arm5 at step 20, 582813 at step 10)", 1, 10 ** 8))
    goal_bias: float = option(OptionSpec("rrt_goal_bias", "float", 0.1,
                                         "RRT baseline: probability of sampling the goal", 0.0, 1.0))
    move: str = option(OptionSpec("rrt_step", "str", "axis", "RRT baseline: 'axis' moves one joint per step "
                                  "(paper Table 5), 'diagonal' moves every joint one step toward the sample",
                                  choices=("axis", "diagonal")))
    validation_rounds: int = option(_MAX_ROUNDS)


@dataclass(frozen=True)
class OMPLSettings(_Stage):
    """OMPL's RRTConnect in continuous joint space."""

    time_limit_s: float = option(OptionSpec("ompl_time", "float", 5.0, "OMPL RRTConnect baseline (--planner "
                                            "ompl): time limit (s)", gt=0.0, hi=3600.0))
    simplify: bool = option(OptionSpec("ompl_simplify", "bool", False,
                                       "OMPL RRTConnect baseline: shortcut the path with OMPL's simplifier"))


@dataclass(frozen=True)
class AORRTCSettings(_Stage):
    """OMPL's asymptotically optimal RRT-Connect, run for a fixed time."""

    time_budget_s: float = option(OptionSpec(
        "aorrtc_time", "float", 1.0, "OMPL AORRTC (--planner aorrtc): the time it spends shortening the path "
        "(s); it always runs this long", gt=0.0, hi=3600.0))


@dataclass(frozen=True)
class SearchSettings(_Stage):
    """What the pipeline's search stage does for every planner."""

    limit_points: str = option(OptionSpec(
        "limit_points", "str", "auto", "grid points with a joint at its limit: 'allow' them on the path, 'avoid' "
        "them (a smooth trajectory through a waypoint at a limit overshoots it), 'auto': allow them, and when no "
        "trajectory fits the path, try it with those waypoints moved into the range, then plan again avoiding them", choices=("auto", "allow", "avoid")))
    fallback: str = option(OptionSpec(
        "fallback", "str", "ompl", "grid planners: when the grid search or Step 1's snap to the grid finds no "
        "path, or no trajectory fits the grid paths, plan with this planner in continuous joint space and the "
        "same exact checks ('ompl': RRTConnect, simplified; 'aorrtc'); 'none': give up",
        choices=("ompl", "aorrtc", "none")))


@dataclass(frozen=True)
class ShortcutSettings(_Stage):
    """Shortcutting the grid planners' validated paths (armdb.plan.shortcut)."""

    enabled: bool = option(OptionSpec(
        "shortcut", "bool", True, "grid planners (split, rrt): shorten the validated path by straight joint-space "
        "edges that the same exact checks accept (greedy from the start, then corners cut, vertices moved toward "
        "their neighbours' midpoint or the TCP's straight line, corners cut again, then shortcut_tries random "
        "shortcuts between points on the path), keeping start and goal; no change lengthens the TCP's path, and "
        "each shortens TCP length + 0.3 m/rad x joint length; with collision_check certified only (sampled "
        "checks could miss an obstacle a grazing shortcut clips); off in `armdb compare` (Table 6) and `armdb "
        "experiments` (Table 7), which run the paper's method"))
    tries: int = option(OptionSpec("shortcut_tries", "int", 0, "shortcut: random shortcut attempts after the other "
                                   "passes (seeded by the planner's seed; 0: none)", 0, 100000))
    max_step_rad: float | None = option(OptionSpec(
        "shortcut_max_step_deg", "float_or_none", 60.0, "shortcut: split the shortened path's edges so that no "
        "joint moves more than this per edge (deg; the trajectory's spline then stays nearer the checked path, "
        "BENCHMARKS.md); null: keep long edges", gt=0.0, hi=360.0, unit="deg"))


@dataclass(frozen=True)
class TrajectorySettings(_Stage):
    """The trajectory stage (armdb.traj.plan_trajectory)."""

    optimize: bool = option(OptionSpec("optimize", "bool", True, "trajectory: reshape the knot intervals with "
                                       "NSGA-II (false: the chord-length allocation)"))
    objectives: tuple = option(OptionSpec(
        "objectives", "str_list", ("jerk", "energy"), "trajectory: NSGA-II objectives; jerk = f1, energy = f2 "
        "(RMS acceleration), time = the duration, work = mechanical energy", choices=OBJECTIVES))
    weights: tuple | None = option(OptionSpec(
        "weights", "float_list_or_none", None, "trajectory: one weight per objective to choose from the Pareto "
        "front (default: its knee point)", lo=0.0))
    duration_s: float | None = option(OptionSpec(
        "duration", "float_or_none", None, "trajectory: duration T (s); default: slack x the shortest chord-length "
        "T within the limits", gt=0.0, hi=3600.0))
    slack: float = option(OptionSpec("slack", "float", DEFAULT_SLACK, "trajectory: default duration = slack x the "
                                     "shortest feasible one", 1.0, 100.0))
    pop_size: int = option(OptionSpec("pop_size", "int", DEFAULT_POP, "trajectory: NSGA-II population size", 4,
                                      10000))
    generations: int = option(OptionSpec("generations", "int", DEFAULT_GENERATIONS, "trajectory: NSGA-II "
                                         "generations", 1, 100000))
    stop_window: int = option(OptionSpec(
        "stop_window", "int", DEFAULT_STOP_WINDOW, "trajectory: end NSGA-II early when the Pareto front's "
        "hypervolume grew by at most stop_tol (relative) over this many generations; 0: run every generation",
        0, 100000))
    stop_tol: float = option(OptionSpec("stop_tol", "float", DEFAULT_STOP_TOL, "trajectory: relative hypervolume "
                                        "gain below which the front counts as stagnant (see stop_window)", 0.0,
                                        1.0))
    warm_start: bool = option(OptionSpec(
        "warm_start", "bool", True, "trajectory: seed NSGA-II's first population with the chord-length, "
        "centripetal and uniform allocations and perturbations of each (false: the chord-length one, its "
        "perturbations and random ones)"))
    nsga2: str = option(OptionSpec("nsga2", "str", "armdb", "trajectory: NSGA-II implementation: 'armdb' "
                                   "(armdb.traj.nsga2) or 'pymoo' (pymoo's NSGA2; same operators, slower per "
                                   "generation)", choices=NSGA2_IMPLEMENTATIONS))
    evaluation: str = option(OptionSpec("evaluation", "str", "cpp", "trajectory: NSGA-II population evaluation: "
                                        "'cpp' (the C++ core) or 'numpy' (the reference)", choices=EVALUATIONS))
    repair_first: bool = option(OptionSpec(
        "repair_first", "bool", False, "trajectory: when the chord-length fit collides (probed on samples 2 deg "
        "apart), subdivide the path before running NSGA-II on it"))
    dt_s: float = option(OptionSpec("dt", "float", MAX_DT, "trajectory: sample period (s) of the written "
                                    "trajectory", gt=0.0, hi=MAX_DT))
    repair_rounds: int = option(OptionSpec("repair_rounds", "int", 4, "trajectory: rounds of waypoint subdivision "
                                           "when the fitted spline collides or leaves a joint range", 0, 50))
    max_candidates: int = 8        # front solutions tried per round, in preference order

    def _cross_check(self):
        w = self.weights
        if w is None:
            return
        n = len(self.objectives)
        if len(w) != n:
            raise SettingsError("TrajectorySettings", "weights", "weights",
                                f"needs {n} numbers, one per objective ({', '.join(self.objectives)})")
        if not any(x > 0 for x in w):
            raise SettingsError("TrajectorySettings", "weights", "weights", "at least one weight must be positive")


def option_specs(*classes) -> dict[str, OptionSpec]:
    """key -> OptionSpec of the option fields of these classes (a key shared by several
    classes, like max_rounds, is one spec)."""
    out: dict[str, OptionSpec] = {}
    for cls in classes:
        for f in fields(cls):
            spec = f.metadata.get("option")
            if spec is None:
                continue
            if out.setdefault(spec.key, spec) is not spec:
                raise TypeError(f"scene option {spec.key} is declared twice with different specs")
    return out


@dataclass(frozen=True)
class Settings:
    """One instance of every stage's settings, and the scene options they came from
    (``options``: key -> value in the file's units, every key present). A new stage's
    class is a field here; its options then exist everywhere (STAGES, OPTION_SPECS)."""

    split: SplitSettings = field(default_factory=SplitSettings)
    ik: IKSettings = field(default_factory=IKSettings)
    check: CheckSettings = field(default_factory=CheckSettings)
    rrt: RRTSettings = field(default_factory=RRTSettings)
    ompl: OMPLSettings = field(default_factory=OMPLSettings)
    aorrtc: AORRTCSettings = field(default_factory=AORRTCSettings)
    search: SearchSettings = field(default_factory=SearchSettings)
    shortcut: ShortcutSettings = field(default_factory=ShortcutSettings)
    trajectory: TrajectorySettings = field(default_factory=TrajectorySettings)
    options: dict = field(default_factory=lambda: default_options())

    @classmethod
    def build(cls, *layers: dict | None, where: str = "options") -> "Settings":
        """Defaults overlaid with each layer of scene options in turn (later wins); every
        value checked once. Raises SceneError naming ``{where}.{key}``. Layers of plain
        values (YAML's and the command line's types) equal to those of one of the last
        BUILD_CACHE_SIZE builds reuse its stage instances (frozen) with a copy of its options."""
        try:
            key = (cls, tuple(_frozen(layer) for layer in layers))
        except TypeError:                            # another type (numpy's): built anew
            key = None
        stages, opts = _kept(key, lambda: _build_stages(cls, layers, where))
        return cls(**stages, options={k: list(v) if isinstance(v, list) else v for k, v in opts.items()})

    def get(self, stage: type):
        """The instance of a stage class, e.g. ``settings.get(SplitSettings)``."""
        for name, cls in _stage_fields(type(self)):
            if cls is stage:
                return getattr(self, name)
        raise KeyError(stage.__name__)

    def with_options(self, where: str = "options", **overrides) -> "Settings":
        """The same settings with some scene options replaced (checked like the rest)."""
        return Settings.build(dict(self.options), overrides, where=where)


BUILD_CACHE_SIZE = 64
# Settings.build's last builds, least recent first: layers' key -> (stages by field name, options)
_BUILT: OrderedDict = OrderedDict()
_BUILT_LOCK = threading.Lock()
_PLAIN = (bool, int, float, str, type(None))


def _frozen(value):
    """A hashable form of a plain option value that tells apart any two values a build
    may treat differently: every value with its type (True is not 1, 1 is not 1.0), floats
    by repr (-0.0 is not 0.0). TypeError for a value of another type."""
    t = type(value)
    if t is dict:
        return t, tuple((_frozen(k), _frozen(v)) for k, v in value.items())
    if t in (list, tuple):
        return t, tuple(_frozen(v) for v in value)
    if t in _PLAIN:
        return t, repr(value) if t is float else value
    raise TypeError(f"{t.__name__} is not a plain option value")


def _kept(key, make):
    """make()'s result, kept under ``key`` among the last BUILD_CACHE_SIZE (key None: not kept)."""
    with _BUILT_LOCK:
        hit = _BUILT.get(key)
        if hit is not None:
            _BUILT.move_to_end(key)
            return hit
    made = make()
    if key is not None:
        with _BUILT_LOCK:
            _BUILT[key] = made
            if len(_BUILT) > BUILD_CACHE_SIZE:
                _BUILT.popitem(last=False)
    return made


def _build_stages(cls, layers, where: str) -> tuple[dict, dict]:
    """(stage instances by Settings field name, options) of Settings.build."""
    opts = resolve_options(*layers, where=where)
    stages = {}
    for name, stage in _stage_fields(cls):
        kw = {n: spec.to_field(opts[spec.key]) for n, spec, _, _ in _option_fields(stage)}
        try:
            stages[name] = stage(**kw)
        except SettingsError as e:
            raise SceneError(f"{where}.{e.key}: {e.reason}") from None
    return stages, opts


@functools.cache
def _stage_fields(cls) -> tuple:
    """(field name, stage class) of the Settings class."""
    return tuple((f.name, f.default_factory) for f in fields(cls) if f.name != "options")


# every stage, in the order of Settings' fields (and of --list-options: the trajectory last)
STAGES = tuple(cls for _, cls in _stage_fields(Settings))
OPTION_SPECS: dict[str, OptionSpec] = option_specs(*STAGES)
PLANNER_OPTIONS = frozenset(option_specs(*(c for c in STAGES if c is not TrajectorySettings)))


# -- the option table ------------------------------------------------------------------------

def default_options() -> dict:
    return {k: s.default for k, s in OPTION_SPECS.items()}


def check_option(name: str, value, where: str = "options", label: str | None = None):
    """Validate one option value; returns it normalised. Raises SceneError naming it as
    ``{where}.{name}`` (or ``label`` when given, e.g. a command-line flag)."""
    spec = OPTION_SPECS.get(name)
    if spec is None:
        raise SceneError(f"{label or f'{where}.{name}'}: unknown option (known: {', '.join(sorted(OPTION_SPECS))})")
    try:
        return spec.check(value)
    except ValueError as e:
        raise SceneError(f"{label or f'{where}.{name}'}: {e}") from None


def resolve_options(*layers: dict | None, where: str = "options") -> dict:
    """Defaults overlaid with each layer in turn (later wins), every value checked."""
    out = default_options()
    for layer in layers:
        for k, v in (layer or {}).items():
            out[k] = check_option(k, v, where)
    return out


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
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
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
