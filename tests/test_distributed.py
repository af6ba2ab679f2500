"""Distributed builds on Dask: a local cluster of 2 workers gives the single-process
database; workers need only picklable inputs; a killed worker does not spoil the result."""

import dataclasses
import os
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from _dbcompare import assert_same_database
from armdb.cli import main
from armdb.db.shards import BuildSpec, ShardDir, check_shard

distributed = pytest.importorskip("distributed")


def run(*args):
    r = CliRunner().invoke(main, [str(a) for a in args])
    return r.exit_code, r.output, r


def _one_line_error(out):
    lines = [l for l in out.splitlines() if l.strip()]
    assert lines and lines[-1].startswith("error: ") and "Traceback" not in out, out
    return lines[-1]


def test_scheduler_build_equals_single_process(tmp_path, db20_path):
    """--scheduler on an existing cluster (2 worker processes): same datasets as in-process."""
    from distributed import LocalCluster
    out = tmp_path / "d.h5"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        code, text, _ = run("build", "--step", 20, "--voxel", 20, "--out", out, "--scheduler",
                            cluster.scheduler_address, "--quiet")
    assert code == 0, text
    assert_same_database(out, db20_path)
    from armdb.db.store import content_hash
    assert content_hash(out) == content_hash(db20_path)
    assert not ShardDir(out).dir.exists()             # shards deleted after assembly


def test_worker_task_needs_only_picklable_inputs(robot, tmp_path):
    """A worker gets the model itself (pickled, its compiled chain left behind), no file."""
    from armdb.db import distributed as dist
    from armdb.db.tasks import raster_task
    from armdb.grid import JointGrid, VoxelGrid
    g, v = JointGrid.for_robot(robot, 40), VoxelGrid.for_robot(robot, 60)
    spec = BuildSpec.of(robot, g, v, 60)
    robot.chain                                   # compiled here: must not travel
    spec = pickle.loads(pickle.dumps(spec))
    assert "_chain" not in spec.robot.__dict__
    dist._CTX.clear()
    p = tmp_path / "q1-0003.h5"
    summary = dist.shard_task(spec, 3, str(p))
    assert summary["task"] == 3
    assert check_shard(p, spec.key, 3, v.size, int(np.prod(g.shape[1:]))) is None
    want = raster_task(robot, g, v, 3)
    import h5py
    with h5py.File(p) as f:
        for k, a in want.items():
            name = k.replace("_", "/") if k != "self" else "self"
            np.testing.assert_array_equal(f[name][()], a)
    # a spec whose key does not match the grids the worker computes is refused
    bad = dataclasses.replace(spec, key="0" * 64)
    from armdb.errors import ArmdbError
    with pytest.raises(ArmdbError, match="other grids"):
        dist.shard_task(bad, 3, str(tmp_path / "x.h5"))


@pytest.mark.parametrize("args,msg", [
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
    (["--scheduler", "localhost:8786"], "must be an address like tcp://HOST:PORT"),
    (["--workers", "2", "--scheme", "brute"], "need --scheme raster"),
    (["--resume", "--scheme", "1-23-45"], "need --scheme raster"),
    (["--workers", "-1"], "--workers must be >= 0"),
])
def test_bad_cluster_options(tmp_path, args, msg):
    code, out, r = run("build", "--step", 90, "--voxel", 150, "--out", tmp_path / "x.h5", *args)
    assert code == 2 and msg in _one_line_error(out)
    assert r.exception is None or isinstance(r.exception, SystemExit)
    assert not list(tmp_path.iterdir())


def test_unreachable_scheduler_is_one_line(robot, tmp_path):
    from armdb.db.distributed import ClusterError, run_on_cluster
    from armdb.grid import JointGrid, VoxelGrid
    g, v = JointGrid.for_robot(robot, 90), VoxelGrid.for_robot(robot, 150)
    with pytest.raises(ClusterError, match="cannot reach tcp://127.0.0.1:9") as e:
        run_on_cluster(BuildSpec.of(robot, g, v, 150), [0], lambda i: tmp_path / f"{i}.h5",
                       scheduler="tcp://127.0.0.1:9", connect_timeout=1)
    assert "\n" not in str(e.value)


def _worker_processes(pid):
    import psutil
    out = []
    for c in psutil.Process(pid).children(recursive=True):
        try:
            if "spawn_main" in " ".join(c.cmdline()):
                out.append(c)
        except psutil.Error:
            pass
    return out


def test_killed_worker_build_still_correct(tmp_path, db20_path):
    """SIGKILL one worker process of a --workers 2 build midway: Dask reruns its task on a
    live worker and the file is right; or the build fails with one line and --resume
    completes it."""
    out = tmp_path / "w.h5"
    sd = ShardDir(out)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "armdb", "build", "--step", "20", "--voxel", "20", "--workers", "2",
                          "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        t_end = time.monotonic() + 120
        while not sd.existing() and time.monotonic() < t_end and p.poll() is None:
            time.sleep(0.02)
        assert sd.existing(), "no shard appeared"
        victims = _worker_processes(p.pid)
        assert len(victims) == 2
        assert not out.exists()                        # midway
        n_before = len(sd.existing())
        victims[0].send_signal(signal.SIGKILL)
        o, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
    assert n_before < 17
    assert "Traceback" not in err, err
    if p.returncode != 0:
        _one_line_error(err)
        assert sd.existing()
        code, text, _ = run("build", "--step", 20, "--voxel", 20, "--out", out, "--resume", "--quiet")
        assert code == 0, text
    else:
        assert "wrote" in o
    assert_same_database(out, db20_path)
    assert not sd.dir.exists()
