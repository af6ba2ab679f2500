"""The chunk decoder (_core.ChunkCache): rows equal h5py's reads, HDF5's Fletcher-32 is
computed as libhdf5 stores it, and damage or an unknown filter pipeline falls back to
libhdf5, whose verdict stands."""

import os
import shutil
import zlib

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from armdb import _core
from armdb.cli import main
from armdb.db import open_db
from armdb.db.store import seal_heaps
from armdb.errors import DatabaseError


def _random_rows(rng, ip, n):
    v = np.sort(rng.choice(len(ip) - 1, size=n, replace=False))
    return v, ip[v], ip[v + 1]


def test_fletcher32_by_hand_and_as_libhdf5_stores_it(db20_deflate_path):
    # words 0x0102 and 0x0300 (odd last byte as the high byte): s1 = 0x0402, s2 = 0x0102 + 0x0402
    assert _core.fletcher32(b"\x01\x02\x03") == 0x0504_0402
    assert _core.fletcher32(b"") == 0
    # 0xffff words: each sum folds to 0xffff
    assert _core.fletcher32(b"\xff\xff" * 1000) == 0xffff_ffff
    with h5py.File(db20_deflate_path) as f:
        d = f["layer45/ids"]
        for k in (0, 1, d.id.get_num_chunks() // 2, d.id.get_num_chunks() - 1):
            mask, raw = d.id.read_direct_chunk((k * d.chunks[0],))
            assert mask == 0 and _core.fletcher32(raw[:-4]) == int.from_bytes(raw[-4:], "little")


@pytest.mark.parametrize("threads", [1, 2, 4])
def test_direct_rows_equal_h5py(db20_deflate_path, robot, rng, threads):
    with h5py.File(db20_deflate_path) as f:
        ids = {l: f[f"{l}/ids"][()] for l in ("layer23", "layer45")}
    db = open_db(db20_deflate_path, robot, threads=threads)
    try:
        for _ in range(5):
            for layer, all_ids in ids.items():
                ip = db.indptr[layer]
                v, a, b = _random_rows(rng, ip, 300)
                got = db.rows(layer, v)
                assert np.array_equal(got, np.concatenate([all_ids[x:y] for x, y in zip(a, b)]))
        assert db.decodes["layer45"]
    finally:
        db.close()


def test_direct_and_libhdf5_reads_agree_on_every_voxel(db20_deflate_path, robot):
    with open_db(db20_deflate_path, robot) as fast, open_db(db20_deflate_path, robot, direct=False) as slow:
        assert not slow.decodes["layer45"] and fast.decodes["layer45"]
        every = np.arange(fast.voxels.size)
        for layer in ("layer23", "layer45"):
            assert np.array_equal(fast.rows(layer, every), slow.rows(layer, every))
            assert len(fast._chunks[layer].loaded()) == fast._chunks[layer].n_chunks


def _damaged_copy(src, dst, layer, k, edit):
    """A copy of src whose chunk k of layer/ids is changed in place by edit(stored bytes)."""
    shutil.copy(src, dst)
    with h5py.File(dst) as f:
        d = f[f"{layer}/ids"]
        info = d.id.get_chunk_info_by_coord((k * d.chunks[0],))
    raw = bytearray(dst.read_bytes())
    chunk = raw[info.byte_offset:info.byte_offset + info.size]
    edit(chunk)
    raw[info.byte_offset:info.byte_offset + info.size] = chunk
    dst.write_bytes(bytes(raw))
    return dst


def _stored(db, layer, ks):
    d = db.f[f"{layer}/ids"]
    return [d.id.read_direct_chunk((k * d.chunks[0],))[1] for k in ks]


def test_a_damaged_chunk_is_left_to_libhdf5_and_reported(db20_deflate_path, robot, tmp_path):
    k = 7

    def flip(b):
        b[len(b) // 2] ^= 0x40

    with open_db(_damaged_copy(db20_deflate_path, tmp_path / "bad.h5", "layer45", k, flip), robot) as db:
        cache = db._chunks["layer45"]
        failed, why = cache.decode([k - 1, k, k + 1], _stored(db, "layer45", [k - 1, k, k + 1]), 2)
        assert failed.tolist() == [k] and why == ["checksum mismatch"]
        assert set(cache.loaded().tolist()) == {k - 1, k + 1}
        c = cache.chunk
        v = int(np.searchsorted(db.indptr["layer45"], k * c + c // 2, side="right") - 1)
        with pytest.raises(DatabaseError, match=r"bad\.h5: damaged \(layer45/ids"):
            db.rows("layer45", [v])


def test_a_chunk_that_passes_the_checksum_but_does_not_inflate_fails(db20_deflate_path, robot, tmp_path):
    k = 3

    def garble(b):                      # zeros after the zlib header, then a matching checksum
        b[2:-4] = bytes(len(b) - 6)
        b[-4:] = _core.fletcher32(bytes(b[:-4])).to_bytes(4, "little")

    with open_db(_damaged_copy(db20_deflate_path, tmp_path / "bad2.h5", "layer23", k, garble), robot) as db:
        failed, why = db._chunks["layer23"].decode([k], _stored(db, "layer23", [k]), 1)
        assert failed.tolist() == [k] and why == ["cannot inflate"]
        with pytest.raises(DatabaseError, match="damaged"):
            db.rows("layer23", np.arange(db.voxels.size))


def test_another_filter_pipeline_is_read_through_libhdf5(db20_deflate_path, robot, tmp_path):
    p = tmp_path / "noshuffle.h5"
    shutil.copy(db20_deflate_path, p)
    with h5py.File(p, "r+") as f:
        ids = f["layer23/ids"][()]
        attrs = dict(f["layer23/ids"].attrs)
        del f["layer23/ids"]
        d = f.create_dataset("layer23/ids", data=ids, chunks=(1000,), compression="gzip")   # no shuffle, other chunk
        d.attrs.update(attrs)
    seal_heaps(p)
    with open_db(p, robot) as db, open_db(db20_deflate_path, robot) as ref:
        assert not db.decodes["layer23"] and db._chunks["layer23"].chunk == 1000
        assert db.decodes["layer45"]
        every = np.arange(db.voxels.size)
        assert np.array_equal(db.rows("layer23", every), ref.rows("layer23", every))
    r = CliRunner().invoke(main, ["info", "--no-verify", str(p)])
    assert r.exit_code == 0, r.output
    lines = {l.split()[0]: l for l in r.output.splitlines() if l.startswith("layer")}
    assert lines["layer23"].endswith("(gzip; rows read through libhdf5)")
    assert lines["layer45"].endswith("(gzip; rows decoded by armdb)")


def test_cache_rejects_rows_out_of_range_and_gathers_only_loaded_chunks():
    c = _core.ChunkCache(10, 4)
    assert c.n_chunks == 3 and c.chunk == 4
    assert c.missing(np.array([0, 5]), np.array([2, 10])).tolist() == [0, 1, 2]
    with pytest.raises(ValueError):
        c.missing(np.array([3]), np.array([11]))
    c.put(0, np.arange(4, dtype=np.uint32))
    c.put(2, np.array([8, 9], dtype=np.uint32))       # the last chunk holds what is left
    with pytest.raises(ValueError):
        c.put(1, np.arange(3, dtype=np.uint32))
    assert c.gather(np.array([1, 8]), np.array([3, 10])).tolist() == [1, 2, 8, 9]
    assert c.missing(np.array([1, 8]), np.array([3, 10])).tolist() == []
    with pytest.raises(RuntimeError, match="not loaded"):
        c.gather(np.array([2]), np.array([6]))
    with pytest.raises(ValueError, match="repeated"):
        c.decode([1, 1], [b"x" * 10, b"x" * 10], 2)
    failed, why = c.decode([1], [b"\x00" * 3], 1)
    assert failed.tolist() == [1] and why == ["chunk too short"]
    failed, why = c.decode([1], [b"\x00" * 16 + b"\x01\x00\x00\x00"], 1)     # zeros sum to 0, not 1
    assert failed.tolist() == [1] and why == ["checksum mismatch"]
    assert c.loaded().tolist() == [0, 2] and c.nbytes == 2 * 4 * 4
    c.retain(np.array([9]), np.array([10]))
    assert c.loaded().tolist() == [2] and c.nbytes == 4 * 4


def test_mark_sets_spans_and_refuses_ids_beyond_the_grid():
    c = _core.ChunkCache(6, 4)
    c.put(0, np.array([0, 2, 5, 1], dtype=np.uint32))
    c.put(1, np.array([3, 9], dtype=np.uint32))
    out = np.zeros(6, bool)
    assert c.mark(np.array([0, 3]), np.array([2, 5]), out, 1)
    assert out.tolist() == [True, True, True, True, False, False]       # ids 0, 2, 1, 3
    out = np.zeros((6, 2), bool)
    assert c.mark(np.array([1]), np.array([3]), out, 2)                  # ids 2 and 5: whole rows
    assert out.any(axis=1).tolist() == [False, False, True, False, False, True] and out[[2, 5]].all()
    out = np.zeros((6, 3), bool)
    assert c.mark(np.array([0, 1, 4]), np.array([2, 3, 5]), out, 3)      # ids 0, 2; 2, 5; 3: id 2 twice
    assert out.all(axis=1).tolist() == out.any(axis=1).tolist() == [True, False, True, True, False, True]
    assert not c.mark(np.array([5]), np.array([6]), np.zeros(6, bool), 1)   # id 9 beyond 6
    with pytest.raises(ValueError, match="writeable"):
        c.mark(np.array([0]), np.array([1]), np.zeros(6, np.uint8), 1)


def test_an_id_beyond_the_joint_grid_is_a_damaged_file(db20_deflate_path, robot, tmp_path):
    p = tmp_path / "big_id.h5"
    shutil.copy(db20_deflate_path, p)
    with h5py.File(p, "r+") as f:                  # rewritten through libhdf5: checksums stay valid
        ip = f["layer45/indptr"][()]
        v = int(np.flatnonzero(np.diff(ip) > 0)[0])
        f["layer45/ids"][ip[v]] = np.uint32(2 ** 31)
    seal_heaps(p)
    from armdb.db.database import Database
    with Database(p, robot) as db:
        with pytest.raises(DatabaseError, match=r"damaged \(layer45/ids: an id beyond the joint grid\)"):
            db.ocqd_blocked([], vox=np.array([v]))


@pytest.mark.parametrize("threads", [2, 4])
def test_mark_groups_on_threads_marks_what_one_thread_and_numpy_do(threads):
    """mark_groups with the groups shared among threads (enough ids that they are used)
    sets exactly what one thread sets and what numpy's scatter of each group's ids sets,
    for spans 1 and 3; an id beyond the grid is refused on threads too."""
    rng = np.random.default_rng(2)
    n, chunk, groups_n, per = 600_000, 4096, 7, 2000          # values: ids < per
    ids = rng.integers(0, per, n).astype(np.uint32)
    c = _core.ChunkCache(n, chunk)
    for k in range(c.n_chunks):
        c.put(k, ids[k * chunk:(k + 1) * chunk])
    cuts = np.sort(rng.integers(0, n, 60))
    a, b = np.r_[0, cuts], np.r_[cuts, n]                     # rows covering every element once
    groups = np.r_[0, np.sort(rng.choice(np.arange(1, len(a)), groups_n - 1, replace=False)), len(a)]
    groups[3] = groups[2]                                      # an empty group
    for span in (1, 3):
        want = np.zeros((groups_n, per * span), dtype=bool)
        for g in range(groups_n):
            for r in range(groups[g], groups[g + 1]):
                v = ids[a[r]:b[r]].astype(np.int64) * span
                for s in range(span):
                    want[g, v + s] = True
        one = np.zeros_like(want)
        many = np.zeros_like(want)
        assert c.mark_groups(a, b, groups, one, span, 1) and c.mark_groups(a, b, groups, many, span, threads)
        np.testing.assert_array_equal(one, want)
        np.testing.assert_array_equal(many, want)
    small = np.zeros((groups_n, per - 1), dtype=bool)           # the largest id is beyond it
    assert not c.mark_groups(a, b, groups, small, 1, threads)


def test_crc32_is_zlibs_and_indptr_ok_checks_a_csr_index(rng):
    for n in (0, 1, 3, 4, 1023, 1 << 20):
        b = rng.integers(0, 256, n, dtype=np.uint8)
        assert _core.crc32(b) == zlib.crc32(b.tobytes()) == _core.crc32(b.tobytes())
    a = rng.integers(0, 2 ** 40, 1000).astype("<i8")
    assert _core.crc32(a) == zlib.crc32(a.tobytes())
    with pytest.raises(ValueError, match="C-contiguous"):
        _core.crc32(a[::2])

    def brute(ip, n):
        return len(ip) > 0 and ip[0] == 0 and ip[-1] == n and all(ip[i] >= ip[i - 1] for i in range(1, len(ip)))
    ip = np.concatenate([[0], np.cumsum(rng.integers(0, 4, 999))]).astype(np.int64)
    cases = [(ip, ip[-1]), (ip, ip[-1] + 1), (np.zeros(0, np.int64), 0), (np.zeros(1, np.int64), 0),
             (np.array([1, 1], np.int64), 1)]
    for k in (1, 500, 998):
        bad = ip.copy()
        bad[k] = bad[k + 1] + 1         # a step down after it
        cases.append((bad, bad[-1]))
    for x, n in cases:
        assert _core.indptr_ok(x, int(n)) == brute(x, n)
    assert sum(_core.indptr_ok(x, int(n)) for x, n in cases) == 2


def test_map_int64_maps_read_only_within_the_file_and_keeps_no_descriptor(tmp_path):
    a = np.arange(5000, dtype=np.int64) * 3
    p = tmp_path / "a.bin"
    p.write_bytes(b"\0" * 4104 + a.tobytes())          # values at an offset within a page
    fds = len(os.listdir("/proc/self/fd"))
    m = _core.map_int64(str(p), 4104, len(a))
    assert len(os.listdir("/proc/self/fd")) == fds
    assert np.array_equal(m, a) and m.dtype == np.int64 and not m.flags.writeable
    with pytest.raises(ValueError):
        m[0] = 1
    assert np.array_equal(_core.map_int64(str(p), 4104 + 8 * 4999, 1), a[-1:])
    with pytest.raises(ValueError, match="past the end of the file"):
        _core.map_int64(str(p), 4104 + 8, len(a))
    for off, n in ((4100, 10), (-8, 1), (0, 0)):
        with pytest.raises(ValueError, match="bad offset or size"):
            _core.map_int64(str(p), off, n)
    with pytest.raises(RuntimeError, match="cannot open"):
        _core.map_int64(str(tmp_path / "none"), 0, 1)
    del m
