"""HDF5 database file, format ``armdb.db/1``.

/                       attrs: format, armdb_version, created, robot_name, urdf_sha256,
                        step_deg, voxel_m, scheme, build_seconds
/robot/urdf             the URDF text it was built from
/grid/q1 … /grid/qn     joint values, degrees
/grid/voxels            attrs origin (m), edge (m), shape
/scqd                   self-collision and floor configurations, packed bits (np.packbits, C order)
/layer23/{indptr,ids}   CSR: voxel -> sorted (q1,q2,q3) ids whose bodies 1-3 meet it
/layer45/{indptr,ids}   CSR: voxel -> sorted full-grid ids whose bodies 4..n meet it

Every dataset is chunked, compressed (shuffle + gzip) and carries HDF5's fletcher32 chunk
checksums, so a damaged chunk fails on read; each also has a ``sha256`` attribute of its
whole content, which ``verify`` (``armdb info``) recomputes. Files are written under a
temporary name and renamed when complete.
"""

from __future__ import annotations

import hashlib
import os
import time
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..errors import DatabaseError
from ..grid import JointGrid, VoxelGrid

FORMAT = "armdb.db/1"
CHUNK = 1 << 12   # 4 Ki elements: a scene decompresses little it does not need (BENCHMARKS.md)


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _put(group, name: str, data: np.ndarray, compress: bool = True):
    data = np.ascontiguousarray(data)
    kw = {}
    if data.size:
        kw = dict(chunks=(min(CHUNK, data.size),), fletcher32=True)
        if compress:
            kw.update(compression="gzip", compression_opts=1, shuffle=True)
    d = group.create_dataset(name, data=data, **kw)
    d.attrs["sha256"] = _sha(data)
    return d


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


def write_database(path: Path, robot, grid: JointGrid, voxels: VoxelGrid, layer23, layer45,
                   scqd: np.ndarray, scheme: str, build_seconds: float) -> None:
    """Write a complete database atomically. layer23/layer45: (indptr, ids); scqd: bool over the grid."""
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs.update(format=FORMAT, armdb_version=__version__,
                           created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                           robot_name=robot.name, urdf_sha256=robot.sha256, step_deg=grid.step_deg,
                           voxel_m=voxels.edge, scheme=scheme, build_seconds=float(build_seconds))
            f.create_group("robot").create_dataset("urdf", data=robot.urdf_text)
            g = f.create_group("grid")
            for i, v in enumerate(grid.values_deg):
                _put(g, f"q{i + 1}", np.asarray(v, dtype=np.float64), compress=False)
            vd = g.create_dataset("voxels", data=np.zeros(0, dtype=np.uint8))
            vd.attrs.update(origin=voxels.origin, edge=voxels.edge, shape=np.array(voxels.shape))
            _put(f, "scqd", np.packbits(np.asarray(scqd, dtype=bool).ravel()))
            f["scqd"].attrs["count"] = int(np.count_nonzero(scqd))
            for name, (indptr, ids) in (("layer23", layer23), ("layer45", layer45)):
                grp = f.create_group(name)
                _put(grp, "indptr", np.asarray(indptr, dtype=np.int64))
                _put(grp, "ids", np.asarray(ids, dtype=np.uint32))


def file_urdf_sha(path: Path) -> str | None:
    """The robot hash of an existing armdb file, or None when it is not one."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format", None) is None:
                return None
            return str(f.attrs.get("urdf_sha256", ""))
    except (OSError, ValueError):
        return None


DATASETS = ("grid/q1", "scqd", "layer23/indptr", "layer23/ids", "layer45/indptr", "layer45/ids")


def verify_checksums(f: h5py.File) -> dict[str, str]:
    """Read every dataset whole; 'ok' or what is wrong, per dataset."""
    out = {}
    names = [n for n in DATASETS if n in f] + [f"grid/q{i}" for i in range(2, 10) if f"grid/q{i}" in f]
    for name in names:
        try:
            data = f[name][()]
        except OSError as e:
            out[name] = f"damaged ({str(e).splitlines()[0]})"
            continue
        want = f[name].attrs.get("sha256")
        out[name] = "ok" if want == _sha(data) else "content hash mismatch"
    return out
