"""``armdb query``: table, --json, --out, errors as ``error: ...`` with exit 2."""

import json

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from armdb.cli import main

from _planfakes import BoxChecker, cspace_from_boxes, grid_of

WALL = (np.radians([-30, -45, -200, -200, -200]), np.radians([30, 65, 200, 200, 200]))


class FakeDB:
    def __init__(self, cspace):
        self.cspace = cspace
        self.calls = 0

    def extract(self, scene):
        self.calls += 1
        return self.cspace


@pytest.fixture
def fake_env(monkeypatch, robot):
    """The CLI on a synthetic CSpace and a joint-space box checker (no database needed)."""
    import armdb.cspace.exact as exact
    import armdb.pipeline.run as pipeline_run
    db = FakeDB(cspace_from_boxes(grid_of(robot), [WALL]))
    monkeypatch.setattr(pipeline_run, "open_database", lambda *a, **k: (db, False))
    monkeypatch.setattr(exact, "Checker", lambda robot, obstacles=(), threads=0, **kw: BoxChecker([WALL]))
    return db


def write_scene(tmp_path, data, name="s.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return str(p)


SCENE = {"name": "wall", "obstacles": [{"type": "sphere", "center": [0.4, 0.3, 0.4], "radius": 0.05}],
         "start": {"joints_deg": [-80, 0, 0, 0, 0]}, "goal": {"joints_deg": [80, 10, 0, -20, 0]}}


def run(*args):
    return CliRunner().invoke(main, ["query", *args])


def test_table_output(fake_env, tmp_path):
    r = run(write_scene(tmp_path, SCENE))
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[0].startswith("wall: ") and "planner split" in lines[0]
    assert lines[1].split()[:5] == ["#", "q1", "q2", "q3", "q4"]
    n = int(lines[0].split()[1])
    rows = [l.split() for l in lines[2:2 + n]]
    assert [float(x) for x in rows[0][1:]] == [-80, 0, 0, 0, 0]
    assert [float(x) for x in rows[-1][1:]] == [80, 10, 0, -20, 0]
    assert "time:" in r.stdout and "exact collision checks:" in r.stdout and "end-effector path length" in r.stdout
    assert fake_env.calls == 1


def test_json_and_path_out(fake_env, tmp_path):
    out = tmp_path / "sub" / "path.json"
    r = run(write_scene(tmp_path, SCENE), "--json", "--path-out", str(out), "--no-trajectory")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    d = json.loads(out.read_text())
    assert s["format"] == "armdb.query/1" and s["metrics"] is None and s["files"] == {"path": str(out)}
    assert d["format"] == "armdb.path/1" and d["planner"] == "split" and d["scene"]["name"] == "wall"
    assert {k: v for k, v in d.items() if k not in ("scene", "urdf", "joint_names")} == s["path"]
    wp = np.array(d["waypoints_deg"])
    assert wp.shape[1] == 5 and np.allclose(wp[0], [-80, 0, 0, 0, 0]) and np.allclose(wp[-1], [80, 10, 0, -20, 0])
    assert {"extract", "ik", "astar", "wrist", "validate", "total"} <= set(d["timings_ms"])
    assert d["n_exact_checks"] > 0 and d["ee_path_length_m"] > 0
    # the grid points avoid the wall
    q = np.radians(wp)
    inside = np.all((q >= WALL[0]) & (q <= WALL[1]), axis=1)
    assert not inside.any()


def test_rrt_planner_and_seed(fake_env, tmp_path):
    s = write_scene(tmp_path, SCENE)
    a = json.loads(run(s, "--planner", "rrt", "--seed", "3", "--json", "--no-trajectory").stdout)
    b = json.loads(run(s, "--planner", "rrt", "--seed", "3", "--json", "--no-trajectory").stdout)
    assert a["planner"] == "rrt" and a["path"]["waypoints_deg"] == b["path"]["waypoints_deg"]


@pytest.mark.parametrize("mutate,expected", [
    (lambda d: d["obstacles"][0].update(radius=-1), "obstacles[0].radius: must be a positive finite number"),
    (lambda d: d.update(goal={"joints_deg": [0, 0, 0, 0, 0, 0]}), "goal.joints_deg: needs 5 joint angles"),
    (lambda d: d.update(goal={"joints_deg": [0, 0, 0, 0, 0]}), "goal.joints_deg: the arm collides there"),
    (lambda d: d.update(goal={"position": [3, 0, 0]}), "goal.position: [3, 0, 0] is out of the arm's reach"),
    (lambda d: d["obstacles"].append({"type": "box", "center": [0, 0, 0], "size": 0.1}),
     "obstacles[1]: overlaps the robot's base"),
])
def test_errors_exit_2_without_traceback(fake_env, tmp_path, mutate, expected):
    import copy
    d = copy.deepcopy(SCENE)
    mutate(d)
    r = run(write_scene(tmp_path, d))
    assert r.exit_code == 2
    assert r.stderr.startswith("error: ") and expected in r.stderr
    assert "Traceback" not in r.output


def test_missing_file_and_no_path(fake_env, tmp_path, monkeypatch):
    r = run(str(tmp_path / "nope.yaml"))
    assert r.exit_code == 2 and "cannot read scene file" in r.stderr
    import armdb.cspace.exact as exact
    full = (np.radians([-30, -200, -200, -200, -200]), np.radians([30, 200, 200, 200, 200]))
    fake_env.cspace = cspace_from_boxes(fake_env.cspace.grid, [full])
    monkeypatch.setattr(exact, "Checker", lambda robot, obstacles=(), threads=0, **kw: BoxChecker([full]))
    r = run(write_scene(tmp_path, SCENE))
    assert r.exit_code == 2 and "error: " in r.stderr and "not connected" in r.stderr


def test_real_database_query(request):
    pytest.importorskip("armdb._core")
    pytest.importorskip("armdb.db")
    from pathlib import Path
    db20_path = request.getfixturevalue("db20_path")
    scene = Path(__file__).resolve().parent.parent / "examples" / "scenes" / "paper_exp2.yaml"
    r = run(str(scene), "--db", str(db20_path), "--json", "--no-trajectory")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)["path"]
    assert len(d["waypoints_deg"]) >= 2 and d["n_exact_checks"] > 0


def test_compare_summary_arithmetic():
    from armdb.experiments.compare import format_compare, summarize
    rows = [{"split": {"ok": True, "time_s": 0.01, "search_s": 0.005, "ee_length_m": 1.0, "points": 5},
             "rrt": {"ok": True, "time_s": 0.05, "search_s": 0.045, "ee_length_m": 1.5, "points": 20}},
            {"split": {"ok": True, "time_s": 0.03, "search_s": 0.025, "ee_length_m": 2.0, "points": 7},
             "rrt": {"ok": False, "time_s": 0.2, "error": "x"}},
            {"split": {"ok": True, "time_s": 0.02, "search_s": 0.015, "ee_length_m": 0.5, "points": 6},
             "rrt": {"ok": True, "time_s": 0.07, "search_s": 0.065, "ee_length_m": 1.0, "points": 30}}]
    out = summarize(rows, ("split", "rrt"), 0)
    assert out["summary"]["split"]["success_rate"] == 1.0
    assert out["summary"]["rrt"]["success_rate"] == pytest.approx(2 / 3)
    assert out["summary"]["split"]["mean_time_s"] == pytest.approx(0.02)
    assert out["summary"]["rrt"]["median_time_s"] == pytest.approx(0.06)
    assert out["summary"]["split"]["max_search_s"] == pytest.approx(0.025)
    assert out["summary"]["split"]["p90_search_s"] == pytest.approx(0.015 + 0.8 * 0.01)
    assert out["length_ratio_rrt_over_split"]["mean"] == pytest.approx((1.5 + 2.0) / 2)
    assert out["length_ratio_rrt_over_split"]["n"] == 2
    assert out["speedup_mean_time"] == pytest.approx(0.06 / 0.02)
    assert "3-2 splitting algorithm" in format_compare(out)


def test_compare_command(request, tmp_path):
    pytest.importorskip("armdb._core")
    pytest.importorskip("armdb.db")
    db20_path = request.getfixturevalue("db20_path")
    out = tmp_path / "c.json"
    r = CliRunner().invoke(main, ["compare", "--scenes", "3", "--seed", "1", "--db", str(db20_path), "--out", str(out)])
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    assert d["n_scenes"] == 3 and len(d["scenes"]) == 3
    for row in d["scenes"]:
        kinds = sorted(o["type"] for o in row["scene"]["obstacles"])
        assert kinds == ["box", "sphere"]
    ok = [row["split"]["ok"] for row in d["scenes"]]
    assert d["summary"]["split"]["success_rate"] == pytest.approx(np.mean(ok)) and sum(ok) >= 2
    assert "RRT algorithm" in r.stdout and "path length ratio" in r.stdout
    # seeded: same scenes again
    r2 = CliRunner().invoke(main, ["compare", "--scenes", "3", "--seed", "1", "--db", str(db20_path),
                                   "--out", str(tmp_path / "d.json")])
    assert r2.exit_code == 0, r2.output
    d2 = json.loads((tmp_path / "d.json").read_text())
    assert [x["scene"] for x in d2["scenes"]] == [x["scene"] for x in d["scenes"]]
    r3 = CliRunner().invoke(main, ["compare", "--scenes", "2", "--pairs", "2", "--db", str(db20_path),
                                   "--out", str(tmp_path / "e.json")])
    assert r3.exit_code == 0, r3.output
    d3 = json.loads((tmp_path / "e.json").read_text())
    assert d3["pairs"] == 2 and "2 cubes, 2 spheres" in r3.stdout
    for row in d3["scenes"]:
        assert sorted(o["type"] for o in row["scene"]["obstacles"]) == ["box", "box", "sphere", "sphere"]
    r4 = CliRunner().invoke(main, ["compare", "--pairs", "0", "--db", str(db20_path)])
    assert r4.exit_code == 2 and "--pairs" in r4.output
    r5 = CliRunner().invoke(main, ["compare", "--planners", "split,astar", "--db", str(db20_path)])
    assert r5.exit_code == 2 and "--planners split,astar" in r5.output
    pytest.importorskip("ompl.geometric")
    r6 = CliRunner().invoke(main, ["compare", "--scenes", "2", "--planners", "split,ompl", "--db", str(db20_path),
                                   "--out", str(tmp_path / "f.json")])
    assert r6.exit_code == 0, r6.output
    d6 = json.loads((tmp_path / "f.json").read_text())
    assert set(d6["summary"]) == {"split", "ompl"} and d6["vs_split"]["ompl"]["length_ratio"]["n"] == 2
    assert "OMPL RRTConnect" in r6.stdout


def test_compare_options_reach_every_plan(request, tmp_path):
    """--option sets the planners' options: each scene's RRT run is the one plan_path gives
    with those options, and with a margin every split path keeps that clearance (by the
    pinocchio + coal oracle at 0.25 deg)."""
    pytest.importorskip("armdb._core")
    db20_path = request.getfixturevalue("db20_path")
    from armdb.db import open_db
    from armdb.cspace.exact import Checker
    from armdb.pipeline import plan_path
    from armdb.experiments.compare import random_scene
    from armdb.model.robot import load_robot
    from armdb.scene import parse_scene
    from oracle import PinOracle
    out = tmp_path / "c.json"
    r = CliRunner().invoke(main, ["compare", "--scenes", "3", "--seed", "2", "--db", str(db20_path), "--out", str(out),
                                  "--option", "rrt_goal_bias=0.3", "--option", "margin=0.02"])
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    assert d["options"] == {"rrt_goal_bias": 0.3, "margin": 0.02}
    assert "options rrt_goal_bias=0.3, margin=0.02" in r.stdout and "split stages (mean ms): ik " in r.stdout
    robot = load_robot()
    db = open_db(db20_path, robot)
    rng = np.random.default_rng(2)
    opts = {"rrt_goal_bias": 0.3, "margin": 0.02}
    for i, row in enumerate(d["scenes"]):
        scene, cspace = random_scene(robot, db, rng, i, margin=0.02)
        assert scene.raw == row["scene"]
        ch = Checker(robot, scene.obstacles, margin=0.02)
        res = plan_path(robot, cspace, scene, {**opts, "shortcut": False}, planner="rrt", seed=2 + i,
                        checker=ch)                             # compare runs the paper's method
        assert row["rrt"]["iterations"] == sum(res.info["iterations"])
        assert row["rrt"]["n_checks"] == res.n_checks
        split = plan_path(robot, cspace, parse_scene(row["scene"], "s"), opts, checker=ch)
        hit, clear = PinOracle(robot.urdf_path, scene.obstacles).polyline(split.waypoints_rad, 0.25)
        assert not hit.any() and clear.min() >= 0.02 - 1e-9
    n = d["summary"]["split"]
    assert n["mean_checks"] == pytest.approx(np.mean([x["split"]["n_checks"] for x in d["scenes"]]))
    assert sum(n["mean_stages_s"].values()) == pytest.approx(n["mean_time_s"])
    assert {"ik", "astar", "wrist", "validate", "other"} <= set(n["mean_stages_s"])
    bad = CliRunner().invoke(main, ["compare", "--db", str(db20_path), "--option", "pop_size=40"])
    assert bad.exit_code == 2 and "pop_size has no effect here" in bad.stderr


# -- the trajectory stage through the CLI (synthetic CSpace and checker) ------------------------

def one_line_error(r, *parts):
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1 and "Traceback" not in r.output, err
    for p in parts:
        assert p in err, err


def test_trajectory_written_with_csv_and_summary(fake_env, tmp_path):
    from armdb.traj.trajfile import read_trajectory
    out, csv = tmp_path / "t.json", tmp_path / "t.csv"
    r = run(write_scene(tmp_path, SCENE), "--out", str(out), "--csv", str(csv))
    assert r.exit_code == 0, r.output
    f = read_trajectory(out)
    assert np.allclose(f.waypoints_deg[0], [-80, 0, 0, 0, 0]) and np.allclose(f.waypoints_deg[-1], [80, 10, 0, -20, 0])
    assert f.scene["name"] == "wall" and f.metrics["planner"] == "split"
    assert len(csv.read_text().splitlines()) == len(f.t) + 1
    assert "f1: sum of RMS jerks" in r.stdout and "uniform knots" in r.stdout
    assert "minimum clearance" in r.stdout and f"wrote {out}" in r.stdout


@pytest.mark.parametrize("args,parts", [
    (["--duration", "-1"], ["--duration -1.0: must be > 0"]),
    (["--duration", "nan"], ["--duration nan: must be a finite number"]),
    (["--objectives", "jerk,speed"], ["--objectives jerk,speed: must be a list of distinct names among"]),
    (["--objectives", "jerk,jerk"], ["--objectives jerk,jerk"]),
    (["--no-trajectory", "--out", "x.json"], ["--out needs the trajectory"]),
    (["--no-trajectory", "--show"], ["--show needs the trajectory"]),
])
def test_bad_flags_exit_2(fake_env, tmp_path, args, parts):
    one_line_error(run(write_scene(tmp_path, SCENE), *args), *parts)
    assert fake_env.calls == 0


@pytest.mark.parametrize("args,parts", [
    (["--option", "e2"], ["--option e2: expected KEY=VALUE"]),
    (["--option", "=4"], ["--option =4: expected KEY=VALUE"]),
    (["--option", "e9=1"], ["--option e9=1: unknown option (known: "]),
    (["--option", "e2=abc"], ["--option e2=abc: must be a number"]),
    (["--option", "e2=[1"], ["--option e2=[1: the value is not valid YAML"]),
    (["--option", "pop_size=2"], ["--option pop_size=2: must be >= 4"]),
])
def test_bad_option_flags_exit_2(fake_env, tmp_path, args, parts):
    one_line_error(run(write_scene(tmp_path, SCENE), *args), *parts)
    assert fake_env.calls == 0


def test_option_flags_override_scene_options(fake_env, tmp_path):
    s = write_scene(tmp_path, dict(SCENE, options={"e2": 3.0, "merge_runs": False}))
    r = run(s, "--option", "e2=5", "--option", "objectives=[time, jerk]", "--option", "qnum_std=null",
            "--no-trajectory", "--json")
    assert r.exit_code == 0, r.output
    o = json.loads(r.stdout)["path"]["options"]
    assert o["e2"] == 5.0 and o["merge_runs"] is False and o["qnum_std"] is None
    assert o["objectives"] == ["time", "jerk"]
    # a dedicated flag wins over --option
    r = run(s, "--option", "duration=50", "--duration", "60", "--json", "--no-optimize")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["path"]["options"]["duration"] == 60.0


@pytest.mark.parametrize("options,parts", [
    ({"pop_size": 2}, ["options.pop_size: must be >= 4"]),
    ({"generations": 1.5}, ["options.generations: must be an integer"]),
    ({"duration": 0}, ["options.duration: must be > 0"]),
    ({"dt": 0.01}, ["options.dt: must be <= 0.005"]),
    ({"objectives": ["jerk", "energy"], "weights": [1.0]}, ["options.weights: needs 2 numbers"]),
    ({"weights": [0, 0]}, ["options.weights: at least one weight must be positive"]),
    ({"optimize": "yes"}, ["options.optimize: must be true or false"]),
    ({"limit_points": "never"}, ["options.limit_points: must be one of auto, allow, avoid"]),
])
def test_bad_scene_options_exit_2(fake_env, tmp_path, options, parts):
    one_line_error(run(write_scene(tmp_path, dict(SCENE, options=options))), *parts)
    assert fake_env.calls == 0


def test_start_equal_to_goal_is_an_error(fake_env, tmp_path):
    d = dict(SCENE, goal=SCENE["start"])
    one_line_error(run(write_scene(tmp_path, d), "--out", str(tmp_path / "t.json")),
                   "start and goal are the same configuration")
    assert not (tmp_path / "t.json").exists()
    r = run(write_scene(tmp_path, d), "--no-trajectory")        # the path alone is one point
    assert r.exit_code == 0 and ": 1 path points" in r.stdout


def test_failure_writes_nothing(fake_env, tmp_path):
    out = tmp_path / "o"
    r = run(write_scene(tmp_path, SCENE), "--duration", "0.05", "--out", str(out / "t.json"), "--csv",
            str(out / "t.csv"), "--plots", str(out / "plots"), "--path-out", str(out / "p.json"))
    one_line_error(r, "trajectory: no trajectory within the limits at T = 0.050 s")
    assert not out.exists()


def test_scene_options_reach_the_trajectory(fake_env, tmp_path):
    d = dict(SCENE, options={"duration": 25.0, "optimize": False})
    s = json.loads(run(write_scene(tmp_path, d), "--json").stdout)
    assert s["metrics"]["duration"] == pytest.approx(25.0) and s["metrics"]["chosen"] == -1
    s = json.loads(run(write_scene(tmp_path, d), "--json", "--duration", "30").stdout)   # flags win
    assert s["metrics"]["duration"] == pytest.approx(30.0)


def test_show_opens_the_viewer_on_the_written_file(fake_env, tmp_path, monkeypatch):
    import armdb.viz.meshcat as viz
    calls = []
    monkeypatch.setattr(viz, "show", lambda traj, **kw: calls.append((traj, kw)) or "http://x")
    out = tmp_path / "t.json"
    r = run(write_scene(tmp_path, SCENE), "--out", str(out), "--show")
    assert r.exit_code == 0, r.output
    (traj, kw), = calls
    assert str(traj) == str(out) and kw["block"] is True and len(kw["obstacles"]) == 1
    calls.clear()
    assert run(write_scene(tmp_path, SCENE), "--show").exit_code == 0      # no file: the dict itself
    assert calls[0][0]["format"] == "armdb.trajectory/1"


def test_help_documents_the_options():
    r = CliRunner().invoke(main, ["query", "--help"])
    flat = " ".join(r.output.split())
    for opt in ("--out", "--csv", "--path-out", "--plots", "--no-trajectory", "--no-optimize", "--duration",
                "--objectives", "--show", "--json", "armdb.trajectory/1", "armdb.path/1"):
        assert opt in flat, opt


def test_joint_limit_mask(robot):
    from armdb.pipeline import interior_limit_points, joint_limit_mask
    g = grid_of(robot)
    m = joint_limit_mask(robot, g)
    idx = np.array([[0, 3, 3, 3, 3], [3, 3, 3, 3, g.shape[4] - 1], [3, 3, 3, 3, 3]])
    assert m[tuple(idx.T)].tolist() == [True, True, False]
    inner = np.prod([n - 2 for n in g.shape])
    assert m.sum() == g.size - inner
    q = g.config_rad(idx)
    assert interior_limit_points(robot, q[[2, 0, 2]]) and not interior_limit_points(robot, q[[0, 2, 1]])


def test_path_along_a_limit_is_planned_again_off_the_limits(fake_env, tmp_path, monkeypatch):
    """The only way round this wall is over q2's limit: no trajectory fits that path (it
    turns on the limit), and without the limit there is no path; both reasons are given."""
    import armdb.cspace.exact as exact
    wall = (np.radians([-30, -100, -200, -200, -200]), np.radians([30, 100, 200, 200, 200]))
    fake_env.cspace = cspace_from_boxes(fake_env.cspace.grid, [wall])
    monkeypatch.setattr(exact, "Checker", lambda robot, obstacles=(), threads=0, **kw: BoxChecker([wall]))
    s = write_scene(tmp_path, SCENE)
    r = run(s, "--no-trajectory", "--json")
    wp = np.array(json.loads(r.stdout)["path"]["waypoints_deg"])
    assert np.isclose(np.abs(wp[1:-1, 1]), 120).any()           # the path runs over q2 = +-120 deg
    fake_env.calls = 0
    r = run(s, "--out", str(tmp_path / "t.json"), "--option", "fallback=none")
    one_line_error(r, "trajectory: ", "leaves its position range",
                   "; planned again with the path's grid points off the joint limits: ", "not connected")
    assert fake_env.calls == 2 and not (tmp_path / "t.json").exists()
    # by default OMPL's RRTConnect, with the same checker, goes round where the grid cannot
    r = run(s, "--out", str(tmp_path / "t.json"), "--path-out", str(tmp_path / "p.json"))
    assert r.exit_code == 0, r.output
    p = json.loads((tmp_path / "p.json").read_text())
    assert p["planner"] == "ompl" and p["info"]["fallback_from"] == "split"
    assert "not connected" in p["info"]["fallback_reason"]


def test_second_attempt_off_the_limits_is_recorded(fake_env, tmp_path, monkeypatch):
    import armdb.pipeline.run as pipeline_run
    import armdb.traj as stage                  # trajectory_stage imports plan_trajectory from here
    from armdb.errors import PlanningError
    real, seen = stage.plan_trajectory, []

    def first_fails(robot, waypoints, *args, **kw):
        seen.append(np.array(waypoints))
        if len(seen) == 1:
            raise PlanningError("joint 2 leaves its position range (stand-in)")
        return real(robot, waypoints, *args, **kw)
    monkeypatch.setattr(stage, "plan_trajectory", first_fails)
    monkeypatch.setattr(pipeline_run, "interior_limit_points", lambda robot, w: True)
    s = json.loads(run(write_scene(tmp_path, SCENE), "--json").stdout)
    m = s["metrics"]
    assert len(seen) == 2 and m["path_attempts"] == 2 and m["limit_points"] == "avoid"
    assert m["rejected_paths"] == [f"{tmp_path / 's.yaml'}: trajectory: joint 2 leaves its position range (stand-in)"]
    assert m["timings"]["optimize_rejected"] >= 0 and fake_env.calls == 2


def test_list_options_names_every_scene_option():
    from armdb.settings import OPTION_SPECS, default_options
    r = CliRunner().invoke(main, ["query", "--list-options"])
    assert r.exit_code == 0, r.output
    default_options()
    names = [line.split(" (default ")[0] for line in r.output.splitlines() if not line.startswith(" ")]
    assert names == list(OPTION_SPECS) and "margin (default 0.01)" in r.output
