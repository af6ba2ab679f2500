"""Storage "plain" (armdb build --storage plain): the OCQD ids contiguous and unfiltered,
read from a memory map (_core.MappedRows). The same content and the same extractions as
the deflate files, the checks of damage, and every writer path."""

import zlib
import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from _dbcompare import random_obstacles
from armdb import _core
from armdb.cli import main
from armdb.db import build_database, open_db
from armdb.db.build import build
from armdb.db.live import LiveExtraction
from armdb.db import store
from armdb.db.store import content_hash, resolve_storage, seal_heaps
from armdb.errors import DatabaseError
from armdb.scene import Obstacle, load_scene

STEP, VOXEL = 30, 30
ROOT = Path(__file__).resolve().parent.parent
LAYERS = ("layer23", "layer45")


@pytest.fixture(scope="module")
def full(robot, tmp_path_factory):
    """(deflate, plain) databases of the full layout, open."""
    d = tmp_path_factory.mktemp("plain")
    dbs = [open_db(build_database(robot, STEP, VOXEL, d / f"{s}.h5", progress=False, storage=s), robot)
           for s in ("deflate", "plain")]
    yield dbs
    for db in dbs:
        db.close()


@pytest.fixture(scope="module")
def sliced(robot, tmp_path_factory):
    """(deflate, plain) databases of the q1-slice layout, open."""
    d = tmp_path_factory.mktemp("plain-slice")
    dbs = [open_db(build_database(robot, STEP, VOXEL, d / f"{s}.h5", progress=False, storage=s, layout="q1-slice"),
                   robot) for s in ("deflate", "plain")]
    yield dbs
    for db in dbs:
        db.close()


def _scenes(seed, n):
    """The paper's Table 2 scene, then n of 2-4 obstacles around the arm."""
    rng = np.random.default_rng(seed)
    return [list(load_scene(ROOT / "examples" / "scenes" / "paper_table2.yaml").obstacles)] + \
        [random_obstacles(rng) for _ in range(n)]


def test_plain_files_hold_the_same_content_contiguous_and_are_mapped(full):
    deflate, plain = full
    assert content_hash(deflate.path) == content_hash(plain.path)
    assert deflate.attrs["storage"] == "deflate" and plain.attrs["storage"] == "plain"
    for layer in LAYERS:
        d = plain.f[f"{layer}/ids"]
        assert d.chunks is None and d.compression is None and d.dtype == np.dtype("<u4")
        assert d.id.get_offset() % 4096 == 0
        assert plain.mapped[layer] and not plain.decodes[layer]
        assert not deflate.mapped[layer] and deflate.decodes[layer]
        assert isinstance(plain._chunks[layer], _core.MappedRows)
    assert plain.path.stat().st_size > 3 * deflate.path.stat().st_size


def test_rows_gather_the_same(full, rng):
    deflate, plain = full
    for layer in LAYERS:
        occupied = np.flatnonzero(np.diff(plain.indptr[layer]))
        for n in (1, 50, 2000):
            v = rng.choice(occupied, size=n)
            assert np.array_equal(plain.rows(layer, v), deflate.rows(layer, v))


def _fresh(db):
    return open_db(db.path, db.robot)


@pytest.mark.parametrize("which", ["full", "sliced"])
def test_extraction_equals_the_deflate_files(request, which):
    """Cold (freshly opened) and live (a second, incremental extraction on the same open
    database; full layout) extractions, bit for bit."""
    pair = request.getfixturevalue(which)
    scenes = _scenes(7, 5)
    for obs, moved in zip(scenes, scenes[1:] + scenes[:1]):
        got = []
        for db in pair:
            with _fresh(db) as d:
                first = d.extract(obs).blocked
                second = d.extract(moved).blocked
                assert (d._live is not None) == (which == "full")
                got.append((first, second))
        (a1, a2), (b1, b2) = got
        assert a1.any() and np.array_equal(a1, b1) and np.array_equal(a2, b2)
    with _fresh(pair[1]) as d:                      # the last live result is the full one
        assert np.array_equal(d.extract(moved).blocked, b2)


def test_a_changed_id_fails_its_block_crc_and_one_beyond_the_grid_is_damage_too(full, tmp_path):
    """A changed id: its block's CRC-32 fails on the first read of a row in it (marking,
    live counts, gathering). With the CRC-32 made to match, an id beyond the joint grid is
    still refused."""
    for fix_crc, msg in ((False, r"damaged \(layer45/ids: block \d+ fails its CRC-32\)"),
                         (True, r"damaged \(layer45/ids: an id beyond the joint grid\)")):
        p = tmp_path / f"big_id_{fix_crc}.h5"
        shutil.copy(full[1].path, p)
        with h5py.File(p, "r+") as f:
            ip = f["layer45/indptr"][()]
            v = int(np.flatnonzero(np.diff(ip) > 0)[0])
            f["layer45/ids"][ip[v]] = np.uint32(2 ** 31)
            if fix_crc:
                f[f"layer45/{store.CRC_NAME}"][...] = store.block_crcs(f["layer45/ids"][()])
        seal_heaps(p)
        with open_db(p, full[1].robot) as db:
            assert db.mapped["layer45"]
            with pytest.raises(DatabaseError, match=msg) as e:
                db.ocqd_blocked([], vox=np.array([v]))
            assert "\n" not in str(e.value)
            with pytest.raises(DatabaseError, match=msg):
                LiveExtraction(db)._count(np.array([v]), +1)     # the live extraction's counts refuse it too
        with open_db(p, full[1].robot) as db:                     # a scene's first extraction (one core call)
            ball = Obstacle("sphere", db.voxels.centers(np.array([v]))[0], radius=1e-4)
            with pytest.raises(DatabaseError, match=msg):
                db.extract([ball])
        with open_db(p, full[1].robot) as db:
            if not fix_crc:
                with pytest.raises(DatabaseError, match=msg):
                    db.rows("layer45", np.array([v]))
                assert db.rows("layer45", np.array([len(ip) - 2])).size == ip[-1] - ip[-2]   # other blocks read


def test_plain_ids_without_their_crcs_are_refused(full, tmp_path):
    p = tmp_path / "nocrc.h5"
    shutil.copy(full[1].path, p)
    with h5py.File(p, "r+") as f:
        del f[f"layer23/{store.CRC_NAME}"]
    seal_heaps(p)
    with pytest.raises(DatabaseError, match=r"damaged \(layer23/ids is stored plain without its ids_crc32\)"):
        open_db(p, full[1].robot)


def test_the_block_crcs_are_zlibs_and_checked_once(full):
    """Each plain ids dataset carries zlib's CRC-32 of every block of PLAIN_BLOCK ids (the
    last shorter); the map checks a block on its first touch only."""
    with h5py.File(full[1].path) as f:
        for layer in LAYERS:
            ids, crcs = f[f"{layer}/ids"][()], f[f"{layer}/{store.CRC_NAME}"]
            assert crcs.attrs["block"] == store.PLAIN_BLOCK
            b = store.PLAIN_BLOCK
            want = [zlib.crc32(ids[k:k + b].astype("<u4").tobytes()) for k in range(0, len(ids), b)]
            assert crcs[()].tolist() == want and len(want) == -(-len(ids) // b) > 1



def test_the_map_checks_each_block_once_and_reads_checked_blocks_only(tmp_path):
    ids = np.arange(3000, dtype="<u4")
    p = tmp_path / "ids.bin"
    p.write_bytes(ids.tobytes())
    crcs = store.block_crcs(ids, 1024)
    a, b = np.array([0, 2500]), np.array([10, 2600])
    m = _core.MappedRows(str(p), 0, len(ids), crcs, 1024)
    with pytest.raises(RuntimeError, match="not checked"):
        m.gather(a, b)
    assert m.missing(a, b).tolist() == [] and m.gather(a, b).tolist() == list(range(10)) + list(range(2500, 2600))
    with open(p, "r+b") as f:       # changed in place after the check: not checked again
        f.seek(4)
        f.write(b"\xff\xff\xff\xff")
    assert m.missing(a, b).tolist() == []
    m.close()
    m = _core.MappedRows(str(p), 0, len(ids), crcs, 1024)
    assert m.missing(a, b).tolist() == [0]
    with pytest.raises(RuntimeError, match="not checked"):
        m.mark(a, b, np.zeros(4000, dtype=bool))
    with pytest.raises(ValueError, match="one CRC-32 per block"):
        _core.MappedRows(str(p), 0, len(ids), crcs[:2], 1024)
    m.close()


def test_info_verifies_the_plain_ids_and_a_flipped_byte_fails(full, tmp_path):
    p = tmp_path / "flip.h5"
    shutil.copy(full[1].path, p)
    r = CliRunner().invoke(main, ["info", str(p)])
    assert r.exit_code == 0, r.output
    assert "storage     plain" in r.output and "checksums   ok" in r.output
    assert r.output.count("(none; rows mapped by armdb)") == 2
    with h5py.File(p) as f:
        d = f["layer45/ids"]
        at = d.id.get_offset() + d.shape[0] * 2         # a byte in the middle of the ids
    raw = bytearray(p.read_bytes())
    raw[at] ^= 0x01
    p.write_bytes(bytes(raw))
    r = CliRunner().invoke(main, ["info", str(p)])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert r.output.strip().splitlines()[-1] == f"error: {p}: checksum check failed: layer45/ids content hash mismatch"


def test_cli_builds_plain_and_refuses_another_storage(tmp_path):
    out = tmp_path / "p.h5"
    r = CliRunner().invoke(main, ["build", "--step", "90", "--voxel", "150", "--storage", "plain", "--out", str(out),
                                  "--quiet"])
    assert r.exit_code == 0, r.output
    with h5py.File(out) as f:
        assert f.attrs["storage"] == "plain" and f["layer45/ids"].chunks is None
    r = CliRunner().invoke(main, ["build", "--step", "90", "--voxel", "150", "--storage", "zip", "--out",
                                  str(tmp_path / "z.h5")])
    assert r.exit_code == 2 and not (tmp_path / "z.h5").exists()
    assert r.output.strip().splitlines() == ["error: --storage must be one of auto, deflate, plain, got 'zip'"]
    assert "memory map" in CliRunner().invoke(main, ["build", "--help"]).output


def test_every_writer_path_writes_plain_storage(robot, tmp_path):
    """In-memory parts, shards (as --resume, --workers and --scheduler builds assemble
    them) and a voxel-centric scheme's write_database: the deflate file's content."""
    ref = content_hash(build_database(robot, 60, 60, tmp_path / "ref.h5", progress=False))
    ref_scheme = content_hash(build_database(robot, 60, 60, tmp_path / "ref2.h5", progress=False, scheme="1-23-45"))
    sharded = build(robot, 60, 60, tmp_path / "shards.h5", progress=False, resume=True, storage="plain")
    assert sharded.sharded
    paths = [(build_database(robot, 60, 60, tmp_path / "mem.h5", progress=False, storage="plain"), ref),
             (sharded.path, ref),
             (build_database(robot, 60, 60, tmp_path / "scheme.h5", progress=False, scheme="1-23-45",
                             storage="plain"), ref_scheme)]
    for p, want in paths:
        with h5py.File(p) as f:
            assert f.attrs["storage"] == "plain" and all(f[f"{layer}/ids"].chunks is None for layer in LAYERS)
        assert content_hash(p) == want
    with pytest.raises(DatabaseError, match="--storage must be one of"):
        build_database(robot, 60, 60, tmp_path / "bad.h5", progress=False, storage="lz4")


def test_the_map_is_checked_closed_and_keeps_no_descriptor(full, tmp_path):
    plain = full[1]
    d = plain.f["layer45/ids"]
    off, n = d.id.get_offset(), d.shape[0]
    size = plain.path.stat().st_size
    crcs = plain.f[f"layer45/{store.CRC_NAME}"][()]

    def mapped(offset, k, path=plain.path):
        return _core.MappedRows(str(path), offset, k, store.block_crcs(np.zeros(k, "<u4")), store.PLAIN_BLOCK)
    with pytest.raises(ValueError, match="past the end of the file"):
        mapped((size - 4 * (n - 1)) // 4 * 4, n)
    with pytest.raises(ValueError, match="bad offset"):
        mapped(off + 2, n - 1)
    with pytest.raises(RuntimeError, match="cannot open"):
        mapped(0, 1, tmp_path / "none.h5")
    m = _core.MappedRows(str(plain.path), off, n, crcs, store.PLAIN_BLOCK)
    ip = plain.indptr["layer45"]
    assert m.missing(ip[:-1], ip[1:]).size == 0 and np.array_equal(m.gather(ip[:-1], ip[1:]), d[()])
    with pytest.raises(ValueError, match="row out of range"):
        m.gather(np.array([0]), np.array([n + 1]))
    m.close()
    with pytest.raises(RuntimeError, match="after close"):
        m.gather(np.array([0]), np.array([1]))
    fds = len(os.listdir("/proc/self/fd"))
    for _ in range(5):
        db = _fresh(plain)
        rows = [db._chunks[layer] for layer in LAYERS]
        db.extract([])
        db.close()
        assert all(r.closed for r in rows)
    assert len(os.listdir("/proc/self/fd")) == fds


def test_a_plain_file_reads_the_same_through_libhdf5(full):
    plain = full[1]
    with open_db(plain.path, plain.robot, direct=False) as slow:
        assert not any(slow.mapped.values()) and not any(slow.decodes.values())
        for layer in LAYERS:
            v = np.flatnonzero(np.diff(plain.indptr[layer]))[::20]
            assert np.array_equal(slow.rows(layer, v), plain.rows(layer, v))


def test_auto_storage_is_plain_up_to_the_limit(robot, tmp_path, monkeypatch):
    """The default: plain while the ids take at most PLAIN_MAX_BYTES (4 bytes an id), else
    deflate; both writer paths (in-memory parts and the voxel-centric scheme) resolve it
    from their own ids, and record what they wrote."""
    limit = store.PLAIN_MAX_BYTES // 4
    assert resolve_storage("auto", limit) == "plain" and resolve_storage("auto", limit + 1) == "deflate"
    assert resolve_storage("deflate", 0) == "deflate" and resolve_storage("plain", 10 * limit) == "plain"
    kinds = {}
    for cap, name in ((store.PLAIN_MAX_BYTES, "big"), (4, "small")):
        monkeypatch.setattr(store, "PLAIN_MAX_BYTES", cap)
        for scheme in ("raster", "1-23-45"):
            p = build_database(robot, 60, 60, tmp_path / f"{name}-{scheme}.h5", progress=False, scheme=scheme)
            with h5py.File(p) as f:
                kinds[name, scheme] = (f.attrs["storage"], f["layer45/ids"].chunks is None)
    assert kinds == {("big", "raster"): ("plain", True), ("big", "1-23-45"): ("plain", True),
                     ("small", "raster"): ("deflate", False), ("small", "1-23-45"): ("deflate", False)}


def test_the_cache_rebuilds_a_file_stored_otherwise_than_asked(robot, capsys):
    """ensure_db: a cached deflate file where storage auto stores plain is built again
    (once); a file stored as asked is used as it is."""
    from armdb.db import ensure_db
    p = ensure_db(robot, 60, 60, progress=False, storage="deflate")
    with h5py.File(p) as f:
        assert f.attrs["storage"] == "deflate"
    assert ensure_db(robot, 60, 60, progress=True) == p
    assert "cached with deflate ids, where storage auto stores them plain; building it again" in capsys.readouterr().err
    with h5py.File(p) as f:
        assert f.attrs["storage"] == "plain"
    stamp = p.stat().st_mtime_ns
    ensure_db(robot, 60, 60, progress=True)
    assert p.stat().st_mtime_ns == stamp and "building" not in capsys.readouterr().err


# -- the indptrs of plain files: one chunk, read raw, checked by their CRC-32 --------------

def _old_layout(monkeypatch):
    """Make the writers lay out plain files as armdb did before the indptrs were one chunk
    (c45143e): indptrs and ids_crc32 chunked, shuffle + gzip, fletcher32."""
    def put_indptr(group, indptr, plain=False):
        return store._put(group, "indptr", np.asarray(indptr, dtype=np.int64))

    def put_crcs(group, crcs):
        store._put(group, store.CRC_NAME, np.asarray(crcs, dtype=np.uint32)).attrs["block"] = store.PLAIN_BLOCK
    monkeypatch.setattr(store, "_put_indptr", put_indptr)
    monkeypatch.setattr(store, "_put_crcs", put_crcs)


@pytest.fixture(scope="module")
def old(robot, tmp_path_factory):
    """{layout: plain database of the old layout, open}, the same builds as ``full`` and
    ``sliced``."""
    d = tmp_path_factory.mktemp("plain-old")
    mp = pytest.MonkeyPatch()
    _old_layout(mp)
    try:
        dbs = {lay: open_db(build_database(robot, STEP, VOXEL, d / f"{lay}.h5", progress=False, storage="plain",
                                           layout=lay), robot) for lay in ("full", "q1-slice")}
    finally:
        mp.undo()
    yield dbs
    for db in dbs.values():
        db.close()


def _flip(path, at, x=0x01):
    raw = bytearray(path.read_bytes())
    raw[at] ^= x
    path.write_bytes(bytes(raw))


def test_plain_indptrs_are_one_aligned_chunk_with_their_crc32(full, old):
    """Each plain indptr is one chunk, 4 KiB-aligned, whose only filter is fletcher32, with
    zlib's CRC-32 of its little-endian bytes; the block CRC-32s are contiguous. Deflate
    files and old plain files keep their gzip chunks. The content is the same in all."""
    deflate, plain = full
    for layer in LAYERS:
        d = plain.f[f"{layer}/indptr"]
        plist = d.id.get_create_plist()
        assert d.chunks == d.shape and d.dtype == np.dtype("<i8")
        assert [plist.get_filter(i)[0] for i in range(plist.get_nfilters())] == [h5py.h5z.FILTER_FLETCHER32]
        assert d.id.get_chunk_info(0).byte_offset % 4096 == 0
        assert int(d.attrs[store.CRC_ATTR]) == zlib.crc32(d[()].astype("<i8").tobytes())
        assert plain.f[f"{layer}/{store.CRC_NAME}"].chunks is None
        ip = plain.indptr[layer]         # mapped: a read-only array over the core's map
        assert np.array_equal(ip, d[()]) and not ip.flags.writeable and type(ip.base).__name__ == "PyCapsule"
        for db in (deflate, old["full"]):
            d = db.f[f"{layer}/indptr"]
            assert d.chunks == (store.CHUNK,) and d.compression == "gzip" and store.CRC_ATTR not in d.attrs
            assert np.array_equal(db.indptr[layer], plain.indptr[layer])
        assert old["full"].f[f"{layer}/{store.CRC_NAME}"].compression == "gzip"
    assert content_hash(old["full"].path) == content_hash(plain.path) == content_hash(deflate.path)


def _monotone_flip(path, layer):
    """(byte offset, index) of an indptr entry whose lowest bit, flipped, leaves the indptr
    a valid one (so only its checksum tells)."""
    with h5py.File(path) as f:
        d = f[f"{layer}/indptr"]
        ip, base = d[()], d.id.get_chunk_info(0).byte_offset
    k = next(k for k in range(len(ip) // 2, len(ip) - 1) if ip[k - 1] < ip[k] < ip[k + 1])
    flipped = ip.copy()
    flipped[k] ^= 1
    assert flipped[0] == 0 and flipped[-1] == ip[-1] and np.all(np.diff(flipped) >= 0)
    return base + 8 * k, k


@pytest.mark.parametrize("layer", LAYERS)
def test_a_flipped_byte_in_a_plain_indptr_is_damage(full, tmp_path, layer):
    """A flipped bit that leaves a valid-looking indptr: its CRC-32 fails at opening, in
    one line; libhdf5's reads (direct=False, any armdb.db/3 reader) fail its fletcher32;
    armdb info and armdb query refuse it with exit code 2."""
    p = tmp_path / "flip.h5"
    shutil.copy(full[1].path, p)
    at, _ = _monotone_flip(p, layer)
    _flip(p, at)
    with pytest.raises(DatabaseError, match=rf"^{p}: damaged \({layer}/indptr fails its CRC-32\)$"):
        open_db(p, full[1].robot)
    with pytest.raises(DatabaseError, match=rf"^{p}: damaged \(.*\)$") as e:
        open_db(p, full[1].robot, direct=False)
    assert "\n" not in str(e.value)
    with h5py.File(p) as f, pytest.raises(OSError):
        f[f"{layer}/indptr"][()]
    r = CliRunner().invoke(main, ["info", str(p)])
    assert r.exit_code == 2 and r.output.strip().splitlines() == [
        f"error: {p}: damaged ({layer}/indptr fails its CRC-32)"]
    scene = str(ROOT / "examples" / "scenes" / "paper_table2.yaml")
    r = CliRunner().invoke(main, ["query", scene, "--no-trajectory", "--db", str(p)])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert r.output.strip().splitlines()[-1] == f"error: {p}: damaged ({layer}/indptr fails its CRC-32)"


def test_an_indptr_rewritten_without_its_crc32_is_refused_and_info_says_so(full, tmp_path):
    """Values changed through libhdf5 (its fletcher32 and the sha256 made to match, the
    indptr still valid): only the CRC-32 tells, at opening and in armdb info's check."""
    p = tmp_path / "edit.h5"
    shutil.copy(full[1].path, p)
    _, k = _monotone_flip(p, "layer23")
    with h5py.File(p, "r+") as f:
        d = f["layer23/indptr"]
        ip = d[()]
        ip[k] ^= 1
        d[k] = ip[k]
        d.attrs["sha256"] = store._sha(ip)
    seal_heaps(p)
    with pytest.raises(DatabaseError, match=r"damaged \(layer23/indptr fails its CRC-32\)"):
        open_db(p, full[1].robot)
    with h5py.File(p) as f:
        assert store.verify_checksums(f)["layer23/indptr"] == "CRC-32 mismatch"
        assert store.verify_checksums(f)["layer45/indptr"] == "ok"


def test_a_damaged_fletcher32_of_an_indptr_is_for_libhdf5_readers(full, tmp_path):
    """The reader checks the raw chunk by its CRC-32, not the fletcher32 after it: values
    intact, it opens and reads the same; libhdf5's reads and armdb info refuse the file."""
    p = tmp_path / "fl.h5"
    shutil.copy(full[1].path, p)
    with h5py.File(p) as f:
        c = f["layer45/indptr"].id.get_chunk_info(0)
    _flip(p, c.byte_offset + c.size - 1)
    scene = _scenes(3, 0)[0]
    with open_db(p, full[1].robot) as db, _fresh(full[1]) as ref:
        assert np.array_equal(db.indptr["layer45"], ref.indptr["layer45"])
        assert np.array_equal(db.extract(scene).blocked, ref.extract(scene).blocked)
    with pytest.raises(DatabaseError, match="damaged"):
        open_db(p, full[1].robot, direct=False)
    r = CliRunner().invoke(main, ["info", str(p)])
    assert r.exit_code == 2 and "layer45/indptr damaged" in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("which", ["full", "sliced"])
def test_old_layout_files_extract_the_same(request, old, which):
    """Plain files of the old layout (gzip indptrs and block CRC-32s) open and extract,
    cold and live, bit for bit as the new ones and the deflate files; a flipped bit in one
    of their indptrs fails its chunk's fletcher32."""
    deflate, plain = request.getfixturevalue(which)
    was = old["full" if which == "full" else "q1-slice"]
    assert was.mapped["layer45"] and store.CRC_ATTR not in was.f["layer45/indptr"].attrs
    scenes = _scenes(11, 3)
    for obs, moved in zip(scenes, scenes[1:] + scenes[:1]):
        got = []
        for db in (deflate, plain, was):
            with _fresh(db) as d:
                got.append((d.extract(obs).blocked, d.extract(moved).blocked))
        assert got[0][0].any()
        assert all(np.array_equal(a, b) for g in got[1:] for a, b in zip(got[0], g))


def test_a_flipped_byte_in_an_old_layout_indptr_is_damage(old, tmp_path):
    p = tmp_path / "oldflip.h5"
    shutil.copy(old["full"].path, p)
    with h5py.File(p) as f:
        c = f["layer45/indptr"].id.get_chunk_info(3)
    _flip(p, c.byte_offset + c.size // 2, 0x40)
    with pytest.raises(DatabaseError, match=rf"^{p}: damaged \(.*\)$") as e:
        open_db(p, old["full"].robot)
    assert "\n" not in str(e.value)


def test_the_cache_rebuilds_an_old_layout_plain_file_once(robot, monkeypatch, capsys):
    """ensure_db builds a cached plain file of the old layout (compressed indptrs) again,
    once; a plain file whose indptrs are too large for one chunk (compressed as well) is
    used as it is."""
    from armdb.db import ensure_db
    from armdb.db.build import default_db_path
    with monkeypatch.context() as mp:
        _old_layout(mp)
        p = build_database(robot, 60, 90, default_db_path(robot, 60, 90), progress=False)
    with h5py.File(p) as f:
        assert f.attrs["storage"] == "plain" and store.CRC_ATTR not in f["layer45/indptr"].attrs
    assert ensure_db(robot, 60, 90, progress=True) == p
    assert "cached with compressed indptrs" in capsys.readouterr().err
    with h5py.File(p) as f:
        assert all(store.CRC_ATTR in f[f"{layer}/indptr"].attrs for layer in LAYERS)
    stamp = p.stat().st_mtime_ns
    ensure_db(robot, 60, 90, progress=True)
    assert p.stat().st_mtime_ns == stamp and "building" not in capsys.readouterr().err
    monkeypatch.setattr(store, "WHOLE_MAX_BYTES", 8)
    p = build_database(robot, 60, 90, default_db_path(robot, 60, 90), progress=False, force=True)
    with h5py.File(p) as f:
        assert store.CRC_ATTR not in f["layer45/indptr"].attrs
    stamp = p.stat().st_mtime_ns
    ensure_db(robot, 60, 90, progress=True)
    assert p.stat().st_mtime_ns == stamp and "building" not in capsys.readouterr().err


def test_an_indptr_too_large_for_one_chunk_is_written_in_gzip_chunks(robot, tmp_path, monkeypatch):
    ref = build_database(robot, 60, 90, tmp_path / "one.h5", progress=False, storage="plain")
    monkeypatch.setattr(store, "WHOLE_MAX_BYTES", 8)
    p = build_database(robot, 60, 90, tmp_path / "gz.h5", progress=False, storage="plain")
    with h5py.File(p) as f:
        d = f["layer45/indptr"]
        assert d.compression == "gzip" and d.chunks == (store.CHUNK,) and store.CRC_ATTR not in d.attrs
    assert content_hash(p) == content_hash(ref)
    with open_db(p, robot) as db, open_db(ref, robot) as want:
        assert all(np.array_equal(db.indptr[layer], want.indptr[layer]) for layer in LAYERS)


def test_a_chunk_address_reported_otherwise_is_read_through_libhdf5(full, tmp_path, monkeypatch):
    """libhdf5 before 1.14.4 reports chunk addresses without the user block: a map at the
    wrong address fails the CRC-32, and libhdf5's read of the chunk decides (the values,
    or damage)."""
    from armdb.db import database
    monkeypatch.setattr(database, "_CHUNK_AFTER_USERBLOCK", not database._CHUNK_AFTER_USERBLOCK)
    with _fresh(full[1]) as db:
        for layer in LAYERS:
            assert np.array_equal(db.indptr[layer], full[1].indptr[layer])
            assert type(db.indptr[layer].base).__name__ != "PyCapsule"
    p = tmp_path / "flip.h5"
    shutil.copy(full[1].path, p)
    _flip(p, _monotone_flip(p, "layer45")[0])
    with pytest.raises(DatabaseError, match=rf"^{p}: damaged \(layer45/indptr fails its CRC-32\)$"):
        open_db(p, full[1].robot)


@pytest.mark.skipif(not Path("/sys/kernel/mm/transparent_hugepage").exists(), reason="no transparent huge pages")
def test_the_mapped_ids_ask_for_huge_pages(full):
    """The ids' memory map carries the huge-page advice (VmFlags hg in /proc/self/smaps):
    where the file is not in the page cache (new, or its pages reclaimed), its faults read
    2 MiB folios and later faults map each at once; the indptrs' maps (read whole at
    opening) do not need it."""
    import re
    path = os.path.realpath(full[1].path)
    maps = [blk for blk in re.split(r"\n(?=[0-9a-f]+-[0-9a-f]+ )", Path("/proc/self/smaps").read_text())
            if blk.split("\n")[0].endswith(" " + path)]
    size = {blk: int(re.search(r"^Size:\s+(\d+) kB", blk, re.M).group(1)) for blk in maps}
    flags = {blk: re.search(r"^VmFlags:(.*)$", blk, re.M).group(1).split() for blk in maps}
    ids = max(maps, key=size.get)
    assert "hg" in flags[ids]
    assert sum(size.values()) * 1024 >= os.path.getsize(path) * 0.5      # the ids' maps are the file's bulk
