"""The online pipeline end to end on the real step-20 database: ``armdb query`` writes a
trajectory file that is re-checked here independently — every sample within every
Table 1 limit on a dense quintic-Hermite re-evaluation (torques by pinocchio), through
every waypoint, collision-free under python-fcl at <= 0.5 deg — and that ``armdb verify``
(MuJoCo) passes; then ``armdb experiments`` on the paper's scenes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from armdb.cli import main

from sim_helpers import fcl_clearance, fcl_contacts, rnea_torques

pytest.importorskip("armdb._core")
SCENES = Path(__file__).resolve().parent.parent / "examples" / "scenes"
SCENE = SCENES / "paper_exp1.yaml"       # a paper scene that plans with the shipped arm
PNG = b"\x89PNG\r\n\x1a\n"


def cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def planned(request, tmp_path_factory):
    """One full query: trajectory, CSV, figures, path, JSON summary."""
    db = request.getfixturevalue("db20_path")
    d = tmp_path_factory.mktemp("query")
    r = cli("query", SCENE, "--db", db, "--out", d / "traj.json", "--csv", d / "traj.csv", "--plots", d / "plots",
            "--path-out", d / "path.json", "--json")
    assert r.exit_code == 0, r.output
    return {"dir": d, "summary": json.loads(r.stdout), "db": db}


@pytest.fixture(scope="module")
def traj(planned):
    from armdb.traj.trajfile import read_trajectory
    return read_trajectory(planned["dir"] / "traj.json")


# -- independent dense re-evaluation: quintic Hermite between samples -------------------

def hermite(t, q, qd, qdd, m=4):
    """q, qd, qdd, qddd at m points per sample interval (left ends, interval by interval)
    and at the last sample, of the quintics matching q, qd, qdd at both ends of every
    interval. Exact where the trajectory is one quintic between two samples."""
    h = np.diff(t)[:, None]
    p0, p1, v0, v1, a0, a1 = q[:-1], q[1:], qd[:-1], qd[1:], qdd[:-1], qdd[1:]
    A = p1 - (p0 + v0 * h + a0 * h ** 2 / 2)
    B = v1 - (v0 + a0 * h)
    C = a1 - a0
    c3 = (20 * A - 8 * B * h + C * h ** 2) / (2 * h ** 3)
    c4 = (-30 * A + 14 * B * h - 2 * C * h ** 2) / (2 * h ** 4)
    c5 = (12 * A - 6 * B * h + C * h ** 2) / (2 * h ** 5)

    def at(s):
        return (p0 + v0 * s + a0 * s ** 2 / 2 + c3 * s ** 3 + c4 * s ** 4 + c5 * s ** 5,
                v0 + a0 * s + 3 * c3 * s ** 2 + 4 * c4 * s ** 3 + 5 * c5 * s ** 4,
                a0 + 6 * c3 * s + 12 * c4 * s ** 2 + 20 * c5 * s ** 3,
                6 * c3 + 24 * c4 * s + 60 * c5 * s ** 2)
    pts = [at(h * k / m) for k in range(m)]
    end = [x[-1:] for x in at(h)]
    return [np.concatenate([np.stack([p[i] for p in pts], axis=1).reshape(-1, q.shape[1]), end[i]])
            for i in range(4)]


def test_hermite_reproduces_a_quintic():
    rng = np.random.default_rng(0)
    c = rng.normal(size=(6, 2))
    t = np.linspace(0, 1, 11)

    def poly(x, d):
        ks = np.arange(6)
        f = np.array([np.prod(np.arange(k - d + 1, k + 1)) if k >= d else 0 for k in ks], dtype=float)
        return sum(f[k] * c[k] * (x[:, None] ** max(k - d, 0)) for k in ks if k >= d)
    q, qd, qdd, qddd = hermite(t, poly(t, 0), poly(t, 1), poly(t, 2), m=4)
    tf = np.concatenate([(t[:-1, None] + np.diff(t)[:, None] * np.arange(4) / 4).ravel(), t[-1:]])
    for got, d in ((q, 0), (qd, 1), (qdd, 2), (qddd, 3)):
        np.testing.assert_allclose(got, poly(tf, d), atol=1e-9)


# -- the trajectory file -----------------------------------------------------------------

def test_trajectory_file_is_complete(planned, traj, robot):
    d = planned["dir"]
    raw = json.loads((d / "traj.json").read_text())
    assert raw["format"] == "armdb.trajectory/1"
    assert raw["scene"] == yaml.safe_load(SCENE.read_text())             # the scene as read
    assert Path(traj.urdf).resolve() == Path(robot.urdf_path).resolve()
    assert tuple(traj.joint_names) == tuple(robot.joint_names)
    step = np.diff(traj.t)
    assert traj.t[0] == 0 and step.max() <= 0.005 + 1e-12 and step.min() > 0
    m = traj.metrics
    for k in ("timings", "path_joint_length_rad", "path_ee_length_m", "trajectory_joint_length_rad",
              "trajectory_ee_length_m", "f1_before", "f1_after", "f2_before", "f2_after", "peak_acceleration_after",
              "peak_jerk_after", "acc_reduction_pct", "jerk_reduction_pct", "limit_margins", "min_clearance_m",
              "exact_checks", "waypoint_times_s"):
        assert k in m, k
    assert {"extract", "ik", "astar", "wrist", "validate", "fit", "optimize", "check", "clearance", "total"} <= set(m["timings"])
    assert m["f1_after"] <= m["f1_before"] and m["f2_after"] <= m["f2_before"]
    assert m["exact_checks"] >= m["exact_checks_path"] + m["exact_checks_trajectory"] > 0
    # the discrete path: exact start and goal at the scene's TCP positions, and all of it fitted
    path = json.loads((d / "path.json").read_text())
    scene = yaml.safe_load(SCENE.read_text())
    W = np.radians(traj.waypoints_deg)
    assert np.abs(robot.tcp(W[0]) - scene["start"]["position"]).max() < 1e-6
    assert np.abs(robot.tcp(W[-1]) - scene["goal"]["position"]).max() < 1e-6
    P = np.array(path["waypoints_deg"])
    assert all(np.abs(traj.waypoints_deg - p).max(axis=1).min() < 1e-6 for p in P)
    # rest to rest
    for a in (traj.qd, traj.qdd, traj.qddd):
        assert np.abs(a[[0, -1]]).max() < 1e-6


def test_passes_every_waypoint(traj):
    """q at each waypoint time, by a Taylor expansion from the nearest sample (error
    below snap * h^4 / 24 with h <= 2.5 ms)."""
    tw = np.asarray(traj.metrics["waypoint_times_s"])
    W = np.radians(traj.waypoints_deg)
    assert len(tw) == len(W) and tw[0] == 0 and abs(tw[-1] - traj.t[-1]) < 1e-9
    i = np.clip(np.searchsorted(traj.t, tw), 0, len(traj.t) - 1)
    i = np.where((i > 0) & (np.abs(traj.t[i - 1] - tw) < np.abs(traj.t[i] - tw)), i - 1, i)
    h = (tw - traj.t[i])[:, None]
    q = traj.q[i] + traj.qd[i] * h + traj.qdd[i] * h ** 2 / 2 + traj.qddd[i] * h ** 3 / 6
    assert np.abs(q - W).max() < 1e-6


def test_every_table1_limit_on_a_dense_reevaluation(traj, robot):
    t, q = traj.t, traj.q
    # the file's derivatives are the derivatives of its positions
    for a, b in ((q, traj.qd), (traj.qd, traj.qdd), (traj.qdd, traj.qddd)):
        fd = np.gradient(a, t, axis=0)
        assert np.abs(fd[2:-2] - b[2:-2]).max() < 1e-3 * max(1.0, np.abs(b).max())
    Q, QD, QDD, QDDD = hermite(t, q, traj.qd, traj.qdd, m=4)
    np.testing.assert_allclose(QDDD[::4][:-1], traj.qddd[:-1], atol=0.02 * robot.jerk.max())
    tol = 1 + 1e-6
    assert np.all(Q >= robot.lower - 1e-9) and np.all(Q <= robot.upper + 1e-9)
    assert np.all(np.abs(QD) <= robot.velocity * tol)
    assert np.all(np.abs(QDD) <= robot.acceleration * tol)
    assert np.all(np.abs(QDDD) <= robot.jerk * tol) and np.all(np.abs(traj.qddd) <= robot.jerk * tol)
    # torques: pinocchio on the file's samples and on the dense points
    tau = rnea_torques(robot, q, traj.qd, traj.qdd)
    assert np.abs(tau - traj.tau).max() < 1e-6 * robot.effort.max()
    tau_dense = rnea_torques(robot, Q, QD, QDD)
    assert np.all(np.abs(tau_dense) <= robot.effort * tol)


def test_collision_free_under_python_fcl(traj, robot):
    from armdb.scene import load_scene
    obstacles = load_scene(SCENE).obstacles
    Q = hermite(traj.t, traj.q, traj.qd, traj.qdd, m=4)[0]
    # a subsequence with every joint moving <= 0.5 deg between consecutive configurations
    lim = np.radians(0.5)
    keep, last = [0], Q[0]
    for k in range(1, len(Q)):
        if np.abs(Q[k] - last).max() > lim:
            keep.append(k - 1)
            last = Q[k - 1]
    keep.append(len(Q) - 1)
    sel = Q[np.unique(keep)]
    assert np.degrees(np.abs(np.diff(sel, axis=0)).max()) <= 0.5
    hits = [(k, c) for k, x in enumerate(sel) if (c := fcl_contacts(robot, x, obstacles))]
    assert not hits, hits[:3]
    # the reported minimum clearance is python-fcl's distance at that sample
    m = traj.metrics
    k = int(np.argmin(np.abs(traj.t - m["min_clearance_t_s"])))
    assert 0 < m["min_clearance_m"] == pytest.approx(fcl_clearance(robot, traj.q[k], obstacles), abs=1e-4)


def test_verify_passes(planned):
    """The planned motion, followed by servos with feed-forward, is clean in MuJoCo. (The
    default PD servo without feed-forward sags by tau / Kp, ~0.3 deg here; this plan starts
    0.1 mm from its sphere, so that run may touch it: the margin of the plan decides.)"""
    r = cli("verify", planned["dir"] / "traj.json", "--control", "servo-ff")
    assert r.exit_code == 0, r.output
    assert "contacts: none" in r.output and "result: ok" in r.output
    r = cli("verify", planned["dir"] / "traj.json")
    assert r.exit_code in (0, 1) and "position/velocity servo (PD, no feed-forward)" in r.output


def test_csv_plots_and_json_summary(planned, traj):
    d, s = planned["dir"], planned["summary"]
    lines = (d / "traj.csv").read_text().splitlines()
    assert lines[0].split(",")[:3] == ["t", "q1", "q2"] and len(lines) == len(traj.t) + 1
    row = np.array(lines[-1].split(","), dtype=float)
    np.testing.assert_allclose(row[1:6], traj.q[-1], atol=1e-9)
    names = {"fit.png", "objectives.png", "acceleration.png", "jerk.png", "scene.png"}
    assert {p.name for p in (d / "plots").iterdir()} == names
    for n in names:
        b = (d / "plots" / n).read_bytes()
        assert b[:8] == PNG and len(b) > 5000, n
    assert s["format"] == "armdb.query/1" and s["files"]["trajectory"] == str(d / "traj.json")
    assert s["metrics"] == traj.metrics and s["path"]["planner"] == "split"
    assert s["timings"]["total"] >= s["timings"]["optimize"] > 0


def test_no_optimize_and_three_objectives(planned, tmp_path):
    r = cli("query", SCENE, "--db", planned["db"], "--no-optimize", "--json")
    assert r.exit_code == 0, r.output
    m = json.loads(r.stdout)["metrics"]
    assert m["chosen"] == -1 and m["pareto_size"] == 0 and m["f1_after"] == pytest.approx(m["f1_before"])
    assert m["timings"]["optimize"] == 0
    out = tmp_path / "t3.json"
    r = cli("query", SCENE, "--db", planned["db"], "--objectives", "time,jerk,energy", "--out", out, "--json")
    assert r.exit_code == 0, r.output
    m = json.loads(out.read_text())["metrics"]
    assert m["objectives"] == ["time", "jerk", "energy"] and m["pareto_size"] > 0
    assert m["duration"] <= m["duration_before"] * 2.0 + 1e-9
    r = cli("verify", out, "--control", "servo-ff")          # the planned motion (see test_verify_passes)
    assert r.exit_code == 0, r.output


def test_fixed_duration(planned):
    r = cli("query", SCENE, "--db", planned["db"], "--duration", "20", "--no-optimize", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["metrics"]["duration"] == pytest.approx(20.0)


# -- the paper's experiments -------------------------------------------------------------

def test_experiments_end_to_end(db20_path, tmp_path):
    """All four paper scenes plan and verify clean in MuJoCo (servos with feed-forward: the
    planned motion), with every figure written; exit 0."""
    out = tmp_path / "exp"
    r = cli("experiments", "--out", out)
    rows = json.loads((out / "summary.json").read_text())
    assert len(rows) == 4 and [row["experiment"] for row in rows] == [1, 2, 3, 4]
    for row in rows:
        assert row["planned"] and row["error"] is None, row
        assert row["collision_free"] and row["limits_ok"], row
        assert row["control"] == "servo-ff"
        # the feedback carries only the integrator's error: far below the torques (0.1-12 N m)
        assert max(row["torque_rms_error_Nm"]) < 1e-3 and max(row["tracking_max_rad"]) < 1e-5, row
        assert row["plan_s"] > 0 and row["optimize_s"] > 0
        assert set(row["reductions"]) == {"uniform", "chord", "centripetal"}
        k = row["experiment"]
        for f in (f"fig{15 + k}_exp{k}.png", f"fig20_torque_exp{k}.png", f"exp{k}/scene.png",
                  f"exp{k}/trajectory.json", f"exp{k}/query_plots/scene.png", f"exp{k}/query_plots/fit.png"):
            assert (out / f).stat().st_size > 1000, f
    assert r.exit_code == 0, r.output
    assert (out / "fig21_rms.png").read_bytes()[:8] == PNG
    assert "peak reduction % after NSGA-II" in r.output and "uniform knots" in r.output
