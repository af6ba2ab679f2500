"""MoveIt planning scenes and motion-plan requests (YAML) read into scenes: poses against
scipy's quaternions (x, y, z, w), joint names mapped onto the chain, the CLI, bad input."""

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from armdb.cli import main
from armdb.errors import SceneError
from armdb.scene.moveit import load_moveit


def _pose(p, q):
    return {"position": dict(zip("xyz", map(float, p))), "orientation": dict(zip("xyzw", map(float, q)))}


Q1 = [0.0, 0.0, np.sin(np.pi / 8), np.cos(np.pi / 8)]          # 45 deg about z, x y z w
Q2 = list(Rotation.from_euler("xyz", [20, -30, 50], degrees=True).as_quat())


def _scene(objects):
    return {"name": "s", "world": {"collision_objects": objects}}


OBJECTS = [
    {"id": "table", "header": {"frame_id": "world"}, "operation": 0,
     "primitives": [{"type": 1, "dimensions": [0.3, 0.2, 0.02]}, {"type": "CYLINDER", "dimensions": [0.2, 0.03]}],
     "primitive_poses": [_pose([0.35, 0.0, 0.1], Q1), _pose([-0.3, 0.25, 0.2], Q2)]},
    {"id": "ball", "pose": _pose([0.0, 0.3, 0.3], Q1),
     "primitives": [{"type": 2, "dimensions": [0.04]}], "primitive_poses": [_pose([0.1, 0.0, 0.0], [0, 0, 0, 1])]},
    {"id": "wedge", "meshes": [{"vertices": [dict(zip("xyz", v)) for v in
                                             ([0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1])],
                                "triangles": [{"vertex_indices": t} for t in
                                              ([0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3])]}],
     "mesh_poses": [_pose([-0.3, -0.3, 0.2], Q2)]},
    {"id": "gone", "operation": 1, "primitives": [{"type": 1, "dimensions": [1, 1, 1]}],
     "primitive_poses": [_pose([0, 0, 0], [0, 0, 0, 1])]},
]


def _request(robot, start, goal, extra=()):
    names = list(robot.joint_names) + [n for n, _ in extra]
    return {"group_name": "arm", "start_state": {"joint_state": {
        "name": names[::-1], "position": [float(v) for v in (list(start) + [v for _, v in extra])[::-1]]}},
        "goal_constraints": [{"joint_constraints": [
            {"joint_name": n, "position": float(v), "tolerance_above": 1e-4, "tolerance_below": 1e-4, "weight": 1.0}
            for n, v in zip(robot.joint_names, goal)]}]}


def _write(tmp_path, scene, request):
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(scene))
    (tmp_path / "request.yaml").write_text(yaml.safe_dump({"motion_plan_request": request}))
    return tmp_path / "request.yaml", tmp_path / "scene.yaml"


def test_planning_scene_and_request(robot, tmp_path):
    start, goal = np.radians([0, 10, 20, 0, 0]), np.radians([40, 20, 10, 10, 0])
    # tool_joint: a joint of the URDF off the planned chain, ignored
    rq, sc = _write(tmp_path, _scene(OBJECTS), _request(robot, start[:robot.dof], goal[:robot.dof],
                                                        extra=[("tool_joint", 0.0)]))
    scene = load_moveit(rq, sc, robot)
    box, cyl, ball, wedge = scene.obstacles
    np.testing.assert_allclose(box.pose[:3, :3], Rotation.from_quat(Q1).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(box.size, [0.3, 0.2, 0.02])
    np.testing.assert_allclose(cyl.pose[:3, :3], Rotation.from_quat(Q2).as_matrix(), atol=1e-12)
    assert (cyl.height, cyl.radius) == (0.2, 0.03)                 # CYLINDER: [height, radius]
    # the object pose composes with the primitive's: 45 deg about z takes x onto (1, 1)/sqrt 2
    np.testing.assert_allclose(ball.center, [0.1 / np.sqrt(2), 0.3 + 0.1 / np.sqrt(2), 0.3], atol=1e-12)
    assert wedge.kind == "mesh" and wedge.mesh.closed
    np.testing.assert_allclose(wedge.mesh.vertices @ wedge.pose[:3, :3].T + wedge.pose[:3, 3],
                               Rotation.from_quat(Q2).apply(np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0],
                                                                      [0, 0, 0.1]])) + [-0.3, -0.3, 0.2], atol=1e-12)
    np.testing.assert_allclose(scene.start.joints_rad, start[:robot.dof], atol=1e-12)
    np.testing.assert_allclose(scene.goal.joints_rad, goal[:robot.dof], atol=1e-12)


@pytest.mark.parametrize("change, msg", [
    (lambda s, r: s["world"]["collision_objects"][0]["primitives"].__setitem__(0, {"type": 4, "dimensions": [1, 1]}),
     "cone primitives are not supported"),
    (lambda s, r: s["world"]["collision_objects"][0]["primitives"].__setitem__(0, {"type": 9, "dimensions": [1]}),
     "unknown shape type 9"),
    (lambda s, r: s["world"]["collision_objects"][0]["primitive_poses"][0].__setitem__(
        "orientation", {"x": 0, "y": 0, "z": 0, "w": 0}), "zero length"),
    (lambda s, r: s["world"]["collision_objects"][0]["primitive_poses"].pop(), "1 poses for 2 primitives"),
    (lambda s, r: r["start_state"]["joint_state"]["name"].__setitem__(0, "no_such_joint"), "not a joint of"),
    (lambda s, r: r["goal_constraints"][0]["joint_constraints"].pop(), "no value for joint"),
    (lambda s, r: r.__setitem__("goal_constraints", []), "non-empty list"),
])
def test_bad_moveit_input(robot, tmp_path, change, msg):
    scene, req = _scene([dict(o) for o in OBJECTS[:1]]), _request(robot, np.zeros(robot.dof), np.ones(robot.dof) * 0.1)
    scene["world"]["collision_objects"][0] = {**OBJECTS[0], "primitives": list(OBJECTS[0]["primitives"]),
                                              "primitive_poses": [dict(p) for p in OBJECTS[0]["primitive_poses"]]}
    change(scene, req)
    rq, sc = _write(tmp_path, scene, req)
    with pytest.raises(SceneError, match=msg) as e:
        load_moveit(rq, sc, robot)
    assert "\n" not in str(e.value)
    r = CliRunner().invoke(main, ["query", str(rq), "--scene", str(sc), "--no-trajectory"])
    assert r.exit_code == 2 and msg.split()[0] in r.output and "Traceback" not in r.output


def test_query_plans_a_moveit_request(robot, tmp_path, db20_path):
    start, goal = np.radians([-60, 30, 20, 0, 0])[:robot.dof], np.radians([60, 30, 20, 0, 0])[:robot.dof]
    scene = _scene([{"id": "post", "primitives": [{"type": 3, "dimensions": [0.3, 0.04]}],
                     "primitive_poses": [_pose([0.3, 0.0, 0.25], [0, 0, 0, 1])]}])
    rq, sc = _write(tmp_path, scene, _request(robot, start, goal))
    r = CliRunner().invoke(main, ["query", str(rq), "--scene", str(sc), "--no-trajectory", "--json"])
    assert r.exit_code == 0, r.output
    import json
    path = np.radians(json.loads(r.output)["path"]["waypoints_deg"])
    np.testing.assert_allclose(path[0], start, atol=1e-6)
    np.testing.assert_allclose(path[-1], goal, atol=1e-6)


def test_example_files(robot):
    from pathlib import Path
    d = Path(__file__).resolve().parent.parent / "examples" / "moveit"
    scene = load_moveit(d / "motion_plan_request.yaml", d / "planning_scene.yaml", robot)
    assert [o.kind for o in scene.obstacles] == ["box", "cylinder"]
    np.testing.assert_allclose(scene.obstacles[0].pose[:3, :3],
                               Rotation.from_quat([0, 0, 0.0998, 0.9950]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(scene.start.joints_rad, [-1.0, 0.5, 0.4, 0.0, 0.0])
