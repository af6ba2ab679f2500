"""Build orchestration: cut the work into independent tasks (one per q1 value, or one per
q2 value of the stored q1 slice: tasks.Layout), run them on threads in the C++ core (or on
a Dask cluster), merge in task order, write the HDF5 file atomically.

Where task results go (raster scheme):

* in memory, by default: the parts are kept and the file is assembled from them in
  blocks of voxel rows (no merged copy), so a build needs about the size of its
  uncompressed database in RAM. An interrupted in-memory build leaves nothing behind.
* in shards (``<out>.shards/q1-NNNN.h5``, see shards.py) when ``--resume``, ``--workers``
  or ``--scheduler`` is given, or automatically when the parts would not fit the memory
  budget (estimated from the tasks finished so far; ``ARMDB_BUILD_MEMORY`` bytes, default
  ``memory_budget_default``). Each finished task's shard survives an interruption (SIGINT,
  SIGTERM, SIGKILL, a dead worker); ``--resume`` verifies the shards there (attributes,
  checksums) and runs only the missing or bad tasks. The file is assembled from the shards
  in streamed blocks and the shards are deleted. Give ``--resume`` on the first run too if
  you want an in-process build to be resumable.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _core
from ..errors import DatabaseError, Interrupted
from ..grid import JointGrid, VoxelGrid
from ..model.compile import build_chain
from ..progress import Progress
from .cache import default_db_path, default_layout
from .distributed import check_scheduler, run_on_cluster
from .interrupt import Interrupt, hold_tasks, interruptible, trace
from .shards import BuildSpec, ShardDir, ShardPart, check_shard, write_shard
from .store import MemoryPart, check_storage, file_urdf_sha, write_database, write_database_parts
from .tasks import SCHEMES, Layout, raster_task, self_task, voxel_sets


def merge_tasks(parts: list[dict]):
    """Merge task results given in q1 order into (layer23, layer45, scqd)."""
    l23 = _core.merge_csr([(p["layer23_indptr"], p["layer23_ids"]) for p in parts])
    l45 = _core.merge_csr([(p["layer45_indptr"], p["layer45_ids"]) for p in parts])
    scqd = np.concatenate([p["self"] for p in parts]).astype(bool)
    return l23, l45, scqd


def _threads(threads: int) -> int:
    return threads if threads and threads > 0 else (os.cpu_count() or 1)


def compute(robot, grid: JointGrid, voxels: VoxelGrid, scheme: str = "raster", threads: int = 0,
            progress: bool = True, intr: Interrupt | None = None):
    """Compute (layer23, layer45, scqd) in memory."""
    if scheme not in SCHEMES:
        raise DatabaseError(f"--scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    intr = intr or Interrupt()
    chain = build_chain(robot, voxels.edge)
    T = _threads(threads)
    if scheme == "raster":
        n1 = grid.shape[0]
        parts = [None] * n1

        def keep(i, part, _seconds):
            parts[i] = part
        _run_threads(lambda i, cancel: raster_task(robot, grid, voxels, i, chain, cancel), range(n1), T, keep,
                     Progress(n1, "build (q1 slices)", progress), intr)
        return merge_tasks(parts)
    # voxel-centric: chunks of voxels, rows in voxel order
    chunk = 256
    starts = list(range(0, voxels.size, chunk))
    parts = [None] * len(starts)

    def keep(k, part, _seconds):
        parts[k] = part
    _run_threads(lambda k, cancel: voxel_sets(robot, grid, voxels, np.arange(starts[k], min(starts[k] + chunk, voxels.size)),
                                              scheme, chain, cancel),
                 range(len(starts)), T, keep, Progress(len(starts), f"build ({scheme}, voxel chunks)", progress), intr)
    l23 = _stack_rows([(p["layer23_indptr"], p["layer23_ids"]) for p in parts])
    l45 = _stack_rows([(p["layer45_indptr"], p["layer45_ids"]) for p in parts])
    scqd = self_collision(robot, grid, robot.chain, T, intr)
    return l23, l45, scqd


def _stack_rows(parts):
    """Stack CSRs whose rows follow each other."""
    ids = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0, np.uint32)
    offs = np.cumsum([0] + [len(p[1]) for p in parts])
    indptr = np.concatenate([[0]] + [p[0][1:] + o for p, o in zip(parts, offs[:-1])]).astype(np.int64)
    return indptr, ids


def self_collision(robot, grid: JointGrid, chain=None, threads: int = 0, intr: Interrupt | None = None) -> np.ndarray:
    """The SCQD (bool, flat over the grid in C order), one q1 slice per task."""
    chain = chain or robot.chain
    out = np.zeros(grid.shape, dtype=bool)

    def keep(i, flags, _seconds):
        out[i] = flags.reshape(grid.shape[1:]).astype(bool)
    _run_threads(lambda i, cancel: self_task(robot, grid, i, chain, cancel), range(grid.shape[0]), _threads(threads),
                 keep, Progress(grid.shape[0], "self-collision (q1 slices)", False), intr or Interrupt())
    return out.ravel()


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

    Keywords of ``build``: workers, scheduler, resume, memory_budget, voxel_order, layout, slice_index, storage."""
    return build(robot, step_deg, voxel_mm, out, scheme, threads, progress, force, **kw).path


def build(robot, step_deg: float = 20, voxel_mm: float = 20, out: str | Path | None = None,
          scheme: str = "raster", threads: int = 0, progress: bool = True, force: bool = False,
          workers: int = 0, scheduler: str | None = None, resume: bool = False,
          memory_budget: int | None = None, voxel_order: str = "morton", layout: str | None = None,
          slice_index: int | None = None, storage: str = "auto") -> BuildReport:
    """``build_database`` with a report. workers > 0: a local Dask cluster of that many
    processes; scheduler: the address of an existing Dask scheduler; resume: build through
    shards and reuse the valid ones already there; memory_budget: bytes of task results
    kept in memory before switching to shards (default: ``memory_budget_default()``);
    voxel_order: "morton" (default) or "xyz", the x-major ids of format armdb.db/1 (for
    comparisons: the file is still written in the current format); layout: "full" or
    "q1-slice" (tasks.Layout; slice_index: the q1 index stored, default the middle one;
    layout None: ``default_layout``); storage: of the OCQD ids, "deflate" (compressed),
    "plain" (uncompressed, read from a memory map) or "auto" (plain up to
    store.PLAIN_MAX_BYTES of ids: store.py)."""
    layout = layout or default_layout(robot, step_deg, voxel_mm)
    grid = JointGrid.for_robot(robot, step_deg)
    voxels = VoxelGrid.for_robot(robot, voxel_mm, voxel_order)
    lay = Layout.choose(layout, robot, grid, slice_index)
    if lay.sliced and scheme != "raster":
        raise DatabaseError(f"--layout {layout} builds with --scheme raster only")
    if voxel_order != "morton" and (workers or scheduler):
        raise DatabaseError("--workers and --scheduler build with Morton voxel ids only")
    if scheme not in SCHEMES:
        raise DatabaseError(f"--scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    check_storage(storage)
    if workers is None or workers < 0:
        raise DatabaseError(f"--workers must be >= 0, got {workers}")
    if workers and scheduler:
        raise DatabaseError("give --scheduler (an existing cluster) or --workers (a local one), not both")
    if scheme != "raster" and (workers or scheduler or resume):
        raise DatabaseError("--resume, --workers and --scheduler build per q1 slice and need --scheme raster")
    if scheduler:
        check_scheduler(scheduler)
    path = Path(out) if out is not None else default_db_path(robot, step_deg, voxel_mm, layout)
    check_target(path, robot, force)
    t0 = time.perf_counter()
    with interruptible() as intr:
        if scheme != "raster":
            try:
                l23, l45, scqd = compute(robot, grid, voxels, scheme, threads, progress, intr)
                intr.check()
            except Interrupted as e:
                raise Interrupted(f"{e}; nothing was kept (voxel-centric schemes build in memory)") from None
            write_database(path, robot, grid, voxels, l23, l45, scqd, scheme, time.perf_counter() - t0, storage)
            return BuildReport(path, seconds=time.perf_counter() - t0)
        job = _Job(robot, grid, voxels, voxel_mm, path, _threads(threads), progress, workers, scheduler, resume,
                   memory_budget_default(lay.kind) if memory_budget is None else memory_budget, t0, intr, lay,
                   storage)
        rep = _build_raster(job)
    rep.seconds = time.perf_counter() - t0
    return rep


SLICE_MEMORY = 512 << 20


def memory_budget_default(layout: str = "full") -> int:
    """Bytes of task results an in-memory build may hold: $ARMDB_BUILD_MEMORY, else
    min(8 GB, half the machine's RAM); for the q1-slice layout min(512 MB, a quarter of the
    RAM): its builds are short, spilling their results to shards costs little and keeps
    them within about 1 GB (BENCHMARKS.md)."""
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
    return int(min(SLICE_MEMORY, ram // 4) if layout == "q1-slice" else min(8 << 30, ram // 2))


def _note(msg: str, progress: bool) -> None:
    if progress:
        sys.stderr.write(msg + "\n")
        sys.stderr.flush()


@dataclass
class _Job:
    """One raster build: what to build, where, and how."""
    robot: object
    grid: JointGrid
    voxels: VoxelGrid
    voxel_mm: float
    path: Path
    threads: int
    progress: bool
    workers: int
    scheduler: str | None
    resume: bool
    budget: int
    t0: float
    intr: Interrupt
    layout: Layout
    storage: str

    @property
    def n_tasks(self) -> int:
        return self.layout.n_tasks(self.grid)

    def task(self, chain):
        """fn(t, cancel) computing task t in this process."""
        return lambda t, cancel: self.layout.run(self.robot, self.grid, self.voxels, t, chain, cancel, compact=True)

    def label(self) -> str:
        if self.layout.sliced:
            return f"build (q2 rows of the q1 = {self.grid.values_deg[0][self.layout.slice]:g} deg slice)"
        return "build (q1 slices)"


class _Collector:
    """Receives finished task results in the client: keeps them in memory, or writes
    shards (from the start, or once the memory budget would be exceeded)."""

    def __init__(self, spec, job: _Job, shards):
        self.spec, self.voxels, self.shards, self.budget = spec, job.voxels, shards, job.budget
        self.n_tasks, self.progress, self.intr = job.n_tasks, job.progress, job.intr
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
                    write_shard(self.shards.path(j), self.spec, self.voxels, j, p.as_dict(), 0.0, self.intr)
                    del self.mem[j]
                self.bytes = 0
            else:
                self.mem[i] = mp
                self.bytes += nb
                return
        write_shard(self.shards.path(i), self.spec, self.voxels, i, part, seconds, self.intr)


def _build_raster(job: _Job) -> BuildReport:
    spec = BuildSpec.of(job.robot, job.grid, job.voxels, job.voxel_mm, job.layout)
    n1 = job.n_tasks
    rep = BuildReport(job.path, n_tasks=n1)
    shards = ShardDir(job.path, job.layout.task_axis)
    rep.shard_dir = shards.dir
    try:
        kept = {}
        if job.workers or job.scheduler or job.resume:
            shards.lock()
            if job.resume:
                kept = _verify_shards(job, spec, shards, rep)
            else:
                shards.clear()
        todo = [i for i in range(n1) if i not in kept]
        rep.reused, rep.computed = len(kept), len(todo)
        col = _Collector(spec, job, shards)
        bar = Progress(len(todo), job.label(), job.progress)
        if job.workers or job.scheduler:
            run_on_cluster(spec, todo, shards.path, scheduler=job.scheduler, workers=job.workers,
                           on_done=lambda s: bar.advance(), intr=job.intr,
                           cancel_marker=shards.cancel_marker)
        else:
            _run_threads(job.task(build_chain(job.robot, job.voxels.edge)), todo, job.threads, col, bar, job.intr)
        rep.sharded = shards.locked
        if shards.locked:
            _assemble_shards(job, shards)
        else:
            _assemble(job, [col.mem[i] for i in range(n1)])
            col.mem.clear()
            _discard_stale_shards(job.path)
    except Interrupted as e:
        raise Interrupted(f"{e}; {_what_was_kept(shards)}") from None
    finally:
        shards.unlock()
    return rep


def _what_was_kept(shards: ShardDir) -> str:
    n = len(shards.existing()) if shards.locked else 0
    if n:
        return f"{n} finished shards kept in {shards.dir}; rerun with --resume to continue"
    if shards.locked:
        return "no task had finished; rerun with --resume to continue"
    return "nothing was kept (an in-memory build: give --resume to keep finished tasks as shards)"


def _verify_shards(job: _Job, spec, shards: ShardDir, rep: BuildReport) -> dict[int, Path]:
    """The valid shards an earlier build left (the others are deleted, the reasons kept in rep.redone)."""
    n1 = job.n_tasks
    old = shards.existing()
    kept: dict[int, Path] = {}
    rep.redone = {}
    if old:
        job.intr.pause("verify")
        bar = Progress(len(old), "verify shards", job.progress)
        for i, p in sorted(old.items()):
            job.intr.check()
            why = (check_shard(p, spec.key, i, job.voxels.size, job.layout.self_size(job.grid), poll=job.intr.check)
                   if i < n1 else "out of range")
            if why is None:
                kept[i] = p
            else:
                rep.redone[i] = why
                p.unlink(missing_ok=True)
            bar.advance()
    msg = f"resume: {len(kept)} of {n1} shards in {shards.dir} are valid, {n1 - len(kept)} tasks to run"
    if rep.redone:
        why = "; ".join(f"{shards.path(i).stem} {w}" for i, w in sorted(rep.redone.items())[:3])
        msg += f" ({len(rep.redone)} rejected: {why}{' …' if len(rep.redone) > 3 else ''})"
    _note(msg, job.progress)
    return kept


def _assemble_shards(job: _Job, shards: ShardDir) -> None:
    parts = []
    try:
        for i in range(job.n_tasks):
            p = shards.path(i)
            if not p.exists():
                raise DatabaseError(f"shard {p} is missing after its task finished; rerun with --resume")
            parts.append(ShardPart(p))
        _assemble(job, parts)
    finally:
        for p in parts:
            p.close()
    shards.remove()


def _assemble(job: _Job, parts) -> None:
    bar = Progress(2 * job.voxels.size, "assemble (voxel rows)", job.progress)

    def check():
        for p in parts:
            why = p.verify() if hasattr(p, "verify") else None
            if why is not None:
                p.close()
                p.path.unlink(missing_ok=True)
                raise DatabaseError(f"shard {p.path}: {why}; it was removed, rerun with --resume to rebuild it")

    def block(layer, n):
        bar.advance(n)
        trace(f"assembled {layer} block of {n} rows")
        job.intr.pause("assemble")
        job.intr.check()

    job.intr.check()
    write_database_parts(job.path, job.robot, job.grid, job.voxels, parts, "raster", time.perf_counter() - job.t0,
                         on_block=block, before_commit=check, layout=job.layout, storage=job.storage)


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


def _run_threads(fn, todo, T, collect, bar, intr: Interrupt) -> None:
    """Run fn(i, cancel) for i in todo on T threads (the C++ core releases the GIL and polls
    the _core.Cancel ``cancel``), at most T + 1 results computed and not yet collected,
    handing each to ``collect(i, part, seconds)`` in the calling thread, which checks
    ``intr`` between results. However it ends, the running tasks are cancelled and their
    threads joined: queue.SimpleQueue and a private flag, not concurrent.futures, whose
    locks a KeyboardInterrupt can leave held (see interrupt.py)."""
    todo = list(todo)
    cancel = _core.Cancel()
    hold_tasks(cancel)
    jobs, results = queue.SimpleQueue(), queue.SimpleQueue()
    for i in todo:
        jobs.put(i)
    slots = threading.Semaphore(T + 1)
    threads = [threading.Thread(target=_worker, args=(fn, jobs, results, slots, cancel), daemon=True,
                                name=f"armdb-build-{k}") for k in range(min(T, len(todo)))]
    for t in threads:
        t.start()
    try:
        for _ in todo:
            i, part, seconds, err = _next_result(results, threads, intr)
            if err is not None:
                raise err
            collect(i, part, seconds)
            bar.advance()
            slots.release()
        intr.check()
    finally:
        cancel.set()
        for _ in threads:
            slots.release()
        for t in threads:
            t.join(timeout=30)


def _worker(fn, jobs, results, slots, cancel) -> None:
    while True:
        slots.acquire()
        if cancel.is_set:
            return
        try:
            i = jobs.get_nowait()
        except queue.Empty:
            return
        t = time.perf_counter()
        trace(f"task {i} start")
        try:
            part = fn(i, cancel)
        except _core.Cancelled:
            trace(f"task {i} cancelled after {time.perf_counter() - t:.2f} s")
            return
        except BaseException as e:  # noqa: BLE001 - handed to the calling thread, which raises it
            results.put((i, None, 0.0, e))
            return
        trace(f"task {i} done")
        results.put((i, part, time.perf_counter() - t, None))


def _next_result(results, threads, intr: Interrupt):
    while True:
        intr.check()
        try:
            return results.get(timeout=0.1)
        except queue.Empty:
            if not any(t.is_alive() for t in threads):
                try:
                    return results.get_nowait()
                except queue.Empty:
                    raise DatabaseError("the build threads stopped before finishing their tasks") from None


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
