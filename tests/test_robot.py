"""The shipped URDF: structure, limits, reach, and C++ FK against pinocchio."""

import numpy as np
import pytest

from armdb.errors import RobotError
from armdb.model.robot import load_robot

# start and end points of the paper's Tables 2 and 7 (m)
PAPER_POINTS = np.array([
    [0.460, 0.088, 0.076], [0.200, 0.400, 0.100],
    [0.461, 0.114, 0.064], [0.130, 0.373, 0.139],
    [0.461, 0.010, 0.053], [0.140, 0.440, 0.060],
    [0.127, 0.314, 0.061], [0.461, 0.516, 0.296],
])


def test_structure_and_table1_limits(robot):
    assert robot.dof == 5
    np.testing.assert_allclose(robot.velocity, 1.7 * np.pi)
    np.testing.assert_allclose(robot.effort, [45.65, 45.65, 45.65, 20.42, 20.42])
    np.testing.assert_allclose(robot.acceleration, 2.3 * np.pi)
    np.testing.assert_allclose(robot.jerk, 8.0)
    # J1 about z, J2-J4 parallel pitch axes, J5 roll about the wrist axis
    np.testing.assert_allclose(robot.joint_axes[0], [0, 0, 1])
    for j in (1, 2, 3):
        np.testing.assert_allclose(robot.joint_axes[j], [0, 1, 0])
    np.testing.assert_allclose(robot.joint_axes[4], [0, 0, 1])
    assert all(b.mass > 0 for b in robot.bodies)
    for b in robot.bodies:
        assert np.all(np.linalg.eigvalsh(b.inertia) > 0)
    kinds = {g.kind for g in robot.geoms}
    assert kinds <= {0, 1, 2} and len(kinds) >= 2


def test_base_stands_on_floor(robot):
    base = [g for g in robot.geoms if g.body == 0]
    assert base
    lo = min(g.pose[2, 3] - g.size[1] / 2 for g in base)
    assert abs(lo) < 1e-12


def test_reach_covers_paper_points_with_margin(robot):
    # the farthest paper point must be well inside the reach of the wrist centre + tool
    shoulder = (robot.joint_origins[0] @ robot.joint_origins[1])[:3, 3]
    links = sum(np.linalg.norm(robot.joint_origins[i][:3, 3]) for i in (2, 3, 4)) + np.linalg.norm(robot.tool[:3, 3])
    d = np.linalg.norm(PAPER_POINTS - shoulder, axis=1)
    assert d.max() < links - 0.1
    assert np.linalg.norm(PAPER_POINTS, axis=1).max() > 0.75  # the paper's farthest point is there


def test_cpp_fk_matches_pinocchio(robot, rng):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(robot.urdf_path)
    data = model.createData()
    chain = robot.chain
    q = rng.uniform(robot.lower, robot.upper, size=(200, 5))
    F = chain.fk(q)
    tool_id = model.getFrameId("tool")
    names = list(robot.body_names)
    for k in range(len(q)):
        pin.forwardKinematics(model, data, q[k])
        pin.updateFramePlacements(model, data)
        for b in range(1, 6):
            fid = model.getFrameId(names[b])
            M = data.oMf[fid]
            np.testing.assert_allclose(F[k, b, :3, :3], M.rotation, atol=1e-9)
            np.testing.assert_allclose(F[k, b, :3, 3], M.translation, atol=1e-9)
        np.testing.assert_allclose((F[k, -1] @ robot.tool)[:3, 3], data.oMf[tool_id].translation, atol=1e-9)
    # and the numpy reference agrees too
    np.testing.assert_allclose(robot.fk(q), F, atol=1e-12)


def test_cpp_tcp_and_tcp_lengths_match_pinocchio(robot, rng):
    """Chain.tcp against pinocchio's tool frame; Chain.tcp_lengths against the polyline of
    pinocchio's TCP at the pieces' ends (ceil(max |dq| / step) equal pieces, at least one)."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(robot.urdf_path)
    data = model.createData()
    tool_id = model.getFrameId("tool")

    def tcp(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[tool_id].translation.copy()

    q = rng.uniform(robot.lower, robot.upper, size=(100, 5))
    np.testing.assert_allclose(robot.chain.tcp(q), [tcp(x) for x in q], atol=1e-12)
    step = np.radians(3.0)
    qa = rng.uniform(robot.lower, robot.upper, size=(20, 5))
    qb = qa + rng.uniform(-0.5, 0.5, size=(20, 5)) * rng.integers(0, 2, size=(20, 1))   # some edges empty
    want = []
    for a, b in zip(qa, qb):
        n = max(1, int(np.ceil(np.abs(b - a).max() / step - 1e-9)))
        p = np.array([tcp(a + k / n * (b - a)) for k in range(n + 1)])
        want.append(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    got = robot.chain.tcp_lengths(qa, qb, step)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert (got[np.all(qa == qb, axis=1)] == 0).all() and (got > 0).sum() > 5
    with pytest.raises(ValueError, match="step"):
        robot.chain.tcp_lengths(qa, qb, 0.0)
    with pytest.raises(ValueError, match="qb"):
        robot.chain.tcp_lengths(qa, qb[:3], step)


def test_bad_urdf_errors(tmp_path):
    p = tmp_path / "bad.urdf"
    p.write_text("<robot name='x'><link name='a'/></robot>")
    with pytest.raises(RobotError, match="tool"):
        load_robot(p)
    p.write_text("not xml")
    with pytest.raises(RobotError, match="not valid XML"):
        load_robot(p)
    with pytest.raises(RobotError, match="cannot read"):
        load_robot(tmp_path / "missing.urdf")
