"""Analytic occupancy tests (primitive vs closed axis-aligned box) against FCL."""

import fcl
import numpy as np
import pytest

from armdb import _core
from armdb.model.robot import BOX, CYLINDER, SPHERE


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


def pyfcl_touch(kind, T, s, lo, hi, solver=fcl.GJKSolverType.GST_INDEP):
    a = fcl.CollisionObject(pyfcl_shape(kind, s), fcl.Transform(T[:3, :3], T[:3, 3]))
    b = fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform(np.eye(3), (lo + hi) / 2))
    hit = fcl.collide(a, b, fcl.CollisionRequest(gjk_solver_type=solver), fcl.CollisionResult()) > 0
    d = fcl.distance(a, b, fcl.DistanceRequest(gjk_solver_type=solver), fcl.DistanceResult())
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
        ccd, _ = pyfcl_touch(kind, T, s, lo, hi, fcl.GJKSolverType.GST_LIBCCD)
        assert cpp == (theirs or ccd)  # our FCL wrapper: contact when either GJK solver finds one
        theirs = theirs or ccd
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
            ids = _core.voxelize(kind, T, s, _core.VoxelGrid(origin, edge, shape))
            want = [k for k, ijk in enumerate(ii)
                    if _core.meets_box(kind, T, s, origin + ijk * edge, origin + (ijk + 1) * edge)]
            assert ids.tolist() == want


def test_morton_voxel_ids_hand_computed():
    from armdb.grid import VoxelGrid
    # shape (2, 2, 4): bits i 1, j 1, k 2; level 0 gives k, j, i bits 0, 1, 2, level 1 k bit 3
    g = VoxelGrid(np.zeros(3), 1.0, (2, 2, 4), "morton")
    assert g.size == 16 and g.n_voxels == 16
    for (i, j, k), want in {(0, 0, 2): 8, (1, 1, 1): 7, (0, 1, 3): 11, (1, 0, 2): 12}.items():
        assert int(g.ids(np.array([i, j, k]))) == want
        assert g.index(want).tolist() == [i, j, k]
    # shape (3, 2, 1): 8 ids, of which 6 and 7 are no voxel
    g = VoxelGrid(np.zeros(3), 1.0, (3, 2, 1), "morton")
    ijk = np.array([[i, j, 0] for i in range(3) for j in range(2)])
    assert g.size == 8 and g.ids(ijk).tolist() == [0, 1, 2, 3, 4, 5]
    assert g.is_voxel(np.arange(9)).tolist() == [True] * 6 + [False] * 3
    assert g.all_ids().tolist() == [0, 1, 2, 3, 4, 5]
    # x-major order is the C order of (i, j, k)
    gx = VoxelGrid(np.zeros(3), 1.0, (3, 2, 5))
    ijk = np.array([[2, 1, 3], [0, 1, 4]])
    assert gx.ids(ijk).tolist() == [2 * 10 + 1 * 5 + 3, 9] and gx.index([28]).tolist() == [[2, 1, 3]]


def test_cpp_morton_voxelize_is_the_python_order(rng):
    """The C++ core and armdb.grid number voxels alike: the Morton ids C++ returns are the
    Python Morton ids of the voxels it returns in x-major order."""
    from armdb.grid import VoxelGrid
    gm = VoxelGrid(np.array([-0.2, -0.2, 0.0]), 0.02, (21, 18, 13), "morton")
    gx = VoxelGrid(gm.origin, gm.edge, gm.shape)
    for kind in (SPHERE, BOX, CYLINDER):
        for _ in range(4):
            T, s, _, _ = sample(rng, kind)
            T[:3, 3] += [0, 0, 0.12]
            s = s * 3
            xm = _core.voxelize(kind, T, s, gx.core)
            mo = _core.voxelize(kind, T, s, gm.core)
            assert len(xm) > 0 and np.all(np.diff(mo) > 0)
            assert mo.tolist() == np.sort(gm.ids(gx.index(xm))).tolist()
            assert np.array_equal(gm.centers(mo), np.asarray(gx.centers(gx.ids(gm.index(mo)))))


def test_fcl_independent_solver_misses_a_shallow_corner_contact():
    """A case from the arm5 database: a voxel corner lies strictly inside the forearm
    cylinder, FCL's own GJK solver reports no contact (FCL #589-like); the analytic test and
    libccd see it, and armdb's FCL wrapper takes either solver's contact."""
    T = np.eye(4)   # the forearm at q = (20, -120, 40, 0, 0) deg
    T[:3] = [[0.16317591116653501, -0.3420201433256687, -0.9254165783983233, -0.5106023882194142],
             [0.05939117461388477, 0.9396926207859084, -0.3368240888334651, -0.18584407085710258],
             [0.9848077530122079, 0.0, 0.17364817766693053, 0.09472963553338619]]
    size = np.array([0.02, 0.4, 0.0])
    lo, hi = np.array([-0.5, -0.3, 0.1]), np.array([-0.4, -0.2, 0.2])
    corner = np.array([-0.5, -0.2, 0.1])
    local = np.linalg.inv(T) @ np.r_[corner, 1.0]
    assert np.hypot(local[0], local[1]) < 0.02 - 1e-3 and abs(local[2]) < 0.2 - 1e-3  # strictly inside
    assert _core.meets_box(CYLINDER, T, size, lo, hi)
    assert _core.fcl_collide(CYLINDER, T, size, BOX, pose(np.eye(3), (lo + hi) / 2), hi - lo)
    assert not pyfcl_touch(CYLINDER, T, size, lo, hi)[0]                                  # GST_INDEP misses it
    assert pyfcl_touch(CYLINDER, T, size, lo, hi, fcl.GJKSolverType.GST_LIBCCD)[0]
