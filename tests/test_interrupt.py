"""A build stops soon after SIGINT or SIGTERM in every phase - a C++ task running, a shard
being written, the resume check, the assembly, a Dask worker busy - with one line
``error: interrupted by SIG...; <what was kept>``, exit code 2, its finished shards kept,
no temporary files, and a --resume that completes to the uninterrupted build's content.

The tests synchronise on what the build prints (ARMDB_BUILD_TRACE=1 event lines) and stop a
phase with ARMDB_BUILD_PAUSE (see armdb/db/interrupt.py), never on sleeps; the timeouts are
generous so that they pass on a loaded machine. A paused task never finishes by itself, so
the build exiting at all shows the C++ task honoured its cancellation flag."""

import os
import queue
import signal
import subprocess
import sys
import threading
import time

import pytest

from armdb.db.build import build, build_database
from armdb.db.shards import ShardDir
from armdb.db.store import content_hash

STEP, VOXEL = 30, 30            # 11 tasks, a fraction of a second each
N1 = 11
SIGNALS = [signal.SIGINT, signal.SIGTERM]
# a build exits within a few seconds of the signal when the machine is idle; the bound leaves
# room for a heavily loaded one (the process's own exit, a Dask cluster's shutdown)
EXIT_WITHIN = 60


@pytest.fixture(scope="module")
def ref(robot, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref.h5"
    build_database(robot, STEP, VOXEL, out, progress=False, threads=1)
    return out


@pytest.fixture(autouse=True)
def _no_stray_builds():
    """A build a failed test left paused is killed."""
    yield
    for b in Build.started:
        if b.p.poll() is None:
            b.p.kill()
            b.p.wait()
    Build.started.clear()


class Build:
    """``armdb build`` in a subprocess whose stderr is read line by line."""
    started: list = []

    def __init__(self, out, *extra, pause=None, step=STEP, voxel=VOXEL, session=False):
        env = dict(os.environ, PYTHONUNBUFFERED="1", ARMDB_BUILD_TRACE="1")
        env.pop("ARMDB_BUILD_PAUSE", None)
        if pause:
            env["ARMDB_BUILD_PAUSE"] = pause
        cmd = [sys.executable, "-m", "armdb", "build", "--step", str(step), "--voxel", str(voxel), "--threads", "1",
               "--out", str(out), *extra]
        self.p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                  start_new_session=session)
        Build.started.append(self)
        self.err, self.lines = [], queue.Queue()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.p.stderr:
            self.err.append(line)
            self.lines.put(line)
        self.lines.put(None)

    def wait_for(self, needle, timeout=600):
        end = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                self.p.kill()
                pytest.fail(f"no {needle!r} within {timeout} s:\n{''.join(self.err)}")
            if line is None:
                pytest.fail(f"the build exited ({self.p.wait()}) before {needle!r}:\n{''.join(self.err)}")
            if needle in line:
                return line

    def interrupt(self, sig, group=False, timeout=180):
        """Send sig (to the process group: as a terminal's Ctrl-C does); (exit code, stderr,
        seconds until it exited, at most EXIT_WITHIN)."""
        t = time.monotonic()
        if group:
            os.killpg(self.p.pid, sig)
        else:
            self.p.send_signal(sig)
        try:
            self.p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait()
            pytest.fail(f"the build did not exit within {timeout} s of {sig.name}:\n{''.join(self.err)}")
        seconds = time.monotonic() - t
        self.reader.join(timeout=60)
        print(f"exited {seconds:.2f} s after {sig.name}")
        assert seconds <= EXIT_WITHIN, f"the build took {seconds:.1f} s to exit after {sig.name}"
        return self.p.returncode, "".join(self.err), seconds


def _check_message(code, err, sig, kept):
    assert code == 2, err
    assert "Traceback" not in err, err
    last = err.rstrip().splitlines()[-1]
    assert last.startswith(f"error: interrupted by {sig.name}; "), err
    assert kept in last, err
    assert sum(line.startswith("error:") for line in err.splitlines()) == 1, err


def _no_temporaries(d):
    left = [p.name for p in d.rglob("*") if p.name.startswith(".") and p.name != ".lock"
            and not p.name.startswith(".cancel-")]
    assert not left, left


def _shards(out):
    return sorted(ShardDir(out).existing())


def _resume_equals(robot, out, ref, reused):
    rep = build(robot, STEP, VOXEL, out, threads=1, progress=False, resume=True)
    assert rep.reused == reused and rep.computed == N1 - reused
    assert content_hash(out) == content_hash(ref)
    assert not ShardDir(out).dir.exists()


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
def test_interrupt_while_a_task_runs(tmp_path, sig):
    out = tmp_path / "t.h5"
    b = Build(out, "--resume", pause="task")
    b.wait_for("trace: task 0 start")
    code, err, _ = b.interrupt(sig)
    _check_message(code, err, sig, "no task had finished; rerun with --resume")
    assert "trace: task 0 cancelled" in err and "task 0 done" not in err
    assert _shards(out) == [] and not out.exists()
    _no_temporaries(tmp_path)


@pytest.mark.slow
def test_interrupt_cancels_real_work(tmp_path):
    """No pause: a step-10 task of the full layout (seconds of C++ work; the q1-slice
    layout's tasks can end before the signal lands) stops at its next poll."""
    out = tmp_path / "r.h5"
    b = Build(out, "--layout", "full", step=10, voxel=20)
    b.wait_for("trace: task 0 start")
    code, err, _ = b.interrupt(signal.SIGINT)
    _check_message(code, err, signal.SIGINT, "nothing was kept (an in-memory build")
    assert "trace: task 0 cancelled" in err and "task 0 done" not in err
    assert not out.exists()
    _no_temporaries(tmp_path)


def test_interrupt_a_voxel_centric_task(tmp_path):
    out = tmp_path / "v.h5"
    b = Build(out, "--scheme", "1-23-45", pause="task")
    b.wait_for("trace: task 0 start")
    code, err, _ = b.interrupt(signal.SIGINT)
    _check_message(code, err, signal.SIGINT, "nothing was kept (voxel-centric schemes build in memory)")
    assert "trace: task 0 cancelled" in err
    _no_temporaries(tmp_path)


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
def test_interrupt_while_a_shard_is_written(robot, ref, tmp_path, sig):
    """Paused inside the third shard's write (its first dataset written): the two finished
    shards stay, the half-written one leaves nothing, --resume redoes only the rest."""
    out = tmp_path / "s.h5"
    b = Build(out, "--resume", pause="shard:3")
    b.wait_for("trace: paused at shard")
    assert list(ShardDir(out).dir.glob(".q1-0002.h5.tmp-*")), "the third shard is not being written"
    code, err, _ = b.interrupt(sig)
    _check_message(code, err, sig, "2 finished shards kept in")
    assert _shards(out) == [0, 1] and not out.exists()
    _no_temporaries(tmp_path)
    _resume_equals(robot, out, ref, reused=2)


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
def test_interrupt_during_assembly(robot, ref, tmp_path, sig):
    out = tmp_path / "a.h5"
    b = Build(out, "--resume", pause="assemble")
    b.wait_for("trace: paused at assemble")
    assert list(tmp_path.glob(".a.h5.tmp-*")), "the database file is not being written"
    code, err, _ = b.interrupt(sig)
    _check_message(code, err, sig, f"{N1} finished shards kept in")
    assert _shards(out) == list(range(N1)) and not out.exists()
    _no_temporaries(tmp_path)
    _resume_equals(robot, out, ref, reused=N1)


def test_interrupt_during_in_memory_assembly(tmp_path):
    out = tmp_path / "m.h5"
    b = Build(out, pause="assemble")
    b.wait_for("trace: paused at assemble")
    code, err, _ = b.interrupt(signal.SIGTERM)
    _check_message(code, err, signal.SIGTERM, "nothing was kept")
    assert not out.exists() and not ShardDir(out).dir.exists()
    assert [p.name for p in tmp_path.iterdir()] == []


def test_interrupt_while_verifying_shards(robot, ref, tmp_path):
    """The resume check is interrupted: no shard it had not judged yet is lost."""
    out = tmp_path / "c.h5"
    b = Build(out, "--resume", pause="assemble")
    b.wait_for("trace: paused at assemble")
    b.interrupt(signal.SIGINT)
    assert _shards(out) == list(range(N1))
    b = Build(out, "--resume", pause="verify")
    b.wait_for("trace: paused at verify")
    code, err, _ = b.interrupt(signal.SIGINT)
    _check_message(code, err, signal.SIGINT, f"{N1} finished shards kept in")
    assert _shards(out) == list(range(N1))
    _resume_equals(robot, out, ref, reused=N1)


def _gone(pid, timeout=120):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
@pytest.mark.parametrize("sig,group", [(signal.SIGINT, False), (signal.SIGTERM, False), (signal.SIGINT, True)],
                         ids=["SIGINT", "SIGTERM", "SIGINT-to-group"])
def test_interrupt_while_a_dask_worker_is_busy(tmp_path, sig, group):
    """--workers 1, the worker's task held in its C++ loop: the client stops it through the
    cancel marker and shuts the cluster down; the worker process is gone afterwards. To
    the process group, as Ctrl-C in a terminal: the workers ignore SIGINT, the client acts."""
    out = tmp_path / "d.h5"
    b = Build(out, "--workers", "1", pause="task", session=group)
    line = b.wait_for("trace: task 0 start on pid")
    pid = int(line.split("pid")[1])
    code, err, _ = b.interrupt(sig, group=group)
    _check_message(code, err, sig, "no task had finished; rerun with --resume")
    assert "trace: task 0 cancelled" in err
    assert _gone(pid), f"worker {pid} still runs"
    _no_temporaries(tmp_path)


def test_interrupt_unpaused_build_keeps_its_shards(robot, db20_path, tmp_path):
    """The step-20 build that once hung (issue 16), signalled as soon as two shards exist."""
    out = tmp_path / "i.h5"
    b = Build(out, "--resume", step=20, voxel=20)
    b.wait_for("trace: shard 1 written")
    code, err, _ = b.interrupt(signal.SIGINT)
    _check_message(code, err, signal.SIGINT, "finished shards kept in")
    kept = _shards(out)
    assert kept[:2] == [0, 1] and kept == list(range(len(kept))) and not out.exists()
    _no_temporaries(tmp_path)
    rep = build(robot, 20, 20, out, threads=1, progress=False, resume=True)
    assert rep.reused == len(kept)
    assert content_hash(out) == content_hash(db20_path)


def test_interrupt_a_q1_slice_build_while_a_shard_is_written(robot, tmp_path):
    """The q1-slice layout's tasks (q2 rows of the slice) stop the same way: paused inside
    the third shard's write, two q2 shards stay and --resume gives the uninterrupted file."""
    ref = build_database(robot, STEP, VOXEL, tmp_path / "ref.h5", progress=False, threads=1, layout="q1-slice")
    out = tmp_path / "q.h5"
    b = Build(out, "--resume", "--layout", "q1-slice", pause="shard:3")
    b.wait_for("trace: paused at shard")
    code, err, _ = b.interrupt(signal.SIGINT)
    _check_message(code, err, signal.SIGINT, "2 finished shards kept in")
    assert sorted(ShardDir(out, "q2").existing()) == [0, 1] and not out.exists()
    _no_temporaries(tmp_path)
    rep = build(robot, STEP, VOXEL, out, threads=1, progress=False, resume=True, layout="q1-slice")
    assert rep.reused == 2 and rep.computed == rep.n_tasks - 2
    assert content_hash(out) == content_hash(ref)
