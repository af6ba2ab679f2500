"""``armdb experiments``: summary and figures of the paper's four experiments, with the
query pipeline replaced by a stand-in that returns hand-made trajectories (the real
pipeline is another module's work)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from armdb.cli import main
from armdb.experiments import table7 as ex
from armdb.errors import ArmdbError, PlanningError
from armdb.model.robot import load_robot
from armdb.scene import Obstacle

from sim_helpers import fcl_contacts, quintic_trajectory, write

ROBOT = load_robot()

# arm motions away from the obstacles (which all lie at x, y > 0 in Table 7)
CLEAN = {
    "paper_exp1": [(150, 20, 40, 20, 0), (120, 40, 40, 20, 0), (100, 30, 60, 10, 0)],
    "paper_exp2": [(-150, 30, 30, 0, 0), (-120, 40, 50, 10, 0)],
}
HIT = [(0, 20, 40, 20, 0), (40, 30, 40, 20, 0)]


def obstacle_dicts(obs):
    out = []
    for o in obs:
        if o.kind == "sphere":
            out.append({"type": "sphere", "center": list(map(float, o.center)), "radius": o.radius})
        elif o.kind == "box":
            out.append({"type": "box", "center": list(map(float, o.center)), "size": list(map(float, o.size))})
        else:
            out.append({"type": "cylinder", "center": list(map(float, o.center)), "radius": o.radius,
                        "height": o.height})
    return out


@pytest.fixture
def scenes(tmp_path):
    """Four scene files (Table 7 obstacles; exp 4 gets one more sphere right on its path)."""
    d = tmp_path / "scenes"
    d.mkdir()
    tr = quintic_trajectory(ROBOT, HIT)
    q = np.array(tr["q"])
    wrist = ROBOT.fk(q[len(q) // 2])[4][:3, 3]
    table7 = {
        "paper_exp1": [Obstacle("sphere", np.array([0.25, 0, 0.4]), radius=0.1),
                       Obstacle("cylinder", np.array([0.4, 0.3, 0.13]), radius=0.1, height=0.2)],
        "paper_exp2": [Obstacle("box", np.array([0.47, 0.2, 0.13]), size=np.full(3, 0.2)),
                       Obstacle("box", np.array([0.3, 0.15, 0.48]), size=np.full(3, 0.1)),
                       Obstacle("box", np.array([0.24, 0.02, 0.45]), size=np.full(3, 0.1))],
        "paper_exp3": [Obstacle("cylinder", np.array([0.25, 0, 0.08]), radius=0.08, height=0.1)],
        "paper_exp4": [Obstacle("box", np.array([0.47, 0.2, 0.13]), size=np.full(3, 0.1)),
                       Obstacle("sphere", wrist, radius=0.04)],
    }
    for name, obs in table7.items():
        (d / f"{name}.yaml").write_text(yaml.safe_dump({
            "name": name, "obstacles": obstacle_dicts(obs),
            "start": {"joints_deg": [0, 0, 0, 0, 0]}, "goal": {"joints_deg": [0, 0, 0, 0, 0]}}))
    # independent truth for the clean ones: FCL sees no contact along the planned motion
    for name, wps in CLEAN.items():
        qq = np.array(quintic_trajectory(ROBOT, wps)["q"])
        assert all(not fcl_contacts(ROBOT, qq[k], table7[name]) for k in range(0, len(qq), 5)), name
    return d


def fake_run_query(scene_path, out, plots, seed=0, options=None):
    """Stand-in for armdb.pipeline.run_query."""
    assert seed == 0 and options == {"shortcut": False}     # the paper's method: no shortcut
    raw = yaml.safe_load(open(scene_path))
    name = raw["name"]
    if name == "paper_exp3":
        raise PlanningError(f"{scene_path}: no collision-free path (stand-in)")
    wps = CLEAN.get(name, HIT)
    tr = quintic_trajectory(ROBOT, wps, scene=raw)
    tr["metrics"] = {"timings": {"extract": 0.25, "astar": 0.5, "wrist": 0.25, "nsga2": 2.0}}
    out.parent.mkdir(parents=True, exist_ok=True)
    return write(tr, out), {"timings": tr["metrics"]["timings"]}


def test_stage_times_and_table():
    assert ex.stage_times({"timings": {"ik": 0.1, "astar": 0.4, "optimize": 2.0, "total": 2.5}}) == (0.5, 2.0)
    assert ex.stage_times({}, {"timings": {"search": 1.0, "nsga_ii": 3.0}}) == (1.0, 3.0)
    assert ex.stage_times(None, None) == (None, None)
    rows = [{"experiment": 1, "planned": True, "collision_free": True, "limits_ok": True, "error": None,
             "torque_rms_error_Nm": [1e-4, 2e-4, 3e-4, 4e-4, 5e-4], "plan_s": 0.5, "optimize_s": 2.0,
             "duration_s": 6.0, "contacts": [], "breaches": []},
            {"experiment": 2, "planned": False, "collision_free": None, "limits_ok": None, "error": "no path",
             "torque_rms_error_Nm": None, "plan_s": None, "optimize_s": None, "duration_s": None,
             "contacts": [], "breaches": []}]
    text = ex.summary_table(rows)
    lines = text.splitlines()
    assert "collision-free" in lines[0] and "RMS tau J5" in lines[0] and "optimize s" in lines[0]
    assert lines[1].split()[:4] == ["1", "yes", "yes", "yes"] and "0.0005" in lines[1]
    assert lines[2].split()[:4] == ["2", "NO", "-", "-"]
    assert "exp 2: not planned: no path" in text
    assert ex.all_ok(rows[:1]) and not ex.all_ok(rows)
    # the Figs. 12-13 table, from a trajectory file's metrics (armdb.traj.befores)
    metrics = {"befores": {k: {"duration_s": 7.5, "acc_reduction_pct": [10.0 * i + j for j in range(5)],
                               "jerk_reduction_pct": [-1.5] * 5} for i, k in enumerate(("uniform", "chord"))}}
    rows[0]["reductions"] = ex.reductions_of(metrics)
    lines = ex.summary_table(rows).splitlines()
    i = lines.index(next(line for line in lines if line.startswith("peak reduction % after NSGA-II")))
    assert lines[i + 2].split() == ["1", "uniform", "knots", "7.50", "0.0", "1.0", "2.0", "3.0", "4.0"] + ["-1.5"] * 5
    assert lines[i + 3].split()[:8] == ["1", "chord-length", "knots", "7.50", "10.0", "11.0", "12.0", "13.0"]
    assert ex.reductions_of({"timings": {}}) is None


def test_experiments_end_to_end_with_a_stand_in_pipeline(scenes, tmp_path, monkeypatch):
    monkeypatch.setattr(ex, "run_query", fake_run_query)      # the stand-in pipeline
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["experiments", "--out", str(out), "--scenes-dir", str(scenes)])
    import traceback
    assert isinstance(r.exception, SystemExit), "".join(traceback.format_exception(*r.exc_info))
    assert r.exit_code == 1, r.output                 # exp 3 not planned, exp 4 hits its sphere
    table = r.output[r.output.index("exp  planned"):]
    rows = {int(l.split()[0]): l.split() for l in table.splitlines()[1:5]}
    assert rows[1][:4] == ["1", "yes", "yes", "yes"] and rows[2][:4] == ["2", "yes", "yes", "yes"]
    assert rows[3][:2] == ["3", "NO"]
    assert rows[4][:3] == ["4", "yes", "NO"]
    assert rows[1][-3:-1] == ["1.00", "2.00"]          # planning and optimisation times
    assert "exp 4: contact link4 <-> obstacle1:sphere" in r.output or \
        "exp 4: contact link5 <-> obstacle1:sphere" in r.output
    summary = json.loads((out / "summary.json").read_text())
    assert [s["planned"] for s in summary] == [True, True, False, True]
    for s in summary[:2]:       # what `armdb verify --control servo-ff` reports for the trajectory
        assert s["collision_free"] and s["control"] == "servo-ff"
        v = CliRunner().invoke(main, ["verify", s["trajectory"], "--json", "--control", "servo-ff"])
        np.testing.assert_allclose(s["torque_rms_error_Nm"], json.loads(v.output)["torque_rms_error_Nm"], rtol=1e-12)
    assert "RMS tau: MuJoCo (servo-ff control) vs analytic" in r.output
    for f in ("fig16_exp1.png", "fig17_exp2.png", "fig19_exp4.png", "fig20_torque_exp1.png",
              "fig20_torque_exp4.png", "fig21_rms.png", "exp1/scene.png", "summary.txt"):
        assert (out / f).stat().st_size > 1000, f
    assert not (out / "fig18_exp3.png").exists()


def test_missing_scenes_are_errors(tmp_path):
    r = CliRunner().invoke(main, ["experiments", "--scenes-dir", str(tmp_path / "none")])
    assert r.exit_code == 2 and "paper_exp1.yaml: scene file not found" in r.output
    with pytest.raises(ArmdbError):
        ex.find_scenes(tmp_path / "none")
