"""Reading a database: checks on open, per-voxel row reads, per-scene extraction."""

from __future__ import annotations

import time
from pathlib import Path

import h5py
import numpy as np

from .. import _core
from ..errors import DatabaseError, GridError, first_line
from ..grid import VOXEL_ORDERS, JointGrid, VoxelGrid
from ..query import CSpace
from .store import FORMAT, READABLE_FORMATS, check_heaps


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


class Database:
    """An open, read-only database. ``extract(scene)`` gives the scene's CSpace.

    Rows read from the file are kept, so extracting again after obstacles move reads only
    the voxels not seen before.
    """

    def __init__(self, path: str | Path, robot=None):
        from ..robot import load_robot
        self.path = Path(path)
        if not self.path.exists():
            raise _err(self.path, "no such database file")
        why = check_heaps(self.path)        # before libhdf5 parses them (see store.py)
        if why is not None:
            raise _err(self.path, why)
        try:
            self.f = h5py.File(self.path, "r", rdcc_nbytes=64 << 20, rdcc_nslots=40009)
        except (OSError, ValueError, RuntimeError):
            raise _err(self.path, "not an HDF5 file or damaged (cannot open)") from None
        try:
            self._check(robot if robot is not None else load_robot())
        except DatabaseError:
            self.f.close()
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError, IndexError, AttributeError) as e:
            self.f.close()
            raise _err(self.path, f"damaged ({first_line(e)})") from None
        self._rows: dict[str, dict[int, np.ndarray]] = {"layer23": {}, "layer45": {}}

    _DTYPES = {"scqd": ("u", 1), "layer23/indptr": ("i", 8), "layer23/ids": ("u", 4),
               "layer45/indptr": ("i", 8), "layer45/ids": ("u", 4)}

    def _check(self, robot):
        a = self.f.attrs
        fmt = a.get("format")
        if fmt is None:
            raise _err(self.path, "not an armdb database (no format attribute)")
        if fmt not in READABLE_FORMATS:
            raise _err(self.path, f"format {_printable(repr(fmt), 40)} is not supported (this armdb reads "
                                  f"{', '.join(map(repr, READABLE_FORMATS))})")
        if a.get("urdf_sha256") != robot.sha256:
            raise _err(self.path, f"built for another robot (URDF sha256 {_printable(a.get('urdf_sha256'), 12)}…, "
                                  f"this robot is {robot.sha256[:12]}…)")
        self.robot = robot
        f = self.f
        for name, kind in self._DTYPES.items():
            if name not in f or not isinstance(f[name], h5py.Dataset):
                raise _err(self.path, f"damaged ({name} is missing)")
            d = f[name]
            if d.dtype.kind != kind[0] or d.dtype.itemsize != kind[1] or d.ndim != 1:
                raise _err(self.path, f"damaged ({name} has type {d.dtype} and shape {d.shape})")
        vals = []
        for i in range(robot.dof):
            name = f"grid/q{i + 1}"
            if name not in f or f[name].dtype != np.float64 or f[name].ndim != 1:
                raise _err(self.path, f"damaged ({name} is missing or not float64)")
            vals.append(np.asarray(f[name][()], dtype=np.float64))
        step = float(a["step_deg"])
        want = _or_none(JointGrid.for_robot, robot, step)
        if want is None or want.shape != tuple(len(x) for x in vals) or \
                not all(np.allclose(x, y, rtol=0, atol=1e-6) for x, y in zip(vals, want.values_deg)):
            raise _err(self.path, "damaged (joint grid does not match the robot's limits and step_deg)")
        self.grid = JointGrid(tuple(vals), step)
        v = f["grid/voxels"].attrs
        edge = float(v["edge"])
        order = v.get("order")
        if isinstance(order, bytes):
            order = order.decode(errors="replace")
        if (fmt == FORMAT) != (order is not None):     # /2 names the order, /1 (x-major) does not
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
        self.voxels = vg
        self.indptr = {}
        for name in ("layer23", "layer45"):
            ip = f[f"{name}/indptr"][()]
            n_ids = f[f"{name}/ids"].shape[0]
            if ip.shape != (self.voxels.size + 1,) or ip[0] != 0 or ip[-1] != n_ids or np.any(np.diff(ip) < 0):
                raise _err(self.path, f"damaged ({name}/indptr is inconsistent)")
            self.indptr[name] = ip
        bits = f["scqd"][()]
        if bits.size != (self.grid.size + 7) // 8:
            raise _err(self.path, "damaged (scqd has the wrong size)")
        self.scqd = np.unpackbits(bits, count=self.grid.size).astype(bool).reshape(self.grid.shape)
        self.scqd.setflags(write=False)
        count = f["scqd"].attrs.get("count")
        if count is not None and int(count) != int(self.scqd.sum()):
            raise _err(self.path, "damaged (scqd count attribute does not match its content)")
        self.attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in a.items()}

    def close(self):
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- rows ------------------------------------------------------------------------------
    def rows(self, layer: str, voxels) -> np.ndarray:
        """Concatenated ids of the given voxels' rows (unsorted across rows)."""
        voxels = np.unique(np.asarray(voxels, dtype=np.int64))
        cache = self._rows[layer]
        need = np.array([v for v in voxels.tolist() if v not in cache], dtype=np.int64)
        if need.size:
            self._read(layer, need, cache)
        parts = [cache[v] for v in voxels.tolist()]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.uint32)

    def _read(self, layer: str, voxels: np.ndarray, cache: dict) -> None:
        ip = self.indptr[layer]
        a, b = ip[voxels], ip[voxels + 1]
        keep = b > a
        for v in voxels[~keep].tolist():
            cache[v] = np.zeros(0, dtype=np.uint32)
        voxels, a, b = voxels[keep], a[keep], b[keep]
        if not voxels.size:
            return
        ds = self.f[f"{layer}/ids"]
        rs, re = read_runs(a, b, ds.chunks[0] if ds.chunks else 1)
        total = int(np.sum(re - rs))
        space = ds.id.get_space()
        space.select_none()
        for s, e in zip(rs.tolist(), re.tolist()):
            space.select_hyperslab((s,), (e - s,), op=h5py.h5s.SELECT_OR)
        out = np.empty(total, dtype=np.uint32)
        try:
            ds.id.read(h5py.h5s.create_simple((total,)), space, out)
        except (OSError, ValueError, RuntimeError) as e:
            raise _err(self.path, f"damaged ({layer}/ids: {first_line(e)})") from None
        # split back per voxel: row k starts at its run's place in out plus its offset in the run
        run = np.searchsorted(rs, a, side="right") - 1
        start = (np.concatenate([[0], np.cumsum(re - rs)])[run] + (a - rs[run])).tolist()
        for v, s, n in zip(voxels.tolist(), start, (b - a).tolist()):
            cache[v] = out[s:s + n]

    # -- extraction ------------------------------------------------------------------------
    def obstacle_voxels(self, obstacles) -> np.ndarray:
        vg = self.voxels
        ids = [_core.voxelize(*o.arrays(), vg.origin, vg.edge, vg.shape, vg.morton) for o in obstacles]
        return np.unique(np.concatenate(ids)) if ids else np.zeros(0, dtype=np.int64)

    def ocqd_blocked(self, obstacles, vox=None) -> np.ndarray:
        """Grid configurations whose bodies share a voxel with the obstacles (no SCQD)."""
        vox = self.obstacle_voxels(obstacles) if vox is None else vox
        shape = self.grid.shape
        b123 = np.zeros(int(np.prod(shape[:3])), dtype=bool)
        b123[self.rows("layer23", vox)] = True
        blocked = np.zeros(self.grid.size, dtype=bool)
        blocked[self.rows("layer45", vox)] = True
        blocked = blocked.reshape(shape)
        blocked |= b123.reshape(shape[:3] + (1,) * (len(shape) - 3))
        return blocked

    def extract(self, scene_or_obstacles) -> CSpace:
        """The scene's blocked grid: OCQD rows of the obstacles' voxels, plus the SCQD."""
        obstacles = getattr(scene_or_obstacles, "obstacles", scene_or_obstacles)
        t0 = time.perf_counter()
        vox = self.obstacle_voxels(obstacles)
        t1 = time.perf_counter()
        blocked = self.ocqd_blocked(obstacles, vox)
        t2 = time.perf_counter()
        blocked |= self.scqd
        t3 = time.perf_counter()
        return CSpace(self.grid, blocked, self.scqd, self.voxels, vox,
                      {"voxelize": t1 - t0, "read": t2 - t1, "combine": t3 - t2})


def read_runs(a: np.ndarray, b: np.ndarray, chunk: int):
    """Runs (starts, ends) covering the rows [a[i], b[i]) (ascending, not overlapping), for
    one hyperslab union: rows that touch, or lie less than a chunk apart, share a run. Such
    a gap holds no whole chunk, so the runs decompress exactly the rows' chunks; fewer
    hyperslabs matter because libhdf5's cost grows with hyperslabs times chunks."""
    brk = np.flatnonzero(a[1:] - b[:-1] >= chunk) + 1
    return a[np.r_[0, brk]], b[np.r_[brk - 1, len(b) - 1]]


def open_db(path: str | Path, robot=None) -> Database:
    return Database(path, robot)
