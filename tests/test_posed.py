"""Posed obstacles (orientation, rpy_deg, cylinder axis) and half-spaces: parsing, voxels and
exact checks against python-fcl/coal (tests/oracle.py) and hand computations."""

import numpy as np
import pytest

from armdb.cspace.exact import Checker
from armdb.errors import SceneError
from armdb.grid import VoxelGrid
from armdb.scene import parse_obstacles
from armdb.scene.poses import quat_matrix, rpy_matrix

from oracle import arm_hits, obj, obstacle_object, touches

GRID = VoxelGrid(np.array([-0.2, -0.2, -0.2]), 0.02, (20, 20, 20))
TOL = 2e-6


def _rand_rotation(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_orientation_forms_agree():
    # rpy (roll 90 deg) = quaternion (cos 45, sin 45, 0, 0) = cylinder axis -y
    a, b, c = parse_obstacles([
        {"type": "cylinder", "center": [0, 0, 0.3], "radius": 0.05, "height": 0.2, "rpy_deg": [90, 0, 0]},
        {"type": "cylinder", "center": [0, 0, 0.3], "radius": 0.05, "height": 0.2,
         "orientation": [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]},
        {"type": "cylinder", "center": [0, 0, 0.3], "radius": 0.05, "height": 0.2, "axis": [0, -2, 0]}])
    for o in (a, b, c):
        np.testing.assert_allclose(o.pose[:3, 2], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-12)
    # yaw then pitch: R = Rz Ry Rx, columns are the rotated axes
    R = rpy_matrix(0, np.pi / 2, np.pi / 2)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(R @ [0, 1, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(quat_matrix(2, 0, 0, 0), np.eye(3))     # normalised


@pytest.mark.parametrize("ob, msg", [
    ({"type": "box", "center": [0, 0, 0], "size": 0.1, "orientation": [0, 0, 0, 0]}, "zero length"),
    ({"type": "box", "center": [0, 0, 0], "size": 0.1, "orientation": [1, 0, 0]}, "list of 4"),
    ({"type": "box", "center": [0, 0, 0], "size": 0.1, "orientation": [1, 0, 0, 0], "rpy_deg": [0, 0, 0]},
     "at most one"),
    ({"type": "plane", "center": [0, 0, 0], "normal": [0, 0, 0]}, "zero length"),
    ({"type": "sphere", "center": [0, 0, 0], "radius": 0.1, "axis": [0, 0, 1]}, "unknown key"),
])
def test_bad_orientations_are_one_line(ob, msg):
    with pytest.raises(SceneError, match=msg) as e:
        parse_obstacles([ob], "s.yaml")
    assert "\n" not in str(e.value) and "obstacles[0]" in str(e.value)


def _voxel_object(lo, hi, grow):
    T = np.eye(4)
    T[:3, 3] = 0.5 * (lo + hi)
    return obj(1, hi - lo + 2 * grow, T)


def _check_voxels(ob, fcl_obj):
    """Every voxel the obstacle is said to meet meets it (grown by TOL), every other one,
    shrunk by TOL, does not (python-fcl)."""
    ids = set(ob.shape.voxelize(GRID).tolist())
    all_ids = GRID.all_ids()
    lo, hi = GRID.box(all_ids)
    for v, a, b in zip(all_ids.tolist(), lo, hi):
        if v in ids:
            assert touches(_voxel_object(a, b, TOL), fcl_obj), v
        else:
            assert not touches(_voxel_object(a, b, -TOL), fcl_obj), v
    return len(ids)


def test_rotated_box_and_cylinder_voxels_match_python_fcl(rng):
    n = 0
    for _ in range(6):
        c = [float(x) for x in rng.uniform(-0.08, 0.08, 3)]
        wxyz = [float(x) for x in _rand_rotation(rng)]
        box, cyl = parse_obstacles([
            {"type": "box", "center": c, "size": [float(x) for x in rng.uniform(0.03, 0.2, 3)], "orientation": wxyz},
            {"type": "cylinder", "center": c, "radius": float(rng.uniform(0.02, 0.08)),
             "height": float(rng.uniform(0.05, 0.25)), "axis": [float(x) for x in rng.normal(size=3)]}])
        for ob in (box, cyl):
            n += _check_voxels(ob, obstacle_object(ob))
    assert n > 500


def test_plane_voxels_by_hand(rng):
    for _ in range(4):
        n = rng.normal(size=3)
        (ob,) = parse_obstacles([{"type": "plane", "center": [float(x) for x in rng.uniform(-0.1, 0.1, 3)],
                                  "normal": [float(x) for x in n]}])
        n = n / np.linalg.norm(n)
        d = n @ ob.center
        lo, hi = GRID.box(GRID.all_ids())
        lowest = np.minimum(lo * n, hi * n).sum(axis=1)         # the voxel's smallest n . x
        want = GRID.all_ids()[lowest <= d + 1e-9]
        got = np.isin(GRID.all_ids(), ob.shape.voxelize(GRID))
        assert 0 < got.sum() < GRID.n_voxels
        near = np.abs(lowest - d) < 1e-6                         # on the plane: either answer
        np.testing.assert_array_equal(got[~near], (lowest <= d)[~near])


def test_posed_obstacle_checks_match_python_fcl(robot, rng):
    hits = 0
    for _ in range(12):
        obs = parse_obstacles([
            {"type": "box", "center": [float(x) for x in rng.uniform([-0.4, -0.4, 0.15], [0.4, 0.4, 0.5])],
             "size": [float(x) for x in rng.uniform(0.04, 0.25, 3)], "rpy_deg": [float(x) for x in rng.uniform(-180, 180, 3)]},
            {"type": "cylinder", "center": [float(x) for x in rng.uniform([-0.4, -0.4, 0.15], [0.4, 0.4, 0.5])],
             "radius": float(rng.uniform(0.02, 0.08)), "height": float(rng.uniform(0.1, 0.4)),
             "axis": [float(x) for x in rng.normal(size=3)]}])
        q = rng.uniform(robot.lower, robot.upper, (25, robot.dof))
        want = np.array([arm_hits(robot, x, obs) for x in q])
        for mode in ("sampled", "certified"):
            np.testing.assert_array_equal(Checker(robot, obs, mode=mode).obstacle_hits(q), want)
        hits += int(want.sum())
    assert 10 < hits < 290


def _lowest(g, P, n):
    """The smallest n . x over a posed primitive (its support function, by hand)."""
    R, c, s = P[:3, :3], P[:3, 3], g.size
    lo = R.T @ n
    if g.kind == 0:
        return n @ c - s[0]
    if g.kind == 1:
        return n @ c - 0.5 * np.abs(lo) @ s
    return n @ c - 0.5 * s[1] * abs(lo[2]) - s[0] * np.hypot(lo[0], lo[1])


def _plane_gap(robot, x, ob):
    """How far the arm's moving bodies are from the half-space (< 0: inside it)."""
    n = ob.pose[:3, 2]
    F = robot.fk(x)
    return min(_lowest(g, F[g.body] @ g.pose, n) for g in robot.geoms if g.body > 0) - n @ ob.pose[:3, 3]


def test_plane_checks_by_hand(robot, rng):
    # python-fcl 0.7 misses half-space contacts of cylinders, so the truth is the support function
    hits = 0
    for _ in range(6):
        (ob,) = parse_obstacles([{"type": "plane", "center": [float(x) for x in rng.uniform(0.25, 0.4) * rng.normal(size=3)],
                                  "normal": [float(x) for x in rng.normal(size=3)]}])
        q = rng.uniform(robot.lower, robot.upper, (40, robot.dof))
        gap = np.array([_plane_gap(robot, x, ob) for x in q])
        ok = np.abs(gap) > 1e-8
        for mode in ("sampled", "certified"):
            ch = Checker(robot, [ob], mode=mode)
            np.testing.assert_array_equal(ch.obstacle_hits(q)[ok], (gap <= 0)[ok])
        np.testing.assert_allclose(ch.clearance(q), np.maximum(gap, 0.0), atol=1e-8)
        # grown by a margin: the half-space moves out along its normal
        grown = Checker(robot, [ob], margin=0.01, mode="sampled").obstacle_hits(q)
        np.testing.assert_array_equal(grown[np.abs(gap - 0.01) > 1e-8], (gap <= 0.01)[np.abs(gap - 0.01) > 1e-8])
        hits += int((gap <= 0).sum())
    assert 5 < hits < 235
