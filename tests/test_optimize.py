"""Knot-interval NSGA-II (armdb.traj.optimize) and the sampled objectives/limits
(armdb.traj.limits), checked against independent dense evaluations (scipy BSpline,
pinocchio RNEA) and hand-made fronts."""

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import BSpline

from armdb.errors import PlanningError, TrajectoryError
from armdb.traj import bspline as bs
from armdb.traj import limits as L
from armdb.traj import optimize as O
from armdb.experiments.paper import table4_rad


@pytest.fixture(scope="module")
def path():
    return table4_rad()


@pytest.fixture(scope="module")
def T_ref(robot, path):
    return L.DEFAULT_SLACK * L.min_duration(robot, bs.fit(path))


def _dense(spline_knots, ctrl, T, n=200001):
    """Independent dense samples: scipy BSpline, time derivatives."""
    u = np.linspace(0, 1, n)
    b = BSpline(spline_knots, ctrl, 5)
    return u, [b(u)] + [b.derivative(d)(u) / T ** d for d in (1, 2, 3)]


def test_objectives_equal_dense_integration(robot, path, T_ref, rng):
    prob = O.KnotProblem(robot, path, T_ref, objectives=("jerk", "energy", "work"))
    X = rng.uniform(prob.xl, prob.xu, (3, prob.n_var))
    F, G = prob.evaluate_batch(X)
    U, T = prob.decode(X)
    for b in range(3):
        s = bs.fit(path, U[b])
        u, (q, qd, qdd, qddd) = _dense(s.knots, s.ctrl, T[b])
        f1 = np.sqrt(np.trapezoid(qddd ** 2, u, axis=0)).sum()     # sqrt((1/T) int j^2 dt)
        f2 = np.sqrt(np.trapezoid(qdd ** 2, u, axis=0)).sum()
        assert F[b, 0] == pytest.approx(f1, rel=1e-6)
        assert F[b, 1] == pytest.approx(f2, rel=1e-6)


def test_mechanical_energy_against_pinocchio(robot, path, T_ref):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(robot.urdf_path)
    data = model.createData()
    s = bs.fit(path)
    m = L.metrics_of(robot, s, T_ref)
    u, (q, qd, qdd, _) = _dense(s.knots, s.ctrl, T_ref, 4001)
    tau = np.array([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(len(u))])
    work = np.trapezoid(np.abs(tau * qd).sum(axis=1), u * T_ref)
    assert m.energy == pytest.approx(work, rel=1e-3)
    assert m.peak_torque == pytest.approx(np.abs(tau).max(axis=0), rel=1e-3, abs=1e-6)


def test_population_evaluation_is_row_independent(robot, path, T_ref, rng):
    prob = O.KnotProblem(robot, path, T_ref, objectives=("time", "jerk", "energy", "work"))
    X = rng.uniform(prob.xl, prob.xu, (6, prob.n_var))
    F, G = prob.evaluate_batch(X)
    for b in (0, 3, 5):
        Fb, Gb = prob.evaluate_batch(X[b:b + 1])
        np.testing.assert_allclose(Fb[0], F[b], rtol=1e-12)
        np.testing.assert_allclose(Gb[0], G[b], rtol=1e-12, atol=1e-12)
    U, T = prob.decode(X)
    np.testing.assert_allclose(F[:, 0], T)
    assert np.all((T >= T_ref * O.TIME_BOUNDS[0] - 1e-9) & (T <= T_ref * O.TIME_BOUNDS[1] + 1e-9))


def test_constraints_track_the_limits(robot, path, T_ref):
    prob = O.KnotProblem(robot, path, T_ref, objectives=("time", "jerk"))
    x0 = np.zeros(prob.n_var)
    fast = x0.copy()
    fast[-1] = np.log(0.5)                                 # half the duration
    F, G = prob.evaluate_batch(np.stack([x0, fast]))
    assert np.all(G[0] <= 0)                                # slack 1.2 -> feasible
    jerk = L.LIMIT_KINDS.index("jerk")
    assert G[1, jerk] > 0                                  # jerk x 8 at half T
    # the jerk ratio equals the dense peak / limit (within sampling), independently
    s = bs.fit(path)
    _, (_, _, _, qddd) = _dense(s.knots, s.ctrl, T_ref)
    ratio = (np.abs(qddd).max(axis=0) / robot.jerk).max()
    assert G[0, jerk] + 1 - O.CONSTRAINT_MARGIN == pytest.approx(ratio, rel=2e-3)


def test_min_duration_is_the_feasibility_boundary(robot, path):
    s = bs.fit(path)
    Tm = L.min_duration(robot, s)

    def worst(T):
        x = L.sample_family(s.knots[None], s.ctrl[None], T, L.REPORT_SAMPLES_PER_SPAN, robot)
        r = L.limit_ratios(robot, x)
        return max(r[k].max() for k in ("velocity", "acceleration", "jerk", "torque"))

    assert worst(Tm) <= 1 + 1e-6
    assert worst(0.99 * Tm) > 1


def test_min_duration_bisects_torque(robot):
    """A heavy, short move limited by torque, not kinematics: bisection result sits on the
    torque limit (checked by the same dynamics at the found T)."""
    P = np.radians([[0, 0, 0, 0, 0], [0, 90, 0, 0, 0]])
    s = bs.fit(P)
    big = np.full(5, 1e6)
    weak = dataclasses.replace(robot, effort=np.array([45.65, 13.5, 45.65, 20.42, 20.42]),
                               velocity=big, acceleration=big, jerk=big)
    Tm = L.min_duration(weak, s)
    x = L.sample_family(s.knots[None], s.ctrl[None], Tm, L.REPORT_SAMPLES_PER_SPAN, weak)
    assert np.abs(x.tau[0, :, 1]).max() == pytest.approx(13.5, rel=1e-4)
    weak = dataclasses.replace(weak, effort=np.array([45.65, 5.0, 45.65, 20.42, 20.42]))
    with pytest.raises(PlanningError, match="gravity"):
        L.min_duration(weak, s)


def test_preference_order_hand_front():
    F = np.array([[0.0, 1.0], [0.05, 0.2], [0.3, 0.1], [1.0, 0.0]])
    assert O.preference_order(F)[0] == 1                     # farthest from the extreme line
    assert O.preference_order(F, weights=[1, 0])[0] == 0
    assert O.preference_order(F, weights=[0, 1])[0] == 3
    assert O.preference_order(F, weights=[1, 1])[0] == 1
    # with a reference only [0.3, 0.1] is no worse in both objectives: it goes first
    order = O.preference_order(F, reference=[0.5, 0.15])
    assert order[0] == 2 and order[1] == 1
    F3 = np.array([[0, 1, 1], [1, 0, 1], [1, 1, 0], [0.3, 0.3, 0.3]])
    assert O.preference_order(F3)[0] == 3
    with pytest.raises(TrajectoryError):
        O.preference_order(F, weights=[1, 2, 3])


def test_nsga2_front_is_feasible_nondominated_and_beats_before(robot, path, T_ref):
    res = O.optimize_knots(robot, path, T_ref, pop_size=16, generations=12, seed=3)
    assert len(res.F) >= 1
    prob = O.KnotProblem(robot, path, T_ref)
    F, G = prob.evaluate_batch(res.X)
    np.testing.assert_allclose(F, res.F, rtol=1e-12)
    assert np.all(G <= 0)
    for i in range(len(F)):
        dominated = np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1)
        assert not dominated.any()
    best = res.F[res.order[0]]
    assert np.all(best <= res.F_before)                      # knee among those beating "before"
    assert res.history["F_min"].shape == (12, 2)
    assert np.all(np.diff(res.history["n_eval"]) > 0)


def test_nsga2_is_seeded(robot, path, T_ref):
    a = O.optimize_knots(robot, path, T_ref, pop_size=12, generations=5, seed=7)
    b = O.optimize_knots(robot, path, T_ref, pop_size=12, generations=5, seed=7)
    c = O.optimize_knots(robot, path, T_ref, pop_size=12, generations=5, seed=8)
    np.testing.assert_array_equal(a.X, b.X)
    assert a.X.shape != c.X.shape or not np.array_equal(a.X, c.X)


def test_three_objectives_make_time_a_variable(robot, path, T_ref):
    res = O.optimize_knots(robot, path, T_ref, objectives=("time", "jerk", "energy"),
                           pop_size=16, generations=10, seed=0)
    assert res.X.shape[1] == len(path)                       # f - 1 intervals + T
    np.testing.assert_allclose(res.F[:, 0], res.T)
    assert res.T.min() < T_ref                                # a faster, feasible allocation exists


def test_bad_objectives_rejected():
    with pytest.raises(TrajectoryError, match="objectives"):
        O.check_objectives(("jerk", "speed"))
    with pytest.raises(TrajectoryError):
        O.check_objectives(("jerk", "jerk"))


def test_robot_limits_are_paper_table1(robot):
    from armdb.experiments.paper import TABLE1, TABLE4_DEG
    np.testing.assert_allclose(robot.velocity, TABLE1["velocity"])
    np.testing.assert_allclose(robot.acceleration, TABLE1["acceleration"])
    np.testing.assert_allclose(robot.jerk, TABLE1["jerk"])
    np.testing.assert_allclose(robot.effort, TABLE1["effort"])
    assert TABLE4_DEG.shape == (19, 5) and np.all(robot.within_limits(np.radians(TABLE4_DEG)))


def test_bench_runs_small():
    from armdb.experiments.traj_bench import run
    text = run(pop_size=8, generations=2, runs=1)
    assert "paper" in text and "median of 1" in text
    rows = [line for line in text.splitlines() if line.strip()[:1].isdigit() and len(line.split()) == 5]
    assert len(rows) == 5
