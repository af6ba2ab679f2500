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
    import armdb.commands.query as q
    import armdb.exact as exact
    db = FakeDB(cspace_from_boxes(grid_of(robot), [WALL]))
    monkeypatch.setattr(q, "open_database", lambda *a, **k: db)
    monkeypatch.setattr(exact, "Checker", lambda robot, obstacles=(), threads=0: BoxChecker([WALL]))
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


def test_json_and_out(fake_env, tmp_path):
    out = tmp_path / "sub" / "path.json"
    r = run(write_scene(tmp_path, SCENE), "--json", "--out", str(out))
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d == json.loads(out.read_text())
    assert d["format"] == "armdb.path/1" and d["planner"] == "split"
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
    a = json.loads(run(s, "--planner", "rrt", "--seed", "3", "--json").stdout)
    b = json.loads(run(s, "--planner", "rrt", "--seed", "3", "--json").stdout)
    assert a["planner"] == "rrt" and a["waypoints_deg"] == b["waypoints_deg"]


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
    import armdb.exact as exact
    full = (np.radians([-30, -200, -200, -200, -200]), np.radians([30, 200, 200, 200, 200]))
    fake_env.cspace = cspace_from_boxes(fake_env.cspace.grid, [full])
    monkeypatch.setattr(exact, "Checker", lambda robot, obstacles=(), threads=0: BoxChecker([full]))
    r = run(write_scene(tmp_path, SCENE))
    assert r.exit_code == 2 and "error: " in r.stderr and "not connected" in r.stderr


def test_real_database_query(request):
    pytest.importorskip("armdb._core")
    pytest.importorskip("armdb.db")
    from pathlib import Path
    db20_path = request.getfixturevalue("db20_path")
    scene = Path(__file__).resolve().parent.parent / "examples" / "scenes" / "paper_exp2.yaml"
    r = run(str(scene), "--db", str(db20_path), "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert len(d["waypoints_deg"]) >= 2 and d["n_exact_checks"] > 0


def test_compare_summary_arithmetic():
    from armdb.plan.compare import format_compare, summarize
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
    assert 0 <= d["summary"]["split"]["success_rate"] <= 1
    assert "RRT algorithm" in r.stdout and "path length ratio" in r.stdout
    # seeded: same scenes again
    r2 = CliRunner().invoke(main, ["compare", "--scenes", "3", "--seed", "1", "--db", str(db20_path),
                                   "--out", str(tmp_path / "d.json")])
    d2 = json.loads((tmp_path / "d.json").read_text())
    assert [x["scene"] for x in d2["scenes"]] == [x["scene"] for x in d["scenes"]]
