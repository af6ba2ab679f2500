"""The RRT baseline (Algorithm 2) and the lazy exact validation shared by both planners."""

import numpy as np
import pytest

from armdb.errors import PlanningError
from armdb.pipeline import plan_path
from armdb.plan.rrt import rrt_grid
from armdb.scene import parse_scene

from _planfakes import BoxChecker, cspace_from_boxes, grid_of


def wall_blocked(shape=(9, 9, 5, 3, 3)):
    b = np.zeros(shape, dtype=bool)
    b[4, :7] = True                 # a wall in q1 with a gap at q2 >= 7
    return b


@pytest.mark.parametrize("step", ["axis", "diagonal"])
def test_rrt_path_is_free_and_connected(step):
    b = wall_blocked()
    s, g = (0, 0, 0, 0, 0), (8, 0, 4, 2, 2)
    path, it = rrt_grid(b, s, g, np.random.default_rng(1), 20000, 0.1, step)
    assert path is not None and it <= 20000
    assert tuple(path[0]) == s and tuple(path[-1]) == g
    assert not b[tuple(path.T)].any()
    d = np.abs(np.diff(path, axis=0))
    assert d.max() == 1
    if step == "axis":
        assert np.all(d.sum(axis=1) == 1)          # one joint per step, as in Table 5
    assert len({tuple(p) for p in path}) == len(path)
    assert any(p[1] >= 7 for p in path if p[0] == 4)   # through the gap


def test_rrt_is_seeded():
    b = wall_blocked()
    s, g = (0, 0, 0, 0, 0), (8, 0, 4, 2, 2)
    a1, _ = rrt_grid(b, s, g, np.random.default_rng(5))
    a2, _ = rrt_grid(b, s, g, np.random.default_rng(5))
    a3, _ = rrt_grid(b, s, g, np.random.default_rng(6))
    assert np.array_equal(a1, a2)
    assert not np.array_equal(a1, a3)


def test_rrt_gives_up_when_disconnected():
    b = np.zeros((6, 6, 3, 3, 3), dtype=bool)
    b[3] = True
    path, it = rrt_grid(b, (0, 0, 0, 0, 0), (5, 0, 0, 0, 0), np.random.default_rng(0), 3000)
    assert path is None and it == 3000


def test_rrt_goal_bias_one_walks_straight_to_the_goal():
    """Every sample is the goal: the tree is a monotone one-joint-per-step walk (axis) or a
    Chebyshev walk (diagonal), hand-countable."""
    b = np.zeros((9, 7, 5, 4, 3), dtype=bool)
    s, g = (0, 6, 0, 3, 1), (8, 1, 4, 0, 2)
    d = np.abs(np.subtract(g, s))
    path, it = rrt_grid(b, s, g, np.random.default_rng(0), 1000, 1.0, "axis")
    assert len(path) == d.sum() + 1 and it == d.sum()
    assert np.all(np.abs(np.diff(path, axis=0)).sum(axis=1) == 1)
    assert np.all(np.abs(path - np.array(g)).sum(axis=1) == d.sum() - np.arange(len(path)))
    path, it = rrt_grid(b, s, g, np.random.default_rng(0), 1000, 1.0, "diagonal")
    assert len(path) == d.max() + 1


def test_rrt_respects_forbidden_edges():
    """A corridor one grid point wide: forbidding one of its edges disconnects it."""
    b = np.ones((6, 1, 1, 1, 2), dtype=bool)
    b[:, 0, 0, 0, 0] = False
    s, g = (0, 0, 0, 0, 0), (5, 0, 0, 0, 0)
    path, _ = rrt_grid(b, s, g, np.random.default_rng(0), 2000)
    assert path is not None and len(path) == 6
    ids = np.ravel_multi_index(tuple(path.T), b.shape)
    path, it = rrt_grid(b, s, g, np.random.default_rng(0), 2000, forbidden5=[(int(ids[3]), int(ids[2]))])
    assert path is None and it == 2000


# --- lazy exact validation on synthetic scenes ------------------------------------------

def _scene(start, goal, **opts):
    return parse_scene({"start": {"joints_deg": start}, "goal": {"joints_deg": goal}, "options": opts}, "t.yaml")


def dense_free(checker, qs):
    for a, b in zip(qs[:-1], qs[1:]):
        s = a + np.linspace(0, 1, 400)[:, None] * (b - a)
        if checker.collides(s).any():
            return False
    return True


@pytest.mark.parametrize("planner", ["split", "rrt"])
def test_exact_collisions_between_grid_points_are_avoided(robot, planner):
    """Thin exact obstacles sit between grid points on the direct route, where the grid
    (the database) cannot see them: the first path hits them, validation forbids those
    edges and the returned path is exactly free."""
    grid = grid_of(robot)
    wall = (np.radians([-30, -45, -200, -200, -200]), np.radians([30, 65, 200, 200, 200]))
    cs = cspace_from_boxes(grid, [wall])
    # an exact-only obstacle: a slab at q1 = -10 (between grid values) that closes the
    # route below the wall (q2 < -45); the route above (q2 >= 80) stays open
    thin = [(np.radians([-10.6, -101, -200, -200, -200]), np.radians([-9.4, -45, 200, 200, 200]))]
    ch = BoxChecker([wall] + thin)
    sc = _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0], max_rounds=200, rrt_iterations=50000)
    res = plan_path(robot, cs, sc, planner=planner, checker=ch)
    assert res.rounds > 1
    assert dense_free(ch, res.waypoints_rad)
    assert not cs.blocked[tuple(res.grid_path.T)].any()
    assert np.allclose(res.waypoints_deg[0], [-80, 0, 0, 0, 0]) and np.allclose(res.waypoints_deg[-1], [80, 0, 0, 0, 0])


def test_no_path_is_a_planning_error(robot):
    grid = grid_of(robot)
    wall = (np.radians([-30, -200, -200, -200, -200]), np.radians([30, 200, 200, 200, 200]))
    cs = cspace_from_boxes(grid, [wall])
    ch = BoxChecker([wall])
    sc = _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0], rrt_iterations=2000)
    with pytest.raises(PlanningError, match="not connected"):
        plan_path(robot, cs, sc, checker=ch)
    with pytest.raises(PlanningError, match="RRT found no path within 2000 iterations"):
        plan_path(robot, cs, sc, planner="rrt", checker=ch)


def test_default_iteration_cap_grows_with_the_grid(robot):
    from armdb.plan.rrt import default_iterations
    assert default_iterations(1000) == 20000 and default_iterations(25 * 10 ** 6) == 10 ** 6
    grid = grid_of(robot)
    wall = (np.radians([-30, -200, -200, -200, -200]), np.radians([30, 200, 200, 200, 200]))
    cs = cspace_from_boxes(grid, [wall])
    with pytest.raises(PlanningError, match=f"RRT found no path within {max(20000, grid.size // 25)} iterations"):
        plan_path(robot, cs, _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0]), planner="rrt", checker=BoxChecker([wall]))


def test_start_equals_goal(robot):
    grid = grid_of(robot)
    cs = cspace_from_boxes(grid, [])
    res = plan_path(robot, cs, _scene([10, 0, 0, 0, 0], [10, 0, 0, 0, 0]), checker=BoxChecker())
    assert res.waypoints_rad.shape == (1, 5) and res.ee_length == 0.0 and res.info["start_equals_goal"]


def dense_polyline_collisions(checker, qs):
    """Reference: each edge sampled 400 times, each vertex on its own."""
    vert = checker.collides(qs)
    edges = np.array([checker.collides(a + np.linspace(0, 1, 400)[:, None] * (b - a)).any()
                      for a, b in zip(qs[:-1], qs[1:])])
    return edges, vert


@pytest.mark.parametrize("seed", range(6))
def test_path_collisions_subset_agrees_with_dense_sampling(seed):
    from armdb.plan.validate import path_collisions
    rng = np.random.default_rng(seed)
    boxes = []
    for _ in range(4):
        c = rng.uniform(-1.5, 1.5, 5)
        boxes.append((c - rng.uniform(0.1, 0.5, 5), c + rng.uniform(0.1, 0.5, 5)))
    ch = BoxChecker(boxes)
    qs = rng.uniform(-2, 2, (9, 5))
    ref_e, ref_v = dense_polyline_collisions(ch, qs)
    e, v = path_collisions(ch, qs, np.radians(0.5))
    assert np.array_equal(e, ref_e | ref_v[:-1] | ref_v[1:]) and np.array_equal(v, ref_v)
    todo = np.flatnonzero(rng.random(8) < 0.5)
    e2, v2 = path_collisions(ch, qs, np.radians(0.5), todo)
    assert np.array_equal(e2[todo], e[todo]) and not e2[np.setdiff1d(np.arange(8), todo)].any()
    touched = np.unique(np.concatenate([todo, todo + 1])).astype(int)
    assert np.array_equal(v2[touched], v[touched]) and not np.delete(v2, touched).any()


def test_validation_does_not_recheck_edges_found_free(robot):
    from armdb.plan.validate import LazyConstraints, check_grid_path
    grid = grid_of(robot)
    cs = cspace_from_boxes(grid, [])
    ch = BoxChecker()
    path5 = np.array([[8, 6, 7, 7, 5], [9, 6, 7, 7, 5], [10, 7, 7, 7, 5], [10, 8, 8, 7, 5]])
    qs5 = grid.config_rad(path5)
    q0, q1 = qs5[0] + np.radians(3), qs5[-1] - np.radians(3)
    lazy = LazyConstraints(cs.blocked)
    check_grid_path(ch, grid, path5, q0, q1, np.radians(1.0), lazy)
    assert len(lazy.free5) == 3
    first = ch.n_checks
    _, _, bad, ok = check_grid_path(ch, grid, path5, q0, q1, np.radians(1.0), lazy)
    assert ok and not bad
    # only the two exact end segments (3 deg: 2 interior samples each, 2 vertices each)
    assert ch.n_checks - first == 8 < first


@pytest.mark.parametrize("which", ["start", "goal", "both"])
def test_validation_takes_the_end_segments_certified_in_step1(robot, which):
    """Given the certificates Step 1 made of the segments between the exact ends and their
    grid points, validation certifies the rest alone: the same verdicts and grid edge
    certificates as without them, the given ones at the end segments, and fewer
    evaluations by exactly those segments' (their certification alone, but for the grid
    end each shares with the next edge: one call certifies a path's edges, and an end two
    edges share is evaluated once) and the two exact ends' self-contact tests."""
    from armdb.cspace.exact import Checker
    from armdb.plan.validate import LazyConstraints, assemble, check_grid_path
    from armdb.scene import Obstacle
    grid = grid_of(robot)
    cs = cspace_from_boxes(grid, [])
    path5 = np.array([[8, 6, 7, 7, 5], [9, 6, 7, 7, 5], [10, 7, 7, 7, 5], [10, 8, 8, 7, 5]])
    qs5 = grid.config_rad(path5)
    q0, q1 = qs5[0] + np.radians(4), qs5[-1] - np.radians(4)
    tcp = robot.fk(qs5[1])[-1][:3, 3]
    ch = Checker(robot, [Obstacle("sphere", tcp + np.array([0.0, 0.25, 0.1]), radius=0.05)], margin=0.01)
    qs, off = assemble(grid, path5, q0, q1)
    assert off == 1 and len(qs) == len(path5) + 2
    ends = ch.certify_edges(np.array([qs[0], qs[-1]]), np.array([qs[1], qs[-2]]))   # as Step 1 certifies them
    assert ends.ok.all() and np.isfinite(ends.clearance).all()
    given = [np.array([ends.clearance[k], ends.seen[k]]) if which in (w, "both") else None
             for k, w in enumerate(("start", "goal"))]
    runs = []
    for e in ((None, None), tuple(given)):
        lazy = LazyConstraints(cs.blocked)
        n0 = ch.n_checks
        got_qs, got_off, bad, ok = check_grid_path(ch, grid, path5, q0, q1, np.radians(1.0), lazy, e)
        runs.append((ch.n_checks - n0, bad, ok, lazy.certs))
        np.testing.assert_array_equal(got_qs, qs)
    (n_all, bad_all, ok_all, c_all), (n_given, bad_given, ok_given, c_given) = runs
    assert bad_all == bad_given == [] and ok_all and ok_given
    np.testing.assert_array_equal(c_given[:, 1:-1], c_all[:, 1:-1])
    saved = 0
    for k, col in ((0, 0), (1, -1)):
        if given[k] is None:
            np.testing.assert_array_equal(c_given[:, col], c_all[:, col])
        else:
            np.testing.assert_array_equal(c_given[:, col], given[k])
            one = ch.certify_edges(qs[[0]], qs[[1]]) if k == 0 else ch.certify_edges(qs[[-2]], qs[[-1]])
            saved += int(one.evals[0]) - 1 + 1  # its certification but the shared end, the exact end's self test
    assert n_all - n_given == saved >= 2


class _Methods:
    """armdb's Checker seen through its methods only: validation takes its Python path."""

    def __init__(self, checker):
        self.c = checker

    def __getattr__(self, name):
        return getattr(self.c, name)


@pytest.mark.parametrize("seed", range(4))
def test_validation_in_the_core_equals_the_python_one(robot, seed):
    """check_grid_path with armdb's certifying Checker runs in one core call; with the same
    Checker seen through its methods it runs path_collisions in Python. Both give the same
    polyline, verdicts, certificates, recorded constraints and evaluation counts, round
    after round (edges found free are skipped), with and without Step 1's end certificates,
    exact ends on and off their grid points, and colliding grid points and edges."""
    from armdb.cspace.exact import Checker
    from armdb.plan.validate import LazyConstraints, check_grid_path
    from armdb.scene import Obstacle
    rng = np.random.default_rng(seed)
    grid = grid_of(robot)
    cs = cspace_from_boxes(grid, [])
    shape = np.array(grid.shape)
    obs = [Obstacle("sphere", rng.uniform([-0.3, -0.3, 0.1], [0.3, 0.3, 0.5]), radius=rng.uniform(0.03, 0.08)),
           Obstacle("box", rng.uniform([-0.3, -0.3, 0.1], [0.3, 0.3, 0.5]), size=rng.uniform(0.05, 0.15, 3))]
    seen_bad = seen_free = 0
    for trial in range(6):
        ch = Checker(robot, obs, margin=0.01)
        p = [rng.integers(1, shape - 1)]
        for _ in range(int(rng.integers(0, 7))):
            p.append(np.clip(p[-1] + rng.integers(-1, 2, 5), 0, shape - 1))
        path5 = np.array(p)
        qg = grid.config_rad(path5)
        q0 = qg[0] + (np.radians(rng.uniform(-4, 4, 5)) if trial % 3 else 0.0)
        q1 = qg[-1] + (np.radians(rng.uniform(-4, 4, 5)) if trial % 2 else 0.0)
        c0 = ch.certify_edges(q0[None], qg[:1]) if trial % 3 else None
        c1 = ch.certify_edges(qg[-1:], q1[None]) if trial % 2 else None
        ends = tuple(None if c is None or not c.ok[0] or trial % 4 == 1 else np.array([c.clearance[0], c.seen[0]])
                     for c in (c0, c1))
        lazies = [LazyConstraints(cs.blocked), LazyConstraints(cs.blocked)]
        for rnd in range(2):        # the second round skips the edges the first found free
            got = []
            for who, lazy in zip((ch, _Methods(ch)), lazies):
                n0 = ch.n_checks
                qs, off, bad, ok = check_grid_path(who, grid, path5, q0, q1, np.radians(1.0), lazy, ends)
                got.append((qs, off, bad, ok, lazy.certs, ch.n_checks - n0, sorted(lazy.free5), sorted(lazy.edges5),
                            lazy.log, sorted(lazy.cert5)))
            a, b = got
            np.testing.assert_array_equal(a[0], b[0])
            assert a[1:4] == b[1:4] and a[5:] == b[5:]
            np.testing.assert_array_equal(a[4], b[4])
            seen_bad += bool(a[2])
            seen_free += not a[2]
    assert seen_bad and seen_free


@pytest.mark.parametrize("ends_deg", [(0, 0), (3, 0), (0, 3), (3, 3)])     # exact ends this far off their grid points
def test_merged_path_is_the_polyline_of_the_kept_points(robot, ends_deg):
    from armdb.plan.validate import assemble, merged_path
    grid = grid_of(robot)
    path5 = np.array([[8, 6, 7, 7, 5], [9, 6, 7, 7, 5], [10, 6, 7, 7, 5], [11, 7, 7, 7, 5], [11, 8, 8, 7, 5]])
    qg = grid.config_rad(path5)
    q0, q1 = qg[0] + np.radians(ends_deg[0]), qg[-1] - np.radians(ends_deg[1])
    qs, off = assemble(grid, path5, q0, q1)
    certs = np.random.default_rng(0).random((2, len(qs) - 1))
    keep = np.array([0, 2, 4])
    got, merged = merged_path(qs, certs, keep, off, len(path5))
    assert np.array_equal(got, assemble(grid, path5[keep], q0, q1)[0])
    cols = ([certs[:, 0]] * off + [certs[:, off:off + 2].min(axis=1), certs[:, off + 2:off + 4].min(axis=1)]
            + [certs[:, -1]] * bool(ends_deg[1]))          # a merged edge: the smallest bounds of those it replaces
    assert np.array_equal(merged, np.column_stack(cols))
    certs[0, 1] = np.nan
    assert merged_path(qs, certs, keep, off, len(path5))[1] is None


def test_ompl_rrtconnect_finds_the_gap_in_continuous_space(robot):
    """OMPL's RRTConnect never sees the grid: with an exact-only slab closing the lower
    route (between grid values) its path still goes through the gap above, free under
    dense re-sampling, from the exact start to the exact goal."""
    pytest.importorskip("ompl.geometric")
    grid = grid_of(robot)
    wall = (np.radians([-30, -45, -200, -200, -200]), np.radians([30, 65, 200, 200, 200]))
    thin = (np.radians([-10.6, -101, -200, -200, -200]), np.radians([-9.4, -45, 200, 200, 200]))
    cs = cspace_from_boxes(grid, [wall])
    ch = BoxChecker([wall, thin])
    res = plan_path(robot, cs, _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0]), planner="ompl", checker=ch)
    assert dense_free(ch, res.waypoints_rad)
    assert np.allclose(res.waypoints_deg[0], [-80, 0, 0, 0, 0]) and np.allclose(res.waypoints_deg[-1], [80, 0, 0, 0, 0])
    assert np.all(robot.within_limits(res.waypoints_rad))
    assert res.grid_path.shape == (0, 5) and res.timings["ompl"] > 0 and res.n_checks > 0


def test_ompl_missing_is_a_one_line_error(robot, monkeypatch):
    import sys
    from armdb.errors import ArmdbError
    monkeypatch.setitem(sys.modules, "ompl", None)
    grid = grid_of(robot)
    with pytest.raises(ArmdbError, match="needs the ompl package"):
        plan_path(robot, cspace_from_boxes(grid, []), _scene([-80, 0, 0, 0, 0], [80, 0, 0, 0, 0]), planner="ompl",
                  checker=BoxChecker())


@pytest.mark.parametrize("seed", range(12))
def test_rrt_kd_tree_neighbours_equal_the_linear_scan(seed):
    """The RRT's KD-tree nearest neighbour gives the same tree as scanning every node (ties
    to the oldest node in both): same path, iterations and tree size."""
    from armdb import _core
    rng = np.random.default_rng(seed)
    shape = tuple(int(x) for x in rng.integers(3, 12, 5))
    b = rng.random(shape) < rng.uniform(0.1, 0.5)
    s = [int(rng.integers(0, n)) for n in shape]
    g = [int(rng.integers(0, n)) for n in shape]
    b[tuple(s)] = b[tuple(g)] = False
    fe = np.zeros((0, 2), dtype=np.int64)
    args = (b, s, g, int(rng.integers(1 << 60)), 4000, 0.0, bool(seed % 2), fe)   # no goal bias: big trees
    kd, lin = _core.rrt_grid(*args, kd_tree=True), _core.rrt_grid(*args, kd_tree=False)
    assert kd[1:] == lin[1:] and kd[2] > 50
    assert (kd[0] is None and lin[0] is None) or np.array_equal(kd[0], lin[0])
