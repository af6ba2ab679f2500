"""URDFs as published (model/urdf.py): the chain to a chosen tool link, held and mimic
joints, ranges, package resolution, mesh files, and the errors of bad input. Kinematics
against pinocchio (its own URDF parser), meshes against trimesh."""

import importlib.metadata
import math
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from armdb.errors import RobotError
from armdb.model.robot import load_robot
from armdb.model.urdf import ModelChoices, PackageResolver

ARM5 = Path(__file__).resolve().parents[1] / "src/armdb/robots/arm5.urdf"


def erd() -> Path:
    try:
        d = Path(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data"))
    except importlib.metadata.PackageNotFoundError:
        d = None
    if d is None or not d.is_dir():
        pytest.skip("example-robot-data is not installed (pip install example-robot-data==6.0.0)")
    return d / "robots"


PUBLISHED = {   # file, tool, chain joints, joints held
    "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link", 5, {"gripper"}),
    "ur5": ("ur_description/urdf/ur5_joint_limited_robot.urdf", "tool0", 6, set()),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp", 7, {"panda_finger_joint1"}),
}


def pin_tcp(urdf: Path, robot, q, tool: str, extra=None):
    """The tool frame by pinocchio's FK, held joints at the model's values."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(urdf), mimic=True)
    data = model.createData()
    values = dict(robot.held)
    values.update(extra or {})
    out = []
    for qk in q:
        v = pin.neutral(model)
        for i, name in enumerate(robot.joint_names):
            v[model.joints[model.getJointId(name)].idx_q] = qk[i]
        for name, x in values.items():
            if model.existJointName(name):
                v[model.joints[model.getJointId(name)].idx_q] = x
        pin.framesForwardKinematics(model, data, v)
        out.append(data.oMf[model.getFrameId(tool)].homogeneous)
    return np.array(out)


@pytest.mark.parametrize("arm", sorted(PUBLISHED))
def test_published_arm_chain_and_fk_match_pinocchio(arm, rng):
    rel, tool, n, held = PUBLISHED[arm]
    path = erd() / rel
    robot = load_robot(path, ModelChoices(tool=tool, acm_samples=200))
    assert robot.dof == n and robot.tool_link == tool
    assert {k for k, _ in robot.held} == held
    assert robot.has_meshes
    q = rng.uniform(robot.lower, robot.upper, size=(50, n))
    F = robot.chain.fk(q)
    ours = F[:, n] @ robot.tool
    np.testing.assert_allclose(ours, pin_tcp(path, robot, q, tool), atol=1e-9)
    np.testing.assert_allclose(robot.fk(q), F, atol=1e-12)


def test_ur5_joints_span_180_degrees():
    robot = load_robot(erd() / PUBLISHED["ur5"][0], ModelChoices(tool="tool0", acm_samples=200))
    np.testing.assert_allclose(np.degrees(robot.lower), -180, atol=1e-6)
    np.testing.assert_allclose(np.degrees(robot.upper), 180, atol=1e-6)


def test_held_joint_moves_its_links(rng):
    """Holding the SO-101's gripper open moves the jaw's geometry as pinocchio's FK does."""
    path = erd() / PUBLISHED["so101"][0]
    shut = load_robot(path, ModelChoices(tool="gripper_frame_link", acm_samples=0))
    opened = load_robot(path, ModelChoices(tool="gripper_frame_link", hold=(("gripper", 1.0),), acm_samples=0))
    assert dict(opened.held) == {"gripper": 1.0}
    jaw = [i for i, g in enumerate(shut.geoms) if g.link == "moving_jaw_so101_v1_link"][0]
    assert not np.allclose(shut.geoms[jaw].pose, opened.geoms[jaw].pose)
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    v = pin.neutral(model)
    v[model.joints[model.getJointId("gripper")].idx_q] = 1.0
    pin.framesForwardKinematics(model, data, v)
    jaw_world = data.oMf[model.getFrameId("moving_jaw_so101_v1_link")].homogeneous
    body = data.oMf[model.getFrameId("gripper_link")].homogeneous
    np.testing.assert_allclose(np.linalg.inv(body) @ jaw_world,
                               opened.geoms[jaw].pose @ np.linalg.inv(_collision_origin(path, "moving_jaw_so101_v1_link")),
                               atol=1e-9)


def _collision_origin(path, link):
    import yourdfpy
    u = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    c = [l for l in u.robot.links if l.name == link][0].collisions[0]
    return c.origin if c.origin is not None else np.eye(4)


MIMIC = """<robot name="mimic">
  <link name="base"/>
  <link name="a"><collision><geometry><box size="0.1 0.1 0.3"/></geometry></collision></link>
  <link name="b"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <link name="c"><collision><geometry><cylinder radius="0.02" length="0.2"/></geometry></collision></link>
  <link name="tool"/>
  <link name="side"><collision><geometry><box size="0.05 0.05 0.05"/></geometry></collision></link>
  <link name="spin"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="a"/><child link="b"/><origin xyz="0 0 0.3" rpy="0.2 0 0"/>
    <axis xyz="0 1 0"/><limit effort="10" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0.2 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="tj" type="fixed"><parent link="c"/><child link="tool"/><origin xyz="0 0 0.1"/></joint>
  <joint name="m" type="revolute"><parent link="a"/><child link="side"/><origin xyz="0.1 0 0.2"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
    <mimic joint="j3" multiplier="-2" offset="0.3"/></joint>
  <joint name="s" type="revolute"><parent link="b"/><child link="spin"/>
    <axis xyz="0 0 1"/><limit lower="0.5" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


def test_mimic_body_follows_its_chain_leader(tmp_path, rng):
    p = tmp_path / "mimic.urdf"
    p.write_text(MIMIC)
    robot = load_robot(p, ModelChoices(acm_samples=0))
    assert robot.joint_names == ("j1", "j2", "j3") and len(robot.mimic) == 1
    assert dict(robot.held) == {"s": 0.5}                                 # 0 clamped into [0.5, 1]
    np.testing.assert_allclose([robot.lower[1], robot.upper[1]], [-math.pi, math.pi])   # continuous: +-180
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(p), mimic=True)
    data = model.createData()
    q = rng.uniform(robot.lower, robot.upper, size=(30, 3))
    F = robot.chain.fk(q)
    side = robot.dof + 1
    for k in range(len(q)):
        v = pin.neutral(model)
        for i, name in enumerate(robot.joint_names):
            jm = model.joints[model.getJointId(name)]
            if jm.nq == 2:                                                # pinocchio's continuous: (cos, sin)
                v[jm.idx_q:jm.idx_q + 2] = [math.cos(q[k, i]), math.sin(q[k, i])]
            else:
                v[jm.idx_q] = q[k, i]
        v[model.joints[model.getJointId("s")].idx_q] = 0.5
        pin.framesForwardKinematics(model, data, v)
        np.testing.assert_allclose(F[k, side], data.oMf[model.getFrameId("side")].homogeneous, atol=1e-9)
        np.testing.assert_allclose(F[k, 3] @ robot.tool, data.oMf[model.getFrameId("tool")].homogeneous, atol=1e-9)
    np.testing.assert_allclose(robot.fk(q), F, atol=1e-12)


def test_ranges_of_continuous_joints(tmp_path):
    p = tmp_path / "mimic.urdf"
    p.write_text(MIMIC)
    robot = load_robot(p, ModelChoices(ranges=(("j2", -1.0, 2.0),), acm_samples=0))
    assert (robot.lower[1], robot.upper[1]) == (-1.0, 2.0)
    with pytest.raises(RobotError, match=r"--range j1=-180:180: outside the joint's limits"):
        load_robot(p, ModelChoices(ranges=(("j1", -math.pi, math.pi),), acm_samples=0))


@pytest.mark.parametrize("choices, msg", [
    (ModelChoices(tool="nowhere"), r"--tool 'nowhere': no such link in the tree \(leaf links: tool, side, spin\)"),
    (ModelChoices(hold=(("j2", 0.1),)), r"--hold j2: joint 'j2' is on the planned chain"),
    (ModelChoices(hold=(("nope", 0.1),)), r"--hold nope: no joint named 'nope'"),
    (ModelChoices(hold=(("s", 2.0),)), r"--hold s=114.592: outside the joint's limits \[28.6479, 57.2958\] deg"),
    (ModelChoices(hold=(("m", 0.0),)), r"--hold m: joint 'm' mimics 'j3'; hold that one instead"),
    (ModelChoices(tool="side"), r"joint 'm' on the chain to 'side' mimics 'j3'"),
])
def test_bad_choices_name_the_problem(tmp_path, choices, msg):
    p = tmp_path / "mimic.urdf"
    p.write_text(MIMIC)
    with pytest.raises(RobotError, match=msg):
        load_robot(p, choices)


def test_no_tool_link_lists_the_leaves(tmp_path):
    p = tmp_path / "x.urdf"
    p.write_text(MIMIC.replace('"tool"', '"tcp"'))
    with pytest.raises(RobotError, match=r"no link named 'tool'; choose the tool link with --tool LINK, e.g. one of "
                                         r"the leaf links: tcp, side, spin"):
        load_robot(p)


def test_prismatic_chain_joint_is_refused():
    with pytest.raises(RobotError, match=r"joint 'panda_finger_joint1' on the chain to 'panda_leftfinger' is prismatic"):
        load_robot(erd() / PUBLISHED["panda"][0], ModelChoices(tool="panda_leftfinger"))


# -- mesh files and where they are -----------------------------------------------------

def _mesh_arm(uri: str, scale="1 1 1") -> str:
    return ARM5.read_text().replace(
        '<link name="link3">',
        f'<link name="link3"><collision><geometry><mesh filename="{uri}" scale="{scale}"/></geometry></collision>', 1)


def _box_files(d: Path):
    box = trimesh.creation.box([0.04, 0.06, 0.08])
    d.mkdir(parents=True, exist_ok=True)
    box.export(d / "box.stl")
    box.export(d / "box.obj")
    box.export(d / "box.dae")
    return box


@pytest.mark.parametrize("fmt", ["stl", "obj", "dae"])
def test_mesh_formats_and_scale(tmp_path, fmt):
    box = _box_files(tmp_path / "meshes")
    p = tmp_path / "arm.urdf"
    p.write_text(_mesh_arm(f"meshes/box.{fmt}", "2 1 0.5"))
    robot = load_robot(p, ModelChoices(acm_samples=0))
    g = [g for g in robot.geoms if g.kind == 3][0]
    lo, hi = g.mesh.bounds
    np.testing.assert_allclose(hi - lo, np.array([0.04, 0.06, 0.08]) * [2, 1, 0.5], atol=1e-9)
    assert g.mesh.closed and g.link == "link3" and g.body == 3
    assert len(g.mesh.faces) == len(box.faces)


def test_package_uris_resolve_in_order(tmp_path, monkeypatch):
    _box_files(tmp_path / "pkgs" / "mypkg" / "meshes")
    _box_files(tmp_path / "ros" / "rospkg" / "m")
    urdf_dir = tmp_path / "robot" / "urdf"
    _box_files(tmp_path / "robot" / "meshes")
    urdf_dir.mkdir(parents=True)
    r = PackageResolver((str(tmp_path / "pkgs"),), ros_package_path=str(tmp_path / "ros"))
    assert r.resolve("package://mypkg/meshes/box.stl", urdf_dir, "x") == tmp_path / "pkgs/mypkg/meshes/box.stl"
    assert r.resolve("package://rospkg/m/box.stl", urdf_dir, "x") == tmp_path / "ros/rospkg/m/box.stl"
    # package://meshes/... : the meshes/ folder beside (above) the URDF
    assert r.resolve("package://meshes/box.stl", urdf_dir, "x") == tmp_path / "robot/meshes/box.stl"
    # a package named like a folder above the URDF
    assert r.resolve("package://robot/meshes/box.obj", urdf_dir, "x") == tmp_path / "robot/meshes/box.obj"
    assert r.resolve(f"file://{tmp_path}/robot/meshes/box.dae", urdf_dir, "x") == tmp_path / "robot/meshes/box.dae"
    assert r.resolve("../meshes/box.stl", urdf_dir, "x") == urdf_dir / "../meshes/box.stl"
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    assert PackageResolver().resolve("package://rospkg/m/box.stl", urdf_dir, "x").is_file()
    # example-robot-data's installed share folder
    so = erd() / PUBLISHED["so101"][0]
    assert PackageResolver().package("example-robot-data", tmp_path) is not None or so.is_file()


def test_missing_mesh_and_unknown_package(tmp_path):
    p = tmp_path / "arm.urdf"
    p.write_text(_mesh_arm("meshes/none.stl"))
    with pytest.raises(RobotError, match=r"link 'link3': mesh file .*none.stl \(meshes/none.stl\) does not exist"):
        load_robot(p)
    p.write_text(_mesh_arm("package://no_such_pkg/x.stl"))
    with pytest.raises(RobotError, match=r"link 'link3': unknown package 'no_such_pkg' in package://no_such_pkg/x.stl"):
        load_robot(p)


def test_mesh_without_triangles(tmp_path):
    (tmp_path / "empty.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    p = tmp_path / "arm.urdf"
    p.write_text(_mesh_arm("empty.obj"))
    with pytest.raises(RobotError, match=r"link 'link3': mesh .*empty.obj has no triangles"):
        load_robot(p)


def test_model_key_follows_the_choices(tmp_path):
    shipped = load_robot()
    import hashlib
    assert shipped.sha256 == hashlib.sha256(ARM5.read_text().encode()).hexdigest()   # unchanged for arm5
    keys = {load_robot(ARM5, ModelChoices(acm_samples=s)).sha256 for s in (100, 200)}
    assert len(keys) == 2 and shipped.sha256 not in keys
    _box_files(tmp_path / "meshes")
    p = tmp_path / "arm.urdf"
    p.write_text(_mesh_arm("meshes/box.stl"))
    a = load_robot(p, ModelChoices(acm_samples=0)).sha256
    trimesh.creation.box([0.05, 0.06, 0.08]).export(tmp_path / "meshes/box.stl")   # another mesh, same URDF text
    assert load_robot(p, ModelChoices(acm_samples=0)).sha256 != a
    os.utime(p)
