"""Scene files: obstacles (sphere, box, cylinder), start, goal, options.

(owner: planner work; the dataclasses below are the shared contract.)

Format (YAML, metres, degrees only in ``joints_deg``)::

    name: paper-table2            # optional
    obstacles:                    # cylinder axis along world z; center = body centre
      - {type: sphere,   center: [0.25, 0.15, 0.25], radius: 0.05}
      - {type: box,      center: [0.30, 0.10, 0.10], size: [0.1, 0.1, 0.1]}   # or size: 0.1 (cube)
      - {type: cylinder, center: [0.35, 0.30, 0.20], radius: 0.05, height: 0.15}
    start: {position: [0.460, 0.088, 0.076]}   # TCP position, or {joints_deg: [q1, ..., q5]}
    goal:  {position: [0.200, 0.400, 0.100]}
    options: {e1: 1.0}            # see OPTION_SPECS; all optional

``parse_scene`` checks the file alone (keys, types, finite numbers, positive sizes).
``check_scene(robot, scene)`` adds the checks that need the robot (joint count and
limits, obstacles overlapping the base). Reachability and collisions of the start and goal
are checked where they are solved: ``armdb.plan.ik.resolve_endpoint``.
"""

from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SceneError


@dataclass(frozen=True)
class Obstacle:
    """One obstacle in metres. Cylinder axis along world z; ``center`` is the body centre.

    kind: "sphere" (radius), "box" (size = full edges), "cylinder" (radius, height).
    """

    kind: str
    center: np.ndarray
    radius: float = 0.0
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))
    height: float = 0.0

    def arrays(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(kind code, 4x4 pose, size triple) in the geometry convention of robot.Geometry."""
        from .robot import BOX, CYLINDER, SPHERE
        T = np.eye(4)
        T[:3, 3] = self.center
        if self.kind == "sphere":
            return SPHERE, T, np.array([self.radius, 0.0, 0.0])
        if self.kind == "box":
            return BOX, T, np.asarray(self.size, dtype=np.float64)
        return CYLINDER, T, np.array([self.radius, self.height, 0.0])


def grown(obstacles, margin: float) -> tuple[Obstacle, ...]:
    """The obstacles grown by ``margin`` (m): spheres and cylinders by margin in radius, boxes
    and cylinder heights by 2 x margin. Each grown body contains every point within margin
    of the original (for boxes and cylinders a little more: their corners are not rounded)."""
    m = float(margin)
    if m == 0.0:
        return tuple(obstacles)
    out = []
    for o in obstacles:
        if o.kind == "sphere":
            out.append(dataclasses.replace(o, radius=o.radius + m))
        elif o.kind == "box":
            out.append(dataclasses.replace(o, size=np.asarray(o.size, dtype=np.float64) + 2 * m))
        else:
            out.append(dataclasses.replace(o, radius=o.radius + m, height=o.height + 2 * m))
    return tuple(out)


@dataclass(frozen=True)
class Endpoint:
    """A start or goal: exactly one of position (m, TCP) or joints_deg."""

    position: np.ndarray | None = None
    joints_deg: np.ndarray | None = None


@dataclass(frozen=True)
class Scene:
    obstacles: tuple[Obstacle, ...]
    start: Endpoint
    goal: Endpoint
    name: str = ""
    options: dict = field(default_factory=dict)
    source: str = ""          # path it was read from, if any
    raw: dict = field(default_factory=dict)   # the scene as read


# --------------------------------------------------------------------------------------
# options
# --------------------------------------------------------------------------------------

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


# 1 cm: MoveIt's own padding defaults are 0 (planning_scene_monitor: default_robot_padding,
# default_object_padding), and 1 cm is the padding its configurations commonly set and the
# default_robot_padding of its predecessor, arm_navigation (README, "Safety margin").
DEFAULT_MARGIN_M = 0.01

# Planner options. Other stages add theirs with ``register_option`` in a module listed in
# STAGE_OPTION_MODULES, imported the first time the full set of options is needed.
OPTION_SPECS: dict[str, OptionSpec] = {
    "e1": OptionSpec("float", 1.0, "Eq. (4) weight of the surrogate cost G (colliding (q4,q5) pairs summed along the path)", 0.0),
    "e2": OptionSpec("float", 2.0, "Eq. (4) weight of Steps, the path length in grid steps (1, sqrt 2, sqrt 3 per move)", 0.0),
    "qnum_std": OptionSpec("int_or_none", None, "points whose surrogate value (the (q4,q5) pairs the obstacles "
                           "block) exceeds it are excluded from Step 2; default: half of the pairs (82 of 165 for "
                           "arm5 at step 20)", 0),
    "merge_runs": OptionSpec("bool", True, "merge straight runs through zero-cost points (paper Step 2)"),
    "wrist_clearance": OptionSpec("float", 2.0, "Step 3: distances to the nearest obstacle square above this "
                                  "(grid units) count as safe; then the wrist heads for the goal", 0.0),
    "ik_phi_samples": OptionSpec("int", 36, "Step 1: samples of the approach pitch q2+q3+q4 over a full turn", 4, 3600),
    "collision_check": OptionSpec("str", "certified", "exact checks of edges and trajectories: 'certified' "
                                  "(conservative advancement: every point of the motion keeps the margin from the "
                                  "obstacles as given and does not touch itself or the floor) or 'sampled' (the "
                                  "obstacles grown by the margin, checked at samples check_step_deg apart; nothing "
                                  "between them is checked)", choices=("certified", "sampled")),
    "check_step_deg": OptionSpec("float", 1.0, "collision_check sampled: exact edge checks sample every joint at "
                                 "most this often (deg)", 0.01, 1.0),
    "margin": OptionSpec("float", DEFAULT_MARGIN_M, "safety margin (m) from every obstacle: the database extraction "
                         "and the configuration checks use the obstacles grown by it (radii + margin, box edges "
                         "and cylinder heights + 2 x margin), certified motions keep it from the obstacles as "
                         "given, and clearance is reported to those; 0 plans to contact (README: the default)",
                         0.0, 1.0),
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
PLANNER_OPTIONS = frozenset(OPTION_SPECS)      # what the path planners read (the rest: later stages)

STAGE_OPTION_MODULES = ("armdb.traj.options",)
_stages_loaded = False


def _load_stage_options() -> None:
    global _stages_loaded
    if not _stages_loaded:
        _stages_loaded = True
        import importlib
        for m in STAGE_OPTION_MODULES:
            importlib.import_module(m)


def register_option(name: str, spec: OptionSpec) -> None:
    """Let another stage declare a scene option (so scene files may use it)."""
    OPTION_SPECS[name] = spec


def default_options() -> dict:
    _load_stage_options()
    return {k: s.default for k, s in OPTION_SPECS.items()}


def _where(source: str) -> str:
    return source or "scene"


def check_option(name: str, value, where: str = "options", label: str | None = None):
    """Validate one option value; returns it normalised. Raises SceneError naming it as
    ``{where}.{name}`` (or ``label`` when given, e.g. a command-line flag)."""
    spec = OPTION_SPECS.get(name)
    if spec is None:
        _load_stage_options()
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


# --------------------------------------------------------------------------------------
# parsing (no robot needed)
# --------------------------------------------------------------------------------------

_TOP_KEYS = ("name", "obstacles", "start", "goal", "options")
_OBSTACLE_KEYS = {"sphere": ("type", "center", "radius"),
                  "box": ("type", "center", "size"),
                  "cylinder": ("type", "center", "radius", "height")}


def _err(src: str, field_: str, msg: str) -> SceneError:
    return SceneError(f"{_where(src)}: {field_}: {msg}")


def _number(v, src, f, positive=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(src, f, "must be a positive finite number" if positive else "must be a finite number")
    v = float(v)
    if not math.isfinite(v) or (positive and v <= 0):
        raise _err(src, f, "must be a positive finite number" if positive else "must be a finite number")
    return v


def _vector(v, n, src, f, positive=False) -> np.ndarray:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise _err(src, f, f"must be a list of {n} numbers")
    return np.array([_number(x, src, f"{f}[{i}]", positive) for i, x in enumerate(v)])


def _unknown(d: dict, allowed, src, f):
    for k in d:
        if k not in allowed:
            pre = f"{f}." if f else ""
            raise _err(src, f"{pre}{k}", f"unknown key (allowed: {', '.join(allowed)})")


def _obstacle(d, src, f) -> Obstacle:
    if not isinstance(d, dict):
        raise _err(src, f, "must be a mapping with a type")
    t = d.get("type")
    if t not in _OBSTACLE_KEYS:
        raise _err(src, f"{f}.type", "must be one of sphere, box, cylinder")
    _unknown(d, _OBSTACLE_KEYS[t], src, f)
    for k in _OBSTACLE_KEYS[t]:
        if k not in d:
            raise _err(src, f"{f}.{k}", f"missing (a {t} needs {', '.join(_OBSTACLE_KEYS[t][1:])})")
    c = _vector(d["center"], 3, src, f"{f}.center")
    if t == "sphere":
        return Obstacle("sphere", c, radius=_number(d["radius"], src, f"{f}.radius", True))
    if t == "box":
        s = d["size"]
        size = (np.full(3, _number(s, src, f"{f}.size", True)) if not isinstance(s, (list, tuple))
                else _vector(s, 3, src, f"{f}.size", True))
        return Obstacle("box", c, size=size)
    return Obstacle("cylinder", c, radius=_number(d["radius"], src, f"{f}.radius", True),
                    height=_number(d["height"], src, f"{f}.height", True))


def _endpoint(d, src, f) -> Endpoint:
    if not isinstance(d, dict):
        raise _err(src, f, "must be a mapping with position or joints_deg")
    _unknown(d, ("position", "joints_deg"), src, f)
    if ("position" in d) == ("joints_deg" in d):
        raise _err(src, f, "give exactly one of position (m) or joints_deg")
    if "position" in d:
        return Endpoint(position=_vector(d["position"], 3, src, f"{f}.position"))
    j = d["joints_deg"]
    if not isinstance(j, (list, tuple)) or len(j) == 0:
        raise _err(src, f"{f}.joints_deg", "must be a list of joint angles in degrees")
    return Endpoint(joints_deg=np.array([_number(x, src, f"{f}.joints_deg[{i}]") for i, x in enumerate(j)]))


def parse_obstacles(data, source: str = "") -> tuple[Obstacle, ...]:
    """The obstacles of a scene's ``obstacles`` list (None: none). Raises SceneError
    naming the field, e.g. ``obstacles[2].radius``."""
    obs = data or []
    if not isinstance(obs, list):
        raise _err(source, "obstacles", "must be a list")
    return tuple(_obstacle(o, source, f"obstacles[{i}]") for i, o in enumerate(obs))


def parse_scene(data, source: str = "") -> Scene:
    """A Scene from the mapping read from a scene file. Raises SceneError naming the field."""
    if not isinstance(data, dict):
        raise SceneError(f"{_where(source)}: a scene file must be a mapping with obstacles, start and goal")
    _unknown(data, _TOP_KEYS, source, "")
    for k in ("start", "goal"):
        if k not in data:
            raise _err(source, k, "missing")
    name = data.get("name", "")
    if name is None:
        name = ""
    if not isinstance(name, str):
        raise _err(source, "name", "must be a string")
    obstacles = parse_obstacles(data.get("obstacles"), source)
    opts = data.get("options", {}) or {}
    if not isinstance(opts, dict):
        raise _err(source, "options", "must be a mapping")
    options = {k: check_option(str(k), v, f"{_where(source)}: options") for k, v in opts.items()}
    return Scene(obstacles=obstacles, start=_endpoint(data["start"], source, "start"),
                 goal=_endpoint(data["goal"], source, "goal"), name=name, options=options,
                 source=source, raw=data)


def load_scene(path) -> Scene:
    """Read and parse a YAML scene file."""
    import yaml
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise SceneError(f"{path}: cannot read scene file ({e.strerror or e})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise SceneError(f"{path}: not valid YAML{where}") from None
    scene = parse_scene(data, str(path))
    return scene


# --------------------------------------------------------------------------------------
# checks that need the robot
# --------------------------------------------------------------------------------------

def base_cylinder(robot):
    """(center (3,), radius, height) of the base link's collision cylinder, or None."""
    from .robot import CYLINDER
    for g in robot.geoms:
        if g.body == 0 and g.kind == CYLINDER:
            R = g.pose[:3, :3]
            if abs(abs(R[2, 2]) - 1.0) > 1e-9:
                continue        # not z-aligned; handled by the bounding-sphere test
            return g.pose[:3, 3].copy(), float(g.size[0]), float(g.size[1])
    return None


def overlaps_z_cylinder(ob: Obstacle, center, radius, height) -> bool:
    """Whether an obstacle meets a solid z-axis cylinder (closed sets)."""
    c = np.asarray(center, dtype=np.float64)
    zlo, zhi = c[2] - height / 2, c[2] + height / 2
    oc = np.asarray(ob.center, dtype=np.float64)
    if ob.kind == "sphere":
        # nearest point of the cylinder to the sphere centre
        d_xy = math.hypot(oc[0] - c[0], oc[1] - c[1])
        px = max(0.0, d_xy - radius)
        pz = max(zlo - oc[2], 0.0, oc[2] - zhi)
        return math.hypot(px, pz) <= ob.radius
    if ob.kind == "box":
        h = np.asarray(ob.size) / 2
        if oc[2] + h[2] < zlo or oc[2] - h[2] > zhi:
            return False
        nx = min(max(c[0], oc[0] - h[0]), oc[0] + h[0])
        ny = min(max(c[1], oc[1] - h[1]), oc[1] + h[1])
        return math.hypot(nx - c[0], ny - c[1]) <= radius
    # cylinder, both z-aligned
    if oc[2] + ob.height / 2 < zlo or oc[2] - ob.height / 2 > zhi:
        return False
    return math.hypot(oc[0] - c[0], oc[1] - c[1]) <= radius + ob.radius


def check_scene(robot, scene: Scene) -> None:
    """Checks that need the robot: joint counts and limits of joints_deg endpoints,
    obstacles overlapping the base. Raises SceneError naming the field."""
    src = scene.source
    for fname, ep in (("start", scene.start), ("goal", scene.goal)):
        if ep.joints_deg is None:
            continue
        j = ep.joints_deg
        if len(j) != robot.dof:
            raise _err(src, f"{fname}.joints_deg", f"needs {robot.dof} joint angles, got {len(j)}")
        lo, hi = np.degrees(robot.lower), np.degrees(robot.upper)
        for i in range(robot.dof):
            if not (lo[i] - 1e-7 <= j[i] <= hi[i] + 1e-7):
                raise _err(src, f"{fname}.joints_deg[{i}]",
                           f"{j[i]:g} is outside the joint limits [{lo[i]:g}, {hi[i]:g}] deg")
    base = base_cylinder(robot)
    for i, ob in enumerate(scene.obstacles):
        if base is not None:
            hit = overlaps_z_cylinder(ob, *base)
        else:   # conservative: bounding spheres of the base primitives
            hit = False
            for g in robot.geoms:
                if g.body == 0:
                    k, T, s = ob.arrays()
                    r_ob = ob.radius if ob.kind == "sphere" else (
                        float(np.linalg.norm(ob.size) / 2) if ob.kind == "box" else math.hypot(ob.radius, ob.height / 2))
                    if np.linalg.norm(ob.center - g.pose[:3, 3]) <= r_ob + g.bounding_radius:
                        hit = True
        if hit:
            raise _err(src, f"obstacles[{i}]", "overlaps the robot's base")
