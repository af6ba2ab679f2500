"""Build tasks on a Dask cluster: an existing one (``--scheduler tcp://HOST:PORT``) or a
local one started for the build (``--workers N``: processes, one thread each).

Each task gets plain data (a ``BuildSpec``: the RobotModel, step, voxel edge, build key),
makes its grids and compiles the chain on the worker (once per worker process), runs
the q1 slice and writes its shard into the shard directory. The workers therefore need
armdb installed and the shard directory on a filesystem they share with the client (for a
local cluster it is the same machine). A worker that dies is replaced and its task rerun
by Dask; a task that kills its workers too often, or fails, stops the build with a one-line
error and leaves the finished shards for ``--resume``.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
import uuid
from pathlib import Path

from .. import _core
from ..errors import ArmdbError, first_line
from ..grid import JointGrid, VoxelGrid
from .interrupt import Interrupt, hold_tasks, trace
from .shards import BuildSpec, build_key, write_shard


class ClusterError(ArmdbError):
    """The cluster could not be reached or a task failed on it."""


_CTX: dict[str, tuple] = {}


def _context(spec: BuildSpec):
    """(robot, grid, voxels) for a spec, made once per worker process (the robot's chain
    is compiled on first use and kept with it)."""
    ctx = _CTX.get(spec.key)
    if ctx is not None:
        return ctx
    robot = spec.robot
    if robot.sha256 != spec.urdf_sha256:
        raise ArmdbError("worker: the model does not match its key")
    grid, voxels = JointGrid.for_robot(robot, spec.step_deg), VoxelGrid.for_robot(robot, spec.voxel_mm)
    if build_key(robot.sha256, grid, voxels, spec.layout) != spec.key:
        raise ArmdbError("worker: computes other grids than the client (different armdb or numpy version?)")
    ctx = _CTX[spec.key] = (robot, grid, voxels)
    return ctx


def shard_task(spec: BuildSpec, task: int, shard_path: str, cancel_marker: str | None = None) -> dict:
    """Run one build task on a worker and write its shard. Returns a small summary; the
    task stops early (summary "cancelled") once the file ``cancel_marker`` appears."""
    robot, grid, voxels = _context(spec)
    t0 = time.perf_counter()
    cancel = _core.Cancel()
    hold_tasks(cancel)
    done = threading.Event()
    if cancel_marker:
        threading.Thread(target=_watch, args=(Path(cancel_marker), cancel, done), daemon=True).start()
    trace(f"task {task} start on pid {os.getpid()}")
    try:
        part = spec.layout.run(robot, grid, voxels, task, None, cancel)
    except _core.Cancelled:
        trace(f"task {task} cancelled after {time.perf_counter() - t0:.2f} s")
        return {"task": task, "cancelled": True, "pid": os.getpid(), "host": socket.gethostname()}
    finally:
        done.set()
    secs = time.perf_counter() - t0
    write_shard(Path(shard_path), spec, voxels, task, part, secs)
    return {"task": task, "seconds": secs, "entries": int(len(part["layer45_ids"]) + len(part["layer23_ids"])),
            "pid": os.getpid(), "host": socket.gethostname()}


def _ignore_sigint_plugin():
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        """A local cluster's workers share the terminal's process group: Ctrl-C reaches them
        too. They ignore it; the client stops their tasks (the cancel marker) and them."""

        def setup(self, worker):
            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)
    return IgnoreSigint()


def _watch(marker: Path, cancel, done: threading.Event) -> None:
    while not done.wait(0.1):
        if marker.exists():
            cancel.set()
            return


def _line(e: BaseException) -> str:
    return f"{type(e).__name__}: {first_line(e)}" if str(e).strip() else type(e).__name__


def check_scheduler(address: str) -> str:
    if "://" not in address or not address.split("://", 1)[1]:
        raise ClusterError(f"--scheduler must be an address like tcp://HOST:PORT, got {address!r}")
    return address


def run_on_cluster(spec: BuildSpec, tasks: list[int], shard_path, scheduler: str | None = None,
                   workers: int = 0, on_done=None, connect_timeout: float = 20.0, intr: Interrupt | None = None,
                   cancel_marker=None) -> None:
    """Run ``tasks`` (q1 indices, or q2 indices of a q1 slice: spec.layout) on a cluster; ``shard_path(i)`` is where task i writes;
    ``on_done(summary)`` is called in the client as each finishes. ``intr`` is checked while
    waiting; on any early exit the file ``cancel_marker(token)`` is written, which stops the
    tasks still running on the workers."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:             # pragma: no cover - dask[distributed] is a dependency
        raise ClusterError("distributed builds need dask[distributed] (pip install 'dask[distributed]')") from None
    if not tasks:
        return
    intr = intr or Interrupt()
    cluster = client = marker = None
    futs = {}
    try:
        cluster, client = _connect(Client, LocalCluster, scheduler, workers, connect_timeout)
        intr.check()
        token = uuid.uuid4().hex[:8]
        marker = Path(cancel_marker(token)) if cancel_marker else None
        for i in tasks:
            futs[client.submit(shard_task, spec, i, str(shard_path(i)), str(marker) if marker else None,
                               key=f"armdb-shard-{token}-{i:04d}", pure=False)] = i
        _collect(futs, shard_path, on_done, intr, spec.layout.task_axis)
    finally:
        _shut_down(client, cluster, futs, marker)


def _collect(futs: dict, shard_path, on_done, intr: Interrupt, axis: str) -> None:
    """Wait for the futures, checking ``intr`` every 0.1 s (a blocking wait would not return
    to it until a task finishes); an interruption wins over whatever the workers report."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker
    ac = as_completed(list(futs))
    while not ac.is_empty():
        intr.check()
        batch = ac.next_batch(block=False)
        if not batch:
            time.sleep(0.1)
            continue
        for fut in batch:
            i = futs[fut]
            try:
                summary = fut.result()
            except BaseException as e:  # noqa: BLE001 - any worker-side failure becomes one line
                intr.check()
                raise _task_error(f"task {axis} index {i}", e, KilledWorker) from None
            intr.check()
            if not Path(shard_path(i)).exists():
                raise ClusterError(f"task {axis} index {i} wrote {shard_path(i)} on {summary.get('host')}, but it is not "
                                   f"visible here: the workers must share the output directory's filesystem")
            if on_done is not None:
                on_done(summary)
            del futs[fut]


def _task_error(task: str, e: BaseException, killed) -> BaseException:
    if isinstance(e, killed):
        return ClusterError(f"{task} killed its workers ({_line(e)}); the finished shards are "
                            f"kept, rerun with --resume")
    if isinstance(e, ArmdbError):
        return ClusterError(f"{task} failed on the cluster: {e}")
    if not isinstance(e, Exception):
        return e
    return ClusterError(f"{task} failed on the cluster: {_line(e)}; "
                        f"the finished shards are kept, rerun with --resume")


def _connect(Client, LocalCluster, scheduler, workers, timeout):
    """(local cluster or None, client) for a scheduler address or a local cluster (its
    workers ignore SIGINT: the client stops them)."""
    cluster = None
    try:
        if scheduler:
            return None, Client(check_scheduler(scheduler), timeout=timeout)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
        client = Client(cluster)
        client.register_plugin(_ignore_sigint_plugin())
        return cluster, client
    except ClusterError:
        raise
    except BaseException as e:
        _shut_down(None, cluster, {}, None)
        if isinstance(e, (OSError, TimeoutError, ValueError)):
            where = scheduler or f"a local cluster of {workers} workers"
            raise ClusterError(f"cannot reach {where}: {_line(e)}") from None
        raise


def _shut_down(client, cluster, futs, marker) -> None:
    """Stop what still runs (the marker first: running tasks poll it), then disconnect;
    shutting down must not mask the real outcome."""
    if futs and marker is not None:
        try:
            marker.touch()
        except OSError:
            pass
    if client is not None:
        try:
            if futs:
                client.cancel(list(futs))
            client.close(timeout=10)
        except Exception:  # noqa: BLE001
            pass
    if cluster is not None:
        try:
            cluster.close(timeout=20)
        except Exception:  # noqa: BLE001
            pass
