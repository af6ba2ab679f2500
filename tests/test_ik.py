"""Step 1: inverse kinematics (checked by forward kinematics) and the Eq. (1) choice."""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from armdb.errors import PlanningError, SceneError
from armdb.grid import JointGrid
from armdb.plan.ik import (analytic_ik, choose_configuration, ik_solutions, numeric_ik,
                           resolve_endpoint, snap, yaw_planar_geometry)
from armdb.model.robot import load_robot
from armdb.scene import Endpoint

from _planfakes import BoxChecker


def random_reachable(robot, rng, n):
    q = robot.lower + (robot.upper - robot.lower) * rng.random((n, robot.dof))
    p = robot.tcp(q)
    return q, p


def test_fk_of_ik_is_the_target(robot, rng):
    _, P = random_reachable(robot, rng, 300)
    found = 0
    for p in P:
        s = ik_solutions(robot, p, n_phi=36, q5_values=(0.0, 0.7))
        if len(s):
            found += 1
            assert np.abs(robot.tcp(s) - p).max() < 1e-6
            assert np.all(robot.within_limits(s))
    assert found >= 290      # phi sampled every 10 deg: nearly every reachable point has a sample


def test_ik_covers_all_branches(robot):
    """Shoulder and elbow branches: with fine phi sampling the solution set holds a
    configuration near the one that produced the point, whatever its branch."""
    rng = np.random.default_rng(7)
    geo = yaw_planar_geometry(robot)
    wide = dataclasses.replace(robot, lower=np.full(5, -np.pi), upper=np.full(5, np.pi))
    for q in wide.lower + (wide.upper - wide.lower) * rng.random((40, 5)):
        q[4] = 0.0
        if not np.radians(10) < abs(q[2]) < np.radians(170):
            continue                       # near the elbow singularities phi sampling is coarse
        s = analytic_ik(wide, geo, robot.tcp(q), n_phi=720, q5_values=(0.0,))
        d = np.abs((s - q + np.pi) % (2 * np.pi) - np.pi).max(axis=1)
        assert d.min() < np.radians(1.0)


def test_analytic_ik_moves_angles_into_the_limits_and_drops_repeats(robot, rng):
    """Limit boxes a full turn wide but not [-pi, pi]: the same solutions, each angle moved
    by a whole turn into them (FK unchanged); a repeated q5 value adds no row; a box
    narrower than the solutions' spread keeps exactly the rows that fit it."""
    geo = yaw_planar_geometry(robot)
    wide = dataclasses.replace(robot, lower=np.full(5, -np.pi), upper=np.full(5, np.pi))
    shifted = dataclasses.replace(robot, lower=np.array([0.0, -2.5, -np.pi, -6.0, -1.0]),
                                  upper=np.array([2 * np.pi, 2 * np.pi - 2.5, np.pi, 2 * np.pi - 6.0, 2 * np.pi - 1.0]))
    _, P = random_reachable(robot, rng, 40)
    for p in P:
        a = analytic_ik(wide, geo, p, n_phi=24, q5_values=(0.0, 0.4))
        b = analytic_ik(shifted, geo, p, n_phi=24, q5_values=(0.0, 0.4))
        assert len(a) == len(b) > 0
        assert np.all((b >= shifted.lower) & (b <= shifted.upper))
        turns = (b - a) / (2 * np.pi)
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
        np.testing.assert_allclose(robot.tcp(b), np.broadcast_to(p, (len(b), 3)), atol=1e-9)
        np.testing.assert_array_equal(analytic_ik(wide, geo, p, n_phi=24, q5_values=(0.0, 0.4, 0.0, 0.4)), a)
        key = np.round(a / 1e-7)
        assert len(np.unique(key, axis=0)) == len(a)
        narrow = dataclasses.replace(wide, lower=np.full(5, -1.5), upper=np.full(5, 1.5))
        inside = a[np.all(np.abs(a) <= 1.5 + 1e-9, axis=1)]
        np.testing.assert_allclose(analytic_ik(narrow, geo, p, n_phi=24, q5_values=(0.0, 0.4)),
                                   np.clip(inside, -1.5, 1.5), atol=1e-12)


def test_geometry_is_read_from_the_urdf(tmp_path):
    """Other link lengths and a lateral offset: the analytic solver still inverts FK."""
    from armdb.model.robot import default_urdf
    text = default_urdf().read_text()
    text = text.replace('<origin xyz="0 0 0.4" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>',
                        '<origin xyz="0.02 0.03 0.29" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>')
    assert "0.02 0.03 0.29" in text
    p = tmp_path / "arm5b.urdf"
    p.write_text(text)
    r = load_robot(p)
    assert yaw_planar_geometry(r) is not None
    rng = np.random.default_rng(2)
    _, P = random_reachable(r, rng, 100)
    n = 0
    for x in P:
        s = ik_solutions(r, x, 36)
        if len(s):
            n += 1
            assert np.abs(r.tcp(s) - x).max() < 1e-6
    assert n > 90


def test_numeric_fallback(robot, rng):
    _, P = random_reachable(robot, rng, 2)
    for p in P:
        s = numeric_ik(robot, p, n_seeds=4)
        assert len(s) and np.abs(robot.tcp(s) - p).max() < 1e-6


def test_unreachable_has_no_solution(robot):
    assert len(ik_solutions(robot, [2.0, 0.0, 0.3])) == 0


@pytest.fixture
def grid(robot):
    return JointGrid.for_robot(robot, 20)


def test_choice_is_the_eq1_maximiser(robot, grid):
    p = np.array([0.45, 0.1, 0.3])
    cands = ik_solutions(robot, p, 36, (0.0,))
    assert len(cands) > 10
    rng = np.random.default_rng(0)
    w = rng.normal(size=5)
    dis_fn = lambda q: q[:, :4] @ w[:4]                       # a stand-in for Eq. (1)
    dis = dis_fn(cands)
    order = np.argsort(-dis)
    # the 3 best branches collide exactly, in every roll angle
    boxes = [(c[:4].tolist() + [-10], c[:4].tolist() + [10]) for c in cands[order[:3]]]
    boxes = [(np.array(lo) - 1e-6, np.array(hi) + 1e-6) for lo, hi in boxes]
    ch = BoxChecker(boxes, dis_fn=dis_fn)
    blocked = np.zeros(grid.shape, dtype=bool)
    q5v = grid.values_rad[4][np.argsort(np.abs(grid.values_rad[4]))]
    choice, why = choose_configuration(robot, grid, blocked, ch, cands, q5v, np.radians(1))
    assert choice is not None, why
    free = ~ch.collides(cands)
    best = np.argmax(np.where(free, dis, -np.inf))          # brute force over the candidates
    assert np.allclose(choice.q[:4], cands[best][:4])
    assert choice.dis == pytest.approx(dis[best])
    assert choice.q[4] == 0.0
    assert np.abs(robot.tcp(choice.q) - p).max() < 1e-9
    # the snapped grid configuration is the nearest grid point
    assert np.array_equal(choice.index, grid.nearest_index(choice.q))


@pytest.mark.parametrize("blocked_share", [0.0, 0.6])
def test_pass2_takes_the_other_rolls_in_ranking_order(robot, grid, blocked_share):
    """Every candidate collides at roll 0 and the best few at the next roll values too:
    pass 2 gives the candidates their other rolls in the ranking's order, each its first
    free one, and takes the first that snaps (brute force over candidates and rolls), having
    checked only the candidates up to it."""
    p = np.array([0.45, 0.1, 0.3])
    cands = ik_solutions(robot, p, 36, (0.0,))
    w = np.random.default_rng(4).normal(size=5)
    dis_fn = lambda q: q[:, :4] @ w[:4]                       # a stand-in for Eq. (1)
    q5v = grid.values_rad[4][np.argsort(np.abs(grid.values_rad[4]), kind="stable")]
    dis = dis_fn(cands)
    room = np.min(np.minimum(cands - robot.lower, robot.upper - cands), axis=1)
    order = np.lexsort((np.zeros(len(cands)), -np.round(dis / 1e-9), room < grid.step_rad / 2))
    boxes = [(np.r_[np.full(4, -10.0), -1e-3], np.r_[np.full(4, 10.0), 1e-3])]     # roll 0, everywhere
    for k, c in enumerate(cands[order[:3]]):       # the best three: their first 1, 2, 3 other rolls too
        top = q5v[1 + k]
        boxes.append((np.r_[c[:4] - 1e-6, -abs(top) - 1e-3], np.r_[c[:4] + 1e-6, abs(top) + 1e-3]))
    blocked = np.random.default_rng(5).random(grid.shape) < blocked_share
    ch = BoxChecker(boxes, dis_fn=dis_fn)
    want = None
    for i in order:                                   # brute force
        free = ~ch.collides(np.column_stack([np.repeat(cands[i:i + 1, :4], len(q5v) - 1, axis=0), q5v[1:]]))
        if not free.any():
            continue
        q = np.r_[cands[i, :4], q5v[1:][np.argmax(free)]]
        g = snap(grid, blocked, ch, q, np.radians(1))
        if g is not None:
            want = (q, g)
            break
    assert want is not None
    ch = BoxChecker(boxes, dis_fn=dis_fn)
    choice, why = choose_configuration(robot, grid, blocked, ch, cands, q5v, np.radians(1))
    assert choice is not None, why
    np.testing.assert_array_equal(choice.q, want[0])
    np.testing.assert_array_equal(choice.index, want[1])
    assert ch.n_checks < len(cands) * (len(q5v) - 1)      # not every candidate in every roll


def test_collision_checks_follow_the_eq1_ranking(robot, grid):
    """Eq. (1) once for every candidate, then collision checks in its order until one snaps:
    the Eq. (1) maximiser (Table 6's scene 4 start, whose best two are the mirror shoulder
    solutions: equal Eq. (1) but for rounding, so the earlier of the two is chosen, or the one
    nearer to ``prefer``) after a few checks, not one per candidate."""
    from armdb.cspace.exact import Checker
    from armdb.scene import Obstacle
    obs = [Obstacle("box", np.array([0.5791, -0.3345, 0.9046]), size=np.full(3, 0.0645)),
           Obstacle("sphere", np.array([0.7742, -0.1306, 0.8515]), radius=0.0503)]
    cands = ik_solutions(robot, np.array([0.0399, -0.3098, 0.6262]), 36, (0.0,))
    d = Checker(robot, obs).axis_distance(cands)
    inside = np.min(np.minimum(cands - robot.lower, robot.upper - cands), axis=1) >= grid.step_rad / 2
    i, j = np.argsort(-np.where(inside, d, -np.inf))[:2]
    assert abs(d[i] - d[j]) < 1e-9 and abs(cands[i, 0] - cands[j, 0]) > np.radians(90)   # a mirror pair
    ch = BoxChecker(dis_fn=lambda q: d[[int(np.flatnonzero((cands == x).all(1))[0]) for x in q]])
    blocked = np.zeros(grid.shape, dtype=bool)
    choice, why = choose_configuration(robot, grid, blocked, ch, cands, (0.0,), np.radians(1))
    assert choice is not None, why
    np.testing.assert_array_equal(choice.q, cands[min(i, j)])
    for more, want in ((1e-12, min(i, j)), (1e-6, max(i, j))):     # the later one ahead by more
        e = d.copy()
        e[max(i, j)] = d[min(i, j)] + more
        f = BoxChecker(dis_fn=lambda q: e[[int(np.flatnonzero((cands == x).all(1))[0]) for x in q]])
        c, _ = choose_configuration(robot, grid, blocked, f, cands, (0.0,), np.radians(1))
        np.testing.assert_array_equal(c.q, cands[want])
        # ``prefer``: a tie goes to the candidate nearer to it in joint space; a lead does not
        near_later = cands[max(i, j)] + 0.01
        c, _ = choose_configuration(robot, grid, blocked, f, cands, (0.0,), np.radians(1), prefer=near_later)
        np.testing.assert_array_equal(c.q, cands[max(i, j)])
        e[max(i, j)] = d[min(i, j)] - more
        c, _ = choose_configuration(robot, grid, blocked, f, cands, (0.0,), np.radians(1), prefer=near_later)
        np.testing.assert_array_equal(c.q, cands[max(i, j) if more < 1e-9 else min(i, j)])
    # collision checks (the candidates' and the snap's samples) beside Eq. (1)'s len(cands)
    assert ch.n_checks - len(cands) < len(cands) // 2


def test_free_near_is_the_box_free_cells_nearest_first(robot, grid, rng):
    """Brute force: ``JointGrid.free_near`` gives every free cell of the floor/ceil box
    around q grown by the radius, by distance to q, ties (q between grid values) in C
    order; snap (with a free-everywhere checker) succeeds exactly where the grown box has
    a free cell."""
    blocked = rng.random(grid.shape) < 0.997
    q = robot.lower + (robot.upper - robot.lower) * rng.random((300, robot.dof))
    q[::3] = np.clip(grid.first_rad + grid.step_rad * np.round(2 * (q[::3] - grid.first_rad) / grid.step_rad) / 2,
                     robot.lower, robot.upper)     # on grid values and halfway between: ties
    v0 = np.array([g[0] for g in grid.values_rad])
    found = 0
    for qk in q:
        f = (qk - v0) / grid.step_rad
        for radius in (0, 1):
            lo = np.maximum(np.floor(f + 1e-9).astype(int) - radius, 0)
            hi = np.minimum(np.ceil(f - 1e-9).astype(int) + radius, np.array(grid.shape) - 1)
            cells = [c for c in itertools.product(*(range(a, b + 1) for a, b in zip(lo, hi))) if not blocked[c]]
            # squared distances summed joint by joint, in units of the 1e-12 rad^2 tie
            d = [math.floor(sum((float(grid.values_rad[i][c[i]]) - float(qk[i])) ** 2 for i in range(len(c)))
                            / 1e-12 + 0.5) for c in cells]
            want = [c for _, c in sorted(zip(d, cells))]        # Python's sort: stable on (d, C order)
            got = grid.core.free_near(qk, grid.step_rad, radius, blocked)
            assert [tuple(c) for c in got] == want
        found += bool(want)
        assert (snap(grid, blocked, BoxChecker(), qk, np.radians(1)) is not None) == bool(want)
    assert 0 < found < len(q)
    with pytest.raises(ValueError, match="blocked"):
        grid.core.free_near(q[0], grid.step_rad, 0, blocked[:2])


def test_screened_choice_is_the_brute_force_one(robot, grid, rng):
    """Pass 1 with the database's screen and lazy exact checks chooses what checking every
    candidate exactly first would choose, with fewer exact checks."""
    rng = np.random.default_rng(3)
    w = rng.normal(size=5)
    dis_fn = lambda q: q[:, :4] @ w[:4]
    blocked = rng.random(grid.shape) < 0.6
    for p in np.array([[0.45, 0.1, 0.3], [0.3, -0.25, 0.2], [0.2, 0.35, 0.4]]):
        cands = ik_solutions(robot, p, 36, (0.0,))
        dis = dis_fn(cands)
        boxes = [(c - 1e-6, c + 1e-6) for c in cands[rng.random(len(cands)) < 0.4]]
        ch = BoxChecker([(np.r_[b[0][:4], -10], np.r_[b[1][:4], 10]) for b in boxes], dis_fn=dis_fn)
        rows = []
        collides = ch.collides
        ch.collides = lambda q: (rows.append(len(q)), collides(q))[1]
        choice, why = choose_configuration(robot, grid, blocked, ch, cands, None, np.radians(1))
        free = ~collides(cands)
        margin = grid.step_rad / 2
        near = np.min(np.minimum(cands - robot.lower, robot.upper - cands), axis=1) < margin
        want = None
        for i in np.lexsort((-dis, near)):
            if free[i] and snap(grid, blocked, ch, cands[i], np.radians(1)) is not None:
                want = i
                break
        assert (choice is None) == (want is None), why
        if want is not None:
            np.testing.assert_array_equal(choice.q, cands[want])
            assert rows[0] <= 4 < len(cands)          # a first batch, not every candidate


def test_snapping_avoids_blocked_grid_points(robot, grid):
    q = np.radians([-5.0, 3.0, 2.0, 1.0, 0.0])
    blocked = np.zeros(grid.shape, dtype=bool)
    near = grid.nearest_index(q)
    blocked[tuple(near)] = True
    ch = BoxChecker()
    c = resolve_endpoint(robot, grid, blocked, ch, Endpoint(joints_rad=q), "start")
    assert not blocked[tuple(c.index)]
    assert np.all(np.abs(c.index - near) <= 1)
    # brute force: no free grid point nearer than the chosen one
    d = np.linalg.norm(c.q_grid - q)
    vals = np.stack(np.meshgrid(*grid.values_rad, indexing="ij"), -1)
    dist = np.linalg.norm(vals - q, axis=-1)
    assert d <= dist[~blocked].min() + 1e-12


@pytest.mark.parametrize("mode", ["certified", "sampled"])
def test_position_endpoint_in_one_core_call_equals_the_two_step_choice(robot, grid, mode):
    """resolve_endpoint has the core solve the analytic IK and run pass 1 in one call
    (``_core.choose_ik_endpoint``); the choice, its candidates, Eq. (1) values, grid
    point, segment certificate and the checks counted equal those of analytic_ik followed
    by choose_configuration, for armdb's Checker and for a checker called back."""
    from armdb.cspace.exact import Checker
    from armdb.plan.ik import MAX_SNAPS, q5_samples, yaw_planar_geometry
    from armdb.scene import Obstacle
    rng = np.random.default_rng(21)
    geo = yaw_planar_geometry(robot)
    chosen = 0
    for trial in range(12):
        p = np.array([rng.uniform(0.15, 0.4), rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.2)])
        obs = [Obstacle("sphere", p + rng.uniform(-0.2, 0.2, 3), radius=0.06),
               Obstacle("box", p + rng.uniform(-0.2, 0.2, 3), size=np.full(3, 0.1))]
        blocked = rng.random(grid.shape) < 0.3
        prefer = robot.lower + (robot.upper - robot.lower) * rng.random(5) if trial % 2 else None
        for wrap in (lambda c: c, _Delegate):
            one, two = wrap(Checker(robot, obs, margin=0.02, mode=mode)), wrap(Checker(robot, obs, margin=0.02, mode=mode))
            try:
                a = resolve_endpoint(robot, grid, blocked, one, Endpoint(position=p), "goal", prefer=prefer)
            except (SceneError, PlanningError):
                a = None
            cands = analytic_ik(robot, geo, p, 36, q5_samples(robot, grid)[:1])
            b, _ = choose_configuration(robot, grid, blocked, two, cands, q5_samples(robot, grid), np.radians(1.0),
                                        MAX_SNAPS, prefer=prefer)
            if b is None:       # resolve_endpoint tries finer approach angles then: not this comparison
                continue
            assert a is not None and one.n_checks == two.n_checks
            chosen += 1
            for f in ("q", "index", "q_grid", "candidates", "candidate_dis"):
                np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
            assert a.dis == b.dis
            assert (a.edge_cert is None) == (b.edge_cert is None)
            if a.edge_cert is not None:
                np.testing.assert_array_equal(a.edge_cert, b.edge_cert)
    assert chosen >= 6


def test_joint_endpoint_carries_its_snap_segment_certificate(robot, grid):
    """A joints_deg endpoint snapped with armdb's certifying Checker carries the certificate
    of its segment to the grid point, the Checker's own certification of that segment."""
    from armdb.cspace.exact import Checker
    from armdb.scene import Obstacle
    q = np.radians([-5.0, 3.0, 2.0, 1.0, 0.0])
    tcp = robot.fk(q)[-1][:3, 3]
    blocked = np.zeros(grid.shape, dtype=bool)
    blocked[tuple(grid.nearest_index(q))] = True
    for mode in ("certified", "sampled"):
        ch = Checker(robot, [Obstacle("sphere", tcp + np.array([0.0, 0.2, 0.05]), radius=0.05)], margin=0.01,
                     mode=mode)
        c = resolve_endpoint(robot, grid, blocked, ch, Endpoint(joints_rad=q), "start")
        if mode == "sampled":
            assert c.edge_cert is None
            continue
        e = ch.certify_edges(q[None], c.q_grid[None])
        assert e.ok[0] and np.isfinite(e.clearance[0])
        np.testing.assert_array_equal(c.edge_cert, [e.clearance[0], e.seen[0]])


def test_snap_segment_must_be_exactly_free(robot, grid):
    q = np.radians([-5.0, 3.0, 2.0, 1.0, 0.0])
    near = grid.nearest_index(q)
    qg = grid.config_rad(near)
    mid = (q + qg) / 2                                 # an exact obstacle on the segment
    ch = BoxChecker([(mid - 0.0095, mid + 0.0095)])
    blocked = np.zeros(grid.shape, dtype=bool)
    c = resolve_endpoint(robot, grid, blocked, ch, Endpoint(joints_rad=q), "start")
    assert not np.array_equal(c.index, near)
    s = np.linspace(0, 1, 200)[:, None] * (c.q_grid - q) + q
    assert not ch.collides(s).any()


def test_endpoint_errors(robot, grid):
    blocked = np.zeros(grid.shape, dtype=bool)
    ch = BoxChecker()
    with pytest.raises(SceneError, match=r"s.yaml: goal.position: \[2, 0, 0.3\] is out of the arm's reach"):
        resolve_endpoint(robot, grid, blocked, ch, Endpoint(position=np.array([2.0, 0, 0.3])), "goal", "s.yaml")
    with pytest.raises(SceneError, match="start.joints_deg: outside the joint limits"):
        resolve_endpoint(robot, grid, blocked, ch, Endpoint(joints_rad=np.radians([0, 0, 170.0, 0, 0])), "start")
    everywhere = BoxChecker([(np.full(5, -10.0), np.full(5, 10.0))])
    with pytest.raises(SceneError, match="start.joints_deg: the arm collides there"):
        resolve_endpoint(robot, grid, blocked, everywhere, Endpoint(joints_rad=np.zeros(5)), "start")
    with pytest.raises(SceneError, match="collides there in every inverse-kinematics solution"):
        resolve_endpoint(robot, grid, blocked, everywhere, Endpoint(position=np.array([0.4, 0.1, 0.3])), "start")
    with pytest.raises(PlanningError, match="no free grid configuration"):
        resolve_endpoint(robot, grid, np.ones(grid.shape, bool), ch, Endpoint(joints_rad=np.zeros(5)), "start")


def test_dedupe_keeps_the_first_of_equal_rows_in_order():
    from armdb.plan.ik import _dedupe
    q = np.array([[3.0, 0, 0, 0, 1], [1.0, 2, 0, 0, 0], [3.0, 0, 0, 0, 1 + 1e-9], [1.0, 2, 0, 0, 0],
                  [0.0, 0, 0, 0, 0], [1.0, 2, 0, 0, 1e-6]])
    np.testing.assert_array_equal(_dedupe(q), q[[0, 1, 4, 5]])
    assert _dedupe(np.zeros((0, 5))).shape == (0, 5)


class CertifyingBoxChecker(BoxChecker):
    """A BoxChecker that certifies like armdb's Checker: self-contact and obstacle boxes
    apart (``collides`` is their union), and an edge certified when none of its dense
    samples, its ends included, is in any box."""

    mode = "certified"

    def __init__(self, self_boxes=(), obstacle_boxes=(), dis_fn=None):
        super().__init__(list(self_boxes) + list(obstacle_boxes), dis_fn)
        self.own = BoxChecker(self_boxes)
        self.obst = BoxChecker(obstacle_boxes)
        self.rows = {"collides": 0, "self_hits": 0, "obstacle_hits": 0, "certify_edges": 0}

    def collides(self, q):
        self.rows["collides"] += len(np.atleast_2d(q))
        return super().collides(q)

    def self_hits(self, q):
        self.rows["self_hits"] += len(np.atleast_2d(q))
        return self.own.collides(q)

    def obstacle_hits(self, q):
        self.rows["obstacle_hits"] += len(np.atleast_2d(q))
        return self.obst.collides(q)

    def certify_edges(self, qa, qb):
        self.rows["certify_edges"] += len(qa)
        s = np.linspace(0, 1, 400)[None, :, None]
        pts = qa[:, None] + s * (qb - qa)[:, None]
        hit = BoxChecker.collides(self, pts.reshape(-1, qa.shape[1])).reshape(len(qa), -1)
        return dataclasses.make_dataclass("Certs", ["ok"])(~hit.any(axis=1))


def brute_force_choice(robot, grid, blocked, checker, cands):
    """The Eq. (1) rule by checking every candidate exactly first: the first free one that
    snaps in the order (inside the limits' half-step margin first, then Eq. (1) descending)."""
    dis = checker.axis_distance(cands)
    near = np.min(np.minimum(cands - robot.lower, robot.upper - cands), axis=1) < grid.step_rad / 2
    free = ~np.asarray(checker.collides(cands), dtype=bool)
    for i in np.lexsort((-dis, near)):
        if free[i]:
            g = snap(grid, blocked, checker, cands[i], np.radians(1))
            if g is not None:
                return i, g
    return None, None


def test_certifying_checker_choice_is_the_brute_force_one(robot, grid):
    """With a certifying checker pass 1 screens self-contact and then the obstacle pairs in
    growing batches and certifies a candidate's snap edge before checking it whole: the same choice as checking
    every candidate first, where the best candidates touch themselves, an obstacle, or
    have their snap edge blocked; and without a full check of the one chosen when its
    first edge certifies."""
    rng = np.random.default_rng(5)
    w = rng.normal(size=5)
    dis_fn = lambda q: q[:, :4] @ w[:4]
    for trial, p in enumerate(np.array([[0.45, 0.1, 0.3], [0.3, -0.25, 0.2], [0.2, 0.35, 0.4], [0.4, 0.0, 0.5]])):
        cands = ik_solutions(robot, p, 36, (0.0,))
        order = np.argsort(-dis_fn(cands))
        box = lambda c, h: (np.r_[c[:4] - h, -10], np.r_[c[:4] + h, 10])
        # the best few touch themselves, the next few an obstacle, one more is blocked on its way to the grid
        selfb = [box(c, 1e-6) for c in cands[order[:2 + 4 * trial]]]
        obstb = [box(c, 1e-6) for c in cands[order[2 + 4 * trial:4 + 4 * trial]]]
        blocked = rng.random(grid.shape) < 0.3
        q = cands[order[4 + 4 * trial]]
        first = grid.config_rad(grid.core.free_near(q, grid.step_rad, 0, blocked)[0])   # snap's first edge's end
        obstb.append(((q + first) / 2 - 1e-3, (q + first) / 2 + 1e-3))
        ch = CertifyingBoxChecker(selfb, obstb, dis_fn)
        want_i, want_g = brute_force_choice(robot, grid, blocked, ch, cands)
        ch.rows = dict.fromkeys(ch.rows, 0)
        choice, why = choose_configuration(robot, grid, blocked, ch, cands, None, np.radians(1))
        assert (choice is None) == (want_i is None), why
        np.testing.assert_array_equal(choice.q, cands[want_i])
        np.testing.assert_array_equal(choice.index, want_g)
        # both screens in batches of 1, 1, 2, 4, ...: at most twice the candidates reached
        dis = dis_fn(cands)
        near = np.min(np.minimum(cands - robot.lower, robot.upper - cands), axis=1) < grid.step_rad / 2
        reached = int(np.flatnonzero(np.lexsort((-dis, near)) == want_i)[0]) + 1
        assert ch.rows["obstacle_hits"] < ch.rows["self_hits"] <= 2 * reached
        assert ch.rows["collides"] <= 1        # the one whose first edge is blocked


def test_certified_snap_edge_certifies_its_start(robot, grid):
    """What pass 1 relies on, with armdb's Checker (certified, 1 cm margin): where the
    straight edge from q to a grid point is certified and q passes the self-contact test,
    q is free by ``collides``; over random configurations near two obstacles, some
    colliding and some certified."""
    from armdb.cspace.exact import Checker
    from armdb.scene import Obstacle
    obs = [Obstacle("sphere", np.array([0.35, 0.05, 0.3]), radius=0.08),
           Obstacle("box", np.array([0.2, -0.3, 0.35]), size=np.full(3, 0.12))]
    ch = Checker(robot, obs, margin=0.01)
    rng = np.random.default_rng(11)
    q = robot.lower + (robot.upper - robot.lower) * rng.random((400, robot.dof))
    g = grid.config_rad(grid.nearest_index(q))
    ok = ch.certify_edges(q, g).ok & ~ch.self_hits(q)
    hit = ch.collides(q)
    assert ok.sum() > 50 and hit.sum() > 20
    assert not hit[ok].any()


class _Delegate:
    """armdb's Checker seen through its methods only (not an instance): the core calls it
    back instead of checking on its own geometry."""

    def __init__(self, checker):
        self.c = checker
        self.mode = checker.mode

    def __getattr__(self, name):
        return getattr(self.c, name)


def _edges_ok(ch, q, cells, step):
    from armdb.plan.validate import edges_collide
    return ~edges_collide(ch, np.repeat(q[None], len(cells), axis=0), cells, step)


@pytest.mark.parametrize("mode", ["certified", "sampled"])
def test_core_checks_choose_what_checking_every_candidate_chooses(robot, grid, mode):
    """With armdb's Checker the core checks on its own geometry (``_core.EndpointChecks``).
    Its choice is the brute force one: every candidate checked with the Checker's own
    ``collides`` and every snap edge with ``edges_collide``, in the ranking's order (half a
    step inside the limits first, Eq. (1) descending within 1e-9 m, then nearest
    ``prefer``); snapping to the first free edge among the floor/ceil box's nearest 6 free
    grid points and then the grown box's, nearest first. And it counts the configurations
    the Checker's methods would count, called back one by one."""
    from armdb.cspace.exact import Checker
    from armdb.scene import Obstacle
    rng = np.random.default_rng(8)
    chosen = 0
    skipped = 0          # targets near the floor, obstacles among the links: the best candidates are not free
    for trial in range(8):
        p = np.array([rng.uniform(0.15, 0.4), rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.08)])
        cands = ik_solutions(robot, p, 36, (0.0,))
        if not len(cands):
            continue
        mid = robot.fk(cands[len(cands) // 2])[3][:3, 3]
        obs = [Obstacle("sphere", mid + rng.uniform(-0.05, 0.05, 3), radius=0.06),
               Obstacle("box", p + rng.uniform(-0.15, 0.15, 3), size=np.full(3, 0.1))]
        ch = Checker(robot, obs, margin=0.03, mode=mode)
        blocked = rng.random(grid.shape) < 0.3
        prefer = cands[0] + 0.01 if trial % 2 else None
        step = np.radians(1)
        dis = ch.axis_distance(cands)
        room = np.min(np.minimum(cands - robot.lower, robot.upper - cands), axis=1)
        near = np.zeros(len(cands)) if prefer is None else np.linalg.norm(cands - prefer, axis=1)
        free = ~ch.collides(cands)
        want = None
        for i in np.lexsort((near, -np.round(dis / 1e-9), room < grid.step_rad / 2)):
            if not free[i]:
                skipped += 1
                continue
            cells = np.concatenate([grid.core.free_near(cands[i], grid.step_rad, 0, blocked)[:6],
                                    grid.core.free_near(cands[i], grid.step_rad, 1, blocked)])
            ok = np.flatnonzero(_edges_ok(ch, cands[i], grid.config_rad(cells), step)) if len(cells) else []
            if len(ok):
                want = (i, cells[ok[0]])
                break
        counts = []
        for checker in (Checker(robot, obs, margin=0.03, mode=mode), _Delegate(Checker(robot, obs, margin=0.03,
                                                                                       mode=mode))):
            choice, why = choose_configuration(robot, grid, blocked, checker, cands, None, step, prefer=prefer)
            assert (choice is None) == (want is None), why
            if want is not None:
                np.testing.assert_array_equal(choice.q, cands[want[0]])
                np.testing.assert_array_equal(choice.index, want[1])
                assert choice.dis == dis[want[0]]
                np.testing.assert_array_equal(choice.candidate_dis, dis)
                # the certificate of the segment to the grid point: the Checker's own, the
                # core's checks certified it (not a checker called back, nor sampled edges)
                if mode == "certified" and isinstance(checker, Checker):
                    c = ch.certify_edges(choice.q[None], choice.q_grid[None])
                    np.testing.assert_array_equal(choice.edge_cert, [c.clearance[0], c.seen[0]])
                else:
                    assert choice.edge_cert is None
            counts.append(checker.n_checks)
        assert counts[0] == counts[1] > 0
        chosen += want is not None
    assert chosen >= 4 and skipped >= 4


@pytest.fixture(scope="module")
def so101():
    from test_urdf_model import PUBLISHED, erd
    from armdb.model.urdf import ModelChoices
    rel, tool, _, _ = PUBLISHED["so101"]
    urdf = erd() / rel
    return urdf, tool, load_robot(urdf, ModelChoices(tool=tool))


def test_mesh_arm_endpoint_is_the_brute_force_choice_and_reaches_the_target(so101):
    """The SO-101 (meshes, numeric IK) with armdb's certified Checker, obstacles beside
    its best candidates and a partly blocked grid: resolve_endpoint's choice is the brute
    force one, and pinocchio's FK of it reaches the target within the IK tolerance."""
    from test_urdf_model import pin_tcp
    from armdb.cspace.exact import Checker
    from armdb.scene import Obstacle
    urdf, tool, r = so101
    grid = JointGrid.for_robot(r, 20)
    rng = np.random.default_rng(4)
    blocked = rng.random(grid.shape) < 0.4
    n_moved = 0
    for k in range(6):
        q0 = r.lower + (r.upper - r.lower) * rng.random(r.dof)
        p = r.tcp(q0[None])[0]
        cands = ik_solutions(r, p, 36, None)
        plain = Checker(r, [], margin=0.01)
        order = np.argsort(-plain.axis_distance(cands))
        # a sphere at the elbow of the best candidate (scenes where the first choice collides)
        elbow = r.fk(cands[order[0]])[3][:3, 3]
        ch = Checker(r, [Obstacle("sphere", elbow, radius=0.02 + 0.01 * k)], margin=0.01)
        want_i, want_g = brute_force_choice(r, grid, blocked, ch, cands)
        try:
            c = resolve_endpoint(r, grid, blocked, ch, Endpoint(position=p), "goal")
        except (SceneError, PlanningError):
            assert want_i is None
            continue
        if want_i is None:             # pass 1 found none; the finer phi round chose
            continue
        np.testing.assert_array_equal(c.q, cands[want_i])
        np.testing.assert_array_equal(c.index, want_g)
        n_moved += int(want_i != order[0])
        assert not ch.collides(c.q[None])[0]
        T = pin_tcp(urdf, r, c.q[None], tool)[0]
        assert np.linalg.norm(T[:3, 3] - p) < 1e-6
    assert n_moved >= 2


def test_the_goal_breaks_eq1_ties_toward_the_start(robot, db20):
    """resolve_endpoints: the goal's Eq. (1) ties (arm5's mirror shoulder solutions) go to
    the solution nearest the chosen start in joint space; the start's, to the first."""
    from armdb.cspace.exact import scene_checker
    from armdb.experiments.compare import random_scene
    from armdb.pipeline.endpoints import resolve_endpoints
    from armdb.scene import grown
    from armdb.settings import Settings
    rng = np.random.default_rng(0)
    differs = 0
    for k in range(12):
        scene, _ = random_scene(robot, db20, rng, k)
        settings = Settings.build(scene.options, None, where="t")
        cs = db20.extract(grown(scene.obstacles, settings.check.margin_m))
        checker = scene_checker(robot, scene.obstacles, settings.check)
        start, goal = resolve_endpoints(robot, cs, checker, scene, settings, "t")
        args = (robot, cs.grid, cs.blocked, checker, scene.goal, "goal", "t", settings.ik.phi_samples,
                settings.check.step_rad)
        np.testing.assert_array_equal(goal.q, resolve_endpoint(*args, prefer=start.q).q)
        first = resolve_endpoint(*args).q
        if not np.array_equal(first, goal.q):
            differs += 1
            assert abs(goal.dis - resolve_endpoint(*args).dis) <= 1e-9      # a tie, not a worse Eq. (1)
            assert np.linalg.norm(goal.q - start.q) < np.linalg.norm(first - start.q)
    assert differs >= 1


@pytest.fixture
def pass2_calls(monkeypatch):
    """A list that gets one entry per call of Step 1's pass 2 (ik._other_rolls)."""
    import armdb.plan.ik as ik
    calls = []
    orig = ik._other_rolls

    def spy(*a, **k):
        calls.append(1)
        return orig(*a, **k)
    monkeypatch.setattr(ik, "_other_rolls", spy)
    return calls


def _both_ways(robot, scene, settings, cs, ep, field, calls):
    """resolve_endpoint of ``ep`` with armdb's Checker (the core checks on its own geometry)
    and with it called back through its methods (_Delegate): per way (the EndpointChoice, or
    the ArmdbError's message; configurations counted; pass-2 calls)."""
    from armdb.cspace.exact import scene_checker
    from armdb.errors import ArmdbError
    out = []
    for wrap in (lambda c: c, _Delegate):
        checker = scene_checker(robot, scene.obstacles, settings.check)
        before = len(calls)
        try:
            e = resolve_endpoint(robot, cs.grid, cs.blocked, wrap(checker), ep, field, "t",
                                 settings.ik.phi_samples, settings.check.step_rad)
        except ArmdbError as err:
            e = str(err)
        out.append((e, checker.n_checks, len(calls) - before))
    return out


def test_pass2_in_the_core_checks_as_the_checker_called_back(robot, db20, pass2_calls):
    """The paper scenes' ends that need pass 2 (paper_exp1's and paper_exp4's: every pass-1
    candidate collides or does not snap): resolved with armdb's Checker (the core checks on
    its own geometry, in pass 2 too, where a candidate's geometry the roll does not move is
    checked first, once for all its roll values) and with the same Checker called back
    through its methods (every roll value checked whole), the same choice (joint angles,
    grid index) and the same configurations counted; the core's certificate of the snap
    segment is the Checker's."""
    from pathlib import Path
    from armdb.cspace.exact import scene_checker
    from armdb.scene import grown, load_scene
    from armdb.settings import Settings
    rolled = 0
    for name in ("paper_exp1", "paper_exp4"):
        scene = load_scene(Path(__file__).parent.parent / "examples" / "scenes" / f"{name}.yaml")
        settings = Settings.build(scene.options, None, where="t")
        cs = db20.extract(grown(scene.obstacles, settings.check.margin_m))
        for field in ("start", "goal"):
            (e0, n0, r0), (e1, n1, r1) = _both_ways(robot, scene, settings, cs, getattr(scene, field), field,
                                                    pass2_calls)
            np.testing.assert_array_equal(e0.q, e1.q)
            np.testing.assert_array_equal(e0.index, e1.index)
            assert n0 == n1 > 0 and r0 == r1
            # the segment's certificate: the Checker's own (called back, none is passed on)
            c = scene_checker(robot, scene.obstacles, settings.check).certify_edges(e0.q[None], e0.q_grid[None])
            np.testing.assert_array_equal(e0.edge_cert, [c.clearance[0], c.seen[0]])
            assert e1.edge_cert is None
            rolled += r0 > 0
    assert rolled >= 2


def test_the_roll_screen_keeps_pass_2_s_choices_and_counts(robot, db20, rng, pass2_calls):
    """Goals drawn among paper_exp4's obstacles, where pass 1 often fails: the core's pass 2
    (the geometry the roll does not move checked once per candidate) makes the choice and
    the count of the Checker called back, which checks every roll value whole."""
    from pathlib import Path
    from armdb.scene import Endpoint, grown, load_scene
    from armdb.settings import Settings
    scene = load_scene(Path(__file__).parent.parent / "examples" / "scenes" / "paper_exp4.yaml")
    settings = Settings.build(scene.options, None, where="t")
    cs = db20.extract(grown(scene.obstacles, settings.check.margin_m))
    lo = np.min([o.shape.pose[:3, 3] - o.shape.bounding_radius for o in scene.obstacles], axis=0)
    hi = np.max([o.shape.pose[:3, 3] + o.shape.bounding_radius for o in scene.obstacles], axis=0)
    rolled = 0
    for _ in range(30):
        got = _both_ways(robot, scene, settings, cs, Endpoint(position=rng.uniform(lo, hi)), "goal", pass2_calls)
        (e0, n0, r0), (e1, n1, r1) = got
        if isinstance(e0, str):
            assert e0 == e1
        else:
            assert e0.q.tolist() == e1.q.tolist() and e0.index.tolist() == e1.index.tolist()
        assert n0 == n1 and r0 == r1
        rolled += r0 > 0
    assert rolled >= 5
