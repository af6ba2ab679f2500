"""HDF5 database file, format ``armdb.db/3`` (``armdb.db/2`` and ``/1`` are still read).

/                       attrs: format, armdb_version, created, robot_name, urdf_sha256,
                        step_deg, voxel_m, scheme, build_seconds, storage ("deflate" or
                        "plain"; a file without one is "deflate"), layout ("full" or
                        "q1-slice"; a file without one is "full"), and for "q1-slice":
                        q1_slice (the q1 index stored), q1_slice_deg, scqd_layout;
                        model (JSON: URDF path, choices, ACM) and model_sha256 (its hash,
                        fixed-length so the checksummed header holds it)
/robot/urdf             the URDF text it was built from
/grid/q1 … /grid/qn     joint values, degrees
/grid/voxels            attrs origin (m), edge (m), shape, order ("morton": see armdb.grid.VoxelGrid)
/scqd                   self-collision and floor configurations, packed bits (np.packbits, C order),
                        over the whole grid, or over the stored slice (q2..qn) when
                        scqd_layout is "slice" (the SCQD does not depend on q1: db/symmetry.py)
/layer23/{indptr,ids}   CSR: voxel id -> sorted (q1,q2,q3) ids whose bodies 1-3 meet it
/layer45/{indptr,ids}   CSR: voxel id -> sorted full-grid ids whose bodies 4..n meet it
                        (a row per voxel id, in id order: Morton order keeps a compact
                        obstacle's rows in few chunks; ids that are no voxel have empty rows)
                        "q1-slice": only the configurations of the stored q1 slice, their ids
                        over (q2, q3), resp. (q2..qn); a query turns the obstacles into that
                        slice once per q1 value (db/database.py)

Formats: /1 x-major voxel ids; /2 the ids' order in grid/voxels; /3 the layout attributes.
Every dataset is chunked, compressed (shuffle + gzip) and carries HDF5's fletcher32 chunk
checksums, so a damaged chunk fails on read (``Database`` decodes the ids' chunks itself and
checks the same checksum); each also has a ``sha256`` attribute of its
whole content, which ``verify`` (``armdb info``) recomputes. Files are written under a
temporary name and renamed when complete.

Storage "plain" (``STORAGES``) writes the two ``ids`` datasets contiguous and unfiltered
(little-endian uint32; every object starts at a multiple of ``ALIGN`` bytes, the ids among
them), with zlib's CRC-32 of every block of PLAIN_BLOCK ids beside each (``ids_crc32``,
attribute ``block``, contiguous too): ``Database`` maps them, checks a block the first time
a row touches it and reads rows in place, with neither a chunk read nor a decode, for about
7 times the size (the step-20 arm5 file: 232 MB instead of 32 MB). Damage to
them fails a block's CRC-32 on reading (where the map cannot be made, every block is checked
at opening), and ``verify`` (their ``sha256``). Each ``indptr`` (read whole at opening) is
one chunk whose only filter is fletcher32, with zlib's CRC-32 of its bytes (attribute
``crc32``, ``_put_indptr``): ``Database`` maps the chunk's values and checks that CRC-32
(libdeflate), instead of inflating 256 gzip chunks (files written before: still read).
Any armdb.db/3 reader reads such a file through libhdf5 (a contiguous dataset; a chunk
whose fletcher32 libhdf5 checks), so the format stays /3. The default, "auto" (``resolve_storage``),
writes plain ids up to PLAIN_MAX_BYTES of them and deflate beyond: the step-20 files are
mapped, the finer grids' files, tens of times larger uncompressed, stay compressed.

Files use the HDF5 1.10 format (checksummed metadata) and start with a 4 KiB user block
listing their string heaps, which readers check before libhdf5 parses them (see
``check_heaps``); neither changes what h5py reads. ``write_database_parts`` assembles a
file from the tasks' parts in blocks of voxel rows (the merged CSR is never in memory);
``content_hash`` hashes a file's content without its timing attributes.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import zlib
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from .. import _core
from .._version import __version__
from ..errors import DatabaseError, first_line
from ..grid import JointGrid, VoxelGrid
from ..model.robot import describe
from .tasks import Layout

FORMAT = "armdb.db/3"          # /3: the layout attributes
READABLE_FORMATS = ("armdb.db/1", "armdb.db/2", FORMAT)   # /1: x-major voxel ids; /2: full layout
# HDF5 1.10 file format: superblock v3, object headers v2 and chunk indexes carry checksums,
# so damaged metadata (attributes included) fails to read instead of misleading the reader
# or crashing libhdf5. Readable by any HDF5 >= 1.10 (h5py >= 2.10).
LIBVER = ("v110", "v110")
CHUNK = 1 << 12   # 4 Ki elements: a scene decompresses little it does not need (BENCHMARKS.md)
STORAGES = ("auto", "deflate", "plain")   # of the ids datasets: chunked + shuffle + gzip, or contiguous and unfiltered
PLAIN_MAX_BYTES = 256 << 20   # storage "auto": plain while the ids take at most this much, else deflate
PLAIN_BLOCK = 256             # plain ids: a CRC-32 per block of this many ids (1 KiB), checked on first read
CRC_NAME = "ids_crc32"        # the dataset of those CRC-32s, beside each plain ids dataset
CRC_ATTR = "crc32"            # plain storage: zlib's CRC-32 of an indptr's little-endian bytes
WHOLE_MAX_BYTES = 1 << 30     # plain storage: an indptr up to this size is one chunk (HDF5: < 4 GiB)
ALIGN = 4096      # plain storage: every object starts at a multiple of it (the map's pages)
IDS = "<u4"       # the ids' type, little-endian in either storage


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def check_storage(storage: str) -> None:
    if storage not in STORAGES:
        raise DatabaseError(f"--storage must be one of {', '.join(STORAGES)}, got {storage!r}")


def resolve_storage(storage: str, n_ids: int) -> str:
    """The storage written for a file of n_ids ids in all: "auto" is plain up to
    PLAIN_MAX_BYTES of them (the step-20 arm5 file: 204 MiB), deflate beyond."""
    check_storage(storage)
    if storage != "auto":
        return storage
    return "plain" if n_ids * np.dtype(IDS).itemsize <= PLAIN_MAX_BYTES else "deflate"


def _layout(n: int, compress: bool = True, plain: bool = False) -> dict:
    """create_dataset keywords for n elements: chunked with fletcher32, shuffle + gzip unless
    not compress; plain (or empty): contiguous and unfiltered."""
    if plain or not n:
        return {}
    kw = dict(chunks=(min(CHUNK, n),), fletcher32=True)
    if compress:
        kw.update(compression="gzip", compression_opts=1, shuffle=True)
    return kw


def _put(group, name: str, data: np.ndarray, compress: bool = True, plain: bool = False):
    data = np.ascontiguousarray(data)
    d = group.create_dataset(name, data=data, **_layout(data.size, compress, plain))
    d.attrs["sha256"] = _sha(data)
    return d


def block_crcs(ids: np.ndarray, block: int = PLAIN_BLOCK) -> np.ndarray:
    """zlib's CRC-32 of each block of ``block`` ids (little-endian bytes; the last block may
    be shorter)."""
    b = np.ascontiguousarray(ids, dtype=IDS).view(np.uint8)
    step = block * np.dtype(IDS).itemsize
    return np.array([zlib.crc32(b[k:k + step]) for k in range(0, len(b), step)], dtype=np.uint32)


def _put_crcs(group, crcs) -> None:
    d = _put(group, CRC_NAME, np.asarray(crcs, dtype=np.uint32), plain=True)
    d.attrs["block"] = PLAIN_BLOCK


def _put_indptr(group, indptr: np.ndarray, plain: bool = False):
    """layer/indptr: chunked like every dataset; storage plain: one chunk whose only filter
    is fletcher32 (libhdf5 checks it), with its CRC-32 (CRC_ATTR), which ``Database``
    checks on the chunk's bytes read raw."""
    ip = np.ascontiguousarray(indptr, dtype="<i8")
    if not plain or ip.nbytes > WHOLE_MAX_BYTES:
        return _put(group, "indptr", ip)
    d = group.create_dataset("indptr", data=ip, chunks=ip.shape, fletcher32=True)
    d.attrs["sha256"] = _sha(ip)
    d.attrs[CRC_ATTR] = np.uint32(zlib.crc32(ip))
    return d


def _create(tmp: Path, storage: str) -> h5py.File:
    """A new file to write a database of this storage into (plain: every object page-aligned)."""
    check_storage(storage)
    kw = dict(alignment_threshold=1, alignment_interval=ALIGN) if storage == "plain" else {}
    return h5py.File(tmp, "w", libver=LIBVER, userblock_size=USERBLOCK, **kw)


# -- global heap guard ------------------------------------------------------------------------
# HDF5 keeps variable-length strings (all our string attributes, /robot/urdf) in "global heap"
# collections, the one metadata structure without a checksum. libhdf5 (2.0.0 at least) loops
# forever on some damaged collections (a free-space object whose size shrank to land on
# zeros). So every file we write carries, in a 4 KiB HDF5 user block (ignored by HDF5), the
# byte ranges of its collections; readers check those collections' structure before libhdf5
# touches them. A legitimate later edit (h5py "r+") may move strings elsewhere; that is fine:
# only the recorded ranges are checked, and only for structure, not content.

USERBLOCK = 4096
_HEAP_MAGIC = b"armdb-heaps/1 "


def _gcol_ok(buf, o: int, end_of_file: int) -> int | None:
    """Size of a well-formed global heap collection at offset o of buf, else None."""
    if buf[o:o + 4] != b"GCOL" or buf[o + 4] != 1 or buf[o + 5:o + 8] != b"\0\0\0":
        return None
    size = int.from_bytes(buf[o + 8:o + 16], "little")
    if size < 4096 or o + size > end_of_file:
        return None
    p, end = o + 16, o + size
    while p < end:
        if p + 16 > end:          # a tail too small for an object header: free space
            break
        idx = int.from_bytes(buf[p:p + 2], "little")
        osize = int.from_bytes(buf[p + 8:p + 16], "little")
        need = osize if idx == 0 else 16 + ((osize + 7) & ~7)
        if need <= 0 or p + need > end:
            return None
        p += need
    return size


def seal_heaps(path: Path) -> None:
    """Record the global heap collections of a closed file (made with userblock_size=USERBLOCK)."""
    import mmap
    with open(path, "r+b") as fh:
        n = os.fstat(fh.fileno()).st_size
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
            found, o = [], m.find(b"GCOL", USERBLOCK)
            while o >= 0:
                size = _gcol_ok(m, o, n)
                if size is not None:
                    found.append((o, size))
                o = m.find(b"GCOL", o + 4)
        text = _HEAP_MAGIC + " ".join(f"{o}:{s}" for o, s in found).encode() + b"\n"
        if len(text) > USERBLOCK:
            return              # unusual file: leave it unsealed (readers then skip the check)
        fh.seek(0)
        fh.write(text.ljust(USERBLOCK, b"\0"))


def bad_block(layer: str, block: int) -> str:
    """What a reader says of an ids block whose CRC-32 fails."""
    return f"damaged ({layer}/ids: block {block} fails its CRC-32)"


def bad_id(layer: str) -> str:
    """What a reader says of an id beyond the joint grid."""
    return f"damaged ({layer}/ids: an id beyond the joint grid)"


def bad_mark(layer: int, block: int) -> str:
    """What a reader says of the core's marking failure (layer 0: layer45, 1: layer23; the
    block that fails its CRC-32, or -1: an id beyond the joint grid)."""
    name = ("layer45", "layer23")[layer]
    return bad_block(name, block) if block >= 0 else bad_id(name)


def check_heaps(path: Path) -> str | None:
    """None if the file's recorded global heap collections are well formed (or it records
    none: written by an older armdb or another program); otherwise what is wrong."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(USERBLOCK)
            if not head.startswith(_HEAP_MAGIC):
                return None
            n = os.fstat(fh.fileno()).st_size
            line = head[len(_HEAP_MAGIC):].split(b"\n", 1)
            if len(line) != 2 or line[1].strip(b"\0"):
                return "damaged (user block)"
            for item in line[0].split():
                o, _, s = item.partition(b":")
                if not (o.isdigit() and s.isdigit()):
                    return "damaged (user block)"
                o, s = int(o), int(s)
                if o < USERBLOCK or o + s > n:
                    return f"damaged (string heap at byte {o} is past the end of the file)"
                fh.seek(o)
                buf = fh.read(s)
                if _gcol_ok(buf, 0, len(buf)) != s:
                    return f"damaged (string heap at byte {o} is inconsistent)"
    except OSError as e:
        return f"unreadable ({e.strerror or e})"
    return None


@contextmanager
def atomic_path(path: Path):
    """Yield a temporary path beside ``path``; rename it to ``path`` only on success."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _write_header(f: h5py.File, robot, grid: JointGrid, voxels: VoxelGrid, scheme: str,
                  build_seconds: float, layout: Layout, storage: str) -> None:
    f.attrs.update(format=FORMAT, armdb_version=__version__,
                   created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                   robot_name=robot.name, urdf_sha256=robot.sha256, step_deg=grid.step_deg,
                   voxel_m=voxels.edge, scheme=scheme, build_seconds=float(build_seconds),
                   storage=storage, **layout.attrs(grid))
    model = json.dumps(describe(robot))
    # strings live in the unchecksummed global heap; a fixed-length hash lives in the
    # (checksummed) object header, so a damaged description is told from a real one
    f.attrs.update(model=model, model_sha256=np.bytes_(model_hash(model)))
    f.create_group("robot").create_dataset("urdf", data=robot.urdf_text)
    g = f.create_group("grid")
    for i, v in enumerate(grid.values_deg):
        _put(g, f"q{i + 1}", np.asarray(v, dtype=np.float64), compress=False)
    vd = g.create_dataset("voxels", data=np.zeros(0, dtype=np.uint8))
    vd.attrs.update(origin=voxels.origin, edge=voxels.edge, shape=np.array(voxels.shape), order=voxels.order)


def write_database(path: Path, robot, grid: JointGrid, voxels: VoxelGrid, layer23, layer45,
                   scqd: np.ndarray, scheme: str, build_seconds: float, storage: str = "auto") -> None:
    """Write a complete database atomically. layer23/layer45: (indptr, ids); scqd: bool over
    the grid; storage: of the ids (STORAGES, ``resolve_storage``)."""
    storage = resolve_storage(storage, len(layer23[1]) + len(layer45[1]))
    with atomic_path(path) as tmp:
        with _create(tmp, storage) as f:
            _write_header(f, robot, grid, voxels, scheme, build_seconds, Layout(), storage)
            _put(f, "scqd", np.packbits(np.asarray(scqd, dtype=bool).ravel()))
            f["scqd"].attrs["count"] = int(np.count_nonzero(scqd))
            for name, (indptr, ids) in (("layer23", layer23), ("layer45", layer45)):
                grp = f.create_group(name)
                _put_indptr(grp, indptr, plain=storage == "plain")
                _put(grp, "ids", np.asarray(ids, dtype=IDS), plain=storage == "plain")
                if storage == "plain":
                    _put_crcs(grp, block_crcs(ids))
        seal_heaps(tmp)


# -- streamed assembly ------------------------------------------------------------------------
# A database is the row-by-row concatenation, in task order, of the tasks' parts (local CSRs over
# all voxels). ``write_database_parts`` writes it without ever holding the merged CSR: the
# merged indptr is the sum of the parts' indptrs; the ids are merged and written in blocks
# of voxel rows. The result is the same file content as ``write_database`` of the merged arrays.

LAYERS = ("layer23", "layer45")
BLOCK_ENTRIES = 1 << 24     # ids merged per block (64 MB of uint32)
BLOCK_ROWS = 1 << 18        # voxel rows per block (bounds the per-part indptr slices)


class MemoryPart:
    """A task result (the dict of ``raster_task``) held in memory in compact form: the ids,
    plus only the non-empty rows of each layer (row index and length, uint32). A q1 slice
    meets a small fraction of the voxels, so this is far smaller than the dense indptrs
    (8 bytes per voxel per layer per task) at fine voxel grids."""

    def __init__(self, d: dict):
        self.ids_ = {}
        self.rows = {}      # layer -> (non-empty row indices uint32, start offset of each int64)
        self.self_ = np.asarray(d["self"], dtype=np.uint8)
        if "n_rows" in d:   # raster_task(compact=True) gives this form
            self.n_rows = int(d["n_rows"])
            for layer in LAYERS:
                self.rows[layer] = (np.asarray(d[f"{layer}_rows"], dtype=np.uint32),
                                    np.asarray(d[f"{layer}_starts"], dtype=np.int64))
                self.ids_[layer] = np.asarray(d[f"{layer}_ids"], dtype=np.uint32)
            return
        self.n_rows = len(d["layer23_indptr"]) - 1
        for layer in LAYERS:
            ip = np.asarray(d[f"{layer}_indptr"], dtype=np.int64)
            if len(ip) - 1 != self.n_rows:
                raise DatabaseError(f"task result: {layer}/indptr has {len(ip) - 1} rows, expected {self.n_rows}")
            nz = np.flatnonzero(ip[1:] != ip[:-1])
            self.rows[layer] = (nz.astype(np.uint32), ip[nz])
            self.ids_[layer] = np.asarray(d[f"{layer}_ids"], dtype=np.uint32)

    @property
    def nbytes(self) -> int:
        return int(self.self_.nbytes + sum(a.nbytes for a in self.ids_.values())
                   + sum(r.nbytes + o.nbytes for r, o in self.rows.values()))

    def indptr(self, layer: str, lo: int = 0, hi: int | None = None) -> np.ndarray:
        """The dense indptr[lo:hi] (int64), rebuilt from the non-empty rows."""
        hi = self.n_rows + 1 if hi is None else min(hi, self.n_rows + 1)
        rows, starts = self.rows[layer]
        n_ids = len(self.ids_[layer])
        if hi <= lo:
            return np.zeros(0, dtype=np.int64)
        # the non-empty rows in [lo, hi - 1) and their lengths, scattered into dense counts
        a, b = np.searchsorted(rows, [lo, hi - 1])
        base = starts[a] if a < len(starts) else n_ids
        end = starts[b] if b < len(starts) else n_ids
        counts = np.zeros(hi - lo, dtype=np.int64)
        sel = rows[a:b].astype(np.int64) - lo + 1
        counts[sel] = np.diff(np.append(starts[a:b], end))
        out = np.cumsum(counts)
        out += base
        return out

    def ids(self, layer: str, a: int, b: int) -> np.ndarray:
        return self.ids_[layer][a:b]

    def self_slice(self) -> np.ndarray:
        return self.self_

    @staticmethod
    def dense(d: dict) -> dict:
        """A task result with dense indptrs (a compact one converted)."""
        return MemoryPart(d).as_dict() if "n_rows" in d else d

    def as_dict(self) -> dict:
        """The task result again, dense indptrs included (e.g. to write it as a shard)."""
        d = {"self": self.self_}
        for layer in LAYERS:
            d[f"{layer}_indptr"] = self.indptr(layer)
            d[f"{layer}_ids"] = self.ids_[layer]
        return d


class _Appender:
    """Append to a fixed-size 1-D dataset in whole chunks, hashing what it writes; a
    contiguous one in whole PLAIN_BLOCKs, with their CRC-32s (``crcs``)."""

    def __init__(self, ds, dtype):
        self.ds, self.dtype = ds, dtype
        self.chunk = ds.chunks[0] if ds.chunks else PLAIN_BLOCK
        self.crcs = None if ds.chunks else []
        self.pos = 0
        self.pending = np.zeros(0, dtype=dtype)
        self.sha = hashlib.sha256()

    def add(self, a: np.ndarray) -> None:
        a = np.ascontiguousarray(a, dtype=self.dtype)
        self.sha.update(a)
        if len(self.pending):
            fill = min(self.chunk - len(self.pending), len(a))
            self.pending = np.concatenate([self.pending, a[:fill]])
            a = a[fill:]
            if len(self.pending) < self.chunk:
                return
            self._write(self.pending)
            self.pending = np.zeros(0, dtype=self.dtype)
        k = len(a) // self.chunk * self.chunk
        if k:
            self._write(a[:k])
        self.pending = a[k:].copy()

    def _write(self, a):
        self.ds[self.pos:self.pos + len(a)] = a
        self.pos += len(a)
        if self.crcs is not None:       # whole blocks, but for the dataset's last
            self.crcs.append(block_crcs(a))

    def close(self) -> str:
        if len(self.pending):
            self._write(self.pending)
        if self.pos != self.ds.shape[0]:
            raise DatabaseError(f"assembly wrote {self.pos} of {self.ds.shape[0]} entries of {self.ds.name}")
        return self.sha.hexdigest()


def _empty_like_put(group, name: str, n: int, dtype, plain: bool = False):
    """The dataset ``_put`` would create for an array of n elements, still unwritten."""
    return group.create_dataset(name, shape=(n,), dtype=dtype, **_layout(n, plain=plain))


def block_bounds(indptr: np.ndarray, block_entries: int = BLOCK_ENTRIES,
                 block_rows: int = BLOCK_ROWS) -> list[tuple[int, int]]:
    """Cut the rows of a CSR into consecutive [v0, v1) ranges of at most block_rows rows
    and about block_entries ids each (a row longer than that is a block of its own)."""
    n = len(indptr) - 1
    out, v0 = [], 0
    while v0 < n:
        v1 = int(np.searchsorted(indptr, indptr[v0] + block_entries, side="right")) - 1
        v1 = min(n, max(v1, v0 + 1), v0 + block_rows)
        out.append((v0, v1))
        v0 = v1
    return out


def merge_layer(group, layer: str, parts, n_rows: int, block_entries: int = BLOCK_ENTRIES, on_block=None,
                storage: str = "deflate") -> None:
    """Write ``layer/indptr`` and ``layer/ids`` (storage: STORAGES) of the row-wise
    concatenation of parts (task order)."""
    indptr = np.zeros(n_rows + 1, dtype=np.int64)
    for p in parts:
        ip = p.indptr(layer)
        if ip.shape != (n_rows + 1,) or ip[0] != 0 or np.any(np.diff(ip) < 0):
            raise DatabaseError(f"{getattr(p, 'name', 'part')}: {layer}/indptr is inconsistent")
        indptr += ip
    grp = group.create_group(layer)
    _put_indptr(grp, indptr, plain=storage == "plain")
    ds = _empty_like_put(grp, "ids", int(indptr[-1]), IDS, plain=storage == "plain")
    app = _Appender(ds, IDS)
    for v0, v1 in block_bounds(indptr, block_entries):
        local = []
        for p in parts:
            ip = p.indptr(layer, v0, v1 + 1)
            local.append((np.ascontiguousarray(ip - ip[0]), np.ascontiguousarray(p.ids(layer, int(ip[0]), int(ip[-1])))))
        mip, mids = _core.merge_csr(local)
        if not np.array_equal(mip + indptr[v0], indptr[v0:v1 + 1]):
            raise DatabaseError(f"assembly of {layer} rows {v0}..{v1}: parts changed while being read")
        app.add(mids)
        del local, mids
        if on_block is not None:
            on_block(layer, v1 - v0)
    ds.attrs["sha256"] = app.close()
    if app.crcs is not None and len(ds):
        _put_crcs(grp, np.concatenate(app.crcs))


def write_database_parts(path: Path, robot, grid: JointGrid, voxels: VoxelGrid, parts, scheme: str,
                         build_seconds: float, block_entries: int = BLOCK_ENTRIES, on_block=None,
                         before_commit=None, layout: Layout = Layout(), storage: str = "auto") -> None:
    """Assemble the tasks' parts (objects with ``indptr(layer, lo, hi)``, ``ids(layer, a, b)``,
    ``self_slice()``, in task order: q1, or q2 of a q1 slice) into a database file,
    atomically, streaming voxel blocks; storage: of the ids (STORAGES, ``resolve_storage``).

    ``before_commit()`` runs after everything is written and before the rename (e.g. to
    check the parts' checksums); raising there leaves no file.
    """
    n_ids = sum(int(p.indptr(layer, voxels.size, voxels.size + 1)[-1]) for p in parts for layer in LAYERS)
    storage = resolve_storage(storage, n_ids)
    with atomic_path(path) as tmp:
        with _create(tmp, storage) as f:
            _write_header(f, robot, grid, voxels, scheme, build_seconds, layout, storage)
            scqd = layout.assemble_scqd(grid, [p.self_slice() for p in parts])
            want = int(np.prod(layout.scqd_shape(grid)))
            if scqd.size != want:
                raise DatabaseError(f"assembly: parts cover {scqd.size} configurations, the SCQD has {want}")
            _put(f, "scqd", np.packbits(scqd))
            f["scqd"].attrs["count"] = int(np.count_nonzero(scqd))
            del scqd
            for layer in LAYERS:
                merge_layer(f, layer, parts, voxels.size, block_entries, on_block, storage)
        seal_heaps(tmp)
        if before_commit is not None:
            before_commit()


# -- content hash ----------------------------------------------------------------------------
VOLATILE_ATTRS = frozenset({"created", "build_seconds", "storage", CRC_ATTR})


def _hash_value(h, v) -> None:
    if isinstance(v, bytes):
        v = v.decode("utf-8", "surrogateescape")
    a = np.asarray(v)
    if a.dtype.kind in "OU":
        h.update(b"s")
        h.update(repr(a.tolist()).encode("utf-8", "surrogateescape"))
    else:
        h.update(a.dtype.str.encode() + repr(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())


def content_hash(path, block: int = 1 << 24) -> str:
    """sha256 over every group, dataset (dtype, shape, values) and attribute of an HDF5 file,
    in name order, leaving out the attributes that record when, how long and how it is
    stored (created, build_seconds, storage, the plain indptrs' crc32) and the plain ids'
    block CRC-32s. Two builds of the same database have the same
    content hash, whatever their chunking, compression, timing or the way they were computed."""
    h = hashlib.sha256()
    with h5py.File(path, "r") as f:
        names = []
        f.visit(names.append)
        for name in [""] + sorted(n for n in names if not n.endswith("/" + CRC_NAME)):   # storage, not content
            obj = f[name] if name else f
            h.update(b"\0" + name.encode() + b"\0")
            for k in sorted(obj.attrs):
                if k in VOLATILE_ATTRS:
                    continue
                h.update(b"@" + k.encode())
                _hash_value(h, obj.attrs[k])
            if isinstance(obj, h5py.Dataset):
                h.update(b"=" + obj.dtype.str.encode() + repr(obj.shape).encode())
                if obj.dtype.kind == "O" or obj.ndim != 1:
                    _hash_value(h, obj[()])
                else:
                    for a in range(0, obj.shape[0], block):
                        h.update(np.ascontiguousarray(obj[a:a + block]).tobytes())
    return h.hexdigest()


def _read_armdb_file(path: Path, read):
    """read(h5py file) of an existing armdb file, or None when it is not one or read fails.
    The heaps are checked before libhdf5 parses the file."""
    if check_heaps(path) is not None:
        return None
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format", None) is None:
                return None
            return read(f)
    except (OSError, ValueError, RuntimeError, TypeError, KeyError, UnicodeDecodeError):
        return None


def file_attr(path: Path, name: str) -> str | None:
    """A root attribute (as text, "" when absent) of an existing armdb file, or None when it
    is not one."""
    return _read_armdb_file(path, lambda f: str(f.attrs.get(name, "")))


def file_storage(path: Path) -> tuple[str, str, int, bool] | None:
    """(format, storage of the ids, the ids in all, whether a plain file has an indptr
    ``_put_indptr`` would write as one chunk stored compressed: a file written before
    7dd46c3, whose opening inflates it) of an existing armdb file, in one read, or None
    when it is not one."""
    def read(f):
        n = sum(int(f[f"{layer}/ids"].shape[0]) for layer in LAYERS if f"{layer}/ids" in f)
        storage = str(f.attrs.get("storage", "deflate"))
        ips = [f[f"{layer}/indptr"] for layer in LAYERS if f"{layer}/indptr" in f]
        inflated = storage == "plain" and any(CRC_ATTR not in d.attrs and d.shape[0] * 8 <= WHOLE_MAX_BYTES
                                              for d in ips)
        return str(f.attrs.get("format", "")), storage, n, inflated
    return _read_armdb_file(path, read)


def model_hash(model: str) -> str:
    return hashlib.sha256(model.encode()).hexdigest()


def file_model(path: Path) -> str | None:
    """The stored model description of an armdb file ("" when it has none), or None when
    it is not one; DatabaseError when the description does not match its hash."""
    def read(f):
        model, want = str(f.attrs.get("model", "")), f.attrs.get("model_sha256")
        if want is not None and bytes(want).decode(errors="replace") != model_hash(model):
            raise DatabaseError(f"{path}: damaged (its model description does not match its checksum)")
        return model
    return _read_armdb_file(path, read)


def file_urdf_text(path: Path) -> str | None:
    """The URDF an armdb file was built from (/robot/urdf), or None."""
    def read(f):
        t = f["robot/urdf"][()]
        return t.decode() if isinstance(t, bytes) else str(t)
    return _read_armdb_file(path, read)


def file_urdf_sha(path: Path) -> str | None:
    """The robot hash of an existing armdb file, or None when it is not one."""
    return file_attr(path, "urdf_sha256")


DATASETS = ("grid/q1", "scqd", "layer23/indptr", "layer23/ids", "layer45/indptr", "layer45/ids")


def verify_checksums(f: h5py.File) -> dict[str, str]:
    """Read every dataset whole; 'ok' or what is wrong, per dataset."""
    out = {}
    names = [n for n in DATASETS + tuple(f"{layer}/{CRC_NAME}" for layer in LAYERS) if n in f] + \
        [f"grid/q{i}" for i in range(2, 10) if f"grid/q{i}" in f]
    for name in names:
        try:
            data = f[name][()]
        except (OSError, ValueError, RuntimeError) as e:
            out[name] = f"damaged ({first_line(e)})"
            continue
        want, crc = f[name].attrs.get("sha256"), f[name].attrs.get(CRC_ATTR)
        if want != _sha(data):
            out[name] = "content hash mismatch"
        elif crc is not None and int(crc) != zlib.crc32(np.ascontiguousarray(data)):
            out[name] = "CRC-32 mismatch"
        else:
            out[name] = "ok"
    return out
