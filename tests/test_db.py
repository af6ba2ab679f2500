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
    from armdb.db.build import default_db_path, ensure_db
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


def test_layer_entries_match_exact_voxel_tests(robot, small, rng):
    """A config is in a voxel's row iff one of its bodies meets the voxel box (FCL oracle)."""
    import fcl
    g, v, res = small
    (_, _), (ip45, ids45), _ = res["raster"]
    (ip23, ids23) = res["raster"][0]
    chain_q = g.config_rad(g.index(np.arange(g.size)))
    from armdb.cspace.exact import make_chain
    P = make_chain(robot).geom_poses(np.ascontiguousarray(chain_q))
    for vox in rng.choice(np.flatnonzero(np.diff(ip45) > 0), 15, replace=False):
        lo, hi = v.box(vox)
        box = fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform(np.eye(3), (lo + hi) / 2))
        req = fcl.CollisionRequest(gjk_solver_type=fcl.GJKSolverType.GST_INDEP)
        want45, want23 = set(), set()
        for gi, geo in enumerate(robot.geoms):
            if geo.body == 0:
                continue
            shape = {0: lambda: fcl.Sphere(geo.size[0]), 1: lambda: fcl.Box(*geo.size),
                     2: lambda: fcl.Cylinder(geo.size[0], geo.size[1])}[geo.kind]()
            for cid in range(g.size):
                T = P[cid, gi]
                if np.linalg.norm(T[:3, 3] - (lo + hi) / 2) > geo.bounding_radius + v.edge:
                    continue
                o = fcl.CollisionObject(shape, fcl.Transform(T[:3, :3], T[:3, 3]))
                if fcl.collide(o, box, req, fcl.CollisionResult()):
                    if geo.body >= 4:
                        want45.add(cid)
                    else:
                        want23.add(cid // (g.shape[3] * g.shape[4]))
        assert set(ids45[ip45[vox]:ip45[vox + 1]].tolist()) == want45
        assert set(ids23[ip23[vox]:ip23[vox + 1]].tolist()) == want23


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
            for name in ("layer23/ids", "layer45/ids", "scqd"):
                d = f[name]
                assert d.chunks is not None and d.compression == "gzip" and d.fletcher32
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
    path = build_database(robot, 90, 150, tmp_path / "c.h5", progress=False)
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
