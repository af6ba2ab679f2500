"""Database build, schemes, HDF5 format and the checks on open."""

import h5py
import numpy as np
import pytest

from armdb.db import build_database, open_db
from armdb.db.build import compute
from armdb.db.store import FORMAT
from armdb.errors import DatabaseError
from armdb.cspace.exact import Checker
from armdb.grid import JointGrid, VoxelGrid

import oracle

STEP, VOXEL = 60, 100  # a small grid: 2400 configurations, ~4400 voxels


@pytest.fixture(scope="module")
def small(robot):
    g, v = JointGrid.for_robot(robot, STEP), VoxelGrid.for_robot(robot, VOXEL)
    return g, v, {s: compute(robot, g, v, s, progress=False) for s in ("raster", "1-23-45", "1-234-5", "brute")}


def test_all_schemes_build_identical_databases(small):
    _, _, res = small
    ref = res["raster"]
    assert len(ref[1][1]) > 1000  # non-trivial
    for s, (l23, l45, scqd) in res.items():
        for a, b in ((l23, ref[0]), (l45, ref[1])):
            np.testing.assert_array_equal(a[0], b[0], err_msg=s)
            np.testing.assert_array_equal(a[1], b[1], err_msg=s)
        np.testing.assert_array_equal(scqd, ref[2], err_msg=s)


def test_rows_are_sorted_and_in_range(small):
    g, v, res = small
    (ip23, ids23), (ip45, ids45), _ = res["raster"]
    for ip, ids, hi in ((ip23, ids23, np.prod(g.shape[:3])), (ip45, ids45, g.size)):
        assert ip.shape == (v.size + 1,) and ip[-1] == len(ids)
        assert ids.max() < hi
        d = np.diff(ids.astype(np.int64))
        row_start = np.zeros(len(ids), bool)
        row_start[ip[:-1][ip[:-1] < len(ids)]] = True
        assert np.all(d[~row_start[1:]] > 0)  # strictly increasing inside each row
        # Morton ids have gaps; their rows are empty
        assert v.order == "morton" and v.size > v.n_voxels
        assert not np.diff(ip)[~v.is_voxel(np.arange(v.size))].any()


def test_cache_in_the_older_format_is_built_again(robot):
    from armdb.db import default_db_path, ensure_db
    from armdb.db.store import seal_heaps
    p = ensure_db(robot, 90, 150, progress=False)
    with h5py.File(p, "r+") as f:
        assert f.attrs["format"] == FORMAT
        f.attrs["format"] = "armdb.db/1"
        del f["grid/voxels"].attrs["order"]
    seal_heaps(p)
    assert ensure_db(robot, 90, 150, progress=False) == p == default_db_path(robot, 90, 150)
    with h5py.File(p) as f:
        assert f.attrs["format"] == FORMAT and f["grid/voxels"].attrs["order"] == "morton"
    open_db(p, robot).close()


def _geom_centres(chain, geoms, q, chunk=20000):
    """World positions (N, G, 3) of the given geometries' frames at configurations q (N, n)."""
    out = np.empty((len(q), len(geoms), 3))
    for a in range(0, len(q), chunk):
        P = chain.geom_poses(np.ascontiguousarray(q[a:a + chunk]))
        out[a:a + chunk] = P[:, geoms][:, :, :3, 3]
    return out


def _fcl_touching(fcl, geo, T, box) -> bool:
    """python-fcl on the URDF primitive at pose T against the voxel box: contact if either
    GJK solver finds one (each misses some shallow contacts, tests/test_geometry.py)."""
    o = oracle.obj(geo.kind, geo.size, T).fcl
    return any(fcl.collide(o, box, fcl.CollisionRequest(gjk_solver_type=s), fcl.CollisionResult())
               for s in (fcl.GJKSolverType.GST_LIBCCD, fcl.GJKSolverType.GST_INDEP))


def _fcl_gap(fcl, geo, T, box) -> float:
    """python-fcl's distance between the primitive at T and the box (smaller of both solvers;
    -1 in contact)."""
    o = oracle.obj(geo.kind, geo.size, T).fcl
    return min(fcl.distance(o, box, fcl.DistanceRequest(gjk_solver_type=s), fcl.DistanceResult())
               for s in (fcl.GJKSolverType.GST_LIBCCD, fcl.GJKSolverType.GST_INDEP))


def _sample_voxels(robot, db, rng, n_reach=40, n_rows=15):
    """Voxels within the arm's reach, uniformly (most rows there are empty or nearly), and
    voxels whose layer45 or layer23 row is not empty."""
    v = db.voxels
    ids = v.all_ids()
    c = robot.joint_origins[0][:3, 3]
    near = ids[np.linalg.norm(v.centers(ids) - c, axis=1) < robot.reach_radius()]
    out = [rng.choice(near, n_reach, replace=False)]
    for layer in ("layer45", "layer23"):
        full = np.flatnonzero(np.diff(db.indptr[layer]) > 0)
        out.append(rng.choice(full, n_rows, replace=False))
    return np.unique(np.concatenate(out))


@pytest.mark.slow
def test_occupancy_has_no_false_negatives_at_step_20(robot, db20, rng):
    """The shipped arm's step-20 / voxel-20 database: for voxels drawn from the whole reach
    (empty rows included) and from non-empty rows, every grid configuration one of whose
    links meets the voxel's closed box by python-fcl on the URDF's primitives (either GJK
    solver) is in the voxel's row: zero false negatives, in both layers. Row entries FCL
    does not confirm are false positives: reported, and all within touching distance."""
    import fcl
    g, v = db20.grid, db20.voxels
    chain = robot.chain
    n45 = g.shape[3] * g.shape[4]
    layers = {"layer45": [i for i, geo in enumerate(robot.geoms) if geo.body >= 4],
              "layer23": [i for i, geo in enumerate(robot.geoms) if 1 <= geo.body <= 3]}
    ids5 = np.arange(g.size)
    q = {"layer45": g.config_rad(g.index(ids5)),
         "layer23": g.config_rad(g.index(np.arange(0, g.size, n45)))}      # q4, q5 at their first values
    centres = {k: _geom_centres(chain, layers[k], q[k]) for k in layers}
    voxels = _sample_voxels(robot, db20, rng)
    stats = {k: [0, 0, 0] for k in layers}       # oracle contacts, row entries, false positives, their gaps
    empty = 0
    for vox in voxels:
        lo, hi = v.box(vox)
        box = fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform(np.eye(3), (lo + hi) / 2))
        for layer, geoms in layers.items():
            row = set(db20.rows(layer, [vox]).tolist())
            empty += not row
            want, cand = set(), set()
            for k, gi in enumerate(geoms):
                geo = robot.geoms[gi]
                near = np.flatnonzero(np.linalg.norm(centres[layer][:, k] - (lo + hi) / 2, axis=1)
                                      <= geo.bounding_radius + v.edge)
                cand.update(near.tolist())
                if not len(near):
                    continue
                P = chain.geom_poses(np.ascontiguousarray(q[layer][near]))[:, gi]
                want.update(int(c) for c, T in zip(near, P) if _fcl_touching(fcl, geo, T, box))
            missed = want - row
            assert not missed, (layer, int(vox), sorted(missed)[:5])
            assert row <= cand, (layer, int(vox))     # nothing beyond a link's reach of the voxel
            stats[layer][0] += len(want)
            stats[layer][1] += len(row)
            stats[layer][2] += len(row - want)
            for c in row - want:           # a contact FCL's collide misses, or a touch: within 10 um
                gap = min(_fcl_gap(fcl, robot.geoms[gi], chain.geom_poses(q[layer][c:c + 1])[0, gi], box)
                          for gi in geoms)
                assert gap < 1e-5, (layer, int(vox), c, gap)
                stats[layer].append(gap)
    for layer, (hits, entries, fp, *gaps) in stats.items():
        print(f"{layer}: {len(voxels)} voxels, {hits} FCL contacts all in the rows; false positives {fp} of "
              f"{entries} row entries ({100 * fp / max(entries, 1):.2f} %), of which FCL's distance query puts "
              f"{sum(x <= 0 for x in gaps)} in contact (python-fcl: -1) and the rest within {max(gaps + [0]):.2g} m")
    print(f"empty rows: {empty} of {2 * len(voxels)}")
    assert empty >= 20 and all(s[0] > 100 for s in stats.values())     # both kinds of rows, many contacts


def test_scqd_against_exact_checker_and_floor(robot, small):
    g, _, res = small
    scqd = res["raster"][2].reshape(g.shape)
    q = g.config_rad(g.index(np.arange(g.size)))
    np.testing.assert_array_equal(scqd.ravel(), Checker(robot).self_hits(q))
    # floor by hand: the lowest point of any moving body below z = 0 is in the SCQD
    F = robot.fk(q)
    low = np.full(len(q), np.inf)
    for geo in robot.geoms:
        if geo.body == 0:
            continue
        T = F[:, geo.body] @ geo.pose
        if geo.kind == 2:
            az = np.abs(T[:, 2, 2])
            z = T[:, 2, 3] - geo.size[1] / 2 * az - geo.size[0] * np.sqrt(np.clip(1 - az ** 2, 0, 1))
        elif geo.kind == 1:
            z = T[:, 2, 3] - np.abs(T[:, 2, :3]) @ (geo.size / 2)
        else:
            z = T[:, 2, 3] - geo.size[0]
        low = np.minimum(low, z)
    assert np.all(scqd.ravel()[low < -1e-9])
    assert (low < 0).sum() >= 1


def test_file_roundtrip_and_extract(robot, small, tmp_path):
    path = build_database(robot, STEP, VOXEL, tmp_path / "s.h5", progress=False)
    g, v, res = small
    with open_db(path, robot) as db:
        assert db.grid.shape == g.shape and db.voxels.shape == v.shape
        np.testing.assert_array_equal(db.scqd.ravel(), res["raster"][2])
        vox = np.array([5, 17, 1000, 2222, 3001])
        got = np.sort(db.rows("layer45", vox))
        ip, ids = res["raster"][1]
        want = np.sort(np.concatenate([ids[ip[x]:ip[x + 1]] for x in vox]))
        np.testing.assert_array_equal(got, want)
        with h5py.File(path) as f:
            assert f.attrs["format"] == FORMAT
            assert f.attrs["urdf_sha256"] == robot.sha256
            assert f["robot/urdf"][()].decode() == robot.urdf_text
            d = f["scqd"]
            assert d.chunks is not None and d.compression == "gzip" and d.fletcher32
            # storage auto: a file this small keeps its ids plain (contiguous, unfiltered)
            assert f.attrs["storage"] == "plain"
            for name in ("layer23/ids", "layer45/ids"):
                assert f[name].chunks is None and f[name].compression is None
    assert not list(tmp_path.glob(".*tmp*"))


def _corrupt(path, what):
    with h5py.File(path, "r+") as f:
        if what == "format":
            f.attrs["format"] = "armdb.db/0"
        elif what == "robot":
            f.attrs["urdf_sha256"] = "0" * 64
        elif what == "indptr":
            f["layer45/indptr"][5] = 10 ** 9


@pytest.mark.parametrize("what,msg", [("format", "format 'armdb.db/0' is not supported"),
                                      ("robot", "built for another robot"),
                                      ("indptr", "damaged")])
def test_bad_files_give_one_line_errors(robot, tmp_path, what, msg):
    path = build_database(robot, 90, 150, tmp_path / "b.h5", progress=False)
    _corrupt(path, what)
    with pytest.raises(DatabaseError, match=msg) as e:
        open_db(path, robot)
    assert "\n" not in str(e.value)


def test_flipped_bytes_are_detected(robot, tmp_path):
    """A deflate file's chunk checksums (plain files: tests/test_plain_storage.py)."""
    path = build_database(robot, 90, 150, tmp_path / "c.h5", progress=False, storage="deflate")
    with h5py.File(path) as f:
        off = f["layer45/ids"].id.get_offset() if f["layer45/ids"].chunks is None else None
        chunk = f["layer45/ids"].id.get_chunk_info(0)
    raw = bytearray(path.read_bytes())
    start = chunk.byte_offset + chunk.size // 2
    for k in range(16):
        raw[start + k] ^= 0xFF
    path.write_bytes(bytes(raw))
    from armdb.db.store import verify_checksums
    with open_db(path, robot) as db:
        status = verify_checksums(db.f)
        assert status["layer45/ids"] != "ok"
        with pytest.raises(DatabaseError, match="damaged"):
            db.rows("layer45", np.arange(db.voxels.size))
    assert off is None


def test_truncated_file(robot, tmp_path):
    path = build_database(robot, 90, 150, tmp_path / "t.h5", progress=False)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DatabaseError):
        with open_db(path, robot) as db:
            db.rows("layer45", np.arange(db.voxels.size))


def test_joint_grid_radians_are_computed_once_read_only_and_survive_pickling(robot):
    import pickle
    g = JointGrid.for_robot(robot, 20)
    assert g.values_rad is g.values_rad
    for v, d in zip(g.values_rad, g.values_deg):
        np.testing.assert_array_equal(v, np.radians(d))
        with pytest.raises(ValueError):
            v[0] = 0.0
    np.testing.assert_array_equal(g.first_rad, np.radians([d[0] for d in g.values_deg]))
    idx = np.array([[0, 1, 2, 3, 4], [len(d) - 1 for d in g.values_deg]])
    np.testing.assert_array_equal(g.config_rad(idx), np.radians([[d[k] for d, k in zip(g.values_deg, row)]
                                                                 for row in idx]))
    h = pickle.loads(pickle.dumps(g))
    assert "values_rad" not in h.__dict__ and h.step_deg == g.step_deg
    np.testing.assert_array_equal(h.config_rad(idx), g.config_rad(idx))
