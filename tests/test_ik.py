"""Step 1: inverse kinematics (checked by forward kinematics) and the Eq. (1) choice."""

import dataclasses

import numpy as np
import pytest

from armdb.errors import PlanningError, SceneError
from armdb.grid import JointGrid
from armdb.plan.ik import (analytic_ik, choose_configuration, ik_solutions, numeric_ik, resolve_endpoint,
                           yaw_planar_geometry)
from armdb.model.robot import load_robot
from armdb.scene import Endpoint

from _planfakes import BoxChecker


def random_reachable(robot, rng, n):
    q = robot.lower + (robot.upper - robot.lower) * rng.random((n, robot.dof))
    p = robot.tcp(q)
    return q, p


def test_fk_of_ik_is_the_target(robot, rng):
    _, P = random_reachable(robot, rng, 300)
    found = 0
    for p in P:
        s = ik_solutions(robot, p, n_phi=36, q5_values=(0.0, 0.7))
        if len(s):
            found += 1
            assert np.abs(robot.tcp(s) - p).max() < 1e-6
            assert np.all(robot.within_limits(s))
    assert found >= 290      # phi sampled every 10 deg: nearly every reachable point has a sample


def test_ik_covers_all_branches(robot):
    """Shoulder and elbow branches: with fine phi sampling the solution set holds a
    configuration near the one that produced the point, whatever its branch."""
    rng = np.random.default_rng(7)
    geo = yaw_planar_geometry(robot)
    wide = dataclasses.replace(robot, lower=np.full(5, -np.pi), upper=np.full(5, np.pi))
    for q in wide.lower + (wide.upper - wide.lower) * rng.random((40, 5)):
        q[4] = 0.0
        if not np.radians(10) < abs(q[2]) < np.radians(170):
            continue                       # near the elbow singularities phi sampling is coarse
        s = analytic_ik(wide, geo, robot.tcp(q), n_phi=720, q5_values=(0.0,))
        d = np.abs((s - q + np.pi) % (2 * np.pi) - np.pi).max(axis=1)
        assert d.min() < np.radians(1.0)


def test_geometry_is_read_from_the_urdf(tmp_path):
    """Other link lengths and a lateral offset: the analytic solver still inverts FK."""
    from armdb.model.robot import default_urdf
    text = default_urdf().read_text()
    text = text.replace('<origin xyz="0 0 0.4" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>',
                        '<origin xyz="0.02 0.03 0.29" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>')
    assert "0.02 0.03 0.29" in text
    p = tmp_path / "arm5b.urdf"
    p.write_text(text)
    r = load_robot(p)
    assert yaw_planar_geometry(r) is not None
    rng = np.random.default_rng(2)
    _, P = random_reachable(r, rng, 100)
    n = 0
    for x in P:
        s = ik_solutions(r, x, 36)
        if len(s):
            n += 1
            assert np.abs(r.tcp(s) - x).max() < 1e-6
    assert n > 90


def test_numeric_fallback(robot, rng):
    _, P = random_reachable(robot, rng, 2)
    for p in P:
        s = numeric_ik(robot, p, n_seeds=4)
        assert len(s) and np.abs(robot.tcp(s) - p).max() < 1e-6


def test_unreachable_has_no_solution(robot):
    assert len(ik_solutions(robot, [2.0, 0.0, 0.3])) == 0


@pytest.fixture
def grid(robot):
    return JointGrid.for_robot(robot, 20)


def test_choice_is_the_eq1_maximiser(robot, grid):
    p = np.array([0.45, 0.1, 0.3])
    cands = ik_solutions(robot, p, 36, (0.0,))
    assert len(cands) > 10
    rng = np.random.default_rng(0)
    w = rng.normal(size=5)
    dis_fn = lambda q: q[:, :4] @ w[:4]                       # a stand-in for Eq. (1)
    dis = dis_fn(cands)
    order = np.argsort(-dis)
    # the 3 best branches collide exactly, in every roll angle
    boxes = [(c[:4].tolist() + [-10], c[:4].tolist() + [10]) for c in cands[order[:3]]]
    boxes = [(np.array(lo) - 1e-6, np.array(hi) + 1e-6) for lo, hi in boxes]
    ch = BoxChecker(boxes, dis_fn=dis_fn)
    blocked = np.zeros(grid.shape, dtype=bool)
    q5v = grid.values_rad[4][np.argsort(np.abs(grid.values_rad[4]))]
    choice, why = choose_configuration(robot, grid, blocked, ch, cands, q5v, np.radians(1))
    assert choice is not None, why
    free = ~ch.collides(cands)
    best = np.argmax(np.where(free, dis, -np.inf))          # brute force over the candidates
    assert np.allclose(choice.q[:4], cands[best][:4])
    assert choice.dis == pytest.approx(dis[best])
    assert choice.q[4] == 0.0
    assert np.abs(robot.tcp(choice.q) - p).max() < 1e-9
    # the snapped grid configuration is the nearest grid point
    assert np.array_equal(choice.index, grid.nearest_index(choice.q))


def test_snapping_avoids_blocked_grid_points(robot, grid):
    q = np.radians([-5.0, 3.0, 2.0, 1.0, 0.0])
    blocked = np.zeros(grid.shape, dtype=bool)
    near = grid.nearest_index(q)
    blocked[tuple(near)] = True
    ch = BoxChecker()
    c = resolve_endpoint(robot, grid, blocked, ch, Endpoint(joints_rad=q), "start")
    assert not blocked[tuple(c.index)]
    assert np.all(np.abs(c.index - near) <= 1)
    # brute force: no free grid point nearer than the chosen one
    d = np.linalg.norm(c.q_grid - q)
    vals = np.stack(np.meshgrid(*grid.values_rad, indexing="ij"), -1)
    dist = np.linalg.norm(vals - q, axis=-1)
    assert d <= dist[~blocked].min() + 1e-12


def test_snap_segment_must_be_exactly_free(robot, grid):
    q = np.radians([-5.0, 3.0, 2.0, 1.0, 0.0])
    near = grid.nearest_index(q)
    qg = grid.config_rad(near)
    mid = (q + qg) / 2                                 # an exact obstacle on the segment
    ch = BoxChecker([(mid - 0.0095, mid + 0.0095)])
    blocked = np.zeros(grid.shape, dtype=bool)
    c = resolve_endpoint(robot, grid, blocked, ch, Endpoint(joints_rad=q), "start")
    assert not np.array_equal(c.index, near)
    s = np.linspace(0, 1, 200)[:, None] * (c.q_grid - q) + q
    assert not ch.collides(s).any()


def test_endpoint_errors(robot, grid):
    blocked = np.zeros(grid.shape, dtype=bool)
    ch = BoxChecker()
    with pytest.raises(SceneError, match=r"s.yaml: goal.position: \[2, 0, 0.3\] is out of the arm's reach"):
        resolve_endpoint(robot, grid, blocked, ch, Endpoint(position=np.array([2.0, 0, 0.3])), "goal", "s.yaml")
    with pytest.raises(SceneError, match="start.joints_deg: outside the joint limits"):
        resolve_endpoint(robot, grid, blocked, ch, Endpoint(joints_rad=np.radians([0, 0, 170.0, 0, 0])), "start")
    everywhere = BoxChecker([(np.full(5, -10.0), np.full(5, 10.0))])
    with pytest.raises(SceneError, match="start.joints_deg: the arm collides there"):
        resolve_endpoint(robot, grid, blocked, everywhere, Endpoint(joints_rad=np.zeros(5)), "start")
    with pytest.raises(SceneError, match="collides there in every inverse-kinematics solution"):
        resolve_endpoint(robot, grid, blocked, everywhere, Endpoint(position=np.array([0.4, 0.1, 0.3])), "start")
    with pytest.raises(PlanningError, match="no free grid configuration"):
        resolve_endpoint(robot, grid, np.ones(grid.shape, bool), ch, Endpoint(joints_rad=np.zeros(5)), "start")


def test_dedupe_keeps_the_first_of_equal_rows_in_order():
    from armdb.plan.ik import _dedupe
    q = np.array([[3.0, 0, 0, 0, 1], [1.0, 2, 0, 0, 0], [3.0, 0, 0, 0, 1 + 1e-9], [1.0, 2, 0, 0, 0],
                  [0.0, 0, 0, 0, 0], [1.0, 2, 0, 0, 1e-6]])
    np.testing.assert_array_equal(_dedupe(q), q[[0, 1, 4, 5]])
    assert _dedupe(np.zeros((0, 5))).shape == (0, 5)
