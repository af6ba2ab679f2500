"""Reading a database: checks on open, per-voxel row reads, per-scene extraction."""

from __future__ import annotations

import time
from pathlib import Path

import h5py
import numpy as np

from .. import _core
from ..errors import DatabaseError
from ..grid import JointGrid, VoxelGrid
from ..query import CSpace
from .store import FORMAT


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
        try:
            self.f = h5py.File(self.path, "r", rdcc_nbytes=64 << 20, rdcc_nslots=40009)
        except OSError:
            raise _err(self.path, "not an HDF5 file or damaged (cannot open)") from None
        try:
            self._check(robot if robot is not None else load_robot())
        except DatabaseError:
            self.f.close()
            raise
        except (OSError, KeyError, ValueError, TypeError) as e:
            self.f.close()
            raise _err(self.path, f"damaged ({str(e).splitlines()[0]})") from None
        self._rows: dict[str, dict[int, np.ndarray]] = {"layer23": {}, "layer45": {}}

    def _check(self, robot):
        a = self.f.attrs
        fmt = a.get("format")
        if fmt is None:
            raise _err(self.path, "not an armdb database (no format attribute)")
        if fmt != FORMAT:
            raise _err(self.path, f"format {fmt!r} is not supported (this armdb reads {FORMAT!r})")
        if a.get("urdf_sha256") != robot.sha256:
            raise _err(self.path, f"built for another robot (URDF sha256 {str(a.get('urdf_sha256'))[:12]}…, "
                                  f"this robot is {robot.sha256[:12]}…)")
        self.robot = robot
        f = self.f
        vals = []
        for i in range(robot.dof):
            vals.append(np.asarray(f[f"grid/q{i + 1}"][()], dtype=np.float64))
        self.grid = JointGrid(tuple(vals), float(a["step_deg"]))
        v = f["grid/voxels"].attrs
        self.voxels = VoxelGrid(np.asarray(v["origin"], dtype=np.float64), float(v["edge"]),
                                tuple(int(x) for x in v["shape"]))
        self.indptr = {}
        for name in ("layer23", "layer45"):
            ip = f[f"{name}/indptr"][()]
            n_ids = f[f"{name}/ids"].shape[0]
            if ip.shape != (self.voxels.size + 1,) or ip[0] != 0 or ip[-1] != n_ids or np.any(np.diff(ip) < 0):
                raise _err(self.path, f"damaged ({name}/indptr is inconsistent)")
            self.indptr[name] = ip
        bits = f["scqd"][()]
        if bits.size * 8 < self.grid.size:
            raise _err(self.path, "damaged (scqd is too short)")
        self.scqd = np.unpackbits(bits, count=self.grid.size).astype(bool).reshape(self.grid.shape)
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
        # merge touching rows into runs: one hyperslab union, one read
        brk = np.flatnonzero(a[1:] != b[:-1]) + 1
        rs, re = a[np.r_[0, brk]], b[np.r_[brk - 1, len(b) - 1]]
        total = int(np.sum(re - rs))
        ds = self.f[f"{layer}/ids"]
        space = ds.id.get_space()
        space.select_none()
        for s, e in zip(rs.tolist(), re.tolist()):
            space.select_hyperslab((s,), (e - s,), op=h5py.h5s.SELECT_OR)
        out = np.empty(total, dtype=np.uint32)
        try:
            ds.id.read(h5py.h5s.create_simple((total,)), space, out)
        except OSError as e:
            raise _err(self.path, f"damaged ({layer}/ids: {str(e).splitlines()[0]})") from None
        # split back per voxel
        offs = np.concatenate([[0], np.cumsum(b - a)])
        for k, v in enumerate(voxels.tolist()):
            cache[v] = out[offs[k]:offs[k + 1]]

    # -- extraction ------------------------------------------------------------------------
    def obstacle_voxels(self, obstacles) -> np.ndarray:
        vg = self.voxels
        ids = [_core.voxelize(*o.arrays(), vg.origin, vg.edge, vg.shape) for o in obstacles]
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
        return CSpace(self.grid, blocked, self.voxels, vox,
                      {"voxelize": t1 - t0, "read": t2 - t1, "combine": t3 - t2})


def open_db(path: str | Path, robot=None) -> Database:
    return Database(path, robot)
