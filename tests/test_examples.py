"""The paper's scenes (examples/scenes) planned on the real step-20 database, and the
result re-checked independently against the exact geometry."""

import re
from pathlib import Path

import numpy as np
import pytest

from armdb.scene import grown

SCENES = Path(__file__).resolve().parent.parent / "examples" / "scenes"

PAPER_SCENES = ("paper_table2", "paper_exp1", "paper_exp2", "paper_exp3", "paper_exp4")


def test_scene_files_parse():
    from armdb.scene import load_scene
    names = sorted(p.stem for p in SCENES.glob("paper_*.yaml"))
    assert names == ["paper_exp1", "paper_exp2", "paper_exp3", "paper_exp4", "paper_table2"]
    t2 = load_scene(SCENES / "paper_table2.yaml")
    assert [o.kind for o in t2.obstacles] == ["sphere", "sphere", "box", "cylinder"]
    assert np.allclose(t2.obstacles[2].size, 0.1) and np.allclose(t2.start.position, [0.46, 0.088, 0.076])


@pytest.mark.parametrize("name", PAPER_SCENES)
@pytest.mark.parametrize("planner", ["split", "rrt", "ompl"])
def test_paper_scene_plans(request, robot, name, planner):
    """Each paper scene plans with its margin (the default 1 cm; paper_exp1 says why it keeps
    0.5 mm), and the path is free by the independent oracle (pinocchio + coal) at 0.25 deg,
    keeps the margin, and its certified clearance is at most the oracle's minimum."""
    pytest.importorskip("armdb._core")
    pytest.importorskip("armdb.db")
    if planner == "ompl":
        pytest.importorskip("ompl.geometric")
    from armdb.pipeline import plan_path
    from armdb.scene import load_scene
    from oracle import PinOracle
    db = request.getfixturevalue("db20")
    scene = load_scene(SCENES / f"{name}.yaml")
    res = plan_path(robot, db, scene, planner=planner, seed=0)
    wp = res.waypoints_rad
    assert np.abs(robot.tcp(wp[0]) - scene.start.position).max() < 1e-6
    assert np.abs(robot.tcp(wp[-1]) - scene.goal.position).max() < 1e-6
    assert np.all(robot.within_limits(wp))
    margin = res.options["margin"]
    assert margin == (0.0005 if name == "paper_exp1" else 0.01)
    hit, clear = PinOracle(robot.urdf_path, scene.obstacles).polyline(wp, 0.25)
    assert not hit.any()
    assert margin - 1e-9 <= res.clearance["certified_m"] <= clear.min() + 1e-9
    cs = db.extract(grown(scene.obstacles, margin))
    assert not cs.blocked[tuple(res.grid_path.T)].any()


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["split", "rrt"])
def test_validation_certificates_bound_each_returned_edge(request, robot, planner):
    """The grid planners return each edge's certified clearance and closest distance from
    their validation (merged straight runs: the smallest of the edges they replace): per
    edge, at least the margin and at most the edge's smallest distance by the independent
    oracle (pinocchio + coal) at 0.25 deg."""
    pytest.importorskip("armdb._core")
    from armdb.cspace.exact import Checker
    from armdb.pipeline.endpoints import resolve_endpoints
    from armdb.plan import registry
    from armdb.plan.problem import PlanningProblem
    from armdb.scene import load_scene
    from armdb.settings import Settings
    from oracle import PinOracle
    scene = load_scene(SCENES / "paper_table2.yaml")
    st = Settings.build(scene.options)
    ch = Checker(robot, scene.obstacles, margin=st.check.margin_m)
    cs = request.getfixturevalue("db20").extract(grown(scene.obstacles, st.check.margin_m))
    start, goal = resolve_endpoints(robot, cs, ch, scene, st, "test")
    entry = registry.get(planner)
    r = entry.solve(PlanningProblem(robot.lower, robot.upper, start, goal, ch, st.check.step_rad, cs, 0, "test"),
                    st.get(entry.settings))
    assert r.certificates.shape == (2, len(r.qs) - 1)
    oracle = PinOracle(robot.urdf_path, scene.obstacles)
    for k, (clear, seen) in enumerate(r.certificates.T):
        hit, d = oracle.polyline(r.qs[k:k + 2], 0.25)
        assert not hit.any()
        assert st.check.margin_m - 1e-9 <= clear <= min(d.min(), seen) + 1e-9, k


def test_straight_runs_merge_through_obstacle_free_points(request, robot):
    """Step 2's merging (the paper: intermediate points of value 0 on a straight run) fires
    on the paper's scenes and six Table 6 scenes, and every merged-away grid point lies on
    its segment, is free and has no (q4,q5) pair blocked by an obstacle (read from the OCQD
    rows directly; the SCQD's self-collision pairs do not count)."""
    pytest.importorskip("armdb._core")
    from armdb.experiments.compare import random_scene
    from armdb.pipeline import plan_path
    from armdb.scene import load_scene
    db = request.getfixturevalue("db20")
    rng = np.random.default_rng(0)
    scenes = [load_scene(SCENES / f"{name}.yaml") for name in PAPER_SCENES]
    scenes += [random_scene(robot, db, rng, i)[0] for i in range(6)]
    merged = 0
    for scene in scenes:
        name = scene.name
        res = plan_path(robot, db, scene)
        ocqd = db.ocqd_blocked(scene.obstacles)
        free = ~db.extract(scene).blocked
        gp = res.grid_path
        dropped = 0
        for a, b in zip(gp[:-1], gp[1:]):
            d = b - a
            n = int(np.abs(d).max())
            assert n > 0 and np.all(d % n == 0)            # a straight run of n unit moves
            for k in range(1, n):
                p = tuple(a + d // n * k)
                assert free[p] and not ocqd[p[:3]].any(), (name, p)
            dropped += n - 1
        assert dropped == res.info["unmerged_points"] - len(gp)
        merged += dropped
    assert merged >= 3


def test_reported_tcp_path_length_against_pinocchio(request, robot):
    pin = pytest.importorskip("pinocchio")
    pytest.importorskip("armdb._core")
    from armdb.pipeline import plan_path
    from armdb.plan.validate import edge_samples
    from armdb.scene import load_scene
    res = plan_path(robot, request.getfixturevalue("db20"), load_scene(SCENES / "paper_exp2.yaml"))
    s, _ = edge_samples(res.waypoints_rad[:-1], res.waypoints_rad[1:], np.radians(1.0))
    model = pin.buildModelFromUrdf(robot.urdf_path)
    data, tool = model.createData(), model.getFrameId("tool")
    p = []
    for q in s:
        pin.framesForwardKinematics(model, data, q)
        p.append(data.oMf[tool].translation.copy())
    length = float(np.linalg.norm(np.diff(np.array(p), axis=0), axis=1).sum())
    assert res.ee_length == pytest.approx(length, rel=1e-9) and length > 0.3


def test_margin_keeps_the_path_that_far_from_the_obstacles(request, robot):
    """options.margin: the path keeps at least the margin from the obstacles as given (by the
    oracle at 0.25 deg), where with margin 0 it comes closer."""
    pytest.importorskip("armdb._core")
    from armdb.pipeline import plan_path
    from armdb.scene import load_scene
    from oracle import PinOracle
    db = request.getfixturevalue("db20")
    scene = load_scene(SCENES / "paper_exp3.yaml")
    oracle = PinOracle(robot.urdf_path, scene.obstacles)

    def closest(res):
        hit, clear = oracle.polyline(res.waypoints_rad, 0.25)
        assert not hit.any()
        return float(clear.min())

    margin = round(closest(plan_path(robot, db, scene, {"margin": 0.0})) + 0.005, 4)
    res = plan_path(robot, db, scene, {"margin": margin})
    assert closest(res) >= margin - 1e-9
    assert res.options["margin"] == margin


def test_query_reports_clearance_to_the_obstacles_as_given(request, robot):
    """With a 2 cm margin the reported clearances (path and trajectory: certified bound and
    sampled minimum) are measured to the obstacles as given: at least the margin, the
    certified ones at most the oracle's minimum."""
    pytest.importorskip("armdb._core")
    from armdb.pipeline import DatabaseSource, QueryRequest, query
    from oracle import PinOracle, spline_samples
    db = request.getfixturevalue("db20")
    q = query(SCENES / "paper_exp3.yaml", QueryRequest(options={"margin": 0.02, "generations": 10},
                                                       database=DatabaseSource(db=db)), robot=robot)
    m = q.data["metrics"]
    oracle = PinOracle(robot.urdf_path, q.scene.obstacles)
    _, clear = oracle.evaluate(spline_samples(q.trajectory.knots, q.trajectory.ctrl, 0.25)[1])
    assert m["margin_m"] == 0.02 and m["collision_check"] == "certified"
    assert 0.02 - 1e-9 <= m["certified_clearance_m"] <= clear.min() + 1e-9
    assert clear.min() <= m["min_clearance_m"] + 1e-6          # denser samples find no more room
    path = q.summary["path"]["clearance"]
    assert 0.02 - 1e-9 <= path["certified_m"] <= path["closest_m"] <= path["certified_m"] + 5e-4
    assert path["margin_m"] == 0.02
    from armdb.commands.query import format_summary, format_trajectory_extras
    assert (f"minimum clearance: >= {m['certified_clearance_m'] * 1e3:.1f} mm certified (sampled minimum "
            f"{m['min_clearance_m'] * 1e3:.1f} mm at t = ") in format_trajectory_extras(m)
    assert (f"path clearance: >= {path['certified_m'] * 1e3:.1f} mm certified (closest found "
            f"{path['closest_m'] * 1e3:.1f} mm); margin 20 mm") in format_summary(q.path)
    tm = m["timings"]          # the setup (robot, scene, database) named apart, in no other part
    assert 0 < tm["setup"] < tm["total"]
    line = format_trajectory_extras(m).splitlines()[-1]
    assert line.startswith(f"total time: {tm['total']:.3f} s (setup {tm['setup']:.3f} s: robot, scene, database; ")
    parts = [float(x) for x in re.findall(r"(?:setup|path|trajectory) ([\d.]+) s", line)]
    assert len(parts) == 3 and sum(parts) <= tm["total"] + 2e-3
