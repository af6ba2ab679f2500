"""plan_trajectory end to end: limits, waypoints, exact-check repair, errors, plots.

Exact checkers are test doubles with the interface of armdb.cspace.exact.Checker: a forbidden
box in joint space, and an analytic sphere test on the robot's FK positions."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.interpolate import BSpline

from armdb.errors import PlanningError, TrajectoryError
from armdb.viz.plots import write_plots
from armdb.traj import MAX_CHECK_STEP_RAD, TrajectorySettings, plan_trajectory, summary_text
from armdb.experiments.paper import table4_rad
from _planfakes import polyline

SMALL = TrajectorySettings(pop_size=12, generations=6)
PLAIN = TrajectorySettings(optimize=False)
BIG = 1e3


class JointBox:
    """collides(q): q inside the box [lo, hi] (deg) of joint space. Records every call."""

    def __init__(self, lo, hi):
        self.lo, self.hi = np.radians(lo), np.radians(hi)
        self.calls = []

    def collides(self, q):
        q = np.asarray(q)
        self.calls.append(q.copy())
        return np.all((q >= self.lo) & (q <= self.hi), axis=1)


class SphereFK:
    """collides(q): a body origin or the TCP of the arm within r of a point."""

    def __init__(self, robot, center, r):
        self.robot, self.c, self.r = robot, np.asarray(center), r

    def points(self, q):
        T = self.robot.fk(q)
        return np.concatenate([T[..., :3, 3], self.robot.tcp(q)[..., None, :]], axis=-2)

    def collides(self, q):
        return np.any(np.linalg.norm(self.points(q) - self.c, axis=-1) < self.r, axis=-1)


def _dense(result, n=40001):
    """Independent resampling of the returned spline (scipy), time derivatives."""
    b = BSpline(result.knots, result.ctrl, 5)
    u = np.linspace(0, 1, n)
    T = result.duration
    return [b(u)] + [b.derivative(d)(u) / T ** d for d in (1, 2, 3)]


def _assert_within_limits(robot, result):
    for series in ([result.q, result.qd, result.qdd, result.qddd], _dense(result)):
        q, qd, qdd, qddd = series
        assert np.all(q >= robot.lower - 1e-12) and np.all(q <= robot.upper + 1e-12)
        assert np.all(np.abs(qd) <= robot.velocity * (1 + 1e-9))
        assert np.all(np.abs(qdd) <= robot.acceleration * (1 + 1e-9))
        assert np.all(np.abs(qddd) <= robot.jerk * (1 + 1e-9))
    assert np.all(np.abs(result.tau) <= robot.effort)


def _assert_passes_through(result, W):
    b = BSpline(result.knots, result.ctrl, 5)
    Q = b(result.params)
    for w in W:                                # every given waypoint, in order
        d = np.abs(Q - w).max(axis=1)
        assert d.min() < 1e-9


@pytest.fixture(scope="module")
def table4(robot):
    return plan_trajectory(robot, table4_rad(), SMALL)


def test_table4_trajectory(robot, table4):
    r = table4
    W = table4_rad()
    _assert_within_limits(robot, r)
    _assert_passes_through(r, W)
    assert np.diff(r.t).max() <= 0.005 + 1e-12 and r.t[0] == 0 and r.t[-1] == pytest.approx(r.duration)
    for k in (r.qd, r.qdd, r.qddd):
        assert np.abs(k[[0, -1]]).max() < 1e-9
    assert r.after.f1 <= r.before.f1 and r.after.f2 <= r.before.f2
    assert r.chosen >= 0 and len(r.pareto_F) >= 1 and r.duration == r.duration_before
    assert np.all(r.acc_reduction_pct <= 100) and r.jerk_reduction_pct.shape == (5,)
    text = summary_text(r)
    for j in range(1, 6):
        assert f"\n     {j}  " in text
    assert "f1" in text and "margin" in text and "peak |jerk| (rad/s^3)" in text
    assert "uniform knots" in text and "chord-length knots" in text and f"each at T = {r.duration_before:.3f} s" in text
    for k in ("fit", "duration", "optimize", "check", "total"):
        assert k in r.timings


def _hand_knots(u):
    """Clamped quintic knots: six at each end, the interior parameters, and one extra knot
    halfway into the first and the last span (bspline.py's module doc)."""
    return np.concatenate([[0.0] * 6, [u[1] / 2], u[1:-1], [(u[-2] + 1) / 2], [1.0] * 6])


def test_befores_are_the_uniform_chord_and_centripetal_fits(robot, table4):
    """Every before is scipy's interpolating quintic through the same waypoints with the same
    rest-to-rest ends, on a knot vector built here from uniform, chord-length and centripetal
    parameters; its peaks at the stated T, and the reductions, follow from scipy's derivatives."""
    from scipy.interpolate import make_interp_spline
    r = table4
    W = table4_rad()
    d = np.linalg.norm(np.diff(W, axis=0), axis=1)
    params = {"uniform": np.arange(len(W)) / (len(W) - 1),
              "chord": np.concatenate([[0], np.cumsum(d)]) / d.sum(),
              "centripetal": np.concatenate([[0], np.cumsum(np.sqrt(d))]) / np.sqrt(d).sum()}
    rest = [(k, np.zeros(5)) for k in (1, 2, 3)]
    assert set(r.befores) == set(params)
    T = r.duration_before
    for kind, u in params.items():
        b = r.befores[kind]
        assert b.duration == T
        ref = make_interp_spline(u, W, k=5, t=_hand_knots(u), bc_type=(rest, rest))
        x = np.linspace(0, 1, 20001)
        for k in range(4):
            np.testing.assert_allclose(b.spline.derivatives(x, 3)[k], ref.derivative(k)(x) if k else ref(x),
                                       atol=1e-7 * max(1.0, np.abs(ref.derivative(k)(x) if k else ref(x)).max()))
        acc = np.abs(ref.derivative(2)(x)).max(axis=0) / T ** 2
        jerk = np.abs(ref.derivative(3)(x)).max(axis=0) / T ** 3
        np.testing.assert_allclose(b.metrics.peak_acceleration, acc, rtol=1e-4)
        np.testing.assert_allclose(b.metrics.peak_jerk, jerk, rtol=1e-4)
        m = r.metrics()["befores"][kind]
        np.testing.assert_allclose(m["jerk_reduction_pct"], 100 * (jerk - r.after.peak_jerk) / jerk, atol=0.02)
        np.testing.assert_allclose(m["acc_reduction_pct"], 100 * (acc - r.after.peak_acceleration) / acc, atol=0.02)
    np.testing.assert_array_equal(r.befores["chord"].spline.knots, r.before_spline.knots)
    np.testing.assert_allclose(r.acc_reduction_pct, r.metrics()["befores"]["chord"]["acc_reduction_pct"])


def test_duration_override_and_too_short(robot):
    W = table4_rad()
    r = plan_trajectory(robot, W, TrajectorySettings(duration_s=90.0, optimize=False))
    assert r.duration == 90.0 and r.duration_before == 90.0 and r.chosen == -1
    _assert_within_limits(robot, r)
    with pytest.raises(PlanningError) as e:
        plan_trajectory(robot, W, TrajectorySettings(duration_s=5.0, optimize=False))
    assert "\n" not in str(e.value) and "jerk" in str(e.value)
    with pytest.raises(PlanningError):
        plan_trajectory(robot, W, TrajectorySettings(duration_s=3.0, pop_size=8, generations=3))


def test_collision_is_repaired_by_inserting_waypoints(robot):
    W = table4_rad()
    box = JointBox([-70, -BIG, -BIG, -BIG, -BIG], [-40, BIG, BIG, BIG, BIG])   # under the -58 deg overshoot
    assert not box.collides(polyline(W, np.radians(0.1))).any()                               # the path itself is free
    n0 = len(box.calls)
    r = plan_trajectory(robot, W, PLAIN, checker=box)
    n_calls = sum(len(c) for c in box.calls[n0:])
    assert r.rounds >= 1 and len(r.waypoints) > len(W) and r.rejected
    assert not box.collides(_dense(r)[0]).any()
    _assert_passes_through(r, W)
    _assert_within_limits(robot, r)
    last = box.calls[-1]                                                     # the accepted check
    assert np.abs(np.diff(last, axis=0)).max() <= MAX_CHECK_STEP_RAD * (1 + 1e-9) and MAX_CHECK_STEP_RAD == np.radians(0.5)
    np.testing.assert_allclose(last[[0, -1]], W[[0, -1]], atol=1e-12)
    assert r.n_checked == n_calls


def test_colliding_front_solutions_are_rejected(robot):
    W = table4_rad()
    box = JointBox([-35, -BIG, -BIG, -BIG, -BIG], [-31, BIG, BIG, BIG, BIG])
    assert not box.collides(polyline(W, np.radians(0.1))).any()
    r = plan_trajectory(robot, W, SMALL, checker=box)
    assert r.rejected
    assert not box.collides(_dense(r)[0]).any()
    _assert_within_limits(robot, r)


def test_sphere_obstacle_on_forward_kinematics(robot):
    W = table4_rad()
    free = plan_trajectory(robot, W, PLAIN)
    probe = SphereFK(robot, np.zeros(3), 0.0)
    # the TCP sample of the chord-length spline farthest from every point of the straight path
    tcp = robot.tcp(free.q[::20])
    path_pts = probe.points(polyline(W, np.radians(0.5))).reshape(-1, 3)
    gap = np.array([np.linalg.norm(path_pts - p, axis=1).min() for p in tcp])
    k = int(np.argmax(gap))
    assert gap[k] > 0.02
    probe = SphereFK(robot, tcp[k], 0.5 * gap[k])
    assert not probe.collides(polyline(W, np.radians(0.1))).any()        # the straight path is free
    assert probe.collides(free.q).any()
    r = plan_trajectory(robot, W, PLAIN, checker=probe)
    assert r.rounds >= 1
    assert not probe.collides(_dense(r, 8001)[0]).any()
    _assert_passes_through(r, W)


def test_unrepairable_collision_raises(robot):
    W = table4_rad()
    box = JointBox([-31, -BIG, -BIG, -BIG, -BIG], [-29, BIG, BIG, BIG, BIG])   # holds waypoints
    with pytest.raises(PlanningError) as e:
        plan_trajectory(robot, W, TrajectorySettings(optimize=False, repair_rounds=2), checker=box)
    assert "collision" in str(e.value) and "\n" not in str(e.value)


def _fits(monkeypatch):
    import armdb.traj as traj
    calls = []
    real = traj.bs.fit
    monkeypatch.setattr(traj.bs, "fit", lambda W, *a, **k: calls.append(len(W)) or real(W, *a, **k))
    return calls


def test_overshoot_next_to_a_waypoint_on_the_limit_is_not_subdivided(robot, monkeypatch):
    """q2 runs along its +120 deg limit: the interpolating spline (scipy's, independently)
    crosses the limit, and a midpoint of that run lies on the limit too, so no round of
    subdivision can help: one fit, then the reason, naming the waypoint."""
    W = np.radians([[0, 0, 0, 0, 0], [40, 120, 0, 0, 0], [80, 120, 0, 0, 0], [120, 0, 0, 0, 0]])
    assert np.isclose(W[1:3, 1], robot.upper[1]).all()
    from scipy.interpolate import make_interp_spline
    from armdb.traj import bspline as bs
    s = bs.fit(W)                      # the chord-length knots; scipy solves the interpolation
    rest = [(d, np.zeros(5)) for d in (1, 2, 3)]
    chord = make_interp_spline(s.params, W, k=5, t=s.knots, bc_type=(rest, rest))
    assert chord(np.linspace(0, 1, 4001))[:, 1].max() > robot.upper[1] + np.radians(1)
    calls = _fits(monkeypatch)
    with pytest.raises(PlanningError) as e:
        plan_trajectory(robot, W, TrajectorySettings(optimize=False, repair_rounds=4))
    msg = str(e.value)
    assert "after 0 repair rounds" in msg and "joint 2 leaves its position range at waypoint 1" in msg
    assert "\n" not in msg and calls == [4]


def test_overshoot_next_to_waypoints_inside_the_limit_is_subdivided(robot, monkeypatch):
    """The same run 1 deg inside the limit: a midpoint pins the spline and it fits."""
    W = np.radians([[0, 0, 0, 0, 0], [40, 119, 0, 0, 0], [80, 119, 0, 0, 0], [120, 0, 0, 0, 0]])
    calls = _fits(monkeypatch)
    r = plan_trajectory(robot, W, TrajectorySettings(optimize=False, repair_rounds=4))
    assert r.rounds >= 1 and len(calls) >= 2 and len(r.waypoints) > len(W)
    assert _dense(r)[0][:, 1].max() <= robot.upper[1] + 1e-9
    _assert_within_limits(robot, r)
    _assert_passes_through(r, W)


def test_three_objectives(robot):
    r = plan_trajectory(robot, table4_rad(), TrajectorySettings(objectives=("time", "jerk", "energy"), pop_size=12,
                                                          generations=6))
    assert r.pareto_F.shape[1] == 3
    np.testing.assert_allclose(r.pareto_F[:, 0], r.pareto_T)
    assert r.duration == pytest.approx(r.pareto_T[r.chosen])
    m = r.metrics()
    assert m["energy_before_J"] > 0 and m["energy_after_J"] > 0
    _assert_within_limits(robot, r)


@pytest.mark.parametrize("waypoints, message", [
    (np.zeros((3, 4)), "shape"),
    ([[0, 0, 0, 0, 0], [4.0, 0, 0, 0, 0]], "outside"),
    ([[0, 0, 0, 0, 0], [np.nan, 0, 0, 0, 0]], "NaN"),
    ([[0.1, 0, 0, 0, 0]] * 3, "two distinct"),
])
def test_bad_waypoints(robot, waypoints, message):
    with pytest.raises(TrajectoryError, match=message):
        plan_trajectory(robot, waypoints, TrajectorySettings(pop_size=6, generations=2))


@pytest.mark.parametrize("kwargs, message", [
    (dict(dt_s=0.01), r"TrajectorySettings.dt_s: must be <= 0.005"),
    (dict(duration_s=-1.0), r"TrajectorySettings.duration_s: must be > 0"),
    (dict(objectives=("jerk", "speed")), r"TrajectorySettings.objectives: must be a list of distinct names"),
    (dict(weights=(1.0,)), r"TrajectorySettings.weights: needs 2 numbers, one per objective \(jerk, energy\)"),
    (dict(weights=(0.0, 0.0)), r"TrajectorySettings.weights: at least one weight must be positive"),
    (dict(slack=0.5), r"TrajectorySettings.slack: must be >= 1"),
])
def test_bad_settings_are_refused_when_made(kwargs, message):
    from armdb.settings import SettingsError
    with pytest.raises(SettingsError, match=f"^{message}"):
        TrajectorySettings(**kwargs)


def test_consecutive_duplicates_are_dropped(robot):
    W = np.radians([[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [10, 5, 0, 0, 0], [20, 0, 0, 0, 0]])
    r = plan_trajectory(robot, W, PLAIN)
    assert len(r.waypoints) == 3


def test_two_waypoints(robot):
    r = plan_trajectory(robot, np.radians([[0, 0, 0, 0, 0], [30, -20, 10, 5, 0]]), SMALL)
    assert r.chosen == -1 and r.optimization is None
    _assert_within_limits(robot, r)
    _assert_passes_through(r, np.radians([[0, 0, 0, 0, 0], [30, -20, 10, 5, 0]]))


def test_write_plots(tmp_path, robot, table4):
    paths = write_plots(table4, tmp_path / "plots")
    assert [p.name for p in paths] == ["fit.png", "objectives.png", "acceleration.png", "jerk.png"]
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20000
    plain = plan_trajectory(robot, table4_rad()[:5], PLAIN)
    names = [p.name for p in write_plots(plain, tmp_path / "plain")]
    assert names == ["fit.png", "acceleration.png", "jerk.png"]


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), f=st.integers(2, 7))
def test_property_never_breaks_a_limit(robot, seed, f):
    """Random waypoints: a returned trajectory meets every limit on scipy's dense resampling
    and passes every waypoint. Without a checker the only possible failure is a joint range
    (the duration meets the others): it is raised only when scipy's fit of the same
    chord-length spline really leaves a range."""
    from scipy.interpolate import make_interp_spline
    rng = np.random.default_rng(seed)
    W = rng.uniform(0.6 * robot.lower, 0.6 * robot.upper, (f, robot.dof))
    try:
        r = plan_trajectory(robot, W, TrajectorySettings(optimize=False, repair_rounds=2))
    except PlanningError as e:
        assert "leaves its position range" in str(e), str(e)
        d = np.linalg.norm(np.diff(W, axis=0), axis=1)
        u = np.concatenate([[0], np.cumsum(d)]) / d.sum()
        rest = [(k, np.zeros(robot.dof)) for k in (1, 2, 3)]
        q = make_interp_spline(u, W, k=5, t=_hand_knots(u), bc_type=(rest, rest))(np.linspace(0, 1, 20001))
        assert np.any(q > robot.upper + 1e-12) or np.any(q < robot.lower - 1e-12)
        return
    _assert_within_limits(robot, r)
    _assert_passes_through(r, W)


def test_with_the_exact_fcl_checker(robot):
    """Integration with armdb.cspace.exact.Checker (skipped when the C++ core is not built)."""
    exact = pytest.importorskip("armdb.cspace.exact")
    from armdb.scene import Obstacle
    W = table4_rad()
    free = plan_trajectory(robot, W, PLAIN)
    tcp = robot.tcp(free.q[::50])
    path_tcp = robot.tcp(polyline(W, np.radians(0.5)))
    gap = np.array([np.linalg.norm(path_tcp - p, axis=1).min() for p in tcp])
    k = int(np.argmax(gap))
    checker = exact.Checker(robot, [Obstacle("sphere", tcp[k], radius=0.3 * gap[k])])
    assert not checker.collides(polyline(W, np.radians(0.1))).any() and checker.collides(free.q).any()
    r = plan_trajectory(robot, W, PLAIN, checker=checker)
    assert r.rounds >= 1 and not checker.collides(_dense(r, 20001)[0]).any()
