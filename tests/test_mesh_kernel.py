"""The C++ mesh kernel (cpp/mesh.h) against independent truths: python-fcl's BVH contact
tests, trimesh's point containment, and hand-computed voxel sets."""

import importlib.metadata
from pathlib import Path

import fcl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from armdb import _core

BOX = 1
VG = _core.VoxelGrid


def core_mesh(m: trimesh.Trimesh):
    return _core.Mesh(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64),
                      bool(m.is_watertight))


def fcl_mesh(m: trimesh.Trimesh):
    b = fcl.BVHModel()
    b.beginModel(len(m.vertices), len(m.faces))
    b.addSubModel(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int32))
    b.endModel()
    return b


def fcl_gap(a, Ta, b, Tb) -> float:
    """python-fcl's distance (negative when it finds contact)."""
    oa = fcl.CollisionObject(a, fcl.Transform(Ta[:3, :3], Ta[:3, 3]))
    ob = fcl.CollisionObject(b, fcl.Transform(Tb[:3, :3], Tb[:3, 3]))
    return fcl.distance(oa, ob, fcl.DistanceRequest(gjk_solver_type=fcl.GJKSolverType.GST_INDEP), fcl.DistanceResult())


def fcl_touch(a, Ta, b, Tb) -> bool:
    oa = fcl.CollisionObject(a, fcl.Transform(Ta[:3, :3], Ta[:3, 3]))
    ob = fcl.CollisionObject(b, fcl.Transform(Tb[:3, :3], Tb[:3, 3]))
    req = fcl.CollisionRequest(gjk_solver_type=fcl.GJKSolverType.GST_INDEP)
    return fcl.collide(oa, ob, req, fcl.CollisionResult()) > 0


def random_pose(rng, spread=0.02):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-spread, spread, 3)
    return T


def shapely_torus():
    return trimesh.creation.torus(major_radius=0.04, minor_radius=0.012, major_sections=24, minor_sections=12)


def open_box():
    m = trimesh.creation.box([0.05, 0.03, 0.02])
    keep = np.ones(len(m.faces), bool)
    keep[np.argmax(m.triangles_center[:, 2])] = False   # one triangle of the top: a hole
    out = trimesh.Trimesh(m.vertices, m.faces[keep], process=False)
    assert not out.is_watertight
    return out


def erd_share() -> Path | None:
    try:
        d = Path(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data"))
    except importlib.metadata.PackageNotFoundError:
        return None
    return d if d.is_dir() else None


def so101_mesh(name):
    d = erd_share()
    if d is None:
        pytest.skip("example-robot-data is not installed (pip install example-robot-data==6.0.0)")
    return trimesh.load(d / "robots/so_arm_description/meshes/so101" / name, force="mesh")


# -- hand-made cases --------------------------------------------------------------------

def test_tetrahedron_matches_the_hand_computed_voxel_set():
    a = 0.03
    tet = trimesh.Trimesh([[0, 0, 0], [a, 0, 0], [0, a, 0], [0, 0, a]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    assert tet.is_watertight
    e, origin, shape = 0.01, np.full(3, -0.02), (7, 7, 7)
    ids = core_mesh(tet).voxelize(np.eye(4), VG(origin, e, shape))
    # the closed box [lo, lo + e] meets {x, y, z >= 0, x + y + z <= a} iff lo + e >= 0 and
    # the sum of max(lo, 0) is at most a
    want = []
    for i in range(7):
        for j in range(7):
            for k in range(7):
                lo = origin + e * np.array([i, j, k])
                if np.all(lo + e >= -1e-12) and np.maximum(lo, 0).sum() <= a + 1e-12:
                    want.append((i * 7 + j) * 7 + k)
    assert ids.tolist() == want


def test_posed_cube_matches_the_analytic_box_rasterizer(rng):
    size = np.array([0.1, 0.06, 0.04])
    cube = core_mesh(trimesh.creation.box(size))
    origin, e, shape = np.full(3, -0.1), 0.01, (20, 20, 20)
    for _ in range(100):
        T = random_pose(rng, 0.03)
        np.testing.assert_array_equal(cube.voxelize(T, VG(origin, e, shape)),
                                      _core.voxelize(BOX, T, size, VG(origin, e, shape)))


def test_axis_aligned_cube_on_voxel_faces_meets_the_neighbours():
    # faces exactly on voxel faces: closed boxes, so the layer beyond each face counts too
    cube = core_mesh(trimesh.creation.box([0.04, 0.04, 0.04]))
    ids = cube.voxelize(np.eye(4), VG(np.full(3, -0.05), 0.01, (10, 10, 10)))
    assert len(ids) == 6 ** 3


def test_columns_through_vertices_and_edges():
    # An octahedron centred on a column line: the line passes through two apexes (four
    # triangles each), and lines x = c, y = 0 run through edges. Its interior voxels must
    # all be found, and none outside.
    r = 0.05
    octa = trimesh.Trimesh([[r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0], [0, 0, r], [0, 0, -r]],
                           [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    assert octa.is_watertight
    M = core_mesh(octa)
    pts = np.array([[0, 0, 0], [0, 0, 0.049], [0, 0, 0.051], [0, 0, -0.2], [0.02, 0, 0], [0.02, 0, 0.031],
                    [0.02, 0, 0.029], [0.024, 0.025, 0], [0.0251, 0.025, 0], [0.025, 0.025, -0.001]])
    want = [True, True, False, False, True, False, True, True, False, False]
    assert M.contains(pts, np.eye(4)).tolist() == want
    # voxel centres on the lines x, y in {-0.02, -0.01, 0, 0.01, 0.02}: through the apexes and edges
    e = 0.01
    origin = np.full(3, -0.065)
    ids = M.voxelize(np.eye(4), VG(origin, e, (13, 13, 13)))
    centres = origin + (np.stack(np.unravel_index(ids, (13, 13, 13)), -1) + 0.5) * e
    inside = np.abs(centres).sum(axis=1) <= r
    grid_centres = origin + (np.stack(np.unravel_index(np.arange(13 ** 3), (13, 13, 13)), -1) + 0.5) * e
    assert np.isin(np.flatnonzero(np.abs(grid_centres).sum(axis=1) < r - 1e-9), ids).all()
    assert inside.sum() > 0


def test_cube_contains_on_the_face_diagonals():
    # trimesh triangulates each face with a diagonal; (0, 0) lies on the top and bottom ones
    M = core_mesh(trimesh.creation.box([1.0, 1.0, 1.0]))
    pts = np.array([[0, 0, 0], [0, 0, 0.7], [0, 0, -0.7], [0.2, 0.2, 0.4], [0.2, 0.2, 0.6], [-0.49, 0.49, 0]])
    assert M.contains(pts, np.eye(4)).tolist() == [True, False, False, True, False, True]


# -- independent oracles ------------------------------------------------------------------

def _boxes_near_surface(m, rng, n_points, k=3):
    """(random surface point, random edge 2-20 mm, origin offset) for k^3 voxel blocks."""
    pts = trimesh.sample.sample_surface(m, n_points, seed=int(rng.integers(1 << 31)))[0]
    for p in pts:
        e = float(rng.uniform(0.002, 0.02))
        yield p, e, -e * (k / 2) + rng.uniform(-e / 2, e / 2, 3)


# FCL's GJK decides contact to about a micrometre (it reports touching at a gap of 0.3 um):
# a box counts as met when the box shrunk by this on every side touches, and as free when
# neither FCL's collision nor its distance query finds the full box touching (each misses
# some contacts the other finds).
FCL_TOL = 1e-6


def _oracle_compare(m, rng, n_points, pose_spread=0.0):
    """(false negatives, false positives, positives, boxes) of voxelize against python-fcl
    (surface contact) or, for closed meshes, trimesh.contains (box centre inside)."""
    M, B = core_mesh(m), fcl_mesh(m)
    fn = fp = pos = total = 0
    k = 3
    for p, e, offset in _boxes_near_surface(m, rng, n_points, k):
        T = random_pose(rng, pose_spread) if pose_spread else np.eye(4)
        origin = T[:3, :3] @ p + T[:3, 3] + offset      # the block straddles the posed surface
        ids = set(M.voxelize(T, VG(origin, e, (k, k, k))).tolist())
        idx = np.stack(np.unravel_index(np.arange(k ** 3), (k, k, k)), -1)
        centres = origin + (idx + 0.5) * e
        local = (centres - T[:3, 3]) @ T[:3, :3]
        inside = m.contains(local) if M.closed else np.zeros(len(centres), bool)
        for v in range(k ** 3):
            Tb = np.eye(4)
            Tb[:3, 3] = centres[v]
            met = fcl_touch(B, T, fcl.Box(*[e - 2 * FCL_TOL] * 3), Tb) or bool(inside[v])
            ours = v in ids
            fn += met and not ours
            fp += ours and not met and not inside[v] and not fcl_touch(B, T, fcl.Box(e, e, e), Tb) and \
                fcl_gap(B, T, fcl.Box(e, e, e), Tb) > 0
            pos += ours
            total += 1
    return fn, fp, pos, total


@pytest.mark.parametrize("make", [shapely_torus, open_box], ids=["torus", "open-box"])
def test_no_false_negatives_against_python_fcl(make, rng):
    fn, fp, pos, total = _oracle_compare(make(), rng, 400)
    print(f"{make.__name__}: {total} boxes, {pos} occupied, {fn} false negatives, "
          f"{fp} false positives ({100 * fp / max(pos, 1):.3f} %)")
    assert total >= 10_000
    assert fn == 0
    assert 0.2 * total < pos < total     # the boxes straddle the surface: both answers occur
    assert fp <= 0.005 * pos


def test_no_false_negatives_on_an_so101_mesh(rng):
    m = so101_mesh("wrist_roll_follower_so101_v1.stl")
    fn, fp, pos, total = _oracle_compare(m, rng, 380, pose_spread=0.01)
    print(f"SO-101 wrist_roll_follower: {total} boxes, {pos} occupied, {fn} false negatives, "
          f"{fp} false positives ({100 * fp / max(pos, 1):.3f} %)")
    assert total >= 10_000
    assert fn == 0
    assert fp <= 0.005 * pos


def test_interior_voxels_match_trimesh_contains(rng):
    m = shapely_torus()
    M = core_mesh(m)
    B = fcl_mesh(m)
    e, origin, shape = 0.004, np.full(3, -0.06), (30, 30, 30)
    for _ in range(3):
        T = random_pose(rng, 0.005)
        ids = M.voxelize(T, VG(origin, e, shape))
        all_ids = np.arange(np.prod(shape))
        centres = origin + (np.stack(np.unravel_index(all_ids, shape), -1) + 0.5) * e
        posed = trimesh.Trimesh(m.vertices @ T[:3, :3].T + T[:3, 3], m.faces, process=False)
        inside = posed.contains(centres)
        assert np.isin(all_ids[inside], ids).all(), "a voxel whose centre is inside is missing"
        # every occupied voxel with its centre outside must touch the surface
        for v in np.setdiff1d(ids, all_ids[inside]):
            Tb = np.eye(4)
            Tb[:3, 3] = centres[v]
            assert fcl_touch(B, T, fcl.Box(e, e, e), Tb)


def test_triangle_box_separating_axes_against_fcl(rng):
    fn = fp = pos = 0
    for _ in range(3000):
        c = rng.uniform(-0.01, 0.01, 3)
        tri = c + rng.normal(0, 0.01, (3, 3))
        lo = rng.uniform(-0.01, 0.005, 3)
        hi = lo + rng.uniform(0.001, 0.01, 3)
        ours = _core.triangle_meets_box(tri[0], tri[1], tri[2], lo, hi)
        b = fcl.BVHModel()
        b.beginModel(3, 1)
        b.addSubModel(tri, np.array([[0, 1, 2]], dtype=np.int32))
        b.endModel()
        Tb = np.eye(4)
        Tb[:3, 3] = 0.5 * (lo + hi)
        truth = fcl_touch(b, np.eye(4), fcl.Box(*(hi - lo)), Tb)
        fn += truth and not ours
        fp += ours and not truth
        pos += ours
    assert fn == 0
    assert fp <= 0.005 * pos and pos > 300


def test_cover_boxes_contain_the_mesh_occupancy(rng):
    m = shapely_torus()
    M = core_mesh(m)
    h = 0.003
    poses, sizes = _core.cover_boxes([M], [np.eye(4)], h)
    assert len(poses) > 0
    origin, e, shape = np.full(3, -0.08), 0.01, (16, 16, 16)
    extra = []
    for _ in range(20):
        T = random_pose(rng, 0.01)
        exact = set(M.voxelize(T, VG(origin, e, shape)).tolist())
        cov = set()
        for P, s in zip(poses, sizes):
            cov.update(_core.voxelize(BOX, T @ P, s, VG(origin, e, shape)).tolist())
        assert exact <= cov
        extra.append(len(cov - exact) / len(exact))
    # each cover cell meets the mesh: its boxes reach at most h*sqrt(3) beyond it
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.5
    pts = np.concatenate([P[:3, 3] + (corners * s) @ P[:3, :3].T for P, s in zip(poses, sizes)])
    far = trimesh.proximity.signed_distance(m, pts)   # > 0 inside
    assert far.min() >= -h * np.sqrt(3) - 1e-9
    assert np.mean(extra) < 0.6


def test_fcl_checks_on_meshes_against_python_fcl(rng):
    m = shapely_torus()
    M, B = core_mesh(m), fcl_mesh(m)
    other = trimesh.creation.icosphere(subdivisions=1, radius=0.015)
    M2, B2 = core_mesh(other), fcl_mesh(other)
    agree = 0
    for _ in range(300):
        T, Tb = random_pose(rng, 0.05), random_pose(rng, 0.05)
        s = rng.uniform(0.005, 0.03, 3)
        ours = _core.mesh_collide(M, T, BOX, s, Tb)
        truth = fcl_touch(B, T, fcl.Box(*s), Tb) or bool(
            trimesh.Trimesh(m.vertices @ T[:3, :3].T + T[:3, 3], m.faces).contains(Tb[None, :3, 3])[0])
        agree += ours == truth
        assert ours or not truth
        ours2 = _core.mesh_mesh_collide(M, T, M2, Tb)
        assert ours2 == fcl_touch(B, T, B2, Tb) or ours2   # containment adds contacts fcl misses
        if not ours2:
            oa = fcl.CollisionObject(B, fcl.Transform(T[:3, :3], T[:3, 3]))
            ob = fcl.CollisionObject(B2, fcl.Transform(Tb[:3, :3], Tb[:3, 3]))
            d = fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())
            assert _core.mesh_mesh_distance(M, T, M2, Tb) == pytest.approx(d, abs=1e-6)
    assert agree >= 297


def test_containment_counts_as_contact():
    m = trimesh.creation.box([0.1, 0.1, 0.1])
    M, B = core_mesh(m), fcl_mesh(m)
    T = np.eye(4)
    small = np.array([0.01, 0.01, 0.01])
    assert not fcl_touch(B, T, fcl.Box(*small), T)       # FCL tests surfaces only
    assert _core.mesh_collide(M, T, BOX, small, T)
    inner = core_mesh(trimesh.creation.box([0.02, 0.02, 0.02]))
    assert _core.mesh_mesh_collide(M, T, inner, T) and _core.mesh_mesh_collide(inner, T, M, T)
    far = np.eye(4)
    far[:3, 3] = [0.2, 0, 0]
    assert not _core.mesh_collide(M, T, BOX, small, far)
    assert _core.mesh_distance(M, T, BOX, small, far) == pytest.approx(0.2 - 0.05 - 0.005, abs=1e-9)


# -- replaying a BVH's recorded fits ------------------------------------------------------------

def _with_fits(m: trimesh.Trimesh, fits):
    V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    return _core.mesh_and_fits(V, F, bool(m.is_watertight), [], None, None, None, None, fits)


def _same_answers(M, M2, B, m, rng, n=150):
    """M and M2 give the same contacts and distances, bit for bit, against boxes and a
    sphere mesh, and those agree with python-fcl's BVH of the same mesh (B)."""
    other = trimesh.creation.icosphere(subdivisions=1, radius=0.012)
    S = core_mesh(other)
    for _ in range(n):
        T, Tb = random_pose(rng, 0.05), random_pose(rng, 0.05)
        s = rng.uniform(0.005, 0.03, 3)
        hit = _core.mesh_collide(M, T, BOX, s, Tb)
        assert hit == _core.mesh_collide(M2, T, BOX, s, Tb)
        assert _core.mesh_mesh_collide(M, T, S, Tb) == _core.mesh_mesh_collide(M2, T, S, Tb)
        d = _core.mesh_distance(M, T, BOX, s, Tb)
        assert d == _core.mesh_distance(M2, T, BOX, s, Tb)
        assert _core.mesh_mesh_distance(M, T, S, Tb) == _core.mesh_mesh_distance(M2, T, S, Tb)
        if not hit:      # FCL's GJK triangle-box distances: to some micrometres
            assert d == pytest.approx(fcl_gap(B, T, fcl.Box(*s), Tb), abs=1e-5)


def test_a_bvh_built_from_recorded_fits_answers_as_the_fitted_one(rng):
    m = trimesh.creation.torus(major_radius=0.04, minor_radius=0.012, major_sections=64, minor_sections=32)
    M, fits = _with_fits(m, None)
    assert fits.shape == (len(m.faces) - 1, 21)      # a binary tree's internal nodes, one per leaf but one
    A = fits[:, :9].reshape(-1, 3, 3)
    np.testing.assert_allclose(A @ A.transpose(0, 2, 1), np.broadcast_to(np.eye(3), A.shape), atol=1e-12)
    assert np.all(fits[:, 12:15] >= 0) and np.all(fits[:, 18:] >= 0)
    # the root's box holds every vertex (its axes are the columns of the first 9, column-major)
    R, c, e = fits[0, :9].reshape(3, 3).T, fits[0, 9:12], fits[0, 12:15]
    assert np.all(np.abs((m.vertices - c) @ R) <= e + 1e-12)
    M2, again = _with_fits(m, fits)
    assert again is None                             # replayed
    _same_answers(M, M2, fcl_mesh(m), m, rng)


def test_degenerate_triangles_get_volumes_that_hold_them(rng):
    """A leaf takes FCL's three-point fit, or FCL's fitter where that has no frame: a box
    with a collinear triangle and one with a repeated vertex on its edges, and a mesh of only
    such triangles, give python-fcl's contacts; the box its distances. (The degenerate
    triangles' own distances are FCL's GJK's: Debian's FCL 0.7.0 puts a box up to 0.1 mm
    farther from a collinear triangle than python-fcl's build does, with FCL's own fitter as
    well.)"""
    m = trimesh.creation.box([0.04, 0.03, 0.02])
    V = np.vstack([m.vertices, 0.5 * (m.vertices[0] + m.vertices[1])])
    F = np.vstack([m.faces, [0, 1, len(V) - 1], [2, 2, 3]])
    seg = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.05, 0, 0], [0.0, 0.1, 0]])
    for k, mesh in enumerate((trimesh.Trimesh(V, F, process=False),
                              trimesh.Trimesh(seg, np.array([[0, 1, 2], [0, 3, 3]]), process=False))):
        M, _ = _with_fits(mesh, None)
        B = fcl_mesh(mesh)
        for _ in range(200):
            T, Tb = random_pose(rng, 0.04), random_pose(rng, 0.04)
            s = rng.uniform(0.002, 0.012, 3)
            hit = _core.mesh_collide(M, T, BOX, s, Tb)
            assert hit == fcl_touch(B, T, fcl.Box(*s), Tb)
            if not hit and k == 0:
                assert _core.mesh_distance(M, T, BOX, s, Tb) == pytest.approx(fcl_gap(B, T, fcl.Box(*s), Tb), abs=1e-5)


@pytest.mark.parametrize("damage", ["short", "long", "not finite", "skewed axes", "negative radius"])
def test_fits_that_do_not_match_the_tree_are_fitted_again(damage, rng):
    m = shapely_torus()
    M, fits = _with_fits(m, None)
    bad = fits.copy()
    if damage == "short":
        bad = bad[:-1]
    elif damage == "long":
        bad = np.vstack([bad, bad[-1:]])
    elif damage == "not finite":
        bad[len(bad) // 2, 10] = np.nan
    elif damage == "skewed axes":
        bad[3, 0] *= 1.01
    else:
        bad[-1, 20] = -1e-3
    M2, again = _with_fits(m, np.ascontiguousarray(bad))
    np.testing.assert_array_equal(again, fits)       # fitted: the same volumes as the first build
    _same_answers(M, M2, fcl_mesh(m), m, rng, n=40)
    with pytest.raises(ValueError, match="shape"):
        _with_fits(m, np.zeros((3, 20)))


def test_build_cores_keeps_each_bvh_s_fits_and_replays_them(tmp_path, monkeypatch, rng):
    from armdb.model import shapes
    monkeypatch.setenv("ARMDB_CACHE", str(tmp_path))
    monkeypatch.setattr(shapes, "FITS_MIN_TRIANGLES", 100)
    tor = shapely_torus()
    tor2 = tor.copy()
    tor2.vertices *= 1.5                            # the same triangles, moved: other fits
    small = trimesh.creation.box([0.02, 0.03, 0.04])  # under the threshold: never kept

    def data(m):
        return shapes.MeshData(np.array(m.vertices, dtype=np.float64), np.array(m.faces, dtype=np.int64),
                               bool(m.is_watertight))
    calls = []
    real = _core.mesh_and_fits

    def spy(*a):
        out = real(*a)
        calls.append((len(a[1]), a[-1] is not None, out[1] is None))   # (triangles, given fits, replayed)
        return out
    monkeypatch.setattr(shapes._core, "mesh_and_fits", spy)
    first = [data(tor), data(tor2), data(small)]
    shapes.build_cores(first + first[:1])           # one listed twice is built once
    n = len(tor.faces)
    assert sorted(calls) == sorted([(n, False, False), (n, False, False), (12, False, False)])
    files = sorted((tmp_path / "bvh").glob("*.npy"))
    assert len(files) == 2 and all(np.load(f).shape == (n - 1, 21) for f in files)
    calls.clear()
    again = [data(tor), data(tor2), data(small)]
    shapes.build_cores(again)
    assert sorted(calls) == sorted([(n, True, True), (n, True, True), (12, False, False)])
    for m, a in ((tor, again[0]), (tor2, again[1])):
        fresh, _ = real(*a._core_args(), None)
        _same_answers(a.core, fresh, fcl_mesh(m), m, rng, n=40)
    for f in files:
        f.write_bytes(b"not a numpy file")
    calls.clear()
    third = data(tor)
    assert third.core.n_triangles == n              # the cached_property builds through build_cores
    assert calls == [(n, False, False)]
    assert sum(np.load(f).shape == (n - 1, 21) for f in files if f.stat().st_size > 100) == 1   # written again


def test_bad_meshes_are_refused():
    with pytest.raises(ValueError, match="no triangles"):
        _core.Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64), True)
    with pytest.raises(ValueError, match="out of range"):
        _core.Mesh(np.zeros((3, 3)), np.array([[0, 1, 3]]), False)
    with pytest.raises(ValueError, match="not finite"):
        _core.Mesh(np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), np.array([[0, 1, 2]]), False)


# -- outer polytopes (the certified checks' first bound) ---------------------------------------

def _halfspaces_hold(eqs, pts, tol=1e-9) -> bool:
    return bool(np.all(pts @ eqs[:, :3].T + eqs[:, 3] <= tol))


@pytest.mark.parametrize("make", [lambda: trimesh.creation.icosphere(4, 0.05),
                                  lambda: trimesh.creation.cylinder(0.03, 0.12, sections=96),
                                  lambda: trimesh.creation.torus(0.06, 0.015, major_sections=64, minor_sections=32)])
def test_outer_polytope_holds_the_hull_and_stays_near_it(make):
    """scipy's hull of the points is inside the outer polytope (its own hull's facet
    equations), the polytope has fewer vertices and little extra volume; with planes enough,
    every one of its vertices lies within the tolerance of every hull facet plane's inner side."""
    from scipy.spatial import ConvexHull
    from armdb.model.shapes import OUTER_TOL_M, outer_polytope
    m = make()
    H = ConvexHull(np.asarray(m.vertices))
    P = H.points[H.vertices]
    W, F, E = outer_polytope(P)
    O = ConvexHull(W)
    assert len(O.vertices) == len(W) < len(P)
    assert _halfspaces_hold(O.equations, P)
    assert O.volume / H.volume - 1 < 0.05
    W2, _, _ = outer_polytope(P, max_planes=5000)
    assert _halfspaces_hold(ConvexHull(W2).equations, P)
    assert np.max(W2 @ H.equations[:, :3].T + H.equations[:, 3]) <= OUTER_TOL_M + 1e-12
    # the triangles are the polytope's boundary: they close, and the C++ mesh accepts them
    assert F.shape[1] == 3 and len(np.unique(np.sort(F, axis=1), axis=0)) == len(F)
    core = _core.Mesh(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64), True,
                      H.vertices.tolist(), H.simplices.astype(np.int64), W, F, E)
    assert core.n_outer == len(W)


def test_an_outer_polytope_that_does_not_hold_the_hull_is_refused():
    from scipy.spatial import ConvexHull
    from armdb.model.shapes import outer_polytope
    m = trimesh.creation.icosphere(3, 0.05)
    V, Fm = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    H = ConvexHull(V)
    W, F, E = outer_polytope(V[H.vertices])
    args = (V, Fm, True, H.vertices.tolist(), H.simplices.astype(np.int64))
    c = V[H.vertices].mean(axis=0)
    shrunk = c + 0.97 * (W - c)                          # hull vertices poke out
    E2 = E.copy()
    E2[:, 3] = -np.einsum("ij,ij->i", E[:, :3], shrunk[F[:, 0]])
    with pytest.raises(ValueError, match="does not hold the hull"):
        _core.Mesh(*args, shrunk, F, E2)
    with pytest.raises(ValueError, match="do not close"):
        _core.Mesh(*args, W, F[:-1], E[:-1])
    with pytest.raises(ValueError, match="not in its plane"):
        _core.Mesh(*args, W, F, E + [0, 0, 0, 1e-6])
    E3 = E.copy()                                        # a plane through a face, tilted: vertices beyond it
    k = int(np.argmax(np.linalg.norm(W[F[:, 0]] - W[F[:, 1]], axis=1)))
    a, b, cc = W[F[k]]
    n = np.cross(b - a, cc - a) + 0.3 * np.cross(np.cross(b - a, cc - a), b - a) / np.linalg.norm(b - a)
    with pytest.raises(ValueError, match="in its plane|not on its boundary"):
        E3[k] = np.r_[n / np.linalg.norm(n), -n @ a / np.linalg.norm(n)]
        _core.Mesh(*args, W, F, E3)
    with pytest.raises(ValueError, match="go together"):
        _core.Mesh(*args, W, F, None)


@pytest.mark.parametrize("seed", range(12))
def test_outer_polytopes_of_soak_like_solids_are_accepted(seed):
    """The solids the soak writes (coarse icospheres, boxes, tori, capsules, shifted and
    scaled): qhull's triangulated facets of the polytope (slivers among them) pass the C++
    check of closure, planes and containment."""
    from armdb.model.shapes import MeshData
    rng = np.random.default_rng(seed)
    k = seed % 4
    m = (trimesh.creation.icosphere(subdivisions=1 + seed % 2, radius=rng.uniform(0.02, 0.07)) if k == 0 else
         trimesh.creation.box(extents=rng.uniform(0.03, 0.15, 3)) if k == 1 else
         trimesh.creation.torus(major_radius=rng.uniform(0.04, 0.08), minor_radius=rng.uniform(0.01, 0.025)) if k == 2
         else trimesh.creation.capsule(height=rng.uniform(0.05, 0.15), radius=rng.uniform(0.015, 0.04), count=[12, 12]))
    V = np.asarray(m.vertices) * rng.uniform(0.5, 2.0) + rng.uniform(-0.01, 0.01, 3)
    md = MeshData(V, np.asarray(m.faces, dtype=np.int64), True)
    core = md.core
    assert core.has_hull and (md.outer is None) == (core.n_outer == 0)


# -- the certifier's GJK supports: climbing the hull's vertex graph ----------------------

@pytest.mark.parametrize("which", ["cube", "cloud", "sphere", "so101 upper arm", "so101 gripper"])
def test_the_climb_reaches_the_farthest_vertex_of_hull_and_outer_polytope(which, rng):
    """Mesh.climb (the certifier's GJK supports) from random start vertices ends at a vertex
    as far along each random direction as numpy's scan of all hull (and outer polytope)
    vertices finds, also where whole faces tie (a cube along its axes)."""
    from armdb.model.shapes import MeshData
    if which == "cube":
        m = trimesh.creation.box((0.1, 0.2, 0.3))
    elif which == "cloud":
        u = rng.normal(size=(3000, 3))
        m = trimesh.convex.convex_hull(u / np.linalg.norm(u, axis=1)[:, None] * [0.05, 0.02, 0.03])   # an ellipsoid
    elif which == "sphere":
        m = trimesh.creation.icosphere(4, 0.05)
    else:
        m = so101_mesh("upper_arm_so101_v1.stl" if which == "so101 upper arm" else "moving_jaw_so101_v1.stl")
    md = MeshData(np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64), bool(m.is_watertight))
    core = md.core
    dirs = rng.normal(size=(500, 3))
    if which == "cube":
        dirs = np.vstack([np.eye(3), -np.eye(3), dirs])
    sets = [(False, md.vertices[md.hull_indices])]
    if core.n_outer:
        sets.append((True, md.outer[0]))
    assert len(sets) == 2 or which == "cube"
    for outer, pts in sets:
        best = (dirs @ pts.T).max(axis=1)
        for start in rng.integers(0, len(pts), 4):
            got = np.einsum("ij,ij->i", dirs, pts[core.climb(dirs, outer, int(start))])
            np.testing.assert_allclose(got, best, rtol=0, atol=1e-12)
