"""armdb build / info / bench schemes from the command line, bad input included."""

import os
import signal
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from armdb.cli import main


def run(*args):
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


@pytest.mark.parametrize("args,msg", [
    (["--step", "0"], "--step must be a positive"),
    (["--step", "-5"], "--step must be a positive"),
    (["--step", "0.01"], "below the supported minimum"),
    (["--voxel", "0"], "--voxel must be a positive"),
    (["--voxel", "nan"], "--voxel must be a positive"),
    (["--voxel", "0.1"], "below the supported minimum"),
    (["--threads", "-1"], "--threads must be"),
])
def test_bad_options(args, msg, tmp_path):
    code, out = run("build", *args, "--out", str(tmp_path / "x.h5"))
    assert code == 2 and msg in out and "Traceback" not in out
    assert not (tmp_path / "x.h5").exists()


def test_unwritable_and_foreign_targets(tmp_path, robot):
    code, out = run("build", "--step", "90", "--voxel", "150", "--out", "/proc/nope/x.h5")
    assert code == 2 and out.startswith("error: ")
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    if os.geteuid() != 0:  # root writes anywhere
        code, out = run("build", "--step", "90", "--voxel", "150", "--out", str(d / "x.h5"))
        assert code == 2 and "not writable" in out
    foreign = tmp_path / "f.h5"
    foreign.write_text("hello")
    code, out = run("build", "--step", "90", "--voxel", "150", "--out", str(foreign))
    assert code == 2 and "not an armdb database" in out
    assert foreign.read_text() == "hello"
    code, out = run("build", "--step", "90", "--voxel", "150", "--out", str(tmp_path / "dir.h5"), "--quiet")
    assert code == 0
    import h5py
    with h5py.File(tmp_path / "dir.h5", "r+") as f:
        f.attrs["urdf_sha256"] = "f" * 64
    code, out = run("build", "--step", "90", "--voxel", "150", "--out", str(tmp_path / "dir.h5"))
    assert code == 2 and "another robot" in out


def test_build_then_info(tmp_path):
    p = tmp_path / "db.h5"
    code, out = run("build", "--step", "60", "--voxel", "50", "--out", str(p))
    assert code == 0 and "wrote" in out
    code, out = run("info", str(p))
    assert code == 0, out
    for word in ("armdb.db/3", "layout      full", "ids in Morton order", "step 60 deg", "edge 50 mm", "layer23", "layer45", "scqd",
                 "checksums   ok", "built in"):
        assert word in out
    code, out = run("info", str(tmp_path / "missing.h5"))
    assert code == 2 and "no such database file" in out


def test_default_location_is_the_cache(armdb_cache, robot):
    from armdb.db import default_db_path
    code, out = run("build", "--step", "90", "--voxel", "150", "--quiet")
    assert code == 0
    p = default_db_path(robot, 90, 150)
    assert p.parent == armdb_cache and p.exists() and robot.sha256[:12] in p.name


def test_bench_schemes_agree():
    code, out = run("bench", "schemes", "--voxels", "4", "--step", "40")
    assert code == 0, out
    assert "ratio 1-234-5 / 1-23-45" in out and out.count(" yes") == 3


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_interrupted_build_leaves_no_file(tmp_path, sig):
    out = tmp_path / "big.h5"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # the full layout: an in-memory build at step 10 (a q1-slice one may spill to shards past its budget)
    p = subprocess.Popen([sys.executable, "-m", "armdb", "build", "--step", "10", "--out", str(out), "--threads", "1",
                          "--layout", "full"],
                         stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    line = p.stderr.readline()      # first progress line: the build is under way
    assert "build" in line
    time.sleep(0.5)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert not out.exists()
    if sig == signal.SIGINT:
        assert p.returncode == 2 and "error: interrupted" in err and "Traceback" not in err
        assert not list(tmp_path.iterdir())  # the temporary file is gone too
