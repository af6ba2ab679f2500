"""One planner interface (PlanningProblem -> PlanResult) and the registry: every planner
the CLI, the pipeline and ``armdb compare`` offer comes from armdb.plan.registry; a planner
added there is reachable from all of them. And OMPL's asymptotically optimal AORRTC."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from armdb.cli import main
from armdb.clock import StageClock
from armdb.pipeline import plan_path
from armdb.plan import registry
from armdb.plan.result import PlanResult
from armdb.plan.validate import path_collisions
from armdb.scene import load_scene, parse_scene
from armdb.settings import STAGES, OMPLSettings, Settings

from _planfakes import BoxChecker, cspace_from_boxes, grid_of, polyline
from oracle import arm_hits

SCENES = Path(__file__).resolve().parent.parent / "examples" / "scenes"


def _scene(start, goal, **opts):
    return parse_scene({"start": {"joints_deg": start}, "goal": {"joints_deg": goal}, "options": opts}, "t.yaml")


def test_every_planner_reads_a_settings_stage_and_reports_its_stages():
    fields = {type(v) for v in vars(Settings()).values()}
    for name, p in registry.PLANNERS.items():
        assert p.name == name and p.settings in STAGES and p.settings in fields
        assert p.stages and set(p.stages) <= set(registry.stage_names())
    assert registry.DEFAULT in registry.PLANNERS and registry.PAPER_BASELINE in registry.PLANNERS


def test_the_cli_offers_the_registry(monkeypatch):
    r = CliRunner().invoke(main, ["query", "--help"])
    flat = " ".join(r.output.split())
    assert r.exit_code == 0 and "[" + "|".join(registry.names()) + "]" in "".join(r.output.split())
    for p in registry.PLANNERS.values():
        assert f"{p.name}: {p.help}" in flat
    bad = CliRunner().invoke(main, ["query", "x.yaml", "--planner", "nope"])
    assert bad.exit_code == 2 and "'nope' is not one of" in bad.output
    bad = CliRunner().invoke(main, ["compare", "--planners", "split,nope"])
    assert bad.exit_code == 2 and "give distinct names among split, rrt, ompl, aorrtc" in bad.stderr


def _straight(problem, settings) -> PlanResult:
    """A test planner: the straight segment from start to goal, checked like the others."""
    clock = StageClock(problem.checker, stages=("straight",))
    qs = np.array([problem.start.q, problem.goal.q])
    with clock.stage("straight"):
        edges, _ = path_collisions(problem.checker, qs, problem.check_step_rad)
    assert settings == OMPLSettings() and problem.cspace is None
    if edges.any():
        from armdb.errors import PlanningError
        raise PlanningError(f"{problem.where}: the straight segment collides")
    return PlanResult(qs, np.zeros((0, problem.dof), dtype=np.int64), 1, clock.stop(), {"straight": True})


@pytest.fixture
def straight(monkeypatch):
    p = registry.Planner("straight", _straight, OMPLSettings, False, "straight line", "straight",
                         "the straight segment (a test planner)", ("straight",))
    monkeypatch.setitem(registry.PLANNERS, "straight", p)
    return p


def test_a_planner_added_to_the_registry_reaches_the_pipeline_and_the_cli(straight, robot, tmp_path, monkeypatch):
    import yaml
    import armdb.cspace.exact as exact
    import armdb.pipeline.run as run
    res = plan_path(robot, None, _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0]), planner="straight", checker=BoxChecker())
    assert res.planner == "straight" and res.info == {"straight": True} and len(res.waypoints_rad) == 2
    assert res.clock.checks["straight"] == 161 and "straight" in res.timings      # 160 deg, a sample per degree
    assert res.n_checks == res.clock.checks["ik"] + 161 and res.clock.checks["ik"] == 2    # each end collides()
    assert res.start.index is None and res.to_dict()["start"]["grid_deg"] is None        # no grid, no snapping
    monkeypatch.setattr(exact, "Checker", lambda robot, obstacles=(), threads=0, **kw: BoxChecker())
    monkeypatch.setattr(run, "open_database", lambda *a, **k: pytest.fail("a planner off the grid opened the database"))
    s = tmp_path / "s.yaml"
    s.write_text(yaml.safe_dump({"start": {"joints_deg": [-80, 0, 0, 0, 0]}, "goal": {"joints_deg": [80, 0, 0, 0, 0]}}))
    r = CliRunner().invoke(main, ["query", str(s), "--planner", "straight", "--no-trajectory", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["planner"] == "straight" and d["path"]["grid_path"] == [] and "straight" in d["path"]["timings_ms"]
    with pytest.raises(Exception, match="the straight segment collides"):
        wall = (np.radians([-30, -200, -200, -200, -200]), np.radians([30, 200, 200, 200, 200]))
        plan_path(robot, None, _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0]), planner="straight",
                  checker=BoxChecker([wall]))


def test_grid_planners_need_a_database(robot):
    from armdb.errors import PlanningError
    with pytest.raises(PlanningError, match="t.yaml: the 3-2 split planner searches the joint grid; it needs a database"):
        plan_path(robot, None, _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0]), checker=BoxChecker())


def _joint_length(qs):
    return float(np.linalg.norm(np.diff(qs, axis=0), axis=1).sum())


def test_aorrtc_spends_its_budget_on_a_shorter_exactly_free_path(robot):
    """paper_exp1 with the exact FCL checker and no database: AORRTC runs for its whole
    time budget and its joint-space path is no longer than RRTConnect's (unsimplified)
    first path; it is free under python-fcl on samples as far apart as the planners
    promise (options.check_step_deg, 1 deg). A shortest path hugs the obstacles, so
    between those samples nothing is promised (the certified checks are another matter)."""
    pytest.importorskip("ompl.geometric")
    from armdb.cspace.exact import Checker
    scene = load_scene(SCENES / "paper_exp1.yaml")
    budget = 1.0
    rc = plan_path(robot, None, scene, planner="ompl", checker=Checker(robot, scene.obstacles))
    ao = plan_path(robot, None, scene, {"aorrtc_time": budget}, planner="aorrtc", checker=Checker(robot, scene.obstacles))
    assert ao.timings["ompl"] >= 0.95 * budget > 10 * rc.timings["ompl"]
    assert _joint_length(ao.waypoints_rad) <= _joint_length(rc.waypoints_rad)
    np.testing.assert_allclose(ao.waypoints_rad[[0, -1]], rc.waypoints_rad[[0, -1]], atol=1e-12)   # same Step 1
    np.testing.assert_allclose(robot.tcp(ao.waypoints_rad[[0, -1]]), [scene.start.position, scene.goal.position],
                               atol=1e-6)
    samples = polyline(ao.waypoints_rad, np.radians(1.0))
    assert not any(arm_hits(robot, q, scene.obstacles) for q in samples)
    assert np.all(robot.within_limits(ao.waypoints_rad))


def test_aorrtc_through_the_gap_of_a_joint_space_wall(robot):
    """The wall of test_rrt with its exact-only slab: AORRTC finds the gap above (free at
    the samples the planners promise), and its path is no longer than RRTConnect's."""
    pytest.importorskip("ompl.geometric")
    wall = (np.radians([-30, -45, -200, -200, -200]), np.radians([30, 65, 200, 200, 200]))
    thin = (np.radians([-10.6, -101, -200, -200, -200]), np.radians([-9.4, -45, 200, 200, 200]))
    cs = cspace_from_boxes(grid_of(robot), [wall])
    sc = _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0], aorrtc_time=0.5)
    ao = plan_path(robot, cs, sc, planner="aorrtc", checker=BoxChecker([wall, thin]))
    rc = plan_path(robot, cs, sc, planner="ompl", checker=BoxChecker([wall, thin]))
    assert not BoxChecker([wall, thin]).collides(polyline(ao.waypoints_rad, np.radians(1.0))).any()
    assert _joint_length(ao.waypoints_rad) <= _joint_length(rc.waypoints_rad)
    assert ao.grid_path.shape == (0, 5) and ao.rounds == 1


def test_ompl_judges_an_edge_at_the_samples_the_re_check_takes(robot):
    """OMPL's motion validator in sampled mode samples an edge where
    armdb.plan.validate.edges_collide does (no joint moving more than the step). A small box
    on the edge's second such sample, between the samples of OMPL's own Euclidean-spaced
    validator, makes the motion invalid; so do random boxes exactly when edges_collide says."""
    ob = pytest.importorskip("ompl.base")
    from armdb.plan.ompl import _motion_validator
    from armdb.plan.validate import edge_samples, edges_collide

    step = np.radians(1.0)
    space = ob.RealVectorStateSpace(5)
    bounds = ob.RealVectorBounds(5)
    bounds.setLow(-4.0)
    bounds.setHigh(4.0)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    s1, s2 = space.allocState(), space.allocState()

    def motion(checker, a, b):
        for i in range(5):
            s1[i], s2[i] = float(a[i]), float(b[i])
        return _motion_validator(ob, si, checker, 5, step).checkMotion(s1, s2)

    a, b = np.zeros(5), np.radians([10.0, 10.0, 0, 0, 0])     # 10 steps of 1 deg; 15 by Euclid
    q = edge_samples(a[None], b[None], step)[0][1]
    assert np.allclose(q, 0.1 * b)
    ts = np.arange(16) / 15
    box = (q - np.radians(0.2), q + np.radians(0.2))
    assert not BoxChecker([box]).collides(ts[:, None] * b).any()      # Euclid's samples miss it
    assert motion(BoxChecker(), a, b) and not motion(BoxChecker([box]), a, b)
    rng, hits = np.random.default_rng(3), 0
    for _ in range(200):
        a, b = rng.uniform(-0.5, 0.5, (2, 5))
        c = a + rng.uniform() * (b - a) + rng.normal(0, 0.05, 5)       # near the edge
        box = (c - rng.uniform(0, 0.1, 5), c + rng.uniform(0, 0.1, 5))
        ck = BoxChecker([box])
        hit = edges_collide(ck, a[None], b[None], step)[0]
        hits += hit
        assert motion(ck, a, b) == (not hit)
    assert 20 < hits < 180
