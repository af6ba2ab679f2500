"""Build shards: one HDF5 file per build task (q1 index), so a build can run on many
processes or machines and resume after an interruption.

Layout: the shards of ``<out>`` live in the directory ``<out>.shards/`` beside it::

    <out>.shards/.lock          held (flock) by the build using the directory
    <out>.shards/q1-0007.h5     the result of task i1 = 7, format ``armdb.shard/1``

A shard holds the task's local CSRs over all voxels and its SCQD slice::

    /                       attrs: format, build_key, task, n_tasks, urdf_sha256, step_deg,
                            voxel_m, voxel_origin, voxel_shape, grid_shape, armdb_version,
                            created, seconds, host, pid
    /layer23/{indptr,ids}   CSR: voxel -> sorted (q1,q2,q3) ids (q1 = task) whose bodies 1-3 meet it
    /layer45/{indptr,ids}   CSR: voxel -> sorted full-grid ids whose bodies 4..n meet it
    /self                   uint8 per configuration of the q1 slice: self-collision or floor

Datasets are chunked, LZF + shuffle compressed (fast: shards are temporary), with
fletcher32 chunk checksums and a ``sha256`` attribute of their content. A shard is written
under a temporary name and renamed when complete. ``build_key`` hashes everything the
result depends on (shard format, armdb version, robot URDF hash, joint grid values, voxel
grid), so a shard of another build is never reused. Shards are deleted once the database
file is assembled.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
import os
import re
import socket
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .._version import __version__
from ..errors import DatabaseError, first_line
from .store import LAYERS, LIBVER, USERBLOCK, atomic_path, check_heaps, seal_heaps

SHARD_FORMAT = "armdb.shard/1"
SHARD_CHUNK = 1 << 16
_NAME = re.compile(r"^q1-(\d{4,})\.h5$")
_TMP = re.compile(r"^\.q1-\d{4,}\.h5\.tmp-\d+$")


def build_key(urdf_sha256: str, grid, voxels) -> str:
    """Hash of everything a task's result depends on."""
    desc = {"format": SHARD_FORMAT, "armdb_version": __version__, "urdf_sha256": urdf_sha256, "scheme": "raster",
            "step_deg": float(grid.step_deg), "q_deg": [np.asarray(v, dtype=np.float64).tolist() for v in grid.values_deg],
            "voxel_origin": np.asarray(voxels.origin, dtype=np.float64).tolist(), "voxel_edge": float(voxels.edge),
            "voxel_shape": [int(x) for x in voxels.shape], "voxel_order": voxels.order}
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class BuildSpec:
    """Everything a worker needs to run a task, as plain picklable data."""

    robot: object           # the RobotModel (picklable; the worker compiles its own chain)
    urdf_sha256: str        # the model key
    step_deg: float
    voxel_mm: float
    key: str                # build_key of the client's grids; the worker checks it gets the same
    n_tasks: int

    @classmethod
    def of(cls, robot, grid, voxels, voxel_mm: float) -> "BuildSpec":
        return cls(robot, robot.sha256, float(grid.step_deg), float(voxel_mm), build_key(robot.sha256, grid, voxels), grid.shape[0])


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _put(group, name, data):
    data = np.ascontiguousarray(data)
    kw = {}
    if data.size:
        kw = dict(chunks=(min(SHARD_CHUNK, data.size),), fletcher32=True, compression="lzf", shuffle=True)
    d = group.create_dataset(name, data=data, **kw)
    d.attrs["sha256"] = _sha(data)


def write_shard(path: Path, spec: BuildSpec, voxels, task: int, part: dict, seconds: float) -> None:
    """Write one task's result atomically."""
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", libver=LIBVER, userblock_size=USERBLOCK) as f:
            f.attrs.update(format=SHARD_FORMAT, build_key=spec.key, task=int(task), n_tasks=int(spec.n_tasks),
                           urdf_sha256=spec.urdf_sha256, step_deg=spec.step_deg, voxel_m=float(voxels.edge),
                           voxel_origin=np.asarray(voxels.origin, dtype=np.float64),
                           voxel_shape=np.array(voxels.shape), armdb_version=__version__,
                           created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), seconds=float(seconds),
                           host=socket.gethostname(), pid=os.getpid())
            for layer in LAYERS:
                g = f.create_group(layer)
                _put(g, "indptr", np.asarray(part[f"{layer}_indptr"], dtype=np.int64))
                _put(g, "ids", np.asarray(part[f"{layer}_ids"], dtype=np.uint32))
            _put(f, "self", np.asarray(part["self"], dtype=np.uint8))
        seal_heaps(tmp)


_DTYPES = {"layer23/indptr": np.int64, "layer23/ids": np.uint32, "layer45/indptr": np.int64,
           "layer45/ids": np.uint32, "self": np.uint8}


def check_shard(path: Path, key: str, task: int, n_rows: int, slice_size: int, full: bool = True) -> str | None:
    """None if ``path`` is a complete, intact shard of task ``task`` of the build ``key``;
    otherwise what is wrong. ``full`` also reads every dataset to check its sha256."""
    why = check_heaps(path)
    if why is not None:
        return why
    try:
        with h5py.File(path, "r") as f:
            a = f.attrs
            if a.get("format") != SHARD_FORMAT:
                return f"format {a.get('format')!r}, expected {SHARD_FORMAT!r}"
            if a.get("build_key") != key:
                return "belongs to another build (robot, grid, voxels or armdb version differ)"
            if int(a.get("task", -1)) != task:
                return f"holds task {a.get('task')}, expected {task}"
            for name, dt in _DTYPES.items():
                if name not in f:
                    return f"{name} is missing"
                d = f[name]
                if d.dtype != dt or d.ndim != 1:
                    return f"{name} has dtype {d.dtype} / shape {d.shape}"
                if "sha256" not in d.attrs:
                    return f"{name} has no checksum"
            for layer in LAYERS:
                ip, ids = f[f"{layer}/indptr"], f[f"{layer}/ids"]
                if ip.shape != (n_rows + 1,):
                    return f"{layer}/indptr has {ip.shape[0]} entries, expected {n_rows + 1}"
                if ip[0] != 0 or ip[-1] != ids.shape[0]:
                    return f"{layer}/indptr does not match {layer}/ids"
            if f["self"].shape != (slice_size,):
                return f"self has {f['self'].shape[0]} entries, expected {slice_size}"
            if full:
                for name in _DTYPES:
                    d = f[name]
                    h = hashlib.sha256()
                    step = 1 << 24
                    for s in range(0, d.shape[0], step):
                        h.update(np.ascontiguousarray(d[s:s + step]).tobytes())
                    if h.hexdigest() != d.attrs["sha256"]:
                        return f"{name} content does not match its checksum"
                    if name.endswith("indptr") and np.any(np.diff(d[()]) < 0):
                        return f"{name} is not monotonic"
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:
        return f"unreadable ({first_line(e)})"
    return None


class ShardPart:
    """A shard as an assembly part (see store.write_database_parts). Hashes what the
    assembly reads in order, so ``verify()`` checks the shard's checksums for free."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.name = self.path.name
        why = check_heaps(self.path)
        if why is not None:
            raise self._damaged(why)
        try:
            self.f = h5py.File(self.path, "r")
        except (OSError, ValueError, RuntimeError) as e:
            raise self._damaged(e) from None
        self._h: dict[str, hashlib._Hash] = {}
        self._pos: dict[str, int] = {}
        self._unhashed: set[str] = set()

    def _damaged(self, e) -> DatabaseError:
        return DatabaseError(f"shard {self.path}: damaged ({first_line(e)}); "
                             f"rerun with --resume to rebuild it")

    def _read(self, name, sel):
        try:
            return self.f[name][sel]
        except (OSError, KeyError, ValueError, RuntimeError) as e:
            raise self._damaged(e) from None

    def _track(self, name, start, data):
        h = self._h.setdefault(name, hashlib.sha256())
        if self._pos.get(name, 0) != start:
            self._unhashed.add(name)
        h.update(np.ascontiguousarray(data).tobytes())
        self._pos[name] = start + len(data)

    def indptr(self, layer, lo=0, hi=None):
        name = f"{layer}/indptr"
        if lo == 0 and hi is None:
            d = self._read(name, ())
            self._track(name, 0, d)
            return d
        return self._read(name, slice(lo, hi))

    def ids(self, layer, a, b):
        name = f"{layer}/ids"
        d = self._read(name, slice(a, b))
        self._track(name, a, d)
        return d

    def self_slice(self):
        d = self._read("self", ())
        self._track("self", 0, d)
        return d

    def verify(self) -> str | None:
        """None when everything read matched the shard's checksums, else what did not."""
        for name in _DTYPES:
            if name in self._unhashed or name not in self._h:
                continue
            if self._pos[name] != self.f[name].shape[0]:
                continue
            if self._h[name].hexdigest() != self.f[name].attrs.get("sha256"):
                return f"{name} content does not match its checksum"
        return None

    def close(self):
        try:
            self.f.close()
        except Exception:  # noqa: BLE001 - closing a damaged file must not mask the real error
            pass


class ShardDir:
    """The shard directory of one output file, locked while a build uses it."""

    def __init__(self, out: Path):
        out = Path(out)
        self.out = out
        self.dir = out.with_name(out.name + ".shards")
        self._lock = None

    def path(self, task: int) -> Path:
        return self.dir / f"q1-{task:04d}.h5"

    def exists(self) -> bool:
        return self.dir.is_dir()

    @property
    def locked(self) -> bool:
        """Whether this object holds the directory's lock."""
        return self._lock is not None

    def lock(self, create: bool = True) -> bool:
        """Take the directory's lock (again: a no-op); False if the directory does not
        exist and create is False. Raises DatabaseError when another build holds it."""
        if self._lock is not None:
            return True
        if not self.dir.exists():
            if not create:
                return False
            try:
                self.dir.mkdir(parents=True)
            except OSError as e:
                raise DatabaseError(f"{self.dir}: cannot create shard directory ({e.strerror})") from None
        if not self.dir.is_dir():
            raise DatabaseError(f"{self.dir}: exists and is not a directory; remove it")
        try:
            fh = open(self.dir / ".lock", "a+")
        except OSError as e:
            raise DatabaseError(f"{self.dir}: cannot write ({e.strerror})") from None
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            who = fh.read().strip()
            fh.close()
            raise DatabaseError(f"{self.dir}: another build is using it{f' (pid {who})' if who else ''}") from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        self._lock = fh
        self._clean_tmp()
        return True

    def unlock(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def _clean_tmp(self) -> None:
        """Temporary files of killed writers: in the shard directory (we hold its lock) and
        the output's own temporary files whose process is gone."""
        for p in self.dir.iterdir():
            if _TMP.match(p.name):
                p.unlink(missing_ok=True)
        pat = re.compile(rf"^\.{re.escape(self.out.name)}\.tmp-(\d+)$")
        for p in self.out.parent.iterdir():
            m = pat.match(p.name)
            if m and not _alive(int(m.group(1))):
                p.unlink(missing_ok=True)

    def existing(self) -> dict[int, Path]:
        out = {}
        if self.dir.is_dir():
            for p in self.dir.iterdir():
                m = _NAME.match(p.name)
                if m:
                    out[int(m.group(1))] = p
        return out

    def clear(self) -> None:
        for p in self.existing().values():
            p.unlink(missing_ok=True)

    def remove(self) -> None:
        """Delete the shards and the directory (other files in it are left alone)."""
        self.clear()
        if self.dir.is_dir():
            for p in self.dir.iterdir():
                if _TMP.match(p.name):
                    p.unlink(missing_ok=True)
            (self.dir / ".lock").unlink(missing_ok=True)
            self.unlock()
            try:
                self.dir.rmdir()
            except OSError:
                pass
        self.unlock()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def slice_size(grid) -> int:
    return int(math.prod(grid.shape[1:]))
