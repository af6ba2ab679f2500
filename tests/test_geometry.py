"""Analytic occupancy tests (primitive vs closed axis-aligned box) against FCL."""

import fcl
import numpy as np
import pytest

from armdb import _core
from armdb.robot import BOX, CYLINDER, SPHERE


def random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def pyfcl_shape(kind, s):
    return {SPHERE: lambda: fcl.Sphere(s[0]), BOX: lambda: fcl.Box(*s), CYLINDER: lambda: fcl.Cylinder(s[0], s[1])}[kind]()


def pyfcl_touch(kind, T, s, lo, hi):
    a = fcl.CollisionObject(pyfcl_shape(kind, s), fcl.Transform(T[:3, :3], T[:3, 3]))
    b = fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform(np.eye(3), (lo + hi) / 2))
    req = fcl.CollisionRequest(gjk_solver_type=fcl.GJKSolverType.GST_INDEP)
    hit = fcl.collide(a, b, req, fcl.CollisionResult()) > 0
    d = fcl.distance(a, b, fcl.DistanceRequest(gjk_solver_type=fcl.GJKSolverType.GST_INDEP), fcl.DistanceResult())
    return hit, d


def sample(rng, kind):
    s = {SPHERE: [rng.uniform(0.01, 0.06), 0, 0],
         BOX: rng.uniform(0.01, 0.1, 3),
         CYLINDER: [rng.uniform(0.01, 0.05), rng.uniform(0.02, 0.3), 0]}[kind]
    T = pose(random_rotation(rng), rng.uniform(-0.08, 0.08, 3))
    lo = rng.uniform(-0.06, 0.04, 3)
    return T, np.array(s, dtype=float), lo, lo + 0.02


@pytest.mark.parametrize("kind", [SPHERE, BOX, CYLINDER])
def test_analytic_matches_fcl_independent_solver(kind):
    rng = np.random.default_rng(kind)
    n, both_yes, analytic_only = 3000, 0, []
    for _ in range(n):
        T, s, lo, hi = sample(rng, kind)
        ours = _core.meets_box(kind, T, s, lo, hi)
        cpp = _core.fcl_collide(kind, T, s, BOX, pose(np.eye(3), (lo + hi) / 2), hi - lo)
        theirs, dist = pyfcl_touch(kind, T, s, lo, hi)
        assert cpp == theirs  # our FCL wrapper is the same test python-fcl makes
        if theirs:
            assert ours, "FCL reports contact, the analytic test misses it"
            both_yes += 1
        elif ours:
            analytic_only.append(dist)
    assert both_yes > 200  # the sample is not trivial
    # the analytic test may only be more generous than FCL within numerical contact distance
    assert all(d < 1e-6 for d in analytic_only), max(analytic_only)


def test_closed_box_semantics_by_hand():
    I = np.eye(4)
    lo, hi = np.zeros(3), np.full(3, 0.02)
    # sphere touching the face x = 0.02 from outside, exactly
    T = I.copy(); T[:3, 3] = [0.03, 0.01, 0.01]
    assert _core.meets_box(SPHERE, T, np.array([0.01, 0, 0]), lo, hi)
    assert not _core.meets_box(SPHERE, T, np.array([0.0099, 0, 0]), lo, hi)
    # cylinder along z whose rim just reaches the box's vertical edge at (0.02, 0.02)
    T = I.copy(); T[:3, 3] = [0.03, 0.03, 0.01]
    r = np.hypot(0.01, 0.01)
    assert _core.meets_box(CYLINDER, T, np.array([r, 0.05, 0]), lo, hi)
    assert not _core.meets_box(CYLINDER, T, np.array([r - 1e-4, 0.05, 0]), lo, hi)
    # cylinder lying along x above the box: its side touches the top face z = 0.02
    T = pose(np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float), [0.01, 0.01, 0.03])
    assert _core.meets_box(CYLINDER, T, np.array([0.01, 0.1, 0]), lo, hi)
    assert not _core.meets_box(CYLINDER, T, np.array([0.009, 0.1, 0]), lo, hi)
    # a short cylinder whose end disc stops before the box
    T = I.copy(); T[:3, 3] = [0.01, 0.01, 0.05]
    assert not _core.meets_box(CYLINDER, T, np.array([0.05, 0.059, 0]), lo, hi)
    assert _core.meets_box(CYLINDER, T, np.array([0.05, 0.06, 0]), lo, hi)
    # box rotated 45 deg about z whose corner reaches the face x = 0
    c = np.cos(np.pi / 4)
    T = pose(np.array([[c, -c, 0], [c, c, 0], [0, 0, 1]]), [-0.01 * np.sqrt(2), 0.01, 0.01])
    assert _core.meets_box(BOX, T, np.array([0.02, 0.02, 0.02]), lo, hi)
    T[0, 3] -= 1e-4
    assert not _core.meets_box(BOX, T, np.array([0.02, 0.02, 0.02]), lo, hi)


def test_voxelize_equals_brute_force_over_boxes(rng):
    origin, edge, shape = np.array([-0.2, -0.2, 0.0]), 0.02, (20, 20, 15)
    ii = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    for kind in (SPHERE, BOX, CYLINDER):
        for _ in range(5):
            T, s, _, _ = sample(rng, kind)
            T[:3, 3] += [0, 0, 0.15]
            s = s * 2
            ids = _core.voxelize(kind, T, s, origin, edge, shape)
            want = [k for k, ijk in enumerate(ii)
                    if _core.meets_box(kind, T, s, origin + ijk * edge, origin + (ijk + 1) * edge)]
            assert ids.tolist() == want
