"""Build orchestration: cut the work into independent tasks (one per q1 value), run them
on threads in the C++ core (or on a Dask cluster), merge in q1 order, write the HDF5 file
atomically.

Where task results go (raster scheme):

* in memory, by default: the parts are kept and the file is assembled from them in
  blocks of voxel rows (no merged copy), so a build needs about the size of its
  uncompressed database in RAM. An interrupted in-memory build leaves nothing behind.
* in shards (``<out>.shards/q1-NNNN.h5``, see shards.py) when ``--resume``, ``--workers``
  or ``--scheduler`` is given, or automatically when the parts would not fit the memory
  budget (estimated from the tasks finished so far; ``ARMDB_BUILD_MEMORY`` bytes, default
  min(8 GB, half the RAM)). Each finished task's shard survives an interruption (SIGINT,
  SIGKILL, a dead worker); ``--resume`` verifies the shards there (attributes, checksums)
  and runs only the missing or bad tasks. The file is assembled from the shards in
  streamed blocks and the shards are deleted. Give ``--resume`` on the first run too if
  you want an in-process build to be resumable.
"""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _core
from ..errors import DatabaseError
from ..grid import JointGrid, VoxelGrid
from ..progress import Progress
from .distributed import check_scheduler, run_on_cluster
from .shards import BuildSpec, ShardDir, ShardPart, check_shard, slice_size, write_shard
from .store import FORMAT, READABLE_FORMATS, MemoryPart, file_attr, file_urdf_sha, write_database, write_database_parts
from .tasks import SCHEMES, raster_task, voxel_sets


def cache_dir() -> Path:
    env = os.environ.get("ARMDB_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armdb"


def _fmt(x: float) -> str:
    return f"{x:g}"


def default_db_path(robot, step_deg: float = 20, voxel_mm: float = 20) -> Path:
    return cache_dir() / f"{robot.sha256[:12]}-s{_fmt(step_deg)}-v{_fmt(voxel_mm)}.h5"


def merge_tasks(parts: list[dict]):
    """Merge task results given in q1 order into (layer23, layer45, scqd)."""
    l23 = _core.merge_csr([(p["layer23_indptr"], p["layer23_ids"]) for p in parts])
    l45 = _core.merge_csr([(p["layer45_indptr"], p["layer45_ids"]) for p in parts])
    scqd = np.concatenate([p["self"] for p in parts]).astype(bool)
    return l23, l45, scqd


def _threads(threads: int) -> int:
    return threads if threads and threads > 0 else (os.cpu_count() or 1)


def compute(robot, grid: JointGrid, voxels: VoxelGrid, scheme: str = "raster", threads: int = 0,
            progress: bool = True):
    """Compute (layer23, layer45, scqd) in memory."""
    if scheme not in SCHEMES:
        raise DatabaseError(f"--scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    T = _threads(threads)
    if scheme == "raster":
        n1 = grid.shape[0]
        parts = [None] * n1

        def keep(i, part, _seconds):
            parts[i] = part
        _run_threads(lambda i: raster_task(robot, grid, voxels, i), range(n1), T, keep,
                     Progress(n1, "build (q1 slices)", progress))
        return merge_tasks(parts)
    # voxel-centric: chunks of voxels, rows in voxel order
    chunk = 256
    starts = list(range(0, voxels.size, chunk))
    parts = [None] * len(starts)

    def keep(k, part, _seconds):
        parts[k] = part
    _run_threads(lambda k: voxel_sets(robot, grid, voxels, np.arange(starts[k], min(starts[k] + chunk, voxels.size)),
                                      scheme),
                 range(len(starts)), T, keep, Progress(len(starts), f"build ({scheme}, voxel chunks)", progress))
    l23 = _stack_rows([(p["layer23_indptr"], p["layer23_ids"]) for p in parts])
    l45 = _stack_rows([(p["layer45_indptr"], p["layer45_ids"]) for p in parts])
    scqd = self_collision(robot, grid, T)
    return l23, l45, scqd


def _stack_rows(parts):
    """Stack CSRs whose rows follow each other."""
    ids = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0, np.uint32)
    offs = np.cumsum([0] + [len(p[1]) for p in parts])
    indptr = np.concatenate([[0]] + [p[0][1:] + o for p, o in zip(parts, offs[:-1])]).astype(np.int64)
    return indptr, ids


def self_collision(robot, grid: JointGrid, threads: int = 0) -> np.ndarray:
    chain = robot.chain
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in grid.shape], indexing="ij"), -1).reshape(-1, len(grid.shape))
    return _core.check_self(chain, np.ascontiguousarray(grid.config_rad(idx)), _threads(threads))


@dataclass
class BuildReport:
    path: Path
    n_tasks: int = 0
    reused: int = 0              # shards kept from an earlier, interrupted build
    computed: int = 0
    sharded: bool = False
    shard_dir: Path | None = None
    redone: dict | None = None   # task -> why its old shard was not reused
    seconds: float = 0.0


def build_database(robot, step_deg: float = 20, voxel_mm: float = 20, out: str | Path | None = None,
                   scheme: str = "raster", threads: int = 0, progress: bool = True, force: bool = False,
                   **kw) -> Path:
    """Build the OCQD and SCQD of ``robot`` and write them to ``out`` (default: the cache).

    Keywords of ``build``: workers, scheduler, resume, memory_budget, voxel_order."""
    return build(robot, step_deg, voxel_mm, out, scheme, threads, progress, force, **kw).path


def build(robot, step_deg: float = 20, voxel_mm: float = 20, out: str | Path | None = None,
          scheme: str = "raster", threads: int = 0, progress: bool = True, force: bool = False,
          workers: int = 0, scheduler: str | None = None, resume: bool = False,
          memory_budget: int | None = None, voxel_order: str = "morton") -> BuildReport:
    """``build_database`` with a report. workers > 0: a local Dask cluster of that many
    processes; scheduler: the address of an existing Dask scheduler; resume: build through
    shards and reuse the valid ones already there; memory_budget: bytes of task results
    kept in memory before switching to shards (default: ``memory_budget_default()``);
    voxel_order: "morton" (default) or "xyz", the x-major ids of format armdb.db/1 (for
    comparisons: the file is still written as armdb.db/2)."""
    grid = JointGrid.for_robot(robot, step_deg)
    voxels = VoxelGrid.for_robot(robot, voxel_mm, voxel_order)
    if voxel_order != "morton" and (workers or scheduler):
        raise DatabaseError("--workers and --scheduler build with Morton voxel ids only")
    if scheme not in SCHEMES:
        raise DatabaseError(f"--scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    if workers is None or workers < 0:
        raise DatabaseError(f"--workers must be >= 0, got {workers}")
    if workers and scheduler:
        raise DatabaseError("give --scheduler (an existing cluster) or --workers (a local one), not both")
    if scheme != "raster" and (workers or scheduler or resume):
        raise DatabaseError("--resume, --workers and --scheduler build per q1 slice and need --scheme raster")
    if scheduler:
        check_scheduler(scheduler)
    path = Path(out) if out is not None else default_db_path(robot, step_deg, voxel_mm)
    check_target(path, robot, force)
    t0 = time.perf_counter()
    if scheme != "raster":
        l23, l45, scqd = compute(robot, grid, voxels, scheme, threads, progress)
        write_database(path, robot, grid, voxels, l23, l45, scqd, scheme, time.perf_counter() - t0)
        return BuildReport(path, seconds=time.perf_counter() - t0)
    rep = _build_raster(robot, grid, voxels, voxel_mm, path, threads, progress, workers, scheduler, resume,
                        memory_budget_default() if memory_budget is None else memory_budget, t0)
    rep.seconds = time.perf_counter() - t0
    return rep


def memory_budget_default() -> int:
    """Bytes of task results an in-memory build may hold: $ARMDB_BUILD_MEMORY, else
    min(8 GB, half the machine's RAM)."""
    env = os.environ.get("ARMDB_BUILD_MEMORY")
    if env:
        try:
            return int(float(env))
        except ValueError:
            raise DatabaseError(f"ARMDB_BUILD_MEMORY must be a number of bytes, got {env!r}") from None
    try:
        ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        ram = 16 << 30
    return int(min(8 << 30, ram // 2))


def _note(msg: str, progress: bool) -> None:
    if progress:
        sys.stderr.write(msg + "\n")
        sys.stderr.flush()


class _Collector:
    """Receives finished task results in the client: keeps them in memory, or writes
    shards (from the start, or once the memory budget would be exceeded)."""

    def __init__(self, spec, voxels, shards, budget: int, n_tasks: int, progress: bool):
        self.spec, self.voxels, self.shards, self.budget = spec, voxels, shards, budget
        self.n_tasks, self.progress = n_tasks, progress
        self.mem: dict[int, MemoryPart] = {}
        self.bytes = 0
        self.seen = 0
        self.sharded = shards.locked

    def __call__(self, i: int, part: dict, seconds: float) -> None:
        self.seen += 1
        if not self.sharded:
            mp = MemoryPart(part)
            nb = mp.nbytes
            est = (self.bytes + nb) / self.seen * self.n_tasks
            if est > self.budget:
                self.shards.lock()
                self.shards.clear()
                self.sharded = True
                _note(f"note: the task results would take about {est / 1e9:.1f} GB (budget {self.budget / 1e9:.1f} GB); "
                      f"building through shards in {self.shards.dir} (resumable with --resume)", self.progress)
                for j, p in sorted(self.mem.items()):
                    write_shard(self.shards.path(j), self.spec, self.voxels, j, p.as_dict(), 0.0)
                self.mem.clear()
                self.bytes = 0
            else:
                self.mem[i] = mp
                self.bytes += nb
                return
        write_shard(self.shards.path(i), self.spec, self.voxels, i, part, seconds)


def _build_raster(robot, grid, voxels, voxel_mm, path, threads, progress, workers, scheduler, resume, budget, t0):
    spec = BuildSpec.of(robot, grid, voxels, voxel_mm)
    n1 = grid.shape[0]
    rep = BuildReport(path, n_tasks=n1)
    shards = ShardDir(path)
    rep.shard_dir = shards.dir
    kept: dict[int, Path] = {}
    try:
        if workers or scheduler or resume:
            shards.lock()
            if resume:
                kept = _valid_shards(shards, spec, grid, voxels, rep, progress)
            else:
                shards.clear()
        todo = [i for i in range(n1) if i not in kept]
        rep.reused, rep.computed = len(kept), len(todo)
        col = _Collector(spec, voxels, shards, budget, n1, progress)
        bar = Progress(len(todo), "build (q1 slices)", progress)
        if workers or scheduler:
            run_on_cluster(spec, todo, shards.path, scheduler=scheduler, workers=workers,
                           on_done=lambda s: bar.advance())
        else:
            _run_threads(lambda i: raster_task(robot, grid, voxels, i), todo, _threads(threads), col, bar)
        rep.sharded = shards.locked
        if shards.locked:
            _assemble_shards(robot, grid, voxels, path, shards, t0, progress)
            shards.remove()
        else:
            _assemble(robot, grid, voxels, path, [col.mem[i] for i in range(n1)], t0, progress)
            col.mem.clear()
            _discard_stale_shards(path)
    finally:
        shards.unlock()
    return rep


def _valid_shards(shards, spec, grid, voxels, rep, progress) -> dict:
    """--resume: the shards left by an earlier run that pass their checks (q1 index ->
    path); the others are deleted and recorded in ``rep.redone``."""
    n1 = grid.shape[0]
    kept: dict[int, Path] = {}
    old = shards.existing()
    rep.redone = {}
    if old:
        bar = Progress(len(old), "verify shards", progress)
        for i, p in sorted(old.items()):
            why = check_shard(p, spec.key, i, voxels.size, slice_size(grid)) if i < n1 else "out of range"
            if why is None:
                kept[i] = p
            else:
                rep.redone[i] = why
                p.unlink(missing_ok=True)
            bar.advance()
    msg = f"resume: {len(kept)} of {n1} shards in {shards.dir} are valid, {n1 - len(kept)} tasks to run"
    if rep.redone:
        why = "; ".join(f"q1-{i:04d} {w}" for i, w in sorted(rep.redone.items())[:3])
        msg += f" ({len(rep.redone)} rejected: {why}{' …' if len(rep.redone) > 3 else ''})"
    _note(msg, progress)
    return kept


def _assemble_shards(robot, grid, voxels, path, shards, t0, progress):
    parts = []
    try:
        for i in range(grid.shape[0]):
            p = shards.path(i)
            if not p.exists():
                raise DatabaseError(f"shard {p} is missing after its task finished; rerun with --resume")
            parts.append(ShardPart(p))
        _assemble(robot, grid, voxels, path, parts, t0, progress)
    finally:
        for p in parts:
            p.close()


def _assemble(robot, grid, voxels, path, parts, t0, progress):
    bar = Progress(2 * voxels.size, "assemble (voxel rows)", progress)

    def check():
        for p in parts:
            why = p.verify() if hasattr(p, "verify") else None
            if why is not None:
                p.close()
                p.path.unlink(missing_ok=True)
                raise DatabaseError(f"shard {p.path}: {why}; it was removed, rerun with --resume to rebuild it")

    write_database_parts(path, robot, grid, voxels, parts, "raster", time.perf_counter() - t0,
                         on_block=lambda layer, n: bar.advance(n), before_commit=check)


def _discard_stale_shards(path: Path) -> None:
    """After a complete build, shards of an earlier build of the same file are obsolete."""
    sd = ShardDir(path)
    if not sd.exists():
        return
    try:
        sd.lock(create=False)
    except DatabaseError:
        return                  # another build is using it
    sd.remove()


def _run_threads(fn, todo, T, collect, bar):
    """Run fn(i) for i in todo on T threads (the C++ core releases the GIL), at most T + 1
    results waiting at a time, handing each finished result to ``collect(i, part, seconds)``
    in the calling thread."""
    def task(i):
        t = time.perf_counter()
        return i, fn(i), time.perf_counter() - t

    pending = list(todo)
    with ThreadPoolExecutor(T) as ex:
        running = set()
        try:
            while pending or running:
                while pending and len(running) < T + 1:
                    running.add(ex.submit(task, pending.pop(0)))
                done, running = wait(running, timeout=0.2, return_when=FIRST_COMPLETED)
                for fut in done:
                    collect(*fut.result())
                    bar.advance()
        except BaseException:
            for f in running:
                f.cancel()
            raise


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
    """The cached database for these parameters, built on first use, and built again when
    the cached file has an older format (it stays readable, but reads slower)."""
    path = default_db_path(robot, step_deg, voxel_mm)
    old = path.exists() and file_attr(path, "format") in set(READABLE_FORMATS) - {FORMAT}
    if old and progress:
        print(f"{path.name}: cached in an older format; building it again", file=sys.stderr, flush=True)
    if old or not path.exists():
        build_database(robot, step_deg, voxel_mm, path, threads=threads, progress=progress)
    return path
