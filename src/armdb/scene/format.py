"""Scene files: obstacles, start, goal, options.

(owner: planner work; the dataclasses below are the shared contract.)

Format (YAML, metres, degrees only in ``joints_deg`` and ``rpy_deg``)::

    name: paper-table2            # optional
    obstacles:                    # center = body centre; see armdb.scene.obstacles for every kind
      - {type: sphere,   center: [0.25, 0.15, 0.25], radius: 0.05}
      - {type: box,      center: [0.30, 0.10, 0.10], size: [0.1, 0.1, 0.1], rpy_deg: [0, 0, 30]}
      - {type: cylinder, center: [0.35, 0.30, 0.20], radius: 0.05, height: 0.15}   # axis world z
      - {type: plane,    center: [0, 0, 0.02], normal: [0, 0, 1]}                    # a table top
      - {type: mesh,     file: part.stl, scale: 0.001, center: [0.3, 0, 0], orientation: [1, 0, 0, 0]}
      - {type: points,   file: cloud.ply, radius: 0.005}
    start: {position: [0.460, 0.088, 0.076]}   # TCP position, or {joints_deg: [q1, ..., q5]}
    # a position may add the TCP's orientation, written as an obstacle's:
    # start: {position: [0.4, 0.1, 0.3], rpy_deg: [180, 0, 90]}   # or orientation: [w, x, y, z]
    goal:  {position: [0.200, 0.400, 0.100]}
    options: {e1: 1.0}            # see armdb.settings.OPTION_SPECS; all optional

File names are relative to the scene file. ``parse_scene`` checks the file alone (keys,
types, finite numbers, positive sizes, readable meshes and clouds). ``check_scene(robot,
scene)`` adds the checks that need the robot (joint count and limits, obstacles overlapping
the base), and ``fit_scene`` also crops point clouds to the arm's reach. Reachability and
collisions of the start and goal are checked where they are solved:
``armdb.plan.ik.resolve_endpoint``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..settings import check_option
from .fields import number, rotation, unknown, vector
from .obstacles import Obstacle, parse_obstacle
from .points import reach_mask


def grown(obstacles, margin: float) -> tuple[Obstacle, ...]:
    """The obstacles grown by ``margin`` (m), see Shape.grown: each grown body contains every
    point within margin of the original (boxes and cylinders a little more: their corners
    are not rounded)."""
    m = float(margin)
    if m == 0.0:
        return tuple(obstacles)
    return tuple(o.grown(m) for o in obstacles)


@dataclass(frozen=True)
class Endpoint:
    """A start or goal: exactly one of position (m, TCP) or joint angles (rad; the file's
    ``joints_deg``). orientation: the TCP frame's rotation in the world (3x3), with a
    position only; None: any."""

    position: np.ndarray | None = None
    joints_rad: np.ndarray | None = None
    orientation: np.ndarray | None = None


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


def _where(source: str) -> str:
    return source or "scene"


def _err(src: str, field_: str, msg: str) -> SceneError:
    return SceneError(f"{_where(src)}: {field_}: {msg}")


def _endpoint(d, src, f) -> Endpoint:
    if not isinstance(d, dict):
        raise _err(src, f, "must be a mapping with position or joints_deg")
    unknown(d, ("position", "joints_deg", "orientation", "rpy_deg"), src, f)
    if ("position" in d) == ("joints_deg" in d):
        raise _err(src, f, "give exactly one of position (m) or joints_deg")
    if "position" in d:
        # the TCP's orientation, written as an obstacle's: orientation [w, x, y, z] or rpy_deg
        return Endpoint(position=vector(d["position"], 3, src, f"{f}.position"),
                        orientation=rotation(d, "", src, f))
    for k in ("orientation", "rpy_deg"):
        if k in d:
            raise _err(src, f"{f}.{k}", "goes with a position, not with joints_deg")
    j = d["joints_deg"]
    if not isinstance(j, (list, tuple)) or len(j) == 0:
        raise _err(src, f"{f}.joints_deg", "must be a list of joint angles in degrees")
    return Endpoint(joints_rad=np.radians([number(x, src, f"{f}.joints_deg[{i}]") for i, x in enumerate(j)]))


def parse_obstacles(data, source: str = "", base: Path | str | None = None) -> tuple[Obstacle, ...]:
    """The obstacles of a scene's ``obstacles`` list (None: none). Raises SceneError
    naming the field, e.g. ``obstacles[2].radius``. base: the directory relative file
    names start from (default: the current directory)."""
    obs = data or []
    if not isinstance(obs, list):
        raise _err(source, "obstacles", "must be a list")
    base = Path(base) if base is not None else None
    return tuple(parse_obstacle(o, source, f"obstacles[{i}]", base) for i, o in enumerate(obs))


def _absolute_files(data: dict, base: Path | None) -> dict:
    """The scene mapping with obstacles' relative file names made absolute (what a
    trajectory file stores, so that it can be read from anywhere)."""
    obs = data.get("obstacles")
    if base is None or not isinstance(obs, list) or not any(isinstance(o, dict) and "file" in o for o in obs):
        return data
    fixed = [{**o, "file": str((base / str(o["file"])).resolve())}
             if isinstance(o, dict) and isinstance(o.get("file"), str) and not Path(o["file"]).is_absolute() else o
             for o in obs]
    return {**data, "obstacles": fixed}


def parse_scene(data, source: str = "", base: Path | str | None = None) -> Scene:
    """A Scene from the mapping read from a scene file (``base``: the directory its file
    names are relative to; load_scene gives the file's). Raises SceneError naming the field."""
    if not isinstance(data, dict):
        raise SceneError(f"{_where(source)}: a scene file must be a mapping with obstacles, start and goal")
    unknown(data, _TOP_KEYS, source, "")
    for k in ("start", "goal"):
        if k not in data:
            raise _err(source, k, "missing")
    name = data.get("name", "")
    if name is None:
        name = ""
    if not isinstance(name, str):
        raise _err(source, "name", "must be a string")
    base = Path(base) if base is not None else None
    obstacles = parse_obstacles(data.get("obstacles"), source, base)
    opts = data.get("options", {}) or {}
    if not isinstance(opts, dict):
        raise _err(source, "options", "must be a mapping")
    options = {k: check_option(str(k), v, f"{_where(source)}: options") for k, v in opts.items()}
    return Scene(obstacles=obstacles, start=_endpoint(data["start"], source, "start"),
                 goal=_endpoint(data["goal"], source, "goal"), name=name, options=options,
                 source=source, raw=_absolute_files(data, base))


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
    return parse_scene(data, str(path), p.resolve().parent)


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


def fit_scene(robot, scene: Scene, margin: float = 0.0) -> Scene:
    """check_scene, then the scene with every point cloud cropped to the points whose ball,
    grown by ``margin`` (m, the margin the planner will add), can meet the arm
    (armdb.scene.points.reach_mask); a cloud with no such point is left out. The same scene
    when nothing is cut."""
    check_scene(robot, scene)
    obs = []
    for ob in scene.obstacles:
        if ob.kind == "points":
            s = ob.shape
            keep = reach_mask(ob.cloud.points @ s.pose[:3, :3].T + s.pose[:3, 3], float(s.size[0]) + margin, robot)
            if not keep.any():
                continue
            if not keep.all():
                ob = dataclasses.replace(ob, cloud=dataclasses.replace(ob.cloud, points=np.ascontiguousarray(
                    ob.cloud.points[keep])))
        obs.append(ob)
    if len(obs) == len(scene.obstacles) and all(a is b for a, b in zip(obs, scene.obstacles)):
        return scene
    return dataclasses.replace(scene, obstacles=tuple(obs))
