"""Build orchestration: cut the work into independent tasks (one per q1 value), run them
on threads in the C++ core, merge in q1 order, write the HDF5 file atomically."""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .. import _core
from ..errors import DatabaseError
from ..exact import make_chain
from ..grid import JointGrid, VoxelGrid
from ..progress import Progress
from .store import file_urdf_sha, write_database

SCHEMES = {"raster": None, "1-23-45": 0, "1-234-5": 1, "brute": 2}


def cache_dir() -> Path:
    env = os.environ.get("ARMDB_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armdb"


def _fmt(x: float) -> str:
    return f"{x:g}"


def default_db_path(robot, step_deg: float = 20, voxel_mm: float = 20) -> Path:
    return cache_dir() / f"{robot.sha256[:12]}-s{_fmt(step_deg)}-v{_fmt(voxel_mm)}.h5"


def raster_task(robot, grid: JointGrid, voxels: VoxelGrid, i1: int, chain=None) -> dict:
    """One independent task: every configuration with q1 index i1 (local CSRs + SCQD slice)."""
    chain = chain or make_chain(robot)
    return _core.raster_task(chain, list(grid.values_rad), voxels.origin, voxels.edge, voxels.shape, int(i1))


def merge_tasks(parts: list[dict]):
    """Merge task results given in q1 order into (layer23, layer45, scqd)."""
    l23 = _core.merge_csr([(p["layer23_indptr"], p["layer23_ids"]) for p in parts])
    l45 = _core.merge_csr([(p["layer45_indptr"], p["layer45_ids"]) for p in parts])
    scqd = np.concatenate([p["self"] for p in parts]).astype(bool)
    return l23, l45, scqd


def voxel_sets(robot, grid: JointGrid, voxels: VoxelGrid, voxel_ids, scheme: str, chain=None) -> dict:
    """Voxel-centric collision sets of the given voxels with one of the paper's schemes."""
    chain = chain or make_chain(robot)
    return _core.voxel_task(chain, list(grid.values_rad), voxels.origin, voxels.edge, voxels.shape,
                            np.asarray(voxel_ids, dtype=np.int64), SCHEMES[scheme])


def _threads(threads: int) -> int:
    return threads if threads and threads > 0 else (os.cpu_count() or 1)


def compute(robot, grid: JointGrid, voxels: VoxelGrid, scheme: str = "raster", threads: int = 0,
            progress: bool = True):
    """Compute (layer23, layer45, scqd) in memory."""
    if scheme not in SCHEMES:
        raise DatabaseError(f"--scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    chain = make_chain(robot)
    T = _threads(threads)
    if scheme == "raster":
        n1 = grid.shape[0]
        bar = Progress(n1, "build (q1 slices)", progress)
        parts = [None] * n1
        with ThreadPoolExecutor(T) as ex:
            futs = {ex.submit(raster_task, robot, grid, voxels, i, chain): i for i in range(n1)}
            try:
                for fut, i in futs.items():
                    parts[i] = _wait(fut)
                    bar.advance()
            except BaseException:
                for f in futs:
                    f.cancel()
                raise
        return merge_tasks(parts)
    # voxel-centric: chunks of voxels, rows in voxel order
    chunk = 256
    starts = list(range(0, voxels.size, chunk))
    bar = Progress(len(starts), f"build ({scheme}, voxel chunks)", progress)
    parts = [None] * len(starts)
    with ThreadPoolExecutor(T) as ex:
        futs = {ex.submit(voxel_sets, robot, grid, voxels, np.arange(s, min(s + chunk, voxels.size)), scheme, chain): k
                for k, s in enumerate(starts)}
        try:
            for fut, k in futs.items():
                parts[k] = _wait(fut)
                bar.advance()
        except BaseException:
            for f in futs:
                f.cancel()
            raise
    l23 = _stack_rows([(p["layer23_indptr"], p["layer23_ids"]) for p in parts])
    l45 = _stack_rows([(p["layer45_indptr"], p["layer45_ids"]) for p in parts])
    scqd = self_collision(robot, grid, chain, T)
    return l23, l45, scqd


def _wait(fut):
    while True:
        try:
            return fut.result(timeout=0.2)
        except TimeoutError:
            continue


def _stack_rows(parts):
    """Stack CSRs whose rows follow each other."""
    ids = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0, np.uint32)
    offs = np.cumsum([0] + [len(p[1]) for p in parts])
    indptr = np.concatenate([[0]] + [p[0][1:] + o for p, o in zip(parts, offs[:-1])]).astype(np.int64)
    return indptr, ids


def self_collision(robot, grid: JointGrid, chain=None, threads: int = 0) -> np.ndarray:
    chain = chain or make_chain(robot)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in grid.shape], indexing="ij"), -1).reshape(-1, len(grid.shape))
    return _core.check_self(chain, np.ascontiguousarray(grid.config_rad(idx)), _threads(threads))


def build_database(robot, step_deg: float = 20, voxel_mm: float = 20, out: str | Path | None = None,
                   scheme: str = "raster", threads: int = 0, progress: bool = True, force: bool = False) -> Path:
    """Build the OCQD and SCQD of ``robot`` and write them to ``out`` (default: the cache)."""
    grid = JointGrid.for_robot(robot, step_deg)
    voxels = VoxelGrid.for_robot(robot, voxel_mm)
    if scheme not in SCHEMES:
        raise DatabaseError(f"--scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    path = Path(out) if out is not None else default_db_path(robot, step_deg, voxel_mm)
    check_target(path, robot, force)
    t0 = time.perf_counter()
    l23, l45, scqd = compute(robot, grid, voxels, scheme, threads, progress)
    write_database(path, robot, grid, voxels, l23, l45, scqd, scheme, time.perf_counter() - t0)
    return path


def check_target(path: Path, robot, force: bool) -> None:
    """Refuse unwritable targets and existing files that are not this robot's database."""
    if path.is_dir():
        raise DatabaseError(f"{path}: is a directory; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DatabaseError(f"{path.parent}: cannot create directory ({e.strerror})") from None
    if not os.access(path.parent, os.W_OK):
        raise DatabaseError(f"{path.parent}: directory is not writable")
    if path.exists() and not force:
        sha = file_urdf_sha(path)
        if sha is None:
            raise DatabaseError(f"{path}: exists and is not an armdb database; remove it or pass --force")
        if sha != robot.sha256:
            raise DatabaseError(f"{path}: exists and holds a database of another robot; remove it or pass --force")
        if not os.access(path, os.W_OK):
            raise DatabaseError(f"{path}: is not writable")


def ensure_db(robot, step_deg: float = 20, voxel_mm: float = 20, progress: bool = True, threads: int = 0) -> Path:
    """The cached database for these parameters, built on first use."""
    path = default_db_path(robot, step_deg, voxel_mm)
    if not path.exists():
        build_database(robot, step_deg, voxel_mm, path, threads=threads, progress=progress)
    return path
