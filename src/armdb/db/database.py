"""Reading a database: checks on open, per-voxel row reads, per-scene extraction."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from .. import _core
from ..errors import DatabaseError, GridError, first_line
from ..grid import VOXEL_ORDERS, JointGrid, VoxelGrid
from ..cspace.cspace import CSpace
from ..model.robot import load_robot
from .live import MAX_CONFIGS, LiveExtraction
from .store import CHUNK, CRC_ATTR, CRC_NAME, READABLE_FORMATS, bad_block, bad_id, bad_mark, block_crcs, check_heaps
from .symmetry import scqd_q1_invariant, turn_about_j1
from .tasks import LAYOUTS, Layout


# the kinds _core.voxelize_turned takes; the rest are turned and voxelized one turn at a time
_TURNED_IN_CORE = ("sphere", "box", "cylinder")
# libhdf5 before 1.14.4 gives chunk addresses without the user block before them (HDF5 #3003)
_CHUNK_AFTER_USERBLOCK = h5py.version.hdf5_version_tuple < (1, 14, 4)


def _or_none(make, robot, x):
    try:
        return make(robot, x)
    except GridError:
        return None


def _printable(v, n: int) -> str:
    """At most n characters of a value read from a file, safe for a one-line message."""
    return "".join(c if c.isprintable() else "?" for c in str(v)[:n])


def _err(path, what):
    return DatabaseError(f"{path}: {what}")


def _is_utf8(s: str) -> bool:
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


class Database:
    """An open, read-only database. ``extract(scene)`` gives the scene's CSpace.

    The chunks read from the file are kept, decoded, so extracting again after obstacles
    move reads only the chunks not read before. Past ``cache_mb`` per layer, a read keeps
    only its own chunks. Ids stored plain (store.STORAGES) are read in place from a map of
    the file instead, each block checked by its CRC-32 when first read.
    """

    def __init__(self, path: str | Path, robot=None, *, direct: bool = True, threads: int | None = None,
                 cache_mb: float = 2048):
        self.path = Path(path)
        self._direct = direct               # False: every read through libhdf5 (for comparisons)
        self.threads = threads or min(4, len(os.sched_getaffinity(0)))
        self.cache_bytes = cache_mb * 2 ** 20   # decoded chunks kept beyond a read's own
        self._live, self._extracted = None, False   # incremental extraction (extract)
        if not self.path.exists():
            raise _err(self.path, "no such database file")
        why = check_heaps(self.path)        # before libhdf5 parses them (see store.py)
        if why is not None:
            raise _err(self.path, why)
        try:
            self.f = h5py.File(self.path, "r")
        except (OSError, ValueError, RuntimeError):
            raise _err(self.path, "not an HDF5 file or damaged (cannot open)") from None
        try:
            self._check(robot if robot is not None else load_robot())
            self._open_chunks()
        except DatabaseError:
            self.f.close()
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError, IndexError, AttributeError) as e:
            self.f.close()
            raise _err(self.path, f"damaged ({first_line(e)})") from None

    _DTYPES = {"scqd": ("u", 1), "layer23/indptr": ("i", 8), "layer23/ids": ("u", 4),
               "layer45/indptr": ("i", 8), "layer45/ids": ("u", 4)}

    def _check(self, robot):
        # h5py opens the root group for each f.attrs and an object for each f[name]: the
        # root attributes are read once, each dataset is looked up once (self._ds)
        a = dict(self.f.attrs.items())
        fmt = self._check_header(robot, a)
        self.robot = robot
        self.grid = self._read_joint_grid(robot, a)
        self.voxels = self._read_voxel_grid(robot, fmt, a)
        self.grid.core, self.grid.zero_first_rad, self.voxels.core     # made here, not in a query
        self._span23 = int(np.prod(self.grid.shape[3:]))               # layer 2-3 rows' span (wrist configurations)
        self.indptr = {name: self._read_indptr(name) for name in ("layer23", "layer45")}
        self._check_layout(robot, a)
        self.scqd = self._read_scqd()
        self.attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in a.items()}
        for k, v in self.attrs.items():     # heap strings carry no checksum: bad UTF-8 is damage
            if isinstance(v, str) and not _is_utf8(v):
                raise _err(self.path, f"damaged (attribute {k!r} is not valid text)")

    def _read_indptr(self, name: str) -> np.ndarray:
        """layer/indptr, checked: against its CRC-32 when it has one (storage plain, where
        it is one chunk, mapped: store._put_indptr), and that it indexes the ids."""
        ds = self._ds[f"{name}/indptr"]
        crc = ds.attrs.get(CRC_ATTR)
        if crc is None:         # chunks checked by their fletcher32 (deflate, older plain files)
            ip = ds[()]
        else:
            crc = int(crc)
            ip = self._one_chunk(ds) if self._direct else None
            if ip is None or _core.crc32(ip) != crc:    # not mapped, or other bytes: libhdf5 reads it
                try:
                    ip = ds[()]
                except OSError:                         # its fletcher32 fails too
                    ip = None
                if ip is None or _core.crc32(ip) != crc:
                    raise _err(self.path, f"damaged ({name}/indptr fails its CRC-32)")
        if ip.shape != (self.voxels.size + 1,) or not _core.indptr_ok(ip, self._ds[f"{name}/ids"].shape[0]):
            raise _err(self.path, f"damaged ({name}/indptr is inconsistent)")
        return ip

    def _one_chunk(self, ds):
        """The little-endian int64 values of a dataset stored as one chunk whose only filter
        is fletcher32, mapped read-only as stored (that checksum unchecked: the caller checks
        them), or None when it is stored otherwise."""
        if ds.chunks != ds.shape or ds.dtype != np.dtype("<i8") or sys.byteorder != "little":
            return None
        plist = ds.id.get_create_plist()
        if plist.get_nfilters() != 1 or plist.get_filter(0)[0] != h5py.h5z.FILTER_FLETCHER32:
            return None
        n, info = ds.shape[0], ds.id.get_chunk_info(0)
        if info.filter_mask or info.size != n * 8 + 4 or info.byte_offset is None:
            return None     # libhdf5 then reads it, checksum and all
        offset = info.byte_offset + (self.f.userblock_size if _CHUNK_AFTER_USERBLOCK else 0)
        try:        # the core checks the bytes lie within the file
            return _core.map_int64(os.fsdecode(self.path), offset, n)
        except (ValueError, RuntimeError):
            return None

    def _check_header(self, robot, a: dict) -> str:
        """The format, robot hash (a: the root attributes) and datasets' types (self._ds:
        the datasets); returns the format."""
        fmt = a.get("format")
        if fmt is None:
            raise _err(self.path, "not an armdb database (no format attribute)")
        if fmt not in READABLE_FORMATS:
            raise _err(self.path, f"format {_printable(repr(fmt), 40)} is not supported (this armdb reads "
                                  f"{', '.join(map(repr, READABLE_FORMATS))})")
        if a.get("urdf_sha256") != robot.sha256:
            raise _err(self.path, f"built for another robot (URDF sha256 {_printable(a.get('urdf_sha256'), 12)}…, "
                                  f"this robot is {robot.sha256[:12]}…)")
        self._ds = {}
        for name, kind in self._DTYPES.items():
            d = self.f.get(name)
            if not isinstance(d, h5py.Dataset):
                raise _err(self.path, f"damaged ({name} is missing)")
            if d.dtype.kind != kind[0] or d.dtype.itemsize != kind[1] or d.ndim != 1:
                raise _err(self.path, f"damaged ({name} has type {d.dtype} and shape {d.shape})")
            self._ds[name] = d
        return fmt

    def _read_joint_grid(self, robot, a: dict) -> JointGrid:
        vals = []
        for i in range(robot.dof):
            name = f"grid/q{i + 1}"
            d = self.f.get(name)
            if not isinstance(d, h5py.Dataset) or d.dtype != np.float64 or d.ndim != 1:
                raise _err(self.path, f"damaged ({name} is missing or not float64)")
            vals.append(np.asarray(d[()], dtype=np.float64))
        step = float(a["step_deg"])
        want = _or_none(JointGrid.for_robot, robot, step)
        if want is None or want.shape != tuple(len(x) for x in vals) or \
                not all(np.allclose(x, y, rtol=0, atol=1e-6) for x, y in zip(vals, want.values_deg)):
            raise _err(self.path, "damaged (joint grid does not match the robot's limits and step_deg)")
        return JointGrid(tuple(vals), step)

    def _read_voxel_grid(self, robot, fmt: str, a: dict) -> VoxelGrid:
        v = self.f["grid/voxels"].attrs
        edge = float(v["edge"])
        order = v.get("order")
        if isinstance(order, bytes):
            order = order.decode(errors="replace")
        if (fmt != "armdb.db/1") != (order is not None):     # from /2 on the order is named; /1 (x-major) names none
            raise _err(self.path, f"format {fmt!r} does not match grid/voxels ("
                                  f"{'no voxel order' if order is None else 'it names a voxel order'})")
        order = "xyz" if order is None else order
        if order not in VOXEL_ORDERS:
            raise _err(self.path, f"damaged (unknown voxel order {_printable(repr(order), 20)})")
        vg = VoxelGrid(np.asarray(v["origin"], dtype=np.float64).reshape(3), edge, tuple(int(x) for x in v["shape"]),
                       order)
        want = _or_none(VoxelGrid.for_robot, robot, edge * 1000)
        if want is None or want.shape != vg.shape or not np.allclose(want.origin, vg.origin, rtol=0, atol=1e-9) \
                or not np.isclose(float(a.get("voxel_m", edge)), edge, rtol=1e-12, atol=0):
            raise _err(self.path, "damaged (voxel grid does not match the robot's reach and voxel edge)")
        return vg

    def _read_scqd(self) -> np.ndarray:
        """The SCQD over the whole grid: a read-only view over q1 when stored for one slice."""
        shape = self.layout.scqd_shape(self.grid)
        n = int(np.prod(shape))
        d = self._ds["scqd"]
        bits = d[()]
        if bits.size != (n + 7) // 8:
            raise _err(self.path, "damaged (scqd has the wrong size)")
        scqd = np.unpackbits(bits, count=n).view(bool).reshape(shape)     # 0s and 1s
        count = d.attrs.get("count")
        if count is not None and int(count) != np.count_nonzero(scqd):
            raise _err(self.path, "damaged (scqd count attribute does not match its content)")
        scqd = np.broadcast_to(scqd, self.grid.shape)
        scqd.setflags(write=False)
        return scqd

    def _check_layout(self, robot, a) -> None:
        """self.layout from the root attributes (files before armdb.db/3: "full"), and for a
        q1 slice the turns W_k that bring the obstacles into it (symmetry.py)."""
        self.layout = Layout.from_attrs(a)
        if self.layout.kind not in LAYOUTS:
            raise _err(self.path, f"damaged (unknown layout {_printable(repr(self.layout.kind), 20)})")
        if not self.layout.sliced:
            return
        q1 = self.grid.values_rad[0]
        if not 0 <= self.layout.slice < len(q1):
            raise _err(self.path, f"damaged (q1 slice index {self.layout.slice} outside the joint grid)")
        if self.layout.scqd_invariant and not scqd_q1_invariant(robot)[0]:
            raise _err(self.path, "damaged (scqd stored for one q1 slice, but this robot's SCQD depends on q1)")
        self._turns = turn_about_j1(robot, q1[self.layout.slice] - q1)
        self._columns = self._row_columns()

    def _row_columns(self) -> np.ndarray:
        """(shape[0] * shape[1], 2) int32: per voxel column (i, j) the k range holding every
        voxel with a stored row in either layer (first > last: none). A turned obstacle
        blocks nothing outside it."""
        vg = self.voxels
        a, b = self.indptr["layer45"], self.indptr["layer23"]     # checked: never decreasing
        occ = np.flatnonzero((a[1:] != a[:-1]) | (b[1:] != b[:-1]))
        ijk = vg.index(occ)
        s0, s1, s2 = vg.shape
        col = ijk[:, 0] * s1 + ijk[:, 1]
        cols = np.empty((s0 * s1, 2), dtype=np.int32)
        cols[:, 0], cols[:, 1] = s2, -1
        np.minimum.at(cols[:, 0], col, ijk[:, 2].astype(np.int32))
        np.maximum.at(cols[:, 1], col, ijk[:, 2].astype(np.int32))
        return cols

    def close(self):
        for rows in self._chunks.values():
            if isinstance(rows, _core.MappedRows):
                rows.close()
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- rows ------------------------------------------------------------------------------
    # Each layer's rows come from one store (C++) with the same row operations (missing,
    # mark, mark_groups, gather, count, nbytes). Ids stored plain (contiguous, unfiltered,
    # little-endian uint32 within the file) are a MappedRows: read in place from a read-only
    # map of the file, each block of ids checked by its CRC-32 on its first touch (missing():
    # the blocks that fail; damage). Otherwise rows are read a chunk at a time into a
    # ChunkCache, which keeps what it decoded. Chunks stored as store._put writes them
    # (shuffle, deflate, fletcher32 on little-endian uint32) are fetched raw by libhdf5
    # (read_direct_chunk) and decoded by the cache on several threads; any other dataset, or
    # a chunk that fails there, is read through libhdf5, whose verdict on damage stands.
    # libhdf5's own reads cost more in per-hyperslab and per-chunk bookkeeping than in
    # inflating (BENCHMARKS.md, issue 3).
    _FILTERS = ((h5py.h5z.FILTER_SHUFFLE, (4,)), (h5py.h5z.FILTER_DEFLATE, None), (h5py.h5z.FILTER_FLETCHER32, ()))

    def _open_chunks(self):
        # mapped[layer]: read from the map; decodes[layer]: chunks decoded here; neither: libhdf5
        self._chunks, self.decodes, self.mapped = {}, {}, {}
        for name in ("layer23", "layer45"):
            ds = self._ds[f"{name}/ids"]
            crcs = self._block_crcs(name, ds)
            rows = self._map(ds, crcs) if self._direct and crcs is not None else None
            if rows is None and crcs is not None:     # plain ids read through libhdf5: all checked now
                bad = np.flatnonzero(block_crcs(ds[()], crcs[1]) != crcs[0])
                if bad.size:
                    raise _err(self.path, bad_block(name, int(bad[0])))
            self.mapped[name] = rows is not None
            self._chunks[name] = rows if rows is not None else \
                _core.ChunkCache(ds.shape[0], ds.chunks[0] if ds.chunks else CHUNK)
            self.decodes[name] = self._direct and self._decodable(ds)

    def _block_crcs(self, layer: str, ds):
        """(CRC-32s, block) of plain ids ``ds`` (store.CRC_NAME beside them), or None for
        chunked ids (they carry their chunks' checksums); plain ids without them are damage."""
        c = self.f.get(f"{layer}/{CRC_NAME}")
        if c is None:
            if not ds.chunks and ds.shape[0]:   # unchecked bytes: no armdb writer leaves them
                raise _err(self.path, f"damaged ({layer}/ids is stored plain without its {CRC_NAME})")
            return None
        crcs, block = c[()], int(c.attrs.get("block", 0))
        if ds.chunks or block <= 0 or crcs.dtype != np.uint32 or crcs.shape != (-(-ds.shape[0] // block),):
            raise _err(self.path, f"damaged ({layer}/{CRC_NAME} does not fit the ids)")
        return crcs, block

    def _map(self, ds, crcs):
        """A MappedRows over a plain ids dataset's bytes in the file (its blocks checked by
        crcs, ``_block_crcs``), or None when it is not contiguous, unfiltered, little-endian
        uint32 at a 4-byte multiple within the file."""
        plist = ds.id.get_create_plist()
        if not ds.shape[0] or ds.dtype != np.dtype("<u4") or sys.byteorder != "little" \
                or plist.get_layout() != h5py.h5d.CONTIGUOUS or plist.get_nfilters() or plist.get_external_count():
            return None
        offset = ds.id.get_offset()
        if offset is None or offset % 4:
            return None
        try:        # the core checks the range lies within the file
            return _core.MappedRows(os.fsdecode(self.path), offset, ds.shape[0], crcs[0], crcs[1])
        except (ValueError, RuntimeError):
            return None

    def _decodable(self, ds) -> bool:
        if not ds.chunks or ds.dtype != np.dtype("<u4") or sys.byteorder != "little":
            return False
        plist = ds.id.get_create_plist()
        filters = [plist.get_filter(i) for i in range(plist.get_nfilters())]
        return len(filters) == 3 and all(f[0] == w[0] and (w[1] is None or tuple(f[2]) == w[1])
                                         for f, w in zip(filters, self._FILTERS))

    def rows(self, layer: str, voxels) -> np.ndarray:
        """Concatenated ids of the given voxels' rows (ascending voxels; unsorted across rows)."""
        cache, a, b = self._ready(layer, np.unique(np.asarray(voxels, dtype=np.int64)))
        out = cache.gather(a, b)
        self._trim(cache, a, b)
        return out

    def _mark(self, layer: str, voxels: np.ndarray, out: np.ndarray, span: int) -> None:
        """out.flat[id * span : (id + 1) * span] = True for every id of the voxels' rows."""
        cache, a, b = self._ready(layer, voxels)
        if not cache.mark(a, b, out, span):
            raise _err(self.path, bad_id(layer))
        self._trim(cache, a, b)

    def _ready(self, layer: str, voxels: np.ndarray):
        ip = self.indptr[layer]
        a, b = ip[voxels], ip[voxels + 1]
        cache = self._chunks[layer]
        need = cache.missing(a, b)
        if need.size and self.mapped[layer]:     # blocks whose CRC-32 does not match
            raise _err(self.path, bad_block(layer, int(need[0])))
        if need.size:
            self._load(layer, need)
        return cache, a, b

    def _trim(self, cache, a, b) -> None:
        if cache.nbytes > self.cache_bytes:
            cache.retain(a, b)

    def _load(self, layer: str, chunks: np.ndarray) -> None:
        cache = self._chunks[layer]
        if self.decodes[layer]:
            ds, c = self.f[f"{layer}/ids"], cache.chunk
            raws, ks, rest = [], [], []
            for k in chunks.tolist():
                try:
                    mask, raw = ds.id.read_direct_chunk((k * c,))
                except (OSError, ValueError, RuntimeError, KeyError):
                    mask, raw = -1, b""
                (ks if mask == 0 else rest).append(k)
                if mask == 0:
                    raws.append(raw)
            failed, _ = cache.decode(ks, raws, self.threads)
            chunks = np.sort(np.concatenate([failed, np.array(rest, dtype=np.int64)]))
        if not chunks.size:
            return
        # through libhdf5: one hyperslab per run of consecutive chunks
        ds, c = self.f[f"{layer}/ids"], cache.chunk
        brk = np.flatnonzero(np.diff(chunks) > 1) + 1
        first, last = chunks[np.r_[0, brk]], chunks[np.r_[brk - 1, len(chunks) - 1]]
        n_el = ds.shape[0]
        starts, ends = first * c, np.minimum((last + 1) * c, n_el)
        space = ds.id.get_space()
        space.select_none()
        for s, e in zip(starts.tolist(), ends.tolist()):
            space.select_hyperslab((s,), (e - s,), op=h5py.h5s.SELECT_OR)
        total = int(np.sum(ends - starts))
        out = np.empty(total, dtype=np.uint32)
        try:
            ds.id.read(h5py.h5s.create_simple((total,)), space, out)
        except (OSError, ValueError, RuntimeError) as e:
            raise _err(self.path, f"damaged ({layer}/ids: {first_line(e)})") from None
        pos = 0
        for k in chunks.tolist():
            m = min(c, n_el - k * c)
            cache.put(k, out[pos:pos + m])
            pos += m

    # -- extraction ------------------------------------------------------------------------
    def obstacle_voxels(self, obstacles) -> np.ndarray:
        """Sorted ids of the voxels the obstacles meet (spheres, boxes and cylinders in one
        C++ call)."""
        shapes = [o.shape for o in obstacles]
        if not shapes:
            return np.zeros(0, dtype=np.int64)
        return self._voxels_turned_by(shapes, np.eye(4)[None])[1]

    def ocqd_blocked(self, obstacles, vox=None, out=None) -> np.ndarray:
        """Grid configurations whose bodies share a voxel with the obstacles (no SCQD);
        out: a bool array of the grid's shape to mark them in instead (returned)."""
        if self.layout.sliced:
            return self._ocqd_sliced(obstacles, out)
        vox = self.obstacle_voxels(obstacles) if vox is None else vox
        vox = np.asarray(vox, dtype=np.int64)
        shape = self.grid.shape
        blocked = np.zeros(shape, dtype=bool) if out is None else out
        span = self._span23                                              # all (q4, q5) of a (q1, q2, q3)
        if self.mapped["layer45"] and self.mapped["layer23"]:            # both layers in one core call
            layer, block = _core.mark_mapped(self._chunks["layer45"], self._chunks["layer23"], self.indptr["layer45"],
                                             self.indptr["layer23"], vox, blocked, span)
            if layer >= 0:
                raise _err(self.path, bad_mark(layer, block))
            return blocked
        self._mark("layer45", vox, blocked, 1)
        self._mark("layer23", vox, blocked, span)
        return blocked

    def _ocqd_sliced(self, obstacles, out=None) -> np.ndarray:
        """The q1-slice layout: blocked[k] is the stored slice's rows of the voxels of the
        obstacles turned by W_k = W(q1_slice - q1_k) (exact voxelization of each turned
        primitive: a contact at q1_k is a contact of the slice with the turned obstacle).
        Primitives are voxelized only within the voxel columns' ranges of stored rows."""
        shape = self.grid.shape
        blocked = np.zeros(shape, dtype=bool) if out is None else out
        if not len(obstacles):
            return blocked
        groups, vox = self._turned_voxels([o.shape for o in obstacles])
        for layer, span in (("layer45", 1), ("layer23", self._span23)):
            cache, a, b = self._ready(layer, vox)   # every chunk any turn needs, decoded in one batch
            if not cache.mark_groups(a, b, groups, blocked, span, self.threads):
                raise _err(self.path, bad_id(layer))
            self._trim(cache, a, b)
        return blocked

    def _turned_voxels(self, shapes):
        """(groups, ids): the voxels of the shapes turned by W_k are ids[groups[k]:groups[k + 1]],
        sorted, k over the q1 values, within the voxel columns of stored rows."""
        return self._voxels_turned_by(shapes, self._turns, self._columns)

    def _voxels_turned_by(self, shapes, turns, columns=None):
        """(groups, ids): the voxels of the shapes turned by turns[k] (4x4) are
        ids[groups[k]:groups[k + 1]], sorted (within ``columns``, each voxel column's (lo, hi)
        k range, when given). Spheres, boxes and cylinders in one C++ call; the
        other kinds (meshes, planes, points) one turn at a time."""
        vg = self.voxels
        prim = [s for s in shapes if s.kind in _TURNED_IN_CORE]
        groups, vox = _core.voxelize_turned(*_primitive_arrays(prim), turns, vg.origin, vg.edge, vg.shape, vg.morton,
                                            columns)
        others = [s for s in shapes if s.kind not in _TURNED_IN_CORE]
        if not others:
            return groups, vox
        per = [np.unique(np.concatenate([vox[groups[k]:groups[k + 1]]] + [m.posed(W).voxelize(vg) for m in others]))
               for k, W in enumerate(turns)]
        return np.cumsum([0] + [len(x) for x in per]), np.concatenate(per)

    def extract(self, scene_or_obstacles) -> CSpace:
        """The scene's blocked grid: OCQD rows of the obstacles' voxels, plus the SCQD. From
        the second call on, only what changed since the last call is re-extracted
        (armdb.db.live; full-layout grids of at most live.MAX_CONFIGS configurations); the
        first is a full extraction, which holds no state."""
        obstacles = getattr(scene_or_obstacles, "obstacles", scene_or_obstacles)
        if self._live is not None or (self._extracted and not self.layout.sliced
                                      and self.grid.size <= MAX_CONFIGS):
            if self._live is None:
                self._live = LiveExtraction(self)
            return self._live.extract(obstacles)
        self._extracted = True
        if not self.layout.sliced and self.mapped["layer45"] and self.mapped["layer23"]:
            shapes = [o.shape for o in obstacles]
            if all(s.kind in _TURNED_IN_CORE for s in shapes):
                return self._extract_mapped(shapes)
        t0 = time.perf_counter()
        blocked = self.scqd.copy()      # the SCQD, the OCQD's rows marked into it
        t1 = time.perf_counter()
        if self.layout.sliced:          # the obstacles' own voxels: only when asked for
            t2 = t1
            self._ocqd_sliced(obstacles, blocked)
            vox = lambda: self.obstacle_voxels(obstacles)   # noqa: E731
        else:
            vox = self.obstacle_voxels(obstacles)
            t2 = time.perf_counter()
            self.ocqd_blocked(obstacles, vox, blocked)
        t3 = time.perf_counter()
        return CSpace(self.grid, blocked, self.scqd, self.voxels, vox,
                      {"voxelize": t2 - t1, "read": t3 - t2, "combine": t1 - t0})

    def _extract_mapped(self, shapes) -> CSpace:
        """extract's common case in one core call: primitives only, both layers mapped."""
        vg = self.voxels
        blocked, vox, layer, block, (tv, tr, tc) = _core.extract_mapped(
            *_primitive_arrays(shapes), vg.core, self.scqd, self._chunks["layer45"], self._chunks["layer23"],
            self.indptr["layer45"], self.indptr["layer23"], self._span23)
        if layer >= 0:
            raise _err(self.path, bad_mark(layer, block))
        return CSpace(self.grid, blocked, self.scqd, vg, vox, {"voxelize": tv, "read": tr, "combine": tc})


def _primitive_arrays(shapes):
    """(kinds, poses, sizes) of core primitives for the core's voxelization."""
    return (np.array([s.code for s in shapes], dtype=np.int32),
            np.array([s.pose for s in shapes], dtype=np.float64).reshape(-1, 4, 4),
            np.array([s.size for s in shapes], dtype=np.float64).reshape(-1, 3))


def open_db(path: str | Path, robot=None, **kw) -> Database:
    return Database(path, robot, **kw)
