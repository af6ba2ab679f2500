"""Resumable builds: shards survive SIGKILL (SIGINT and SIGTERM: test_interrupt.py), --resume
does only what is missing or bad, and the final file's content equals an uninterrupted build's."""

import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import pytest
from click.testing import CliRunner

from _dbcompare import assert_same_database
from armdb.cli import main
from armdb.db.build import build, build_database, compute
from armdb.db.tasks import raster_task
from armdb.db.shards import BuildSpec, ShardDir, write_shard
from armdb.db.store import MemoryPart, content_hash, write_database, write_database_parts
from armdb.errors import DatabaseError
from armdb.grid import JointGrid, VoxelGrid

STEP, VOXEL = 30, 30            # 11 tasks, a fraction of a second each


def run(*args):
    r = CliRunner().invoke(main, [str(a) for a in args])
    return r.exit_code, r.output


@pytest.fixture(scope="module")
def small(robot, tmp_path_factory):
    """Reference database (in memory, uninterrupted) and its grids."""
    g, v = JointGrid.for_robot(robot, STEP), VoxelGrid.for_robot(robot, VOXEL)
    ref = tmp_path_factory.mktemp("ref") / "ref.h5"
    build_database(robot, STEP, VOXEL, ref, progress=False, threads=1)
    return g, v, ref


def _popen_build(out, *extra):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "armdb", "build", "--step", "20", "--voxel", "20", "--threads", "1",
                             "--out", str(out), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)


def _wait_for_shards(sd, p, n, timeout=120):
    t_end = time.monotonic() + timeout
    while len(sd.existing()) < n and time.monotonic() < t_end and p.poll() is None:
        time.sleep(0.02)
    assert len(sd.existing()) >= n, "the build wrote no shards"


def _interrupted_build(out, n_shards, sig):
    """Start ``armdb build --resume``, send ``sig`` once it has written n_shards shards;
    returns (its shard directory, exit code, stderr)."""
    sd = ShardDir(out)
    p = _popen_build(out, "--resume")
    try:
        _wait_for_shards(sd, p, n_shards)
        p.send_signal(sig)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    return sd, p.returncode, err


def test_sigkill_then_resume_equals_uninterrupted(tmp_path, db20_path):
    out = tmp_path / "k.h5"
    sd, _, _ = _interrupted_build(out, 3, signal.SIGKILL)
    assert not out.exists()
    kept = len(sd.existing())
    assert 3 <= kept
    code, text = run("build", "--step", 20, "--voxel", 20, "--threads", 1, "--resume", "--out", out, "--quiet")
    assert code == 0, text
    if kept < 17:
        assert f"{kept} of 17 tasks reused from shards" in text
    assert content_hash(out) == content_hash(db20_path)
    assert_same_database(out, db20_path)
    assert not sd.dir.exists()
    assert [x.name for x in tmp_path.iterdir()] == ["k.h5"]     # no temporary files left


def _all_shards(robot, g, v, out):
    spec = BuildSpec.of(robot, g, v, VOXEL)
    sd = ShardDir(out)
    sd.dir.mkdir()
    for i in range(g.shape[0]):
        write_shard(sd.path(i), spec, v, i, raster_task(robot, g, v, i), 0.0)
    return spec, sd


def _flip_chunk(path, name):
    with h5py.File(path) as f:
        c = f[name].id.get_chunk_info(0)
    raw = bytearray(path.read_bytes())
    for k in range(8):
        raw[c.byte_offset + c.size // 2 + k] ^= 0x5A
    path.write_bytes(bytes(raw))


def test_resume_redoes_bad_shards_only(robot, small, tmp_path):
    g, v, ref = small
    out = tmp_path / "r.h5"
    spec, sd = _all_shards(robot, g, v, out)
    _flip_chunk(sd.path(1), "layer45/ids")                       # damaged data
    with h5py.File(sd.path(2), "r+") as f:                       # another build's shard
        f.attrs["build_key"] = "f" * 64
    raw = sd.path(3).read_bytes()
    sd.path(3).write_bytes(raw[: len(raw) // 2])                 # truncated
    with h5py.File(sd.path(4), "r+") as f:                       # a dataset missing
        del f["self"]
    shutil.copy(sd.path(6), sd.path(5))                          # holds task 6, named 5
    with h5py.File(sd.path(7), "r+") as f:                       # checksum attribute wrong
        f["layer23/ids"].attrs["sha256"] = "0" * 64
    sd.path(8).unlink()                                          # never written
    (sd.dir / ".q1-0009.h5.tmp-99999999").write_bytes(b"half a shard")   # a killed writer's
    rep = build(robot, STEP, VOXEL, out, threads=1, progress=False, resume=True)
    assert set(rep.redone) == {1, 2, 3, 4, 5, 7}
    assert "another build" in rep.redone[2] and "task 6" in rep.redone[5] and "checksum" in rep.redone[7]
    assert rep.reused == 4 and rep.computed == 7 and rep.sharded
    assert content_hash(out) == content_hash(ref)
    assert not sd.dir.exists()


def test_damage_after_verification_is_caught_at_assembly(robot, small, tmp_path, monkeypatch):
    """A shard that passes the resume check but does not match its checksums when the
    assembly reads it: no file, that shard removed, the next --resume completes."""
    g, v, ref = small
    out = tmp_path / "a.h5"
    _, sd = _all_shards(robot, g, v, out)
    with h5py.File(sd.path(4), "r+") as f:
        f["layer45/ids"].attrs["sha256"] = "0" * 64
    import armdb.db.build as build_mod
    monkeypatch.setattr(build_mod, "check_shard", lambda *a, **k: None)     # the resume check passes it
    with pytest.raises(DatabaseError, match=r"q1-0004.h5: layer45/ids content does not match its checksum") as e:
        build(robot, STEP, VOXEL, out, threads=1, progress=False, resume=True)
    assert "\n" not in str(e.value)
    assert not out.exists() and not [x for x in tmp_path.iterdir() if x.name.startswith(".")]
    assert sorted(sd.existing()) == [i for i in range(g.shape[0]) if i != 4]
    monkeypatch.undo()
    rep = build(robot, STEP, VOXEL, out, threads=1, progress=False, resume=True)
    assert rep.reused == g.shape[0] - 1 and rep.computed == 1
    assert content_hash(out) == content_hash(ref)


def test_build_without_resume_ignores_old_shards(robot, small, tmp_path):
    g, v, ref = small
    out = tmp_path / "o.h5"
    _, sd = _all_shards(robot, g, v, out)
    with h5py.File(sd.path(0), "r+") as f:               # a plausible but wrong shard
        f["self"][0] ^= 1
        f["self"].attrs["sha256"] = __import__("hashlib").sha256(f["self"][()].tobytes()).hexdigest()
    rep = build(robot, STEP, VOXEL, out, threads=1, progress=False, resume=False, memory_budget=1)
    assert rep.sharded and rep.reused == 0
    assert content_hash(out) == content_hash(ref)


def test_over_budget_build_switches_to_shards(robot, small, tmp_path, capsys):
    g, v, ref = small
    out = tmp_path / "b.h5"
    rep = build(robot, STEP, VOXEL, out, threads=2, progress=True, memory_budget=1)
    assert rep.sharded and rep.computed == g.shape[0]
    assert "building through shards" in capsys.readouterr().err
    assert_same_database(out, ref)
    assert not ShardDir(out).dir.exists()


def test_plain_build_discards_stale_shards(robot, small, tmp_path):
    g, v, ref = small
    out = tmp_path / "p.h5"
    sd = ShardDir(out)
    sd.dir.mkdir()
    sd.path(0).write_bytes(b"junk")
    build_database(robot, STEP, VOXEL, out, threads=1, progress=False)
    assert not sd.dir.exists()
    assert content_hash(out) == content_hash(ref)


def test_shard_dir_is_locked(robot, small, tmp_path):
    out = tmp_path / "l.h5"
    other = ShardDir(out)
    other.lock()
    try:
        with pytest.raises(DatabaseError, match="another build is using it"):
            build(robot, STEP, VOXEL, out, threads=1, progress=False, resume=True)
    finally:
        other.unlock()
    assert not out.exists()


def test_streamed_assembly_in_small_blocks_equals_whole_merge(robot, small, tmp_path):
    """Blocks of a few hundred entries (many partial chunks) give the same file."""
    g, v, ref = small
    parts = [MemoryPart(raster_task(robot, g, v, i)) for i in range(g.shape[0])]
    a, b = tmp_path / "blocks.h5", tmp_path / "whole.h5"
    write_database_parts(a, robot, g, v, parts, "raster", 0.0, block_entries=777)
    l23, l45, scqd = compute(robot, g, v, progress=False)
    write_database(b, robot, g, v, l23, l45, scqd, "raster", 0.0)
    assert_same_database(a, b)
    assert content_hash(a) == content_hash(b) == content_hash(ref)


def test_content_hash_ignores_timing_only(small, tmp_path):
    _, _, ref = small
    c = tmp_path / "c.h5"
    shutil.copy(ref, c)
    h0 = content_hash(ref)
    with h5py.File(c, "r+") as f:
        f.attrs["created"] = "1999-01-01T00:00:00Z"
        f.attrs["build_seconds"] = 1e9
    assert content_hash(c) == h0
    with h5py.File(c, "r+") as f:
        f.attrs["scheme"] = "brute"
    assert content_hash(c) != h0
    shutil.copy(ref, c)
    with h5py.File(c, "r+") as f:
        f["layer45/ids"][7] += 1
    assert content_hash(c) != h0
