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
    options: {e1: 1.0}            # see armdb.settings.OPTION_SPECS; all optional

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

from ..errors import SceneError
from ..model.shapes import Shape
from ..settings import check_option


@dataclass(frozen=True)
class Obstacle:
    """One obstacle of a scene file, in metres. Cylinder axis along world z; ``center`` is
    the body centre. kind: "sphere" (radius), "box" (size = full edges), "cylinder" (radius,
    height). ``margin``: the obstacle grown by it (``grown``). Its geometry is ``shape``."""

    kind: str
    center: np.ndarray
    radius: float = 0.0
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))
    height: float = 0.0
    margin: float = 0.0

    @property
    def shape(self) -> Shape:
        s = self.__dict__.get("_shape")
        if s is None:
            T = np.eye(4)
            T[:3, 3] = self.center
            dims = {"sphere": (self.radius, 0.0, 0.0), "box": tuple(np.asarray(self.size, dtype=np.float64)),
                    "cylinder": (self.radius, self.height, 0.0)}[self.kind]
            s = Shape(self.kind, T, np.array(dims, dtype=np.float64)).grown(self.margin)
            object.__setattr__(self, "_shape", s)
        return s

    def arrays(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(kind code, 4x4 pose, size triple) for the C++ core."""
        s = self.shape
        return s.code, s.pose, s.size


def grown(obstacles, margin: float) -> tuple[Obstacle, ...]:
    """The obstacles grown by ``margin`` (m), see Shape.grown: each grown body contains every
    point within margin of the original (boxes and cylinders a little more: their corners
    are not rounded)."""
    m = float(margin)
    if m == 0.0:
        return tuple(obstacles)
    return tuple(dataclasses.replace(o, margin=o.margin + m) for o in obstacles)


@dataclass(frozen=True)
class Endpoint:
    """A start or goal: exactly one of position (m, TCP) or joint angles (rad; the file's
    ``joints_deg``)."""

    position: np.ndarray | None = None
    joints_rad: np.ndarray | None = None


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
# parsing (no robot needed)
# --------------------------------------------------------------------------------------

_TOP_KEYS = ("name", "obstacles", "start", "goal", "options")
_OBSTACLE_KEYS = {"sphere": ("type", "center", "radius"),
                  "box": ("type", "center", "size"),
                  "cylinder": ("type", "center", "radius", "height")}


def _where(source: str) -> str:
    return source or "scene"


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
    return Endpoint(joints_rad=np.radians([_number(x, src, f"{f}.joints_deg[{i}]") for i, x in enumerate(j)]))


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

def overlaps_base(robot, ob: Obstacle) -> bool:
    """Whether an obstacle meets the robot's fixed base (exact, closed sets)."""
    return any(ob.shape.touches(g.shape) for g in robot.geoms if g.body == 0)


def check_scene(robot, scene: Scene) -> None:
    """Checks that need the robot: joint counts and limits of joints_deg endpoints,
    obstacles overlapping the base. Raises SceneError naming the field."""
    src = scene.source
    for fname, ep in (("start", scene.start), ("goal", scene.goal)):
        if ep.joints_rad is None:
            continue
        j = np.degrees(ep.joints_rad)          # the file's numbers, for the messages
        if len(j) != robot.dof:
            raise _err(src, f"{fname}.joints_deg", f"needs {robot.dof} joint angles, got {len(j)}")
        lo, hi = np.degrees(robot.lower), np.degrees(robot.upper)
        for i in range(robot.dof):
            if not (lo[i] - 1e-7 <= j[i] <= hi[i] + 1e-7):
                raise _err(src, f"{fname}.joints_deg[{i}]",
                           f"{j[i]:g} is outside the joint limits [{lo[i]:g}, {hi[i]:g}] deg")
    for i, ob in enumerate(scene.obstacles):
        if overlaps_base(robot, ob):
            raise _err(src, f"obstacles[{i}]", "overlaps the robot's base")
