"""Arms other than the shipped one: a 4-joint arm (one wrist joint) and a 6-joint arm (three
wrist joints), both without the analytic IK. The numeric IK against pinocchio's forward
kinematics; the 3-2 split and the grid RRT against the pinocchio + coal oracle at 0.25 deg;
the command line with --urdf."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from armdb.cli import main
from armdb.model.robot import load_robot
from oracle import PinOracle

DATA = Path(__file__).parent.parent / "examples" / "robots"
ARMS = {"arm4": DATA / "arm4.urdf", "arm6": DATA / "arm6.urdf"}


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm(request):
    return load_robot(ARMS[request.param])


@pytest.fixture(scope="module")
def arm_db(arm, armdb_cache):
    from armdb.db import ensure_db, open_db
    db = open_db(ensure_db(arm, 30, 30, progress=False), arm)
    yield db
    db.close()


def test_the_test_arms_have_no_analytic_ik(arm):
    from armdb.plan.ik import yaw_planar_geometry
    assert arm.dof in (4, 6) and yaw_planar_geometry(arm) is None


def test_numeric_ik_reaches_the_point_by_pinocchio(arm):
    import pinocchio as pin
    from armdb.plan.ik import ik_solutions
    model = pin.buildModelFromUrdf(str(arm.urdf_path))
    data = model.createData()
    tool = model.getFrameId("tool")

    def tcp(q):
        pin.framesForwardKinematics(model, data, np.asarray(q, dtype=np.float64))
        return data.oMf[tool].translation.copy()

    rng = np.random.default_rng(7)
    found = 0
    for q in arm.lower + (arm.upper - arm.lower) * rng.random((20, arm.dof)):
        p = tcp(q)
        sols = ik_solutions(arm, p)
        found += len(sols) > 0
        assert np.all(arm.within_limits(sols))
        for s in sols:
            assert np.linalg.norm(tcp(s) - p) < 1e-7
        assert len(np.unique(np.round(sols, 4), axis=0)) == len(sols)       # distinct solutions
    assert found >= 19


@pytest.mark.parametrize("planner", ["split", "rrt"])
def test_planners_give_exactly_free_paths(arm, arm_db, planner):
    from armdb.pipeline import plan_path
    from armdb.experiments.compare import random_scene
    rng = np.random.default_rng(3)
    for i in range(4):
        scene, cspace = random_scene(arm, arm_db, rng, i)
        path = plan_path(arm, arm_db, scene, planner=planner, seed=i)
        assert path.waypoints_rad.shape[1] == arm.dof and path.grid_path.shape[1] == arm.dof
        assert not cspace.blocked[tuple(path.grid_path.T)].any()       # never through a blocked cell
        np.testing.assert_allclose(arm.tcp(path.waypoints_rad[[0, -1]]),
                                   [scene.start.position, scene.goal.position], atol=1e-6)
        hit, clear = PinOracle(arm.urdf_path, scene.obstacles).polyline(path.waypoints_rad, 0.25)
        assert not hit.any() and clear.min() >= path.options["margin"] - 1e-9


def test_a_three_joint_arm_plans_with_the_rrt_and_the_split_says_why_not(tmp_path, armdb_cache):
    import re
    from armdb.db import ensure_db, open_db
    from armdb.errors import PlanningError
    from armdb.pipeline import plan_path
    from armdb.experiments.compare import random_scene
    text = ARMS["arm4"].read_text()
    text = re.sub(r'  <link name="link4">.*?</link>\n', "", text, flags=re.S)
    text = re.sub(r'  <joint name="joint4".*?</joint>\n', "", text, flags=re.S).replace(
        '<parent link="link4"/>\n    <child link="tool"/>', '<parent link="link3"/>\n    <child link="tool"/>')
    (tmp_path / "arm3.urdf").write_text(text)
    (tmp_path / "arm3.limits.yaml").write_text("acceleration: [7, 7, 7]\njerk: [8, 8, 8]\n")
    arm = load_robot(tmp_path / "arm3.urdf")
    assert arm.dof == 3
    db = open_db(ensure_db(arm, 30, 30, progress=False), arm)
    scene, _ = random_scene(arm, db, np.random.default_rng(1))
    path = plan_path(arm, db, scene, planner="rrt")
    hit, clear = PinOracle(arm.urdf_path, scene.obstacles).polyline(path.waypoints_rad, 0.25)
    assert not hit.any() and clear.min() >= path.options["margin"] - 1e-9
    with pytest.raises(PlanningError, match="needs at least 4 joints.*this arm has 3: choose another --planner"):
        plan_path(arm, db, scene, planner="split")
    db.close()


def test_info_describes_another_arms_database_by_its_stored_urdf(arm, arm_db):
    r = CliRunner().invoke(main, ["info", str(arm_db.path), "--no-verify"])
    assert r.exit_code == 0, r.output
    assert f"robot       {arm.name}  model key {arm.sha256[:16]}" in r.stdout
    assert f"q{arm.dof}  " in r.stdout and f"q{arm.dof + 1}  " not in r.stdout
    r = CliRunner().invoke(main, ["info", str(arm_db.path), "--no-verify", "--urdf", str(ARMS["arm6" if arm.dof == 4 else "arm4"])])
    assert r.exit_code == 2 and "built for another robot" in r.stderr


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_an_arm_without_a_limits_file_has_no_acceleration_or_jerk_limit(tmp_path):
    from armdb.traj import TrajectorySettings, plan_trajectory, summary_text
    (tmp_path / "arm4.urdf").write_text(ARMS["arm4"].read_text())          # no arm4.limits.yaml beside it
    arm = load_robot(tmp_path / "arm4.urdf")
    assert np.isinf(arm.acceleration).all() and np.isinf(arm.jerk).all()
    r = plan_trajectory(arm, np.radians([[40, 30, 60, 40], [0, 40, 50, 20], [-40, 20, 70, 30]]),
                        TrajectorySettings(pop_size=8, generations=3))
    m = r.after.margins
    assert m["acceleration"]["joint"] is None and m["jerk"]["joint"] is None
    assert 0 < m["velocity"]["rel"] < 1 and m["velocity"]["joint"] in range(1, 5)
    text = summary_text(r)
    assert "acceleration  no limit given" in text and "jerk          no limit given" in text and "nan" not in text


def _scene_6(tmp_path):
    arm = load_robot(ARMS["arm6"])
    qa, qb = np.radians([40, 30, 60, 40, 0, 20]), np.radians([-40, 30, 60, 40, 0, -20])
    mid = arm.tcp((qa + qb) / 2)
    scene = {"name": "arm6", "obstacles": [{"type": "sphere", "center": [round(float(x), 3) for x in mid],
                                            "radius": 0.06}],
             "start": {"position": [round(float(x), 4) for x in arm.tcp(qa)]},
             "goal": {"joints_deg": [-40, 30, 60, 40, 0, -20]}}
    p = tmp_path / "arm6.yaml"
    p.write_text(yaml.safe_dump(scene))
    return arm, p


def test_query_command_plans_for_another_urdf(tmp_path):
    arm, s = _scene_6(tmp_path)
    out = tmp_path / "t.json"
    r = CliRunner().invoke(main, ["query", str(s), "--urdf", str(ARMS["arm6"]), "--step", "30", "--voxel", "30",
                                  "--out", str(out), "--json", "--option", "generations=8", "--option", "pop_size=12"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    wp = np.array(d["path"]["waypoints_deg"])
    assert wp.shape[1] == 6 and np.allclose(wp[-1], [-40, 30, 60, 40, 0, -20])
    from armdb.traj.trajfile import read_trajectory
    t = read_trajectory(out)
    assert Path(t.urdf) == ARMS["arm6"].resolve() and t.q.shape[1] == 6
    # MuJoCo finds the arm by the file's (absolute) URDF path; moved away, it asks for --urdf
    r = CliRunner().invoke(main, ["verify", str(out)])
    assert r.exit_code == 0 and "result: ok" in r.stdout, r.output
    d = json.loads(out.read_text())
    d["urdf"] = str(tmp_path / "gone" / "arm6.urdf")
    if d.get("model"):                           # the model record names the URDF too
        d["model"]["urdf"] = d["urdf"]
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps(d))
    r = CliRunner().invoke(main, ["verify", str(moved)])
    assert r.exit_code == 2 and "which is not here" in r.stderr and "give --urdf" in r.stderr
    r = CliRunner().invoke(main, ["verify", str(moved), "--urdf", str(ARMS["arm6"])])
    assert r.exit_code == 0 and "result: ok" in r.stdout, r.output


def test_urdf_paths_are_kept_absolute(monkeypatch):
    monkeypatch.chdir(DATA)
    assert Path(load_robot("arm4.urdf").urdf_path) == ARMS["arm4"].resolve()


def test_a_database_of_another_arm_is_refused(tmp_path, db20_path):
    _, s = _scene_6(tmp_path)
    r = CliRunner().invoke(main, ["query", str(s), "--urdf", str(ARMS["arm6"]), "--db", str(db20_path),
                                  "--no-trajectory"])
    assert r.exit_code == 2 and "built for another robot" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_missing_urdf_is_a_one_line_error(tmp_path):
    _, s = _scene_6(tmp_path)
    r = CliRunner().invoke(main, ["query", str(s), "--urdf", str(tmp_path / "none.urdf")])
    assert r.exit_code == 2 and "cannot read URDF" in r.stderr and "Traceback" not in r.output
