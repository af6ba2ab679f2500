"""Paths through grid points on a joint limit, and the fallback to OMPL (issue 14's narrow
scenes): waypoints pulled off the limits, the fallback's path checked by python-fcl."""

import numpy as np
import pytest

from armdb.cspace.exact import Checker, scene_checker
from armdb.errors import PlanningError
from armdb.experiments.scenegen import family_scene
from armdb.pipeline import plan_path
from armdb.pipeline.run import QueryRequest, query
from armdb.pipeline.trajectory import pull_off_limits
from armdb.plan.validate import edge_samples
from armdb.scene import parse_scene
from armdb.settings import Settings, TrajectorySettings
from armdb.traj import plan_trajectory

from oracle import arm_hits

FAST = TrajectorySettings(generations=10, pop_size=20)


def _fcl_free(robot, qs, obstacles):
    s, _ = edge_samples(qs[:-1], qs[1:], np.radians(0.5))
    return not any(arm_hits(robot, q, obstacles) for q in s)


def test_waypoint_on_a_limit_overshoots_and_pulled_inside_does_not(robot):
    """Joint 3 turns around at its lower limit: the spline through that waypoint leaves the
    range (no subdivision helps); pulled 10 deg inside, the trajectory stays within it."""
    W = np.radians([[0, 20, -100, 0, 0], [0, 20, -140, 40, 0], [0, 50, -100, 40, 0], [0, 70, -60, 40, 0]])
    assert np.isclose(W[1, 2], robot.lower[2])
    checker = Checker(robot, ())
    with pytest.raises(PlanningError, match="lies on that limit"):
        plan_trajectory(robot, W, FAST, checker=checker)
    pulled, moved = pull_off_limits(robot, checker, W, np.radians(1.0), np.radians(10.0))
    assert moved == 1 and np.degrees(pulled[1, 2]) == pytest.approx(-130.0)
    np.testing.assert_array_equal(pulled[[0, 2, 3]], W[[0, 2, 3]])
    tr = plan_trajectory(robot, pulled, FAST, checker=checker)
    assert (tr.q >= robot.lower - 1e-12).all() and (tr.q <= robot.upper + 1e-12).all()


def test_pull_keeps_segments_free_or_leaves_the_waypoint(robot):
    """A sphere just where the pulled waypoint would go: the move is refused (shrunk, moved
    toward the neighbours or the waypoint dropped instead), every segment stays free by FCL."""
    W = np.radians([[0, 20, -100, 0, 0], [0, 20, -140, 40, 0], [0, 50, -100, 40, 0], [0, 70, -60, 40, 0]])
    q = W[1].copy()
    q[2] = np.radians(-130)
    p = robot.tcp(q)
    scene = parse_scene({"obstacles": [{"type": "sphere", "center": [float(x) for x in p], "radius": 0.03}],
                         "start": {"joints_deg": [0] * 5}, "goal": {"joints_deg": [0] * 5}})
    checker = Checker(robot, scene.obstacles)
    out = pull_off_limits(robot, checker, W, np.radians(1.0), np.radians(10.0))
    if out is not None:
        assert not np.isclose(out[0][:, 2], robot.lower[2]).any()
        assert _fcl_free(robot, out[0], scene.obstacles)
        assert not any(np.allclose(w, q) for w in out[0])


@pytest.mark.slow
def test_generated_narrow_scenes_the_old_flow_fails(robot, db20):
    """Generated shelf and cage scenes: where the grid planner's flow of before gives up (the
    path through limit grid points has no trajectory and the re-plan off the limits fails),
    ``query`` now returns a trajectory, and its path is free by python-fcl."""
    rng = np.random.default_rng(11)
    fixed = 0
    for i in range(12):
        data = family_scene(robot, "bookshelf_tall" if i % 2 else "cage", i, rng)
        sc = parse_scene(data, data["name"])
        old = _old_flow(robot, db20, sc)
        if old:
            continue
        try:
            q = query(sc, QueryRequest(options={"generations": 10, "pop_size": 20}), robot=robot)
        except PlanningError as e:
            assert "the fallback, RRTConnect, failed too" in str(e)    # OMPL cannot either
            continue
        path = q.path
        assert _fcl_free(robot, path.waypoints_rad, sc.obstacles)
        assert not any(arm_hits(robot, x, sc.obstacles) for x in q.trajectory.q[::5])
        assert path.planner in ("split", "ompl") and (path.planner == "split") == ("fallback_from" not in path.info)
        fixed += 1
    assert fixed >= 1


def _old_flow(robot, db, sc) -> bool:
    """Whether the flow before the fix plans a trajectory: the split's path with limit points
    allowed, then avoided; no pulling, no fallback."""
    for mode in ("allow", "avoid"):
        try:
            p = plan_path(robot, db, sc, {"limit_points": mode, "fallback": "none"})
            plan_trajectory(robot, p.waypoints_rad, FAST, checker=scene_checker(robot, sc.obstacles, Settings.build().check))
            return True
        except PlanningError:
            continue
    return False
