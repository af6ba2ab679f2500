"""Per-scene extraction: the blocked grid equals the database's sets by brute force, only
the scene's voxel rows are read, and a second extraction reuses what was read."""

import h5py
import numpy as np

from armdb.db import Database
from armdb.scene import Obstacle


def _brute_blocked(path, db, vox):
    with h5py.File(path) as f:
        ip23, ids23 = f["layer23/indptr"][()], f["layer23/ids"][()]
        ip45, ids45 = f["layer45/indptr"][()], f["layer45/ids"][()]
    g = db.grid
    b = np.zeros(g.shape, bool)
    n45 = g.shape[3] * g.shape[4]
    for v in vox:
        for c in ids23[ip23[v]:ip23[v + 1]]:
            b.reshape(-1, n45)[c] = True
        b.reshape(-1)[ids45[ip45[v]:ip45[v + 1]]] = True
    return b | db.scqd


def _touched(db, layer, vox):
    """Chunks of layer/ids that hold some element of the voxels' rows (by plain loops)."""
    ip, c = db.indptr[layer], db.f[f"{layer}/ids"].chunks[0]
    return {k for v in vox for k in range(ip[v] // c, (ip[v + 1] - 1) // c + 1) if ip[v + 1] > ip[v]}


def test_the_default_step20_file_is_mapped_and_extracts_the_brute_force_grid(robot, db20_path, db20_deflate_path):
    """Storage auto keeps the step-20 file's ids plain (mapped); its extraction is the
    brute-force one and the deflate file's."""
    a = [Obstacle("sphere", np.array([0.35, 0.1, 0.3]), radius=0.06),
         Obstacle("box", np.array([-0.3, -0.2, 0.2]), size=np.array([0.1, 0.1, 0.1]))]
    with Database(db20_path, robot) as db, Database(db20_deflate_path, robot) as ref:
        assert db.mapped == {"layer23": True, "layer45": True} and not any(ref.mapped.values())
        cs = db.extract(a)
        np.testing.assert_array_equal(cs.blocked, _brute_blocked(db20_path, db, db.obstacle_voxels(a)))
        np.testing.assert_array_equal(cs.blocked, ref.extract(a).blocked)


def test_the_mapped_extraction_s_grids_outlive_their_database_and_take_writes(robot, db20_path):
    """The blocked grid of the one-call extraction is a copy of its own: in memory numpy
    allocated, or (where that was fresh) 2 MiB-aligned memory a capsule owns. Grids of
    several extractions, kept while the database is closed and collected, each hold the
    brute-force grid and take writes like any numpy array."""
    import gc
    a = [Obstacle("box", np.array([0.3, 0.2, 0.25]), size=np.array([0.12, 0.1, 0.2]))]
    grids = []
    for _ in range(3):
        with Database(db20_path, robot) as db:
            want = _brute_blocked(db20_path, db, db.obstacle_voxels(a))
            grids.append(db.extract(a).blocked)
        del db
    gc.collect()
    filler = [np.ones(want.shape, bool) for _ in range(4)]     # reuse of freed memory would show
    for g in grids:
        assert g.flags.writeable and g.flags.c_contiguous and want.any() and not want.all()
        assert g.base is None or (type(g.base).__name__ == "PyCapsule" and g.ctypes.data % (1 << 21) == 0)
        np.testing.assert_array_equal(g, want)
        g[...] = ~want
        np.testing.assert_array_equal(g, ~want)
    del filler


def test_extract_matches_brute_force_and_reads_only_scene_chunks(robot, db20_deflate_path, monkeypatch):
    db = Database(db20_deflate_path, robot)
    assert db.decodes == {"layer23": True, "layer45": True}
    loads = []
    orig = Database._load

    def counting(self, layer, chunks):
        loads.append((layer, set(chunks.tolist())))
        return orig(self, layer, chunks)

    monkeypatch.setattr(Database, "_load", counting)
    a = [Obstacle("sphere", np.array([0.35, 0.1, 0.3]), radius=0.06)]
    cs = db.extract(a)
    vox = db.obstacle_voxels(a)
    assert set(cs.obstacle_voxels.tolist()) == set(vox.tolist()) and len(vox) > 20
    np.testing.assert_array_equal(cs.blocked, _brute_blocked(db20_deflate_path, db, vox))
    # exactly the chunks holding the scene's rows were decoded
    seen = {l: set(db._chunks[l].loaded().tolist()) for l in ("layer23", "layer45")}
    for l in seen:
        assert seen[l] == _touched(db, l, vox) and seen[l]
    assert len(seen["layer45"]) < db._chunks["layer45"].n_chunks // 10

    # the obstacle moves a little: only chunks not decoded before are read
    loads.clear()
    b = [Obstacle("sphere", np.array([0.37, 0.1, 0.3]), radius=0.06)]
    cs2 = db.extract(b)
    vox2 = db.obstacle_voxels(b)
    assert loads
    for l, got in loads:
        assert got == _touched(db, l, vox2) - seen[l]
    np.testing.assert_array_equal(cs2.blocked, _brute_blocked(db20_deflate_path, db, vox2))
    # and the same scene again reads nothing
    loads.clear()
    db.extract(b)
    assert not loads
    db.close()


def test_past_the_cache_limit_a_read_keeps_only_its_own_chunks(robot, db20_deflate_path):
    a = [Obstacle("sphere", np.array([0.35, 0.1, 0.3]), radius=0.06)]
    b = [Obstacle("box", np.array([-0.3, -0.2, 0.2]), size=np.array([0.1, 0.1, 0.1]))]
    with Database(db20_deflate_path, robot, cache_mb=0.01) as db:      # less than one chunk
        db.extract(a)
        cs = db.extract(b)
        vox = db.obstacle_voxels(b)
        for l in ("layer23", "layer45"):
            assert set(db._chunks[l].loaded().tolist()) == _touched(db, l, vox)
        np.testing.assert_array_equal(cs.blocked, _brute_blocked(db20_deflate_path, db, vox))
        np.testing.assert_array_equal(db.extract(a).blocked, _brute_blocked(db20_deflate_path, db, db.obstacle_voxels(a)))


def test_an_x_major_file_of_format_1_extracts_the_same(robot, db20, tmp_path):
    """Files of format armdb.db/1 (x-major voxel ids, before Morton order) are still read,
    and give the same blocked grids as the Morton-ordered default database."""
    from armdb.db import build_database, open_db
    from armdb.db.store import seal_heaps
    p = build_database(robot, 20, 20, tmp_path / "old.h5", progress=False, voxel_order="xyz")
    with h5py.File(p, "r+") as f:
        f.attrs["format"] = "armdb.db/1"
        del f["grid/voxels"].attrs["order"]
    seal_heaps(p)
    old = open_db(p, robot)
    assert old.voxels.order == "xyz" and db20.voxels.order == "morton"
    assert old.voxels.size == db20.voxels.n_voxels < db20.voxels.size
    obstacles = [Obstacle("box", np.array([0.4, 0.1, 0.2]), size=np.array([0.1, 0.15, 0.1])),
                 Obstacle("sphere", np.array([0.1, 0.45, 0.3]), radius=0.06),
                 Obstacle("cylinder", np.array([-0.3, -0.2, 0.1]), radius=0.05, height=0.2)]
    for o in obstacles:
        a, b = old.extract([o]), db20.extract([o])
        assert np.array_equal(a.blocked, b.blocked) and a.blocked.sum() > b.base.sum()
        assert np.array_equal(np.sort(db20.voxels.ids(old.voxels.index(a.obstacle_voxels))), b.obstacle_voxels)
    old.close()


def test_obstacle_voxels_are_the_union_of_each_shapes_voxels(db20):
    """One C++ call for the primitives, the other kinds one by one: the sorted union of the
    voxels each obstacle's own voxelization finds, for primitives, other kinds and both."""
    from armdb.scene import parse_obstacles
    pts = np.random.default_rng(0).uniform(-0.03, 0.03, (40, 3)) + [0.3, -0.2, 0.3]
    obs = parse_obstacles([
        {"type": "sphere", "center": [0.35, 0.1, 0.3], "radius": 0.06},
        {"type": "box", "center": [0.2, 0.3, 0.2], "size": [0.1, 0.05, 0.2], "rpy_deg": [10, 20, 30]},
        {"type": "cylinder", "center": [0.38, 0.12, 0.25], "radius": 0.04, "height": 0.15, "rpy_deg": [0, 45, 0]},
        {"type": "points", "points": pts.tolist(), "radius": 0.01}])
    for group in (obs[:3], obs[3:], obs, obs[1:2]):
        want = np.unique(np.concatenate([o.shape.voxelize(db20.voxels) for o in group]))
        got = db20.obstacle_voxels(group)
        assert got.dtype == np.int64 and len(want) > 5
        np.testing.assert_array_equal(got, want)
    assert db20.obstacle_voxels([]).shape == (0,)
