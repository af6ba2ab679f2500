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
import socket
import time
import uuid
from pathlib import Path

from ..errors import ArmdbError, first_line
from ..grid import JointGrid, VoxelGrid
from .shards import BuildSpec, build_key, write_shard
from .tasks import raster_task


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
    if build_key(robot.sha256, grid, voxels) != spec.key:
        raise ArmdbError("worker: computes other grids than the client (different armdb or numpy version?)")
    ctx = _CTX[spec.key] = (robot, grid, voxels)
    return ctx


def shard_task(spec: BuildSpec, task: int, shard_path: str) -> dict:
    """Run one build task on a worker and write its shard. Returns a small summary."""
    robot, grid, voxels = _context(spec)
    t0 = time.perf_counter()
    part = raster_task(robot, grid, voxels, task)
    secs = time.perf_counter() - t0
    write_shard(Path(shard_path), spec, voxels, task, part, secs)
    return {"task": task, "seconds": secs, "entries": int(len(part["layer45_ids"]) + len(part["layer23_ids"])),
            "pid": os.getpid(), "host": socket.gethostname()}


def _line(e: BaseException) -> str:
    return f"{type(e).__name__}: {first_line(e)}" if str(e).strip() else type(e).__name__


def check_scheduler(address: str) -> str:
    if "://" not in address or not address.split("://", 1)[1]:
        raise ClusterError(f"--scheduler must be an address like tcp://HOST:PORT, got {address!r}")
    return address


def run_on_cluster(spec: BuildSpec, tasks: list[int], shard_path, scheduler: str | None = None,
                   workers: int = 0, on_done=None, connect_timeout: float = 20.0) -> None:
    """Run ``tasks`` (q1 indices) on a cluster; ``shard_path(i)`` is where task i writes;
    ``on_done(summary)`` is called in the client as each finishes."""
    try:
        from distributed import Client, LocalCluster, as_completed
        from distributed.scheduler import KilledWorker
    except ImportError:             # pragma: no cover - dask[distributed] is a dependency
        raise ClusterError("distributed builds need dask[distributed] (pip install 'dask[distributed]')") from None
    if not tasks:
        return
    cluster = client = None
    futs = {}
    try:
        cluster, client = _connect(Client, LocalCluster, scheduler, workers, connect_timeout)
        token = uuid.uuid4().hex[:8]
        for i in tasks:
            futs[client.submit(shard_task, spec, i, str(shard_path(i)), key=f"armdb-shard-{token}-{i:04d}",
                               pure=False)] = i
        for fut in as_completed(list(futs)):
            i = futs[fut]
            try:
                summary = fut.result()
            except KilledWorker as e:
                raise ClusterError(f"task q1 index {i} killed its workers ({_line(e)}); the finished shards are "
                                   f"kept, rerun with --resume") from None
            except ArmdbError as e:
                raise ClusterError(f"task q1 index {i} failed on the cluster: {e}") from None
            except Exception as e:  # noqa: BLE001 - any worker-side failure becomes one line
                raise ClusterError(f"task q1 index {i} failed on the cluster: {_line(e)}; "
                                   f"the finished shards are kept, rerun with --resume") from None
            if not Path(shard_path(i)).exists():
                raise ClusterError(f"task q1 index {i} wrote {shard_path(i)} on {summary.get('host')}, but it is not "
                                   f"visible here: the workers must share the output directory's filesystem")
            if on_done is not None:
                on_done(summary)
            del futs[fut]
    finally:
        _shut_down(client, cluster, futs)


def _connect(Client, LocalCluster, scheduler, workers, timeout):
    """(local cluster or None, client) for a scheduler address or a local cluster."""
    cluster = None
    try:
        if scheduler:
            return None, Client(check_scheduler(scheduler), timeout=timeout)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
        return cluster, Client(cluster)
    except ClusterError:
        raise
    except BaseException as e:
        _shut_down(None, cluster, {})
        if isinstance(e, (OSError, TimeoutError, ValueError)):
            where = scheduler or f"a local cluster of {workers} workers"
            raise ClusterError(f"cannot reach {where}: {_line(e)}") from None
        raise


def _shut_down(client, cluster, futs) -> None:
    """Cancel what is left and close; shutting down must not mask the real outcome."""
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
