"""MoveIt planning scenes and motion-plan requests, as YAML (what ``ros2 topic echo`` of a
moveit_msgs/PlanningScene or MotionPlanRequest, or MoveIt's scene dumps to YAML, print).

Planning scene: ``world.collision_objects``, each with an optional object ``pose``, and
``primitives`` (shape_msgs/SolidPrimitive: type 1 BOX dimensions [x, y, z], 2 SPHERE
[radius], 3 CYLINDER [height, radius]; the names BOX, SPHERE, CYLINDER too) with
``primitive_poses``, and ``meshes`` (vertices {x, y, z}, triangles {vertex_indices}) with
``mesh_poses``. Poses are {position: {x, y, z}, orientation: {x, y, z, w}} (ROS order: w
last), in the frame of the robot's base (``header.frame_id`` is not resolved). Objects
whose ``operation`` is REMOVE (1) are left out. Cones, prisms, planes (moveit ``planes``)
and octomaps are refused with one line naming them.

Motion-plan request (the message itself, or under ``request:`` or
``motion_plan_request:``): ``start_state.joint_state`` {name, position} and the first of
``goal_constraints`` with ``joint_constraints`` [{joint_name, position}]. Every joint of
the planned chain must be given; names of the robot's other joints (a gripper, a held
joint) are ignored; a name the robot does not have is an error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..model.robot import urdf_joint_types
from .fields import number
from .format import Endpoint, Scene, parse_scene
from .poses import quat_matrix

PRIMITIVES = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone", 5: "prism"}
_NAMES = {v.upper(): k for k, v in PRIMITIVES.items()}
REMOVE = 1


def _err(src, f, msg) -> SceneError:
    return SceneError(f"{src}: {f}: {msg}")


def read_yaml(path, what: str):
    import yaml
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise SceneError(f"{path}: cannot read {what} ({e.strerror or e})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise SceneError(f"{path}: not valid YAML" + (f" at line {mark.line + 1}" if mark else "")) from None


def _mapping(v, src, f) -> dict:
    if not isinstance(v, dict):
        raise _err(src, f, "must be a mapping")
    return v


def _xyz(d, keys, src, f) -> np.ndarray:
    d = _mapping(d, src, f)
    for k in keys:
        if k not in d:
            raise _err(src, f"{f}.{k}", "missing")
    return np.array([number(d[k], src, f"{f}.{k}") for k in keys])


def _pose(d, src, f) -> np.ndarray:
    """The 4x4 of a geometry_msgs/Pose (missing position or orientation: zero, identity)."""
    d = _mapping(d, src, f)
    T = np.eye(4)
    if "position" in d:
        T[:3, 3] = _xyz(d["position"], "xyz", src, f"{f}.position")
    if "orientation" in d:
        x, y, z, w = _xyz(d["orientation"], "xyzw", src, f"{f}.orientation")
        try:
            T[:3, :3] = quat_matrix(w, x, y, z)
        except ValueError as e:
            raise _err(src, f"{f}.orientation", f"{e} (x, y, z, w)") from None
    return T


def _primitive(p, T, src, f) -> dict:
    p = _mapping(p, src, f)
    t = p.get("type")
    code = _NAMES.get(t.upper()) if isinstance(t, str) else t
    if isinstance(code, bool) or code not in PRIMITIVES:
        raise _err(src, f"{f}.type", f"unknown shape type {t!r} (known: 1 BOX, 2 SPHERE, 3 CYLINDER)")
    kind = PRIMITIVES[code]
    if kind in ("cone", "prism"):
        raise _err(src, f"{f}.type", f"{kind} primitives are not supported (box, sphere, cylinder)")
    dims = p.get("dimensions")
    need = {"box": 3, "sphere": 1, "cylinder": 2}[kind]
    if not isinstance(dims, list) or len(dims) < need:
        raise _err(src, f"{f}.dimensions", f"a {kind} needs {need} dimensions")
    dims = [number(x, src, f"{f}.dimensions[{i}]", True) for i, x in enumerate(dims[:need])]
    pose = {"center": T[:3, 3].tolist(), "orientation": _wxyz(T)}
    if kind == "box":
        return {"type": "box", "size": dims, **pose}
    if kind == "sphere":
        return {"type": "sphere", "radius": dims[0], **pose}
    return {"type": "cylinder", "height": dims[0], "radius": dims[1], **pose}


def _wxyz(T) -> list:
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return [float(w), float(x), float(y), float(z)]


def _mesh(m, T, src, f) -> dict:
    m = _mapping(m, src, f)
    V = m.get("vertices")
    tris = m.get("triangles")
    if not isinstance(V, list) or not V:
        raise _err(src, f"{f}.vertices", "must be a non-empty list of {x, y, z}")
    if not isinstance(tris, list) or not tris:
        raise _err(src, f"{f}.triangles", "must be a non-empty list of {vertex_indices: [i, j, k]}")
    verts = [_xyz(v, "xyz", src, f"{f}.vertices[{i}]").tolist() for i, v in enumerate(V)]
    faces = [_mapping(t, src, f"{f}.triangles[{i}]").get("vertex_indices") for i, t in enumerate(tris)]
    faces = [list(t) if isinstance(t, (list, tuple)) else t for t in faces]
    return {"type": "mesh", "vertices": verts, "faces": faces, "center": T[:3, 3].tolist(), "orientation": _wxyz(T)}


def _listed(o, key, src, f) -> list:
    v = o.get(key) or []
    if not isinstance(v, list):
        raise _err(src, f"{f}.{key}", "must be a list")
    return v


def _object(o, src, f) -> list[dict]:
    o = _mapping(o, src, f)
    if o.get("operation", 0) == REMOVE:
        return []
    if o.get("planes"):
        raise _err(src, f"{f}.planes", "MoveIt planes are not supported (give a box, or an armdb plane)")
    base = _pose(o["pose"], src, f"{f}.pose") if "pose" in o else np.eye(4)
    out = []
    for key, poses_key, make in (("primitives", "primitive_poses", _primitive), ("meshes", "mesh_poses", _mesh)):
        shapes, poses = _listed(o, key, src, f), _listed(o, poses_key, src, f)
        if len(poses) != len(shapes):
            raise _err(src, f"{f}.{poses_key}", f"{len(poses)} poses for {len(shapes)} {key}")
        for i, (s, p) in enumerate(zip(shapes, poses)):
            out.append(make(s, base @ _pose(p, src, f"{f}.{poses_key}[{i}]"), src, f"{f}.{key}[{i}]"))
    return out


def planning_scene_obstacles(data, src: str) -> list[dict]:
    """The obstacles of a moveit_msgs/PlanningScene mapping, as armdb scene-file obstacles."""
    d = _mapping(data, src, "planning scene")
    world = _mapping(d.get("world") or {}, src, "world")
    octo = world.get("octomap")
    if isinstance(octo, dict) and isinstance(octo.get("octomap"), dict) and octo["octomap"].get("data"):
        raise _err(src, "world.octomap", "octomaps are not read (give the cloud as an armdb points obstacle)")
    objs = world.get("collision_objects") or []
    if not isinstance(objs, list):
        raise _err(src, "world.collision_objects", "must be a list")
    return [ob for i, o in enumerate(objs) for ob in _object(o, src, f"world.collision_objects[{i}]")]


def _joints(names, values, robot, src, f) -> np.ndarray:
    """Joint values in the order of the robot's chain; SceneError naming what is wrong."""
    if not isinstance(names, list) or not isinstance(values, list) or len(names) != len(values):
        raise _err(src, f, "needs lists name and position of one length")
    known = set(urdf_joint_types(robot.urdf_path)) if robot.urdf_path else set(robot.joint_names)
    given = {}
    for i, (n, v) in enumerate(zip(names, values)):
        if n not in known:
            raise _err(src, f"{f}.name[{i}]", f"{n!r} is not a joint of {robot.name}")
        given[n] = number(v, src, f"{f}.position[{i}]")
    missing = [n for n in robot.joint_names if n not in given]
    if missing:
        raise _err(src, f, f"no value for joint {missing[0]!r} of the planned chain ({', '.join(robot.joint_names)})")
    return np.array([given[n] for n in robot.joint_names])


def parse_request(data, robot, src: str) -> tuple[Endpoint, Endpoint]:
    """(start, goal) of a moveit_msgs/MotionPlanRequest mapping, joint angles in rad."""
    d = _mapping(data, src, "request")
    for k in ("request", "motion_plan_request"):
        if k in d and isinstance(d[k], dict):
            d = d[k]
    js = _mapping(_mapping(d.get("start_state"), src, "start_state").get("joint_state"), src,
                  "start_state.joint_state")
    start = _joints(js.get("name"), js.get("position"), robot, src, "start_state.joint_state")
    goals = d.get("goal_constraints")
    if not isinstance(goals, list) or not goals:
        raise _err(src, "goal_constraints", "must be a non-empty list (armdb plans to the first)")
    jc = _mapping(goals[0], src, "goal_constraints[0]").get("joint_constraints")
    if not isinstance(jc, list) or not jc:
        raise _err(src, "goal_constraints[0].joint_constraints",
                   "must be a non-empty list (armdb reads joint goals; pose goals are not read)")
    items = [_mapping(c, src, f"goal_constraints[0].joint_constraints[{i}]") for i, c in enumerate(jc)]
    goal = _joints([c.get("joint_name") for c in items], [c.get("position") for c in items], robot, src,
                   "goal_constraints[0].joint_constraints")
    return Endpoint(joints_rad=start), Endpoint(joints_rad=goal)


def load_moveit(request_path, scene_path, robot) -> Scene:
    """The Scene of a MoveIt motion-plan request file and a planning-scene file (its
    ``raw``: the same scene in armdb's format, joints in degrees)."""
    obstacles = planning_scene_obstacles(read_yaml(scene_path, "planning scene"), str(scene_path))
    start, goal = parse_request(read_yaml(request_path, "motion-plan request"), robot, str(request_path))
    data = {"name": Path(request_path).stem, "obstacles": obstacles,
            "start": {"joints_deg": np.degrees(start.joints_rad).tolist()},
            "goal": {"joints_deg": np.degrees(goal.joints_rad).tolist()}}
    return parse_scene(data, str(request_path))
