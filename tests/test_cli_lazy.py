"""The CLI imports a command's module only when that command is run or listed, and a
query imports only the stages it runs."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from click.testing import CliRunner

from armdb.cli import main
from armdb.commands import MODULES

SCENE = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "paper_table2.yaml"


def test_help_lists_every_command():
    out = CliRunner().invoke(main, ["--help"]).output
    listed = {line.split()[0] for line in out.split("Commands:")[1].splitlines() if line.strip()}
    assert listed == set(MODULES)
    for name in MODULES:
        assert main.get_command(None, name).name == name


def test_query_help_does_not_import_the_simulator():
    code = ("import sys; from armdb.cli import main\n"
            "try:\n    main(['query', '--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m in ('mujoco', 'armdb.verify.sim', 'armdb.commands.verify',"
            " 'armdb.commands.query')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "['armdb.commands.query']"


# runs `armdb ARGS...` in a fresh interpreter, then prints the modules of interest it imported
_PROBE = """import json, sys
from armdb.cli import main
try:
    main(sys.argv[1:], prog_name="armdb")
except SystemExit as e:
    assert not e.code, e.code
print(json.dumps(sorted(m for m in sys.modules if m in ("scipy", "armdb.traj", "armdb.db.build", "numpy.ma")
                        or m.startswith(("scipy.", "armdb.traj.")))))
"""


def _fresh_query(*args) -> tuple[str, list]:
    r = subprocess.run([sys.executable, "-c", _PROBE, "query", str(SCENE), *args], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    *out, modules = r.stdout.strip().splitlines()
    return "\n".join(out), json.loads(modules)


def test_a_path_only_query_imports_no_trajectory_code_scipy_or_build(db20_path):
    """A fresh `armdb query --no-trajectory` on a cached database: the path is planned and
    printed, and neither armdb.traj, any of scipy, numpy.ma nor the database build was imported."""
    out, modules = _fresh_query("--no-trajectory")
    assert "paper-table2: " in out and "path points, planner split" in out and "path clearance: >=" in out
    assert modules == []


def test_a_query_with_the_trajectory_imports_it_and_no_scipy(db20_path):
    """The control of the test above: with the trajectory, the probe sees armdb.traj. Its
    spline fit solves with numpy, so no scipy is imported (scipy.linalg alone took a fresh
    process ~0.2 s), nor numpy.ma (np.unique's, ~15 ms); the database still is not built."""
    out, modules = _fresh_query()
    assert "trajectory length: " in out
    assert {"armdb.traj", "armdb.traj.bspline"} <= set(modules)
    assert not [m for m in modules if m == "scipy" or m.startswith("scipy.")]
    assert "armdb.db.build" not in modules and "numpy.ma" not in modules


def test_build_database_is_still_armdb_db_s():
    import armdb.db
    import armdb.db.build
    assert armdb.db.build_database is armdb.db.build.build_database
    assert not hasattr(armdb.db, "no_such_name")


def test_spaced_indices_are_the_travel_buckets_first_and_last_included(rng):
    """The trajectory report's samples (pipeline.trajectory.spaced_indices, written without
    np.unique, which imports numpy.ma): the first and last sample and each one where the
    cumulative largest-joint travel enters a new multiple of the step, once each, by a
    plain loop."""
    from armdb.pipeline.trajectory import spaced_indices
    for n, step in ((2, 0.1), (3, 10.0), (50, 0.05), (400, 0.02)):
        q = np.cumsum(rng.normal(scale=0.03, size=(n, 5)), axis=0)
        got = spaced_indices(q, step)
        travel, want, bucket = 0.0, [0], 0
        for i in range(1, n):
            travel += np.abs(q[i] - q[i - 1]).max()
            if np.floor(travel / step) > bucket:
                bucket = np.floor(travel / step)
                want.append(i)
        if want[-1] != n - 1:
            want.append(n - 1)
        assert got.tolist() == want
