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


def test_extract_matches_brute_force_and_reads_only_scene_rows(robot, db20_path, monkeypatch):
    db = Database(db20_path, robot)
    read = []
    orig = Database._read

    def counting(self, layer, voxels, cache):
        read.append((layer, np.asarray(voxels).copy()))
        return orig(self, layer, voxels, cache)

    monkeypatch.setattr(Database, "_read", counting)
    a = [Obstacle("sphere", np.array([0.35, 0.1, 0.3]), radius=0.06)]
    cs = db.extract(a)
    vox = db.obstacle_voxels(a)
    assert set(cs.obstacle_voxels.tolist()) == set(vox.tolist()) and len(vox) > 20
    np.testing.assert_array_equal(cs.blocked, _brute_blocked(db20_path, db, vox))
    # only the rows of the scene's voxels came from the file
    assert {l for l, _ in read} == {"layer23", "layer45"}
    assert all(set(v.tolist()) <= set(vox.tolist()) for _, v in read)

    # the obstacle moves a little: only the voxels not seen before are read
    read.clear()
    b = [Obstacle("sphere", np.array([0.37, 0.1, 0.3]), radius=0.06)]
    cs2 = db.extract(b)
    vox2 = db.obstacle_voxels(b)
    new = set(vox2.tolist()) - set(vox.tolist())
    assert new and all(set(v.tolist()) <= new for _, v in read)
    np.testing.assert_array_equal(cs2.blocked, _brute_blocked(db20_path, db, vox2))
    # and the same scene again reads nothing
    read.clear()
    db.extract(b)
    assert not read
    db.close()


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


def test_read_runs_cover_the_rows_and_no_other_chunk(rng):
    from armdb.db.database import read_runs
    chunk = 16
    for _ in range(200):
        n = int(rng.integers(1, 30))
        lens = rng.integers(1, 40, size=n)
        gaps = rng.choice([0, 1, 5, 15, 16, 17, 40], size=n)
        a = np.cumsum(gaps + np.r_[0, lens[:-1]])
        b = a + lens
        rs, re = read_runs(a, b, chunk)
        assert np.all(rs[1:] - re[:-1] >= chunk) and np.all(re > rs)
        cover = np.zeros(b[-1], bool)
        for s_, e_ in zip(rs, re):
            cover[s_:e_] = True
        rows = np.zeros(b[-1], bool)
        for s_, e_ in zip(a, b):
            rows[s_:e_] = True
        assert np.all(cover[rows])                      # every row is read
        need = {i // chunk for i in np.flatnonzero(rows)}
        assert {i // chunk for i in np.flatnonzero(cover)} == need   # and no chunk it does not need
