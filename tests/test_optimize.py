"""Knot-interval NSGA-II (armdb.traj.optimize) and the sampled objectives/limits
(armdb.traj.limits), checked against independent dense evaluations (scipy BSpline,
pinocchio RNEA) and hand-made fronts."""

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import BSpline

from armdb.errors import PlanningError, TrajectoryError
from armdb.model.dynamics import gravity_torque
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
    # the sampled jerk ratio is the dense peak / limit (scipy) to within the margin that covers
    # the samples' miss, and never above it
    s = bs.fit(path)
    _, (_, _, _, qddd) = _dense(s.knots, s.ctrl, T_ref)
    ratio = (np.abs(qddd).max(axis=0) / robot.jerk).max()
    sampled = G[0, jerk] + 1 - O.CONSTRAINT_MARGIN
    assert ratio * (1 - O.CONSTRAINT_MARGIN) <= sampled <= ratio * (1 + 1e-9)


def _dense_ratios(robot, s, T, per_span=2000):
    """Peak |value| / limit over joints, per limit kind, of spline s run over T: scipy's BSpline
    and its derivatives at per_span points in every knot span, torques by pinocchio's RNEA."""
    import pinocchio as pin
    b = BSpline(s.knots, s.ctrl, 5)
    k = s.knots
    x = np.unique(np.concatenate([np.linspace(k[i], k[i + 1], per_span + 1) for i in range(5, len(k) - 6)]))
    q, qd, qdd, qddd = b(x), b.derivative(1)(x) / T, b.derivative(2)(x) / T ** 2, b.derivative(3)(x) / T ** 3
    out = {kind: float((np.abs(v).max(axis=0) / lim).max())
           for kind, v, lim in (("velocity", qd, robot.velocity), ("acceleration", qdd, robot.acceleration),
                                ("jerk", qddd, robot.jerk))}
    model = pin.buildModelFromUrdf(robot.urdf_path)
    data = model.createData()
    tau = np.array([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(len(x))])
    out["torque"] = float((np.abs(tau).max(axis=0) / robot.effort).max())
    return out


def _paths():
    rng = np.random.default_rng(7)
    return {"table4": table4_rad(), "table4_corrected": table4_rad(corrected=True),
            "random5": rng.uniform(-1.0, 1.0, (5, 5)), "random9": rng.uniform(-1.2, 1.2, (9, 5)),
            "two": np.radians([[0, 0, 0, 0, 0], [40, 70, -30, 20, 10]])}


def _binding(robot, kind, s):
    """The robot with only `kind` limited (the others 1e6); for torque, efforts just above
    what gravity alone needs along s, so that the dynamic torque binds."""
    big = np.full(robot.dof, 1e6)
    lim = {k: big for k in ("velocity", "acceleration", "jerk", "effort")}
    if kind == "torque":
        g = gravity_torque(robot, s(np.linspace(0, 1, 4001)))
        lim["effort"] = 1.05 * np.abs(g).max(axis=0) + 0.02
    else:
        lim[kind] = getattr(robot, kind)
    return dataclasses.replace(robot, **lim)


@pytest.mark.parametrize("name", list(_paths()))
def test_min_duration_is_the_boundary_on_a_dense_independent_evaluation(robot, name):
    """At the returned T no limit is exceeded anywhere (scipy, 2000 points per span; torque
    by pinocchio), at 0.99 T the binding one is: for each limit kind alone, and for the
    Table 1 limits together."""
    s = bs.fit(_paths()[name])
    for kind in ("velocity", "acceleration", "jerk", "torque", None):
        r = robot if kind is None else _binding(robot, kind, s)
        T = L.min_duration(r, s)
        at, below = _dense_ratios(r, s, T), _dense_ratios(r, s, 0.99 * T)
        assert max(at.values()) <= 1.0, (kind, at)
        binds = kind or max(at, key=at.get)
        assert below[binds] > 1.0, (kind, below)
        assert at[binds] > 1.0 - 1e-4, (kind, at)      # and T is not needlessly long


def test_kinematic_peaks_are_exact(robot, path):
    """On the Table 4 path the sampler used to miss the jerk peak (at its T scipy found
    1.0000368 x the limit); the root-based peaks are never below a dense evaluation."""
    s = bs.fit(path)
    P = L.kinematic_peaks(s)
    b = BSpline(s.knots, s.ctrl, 5)
    x = np.linspace(0, 1, 400001)
    for d in (1, 2, 3):
        dense = np.abs(b.derivative(d)(x)).max(axis=0)
        assert np.all(P[d - 1] >= dense * (1 - 1e-12)) and np.all(P[d - 1] <= dense * (1 + 1e-6))
    x48, span, _ = L.span_grid(s.knots[None], L.REPORT_SAMPLES_PER_SPAN)
    sampled = np.abs(bs.evaluate_batch(s.knots[None], s.ctrl[None], x48, 3, span)[3, 0]).max(axis=0)
    assert P[2].max() / sampled.max() > 1 + 1e-5          # what the 48-per-span sampler missed


def test_min_duration_gravity_beyond_the_effort_is_an_error(robot):
    P = np.radians([[0, 0, 0, 0, 0], [0, 90, 0, 0, 0]])
    s = bs.fit(P)
    weak = dataclasses.replace(robot, effort=np.array([45.65, 5.0, 45.65, 20.42, 20.42]))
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
    rows = [line for line in text.splitlines() if line.strip()[:1].isdigit() and len(line.split()) == 9]
    assert len(rows) == 10                         # per joint, Table 4 as printed and corrected
    assert "row 15 corrected" in text and "likely a misprint" in text
    # the paper's figures in the last column of each half
    assert [float(r.split()[4]) for r in rows[:5]] == [5.1, 52.5, 36.3, 20.2, 76.6]
    assert [float(r.split()[8]) for r in rows[5:]] == [18.2, 55.6, 25.9, 37.4, 75.3]
