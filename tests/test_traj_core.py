"""The C++ trajectory kernels (cpp/traj.cpp) and NSGA-II (cpp/nsga2.cpp, armdb.traj.nsga2)
against independent truths: scipy's BSpline for fits, samples and span polynomials,
pinocchio's RNEA for torques and torque bounds, hand-integrated polynomials for the
quadrature weights, pymoo for ranks, crowding, hypervolume and NSGA-II on ZDT1."""

import numpy as np
import pytest
from scipy.interpolate import BSpline

from armdb import _core
from armdb.traj import limits as L
from armdb.traj import nsga2 as N2

pin = pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def pin_model(robot):
    return pin.buildModelFromUrdf(robot.urdf_path)


def _pin_rnea(model, q, qd, qdd):
    data = model.createData()
    return np.array([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(len(q))])


def _random_params(rng, B, f):
    P = np.sort(rng.uniform(0, 1, (B, f)), axis=1)
    P[:, 0], P[:, -1] = 0.0, 1.0
    return P


@pytest.fixture
def fits(robot, rng):
    """Waypoints (7, dof), parameters (3, 7) and the C++ fits: knots (3, 19), ctrl (3, 13, dof)."""
    W = rng.uniform(robot.lower, robot.upper, (7, robot.dof))
    P = _random_params(rng, 3, 7)
    knots, ctrl = _core.spline_fit(W, P)
    return W, P, knots, ctrl


# -- splines -------------------------------------------------------------------------------
def test_fit_interpolates_and_rests_per_scipy(fits):
    W, P, knots, ctrl = fits
    for b in range(len(P)):
        s = BSpline(knots[b], ctrl[b], 5)
        np.testing.assert_allclose(s(P[b]), W, atol=1e-10)
        for d in (1, 2, 3):                       # rest to rest: v, a, jerk zero at both ends
            np.testing.assert_allclose(s.derivative(d)([0.0, 1.0]), 0.0, atol=1e-7 * np.abs(ctrl[b]).max())
        assert np.abs(s.derivative(1)(np.linspace(0, 1, 101))).max() > 1.0     # and it moves


def test_eval_and_power_form_equal_scipy(fits, rng):
    _, _, knots, ctrl = fits
    u = np.concatenate([[0.0, 1.0], knots[0, 6:-6], rng.uniform(0, 1, 300)])
    D = _core.spline_eval(knots[0], ctrl[0], u, 3)
    s = BSpline(knots[0], ctrl[0], 5)
    for d in range(4):
        ref = s.derivative(d)(u) if d else s(u)
        np.testing.assert_allclose(D[d], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    e, a, h = _core.spline_power_form(knots[0], ctrl[0])
    tau = np.linspace(0, 1, 7)
    for k in range(len(a)):
        poly = np.einsum("kj,tk->tj", e[k], tau[:, None] ** np.arange(6))
        np.testing.assert_allclose(poly, s(a[k] + h[k] * tau), atol=1e-9)


def test_samples_equal_scipy_and_pinocchio(robot, pin_model, fits):
    _, _, knots, ctrl = fits
    T = np.array([2.0, 3.5, 7.0])
    S, stride = 12, 3
    u, w, q, qd, qdd, qddd, tau = _core.spline_samples(knots, ctrl, T, S, L.compiled_dynamics(robot), stride)
    ns = ctrl.shape[1] - 5
    assert u.shape == (3, ns * S + 1) and tau.shape == (3, ns * S // stride + 1, robot.dof)
    for b in range(3):
        s = BSpline(knots[b], ctrl[b], 5)
        spans = np.unique(knots[b])
        np.testing.assert_allclose(u[b, ::S], spans, atol=1e-15)     # S equal steps per nonempty span
        for v, d in ((q, 0), (qd, 1), (qdd, 2), (qddd, 3)):
            ref = (s.derivative(d)(u[b]) if d else s(u[b])) / T[b] ** d
            np.testing.assert_allclose(v[b], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        ref = _pin_rnea(pin_model, q[b, ::stride], qd[b, ::stride], qdd[b, ::stride])
        np.testing.assert_allclose(tau[b], ref, atol=1e-8)


def test_quadrature_weights_integrate_degree_7_exactly(fits):
    _, _, knots, ctrl = fits
    u, w = _core.spline_samples(knots, ctrl, np.ones(3), 12)[:2]
    for k in range(8):                            # int_0^1 u^k du, per span piece exactly
        np.testing.assert_allclose((w * u ** k).sum(axis=1), 1.0 / (k + 1), rtol=1e-12)


def test_fit_rejects_parameters_that_do_not_increase(robot):
    W = np.zeros((3, robot.dof))
    W[1] += 0.5
    with pytest.raises(ValueError, match="singular"):
        _core.spline_fit(W, np.array([[0.0, 0.0, 1.0]]))


# -- dynamics ------------------------------------------------------------------------------
def test_rnea_equals_pinocchio(robot, pin_model, rng):
    N = 200
    q = rng.uniform(robot.lower, robot.upper, (N, robot.dof))
    qd = rng.uniform(-1, 1, (N, robot.dof)) * robot.velocity
    qdd = rng.uniform(-3, 3, (N, robot.dof)) * robot.acceleration
    dyn = L.compiled_dynamics(robot)
    ref = _pin_rnea(pin_model, q, qd, qdd)
    np.testing.assert_allclose(_core.rnea(dyn, q, qd, qdd), ref, atol=1e-9)
    assert np.abs(ref).max() > 1.0
    g = _pin_rnea(pin_model, q, 0 * q, 0 * q)
    np.testing.assert_allclose(_core.rnea(dyn, q, qd, qdd, with_gravity=False), ref - g, atol=1e-9)


def test_torque_bounds_are_where_pinocchio_reaches_the_effort(robot, pin_model, fits, rng):
    """s = the largest 1/T^2 at which |tau| <= effort at u: at T = s^-1/2 pinocchio's torque of
    that joint equals +-effort; the golden-section least bound is the dense minimum."""
    _, _, knots, ctrl = fits
    k, c = knots[0], ctrl[0]
    u = rng.uniform(0.05, 0.95, 40)
    dyn = L.compiled_dynamics(robot)
    D = _core.spline_eval(k, c, u, 2)
    grav = _pin_rnea(pin_model, D[0], 0 * D[0], 0 * D[0])
    effort = 3.0 * np.abs(grav).max(axis=0) + 1.0
    g, s = _core.torque_bounds(dyn, effort, k, c, u)
    np.testing.assert_allclose(g, grav, atol=1e-9)
    assert np.isfinite(s).sum() > 100
    for m in range(len(u)):
        for j in range(robot.dof):
            if not np.isfinite(s[m, j]):
                continue
            T = 1.0 / np.sqrt(s[m, j])
            tau = _pin_rnea(pin_model, D[0][m:m + 1], D[1][m:m + 1] / T, D[2][m:m + 1] / T ** 2)[0, j]
            assert abs(tau) == pytest.approx(effort[j], rel=1e-7)
    x = np.linspace(0.0, 1.0, 200001)                     # the least bound: dense, and refined
    sd = _core.torque_bounds(dyn, effort, k, c, x)[1]
    i, j = np.unravel_index(np.argmin(sd), sd.shape)
    grid = L.span_grid(k[None], L.SAMPLES_PER_SPAN)[0][0]
    n = int(np.searchsorted(grid, x[i]))
    least = _core.least_torque_bound(dyn, effort, k, c, grid[[n - 1]], grid[[n]], np.array([j], dtype=np.int32),
                                     1e-10)
    assert sd[i, j] * (1 - 1e-6) <= least <= sd[i, j] * (1 + 1e-9)
    assert least < _core.torque_bounds(dyn, effort, k, c, grid)[1][:, j].min()   # below the samples'


# -- NSGA-II -------------------------------------------------------------------------------
def test_ranks_and_crowding_equal_pymoo(rng):
    from pymoo.operators.survival.rank_and_crowding.metrics import calc_crowding_distance
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
    F = rng.integers(0, 6, (120, 3)).astype(float)          # ties and duplicates included
    ranks = N2.nondominated_ranks(F)
    for r, front in enumerate(NonDominatedSorting().do(F)):
        assert np.all(ranks[front] == r)
    G = rng.dirichlet(np.ones(3), 25)                      # one front: on the plane sum = 1
    assert np.all(N2.nondominated_ranks(G) == 0)
    # pymoo averages the normalised gaps over the objectives, armdb sums them: a factor m
    np.testing.assert_allclose(N2.crowding(G), 3 * calc_crowding_distance(G), rtol=1e-12)



def test_normalised_hypervolume_of_fronts_equal_to_rounding():
    """Two one-point fronts equal but for the last digits (two runs that both find the single
    optimum) have the same normalised hypervolume, (1.1 - 0) ** 2 each, as by hand; a real
    range is still normalised: the point (2, 1) of the range (0..2, 1..3) scores 0.1 * 1.1."""
    a, b = np.array([[6.049, 2.467]]), np.array([[6.049 + 4e-15, 2.467 + 2e-15]])
    both = np.concatenate([a, b])
    ideal, nadir = both.min(axis=0), both.max(axis=0)
    assert N2.normalised_hv(a, ideal, nadir) == pytest.approx(1.21) == N2.normalised_hv(b, ideal, nadir)
    assert N2.normalised_hv(np.array([[2.0, 1.0]]), np.array([0.0, 1.0]), np.array([2.0, 3.0])) == pytest.approx(0.11)

def test_hypervolume_equals_pymoo(rng):
    from pymoo.indicators.hv import HV
    for m in (2, 3):
        F = rng.uniform(0, 1, (60, m))
        ref = np.full(m, 1.1)
        assert N2.hypervolume(F, ref) == pytest.approx(HV(ref_point=ref)(F), rel=1e-12)
    assert N2.hypervolume(np.array([[0.5, 0.5]]), np.array([1.0, 1.0])) == pytest.approx(0.25)


def _zdt1(X):
    f1 = X[:, 0]
    g = 1.0 + 9.0 * X[:, 1:].mean(axis=1)
    return np.stack([f1, g * (1.0 - np.sqrt(f1 / g))], axis=1), np.zeros((len(X), 1))


def test_nsga2_on_zdt1_matches_pymoo():
    """ZDT1 (30 variables), population 60, 250 generations, three seeds each: armdb's
    NSGA-II reaches a hypervolume (reference (1.1, 1.1)) within 1 % of pymoo's NSGA2 with
    the same operators, and within 2 % of the true front's (f2 = 1 - sqrt(f1), densely sampled)."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize
    from pymoo.problems import get_problem
    ref = np.array([1.1, 1.1])
    f = np.linspace(0, 1, 100001)
    true_hv = N2.hypervolume(np.stack([f, 1 - np.sqrt(f)], axis=1), ref)
    ours, theirs = [], []
    for seed in range(3):
        X0 = np.random.default_rng(seed).uniform(0, 1, (60, 30))
        run = N2.minimize(_zdt1, np.zeros(30), np.ones(30), X0, 250, seed)
        assert np.all(run.CV[run.front] <= 0) and len(run.front) > 10
        ours.append(N2.hypervolume(run.F[run.front], ref))
        res = minimize(get_problem("zdt1"), NSGA2(pop_size=60), ("n_gen", 250), seed=seed, verbose=False)
        theirs.append(N2.hypervolume(res.F, ref))
    assert np.mean(ours) >= 0.99 * np.mean(theirs), (ours, theirs)
    assert np.mean(ours) >= 0.98 * true_hv, (ours, true_hv)


def test_nsga2_keeps_constraints_and_stops_on_stagnation():
    """A constrained bi-objective problem (feasible: x0 + x1 >= 1): the final front is
    feasible and near the boundary; with the stagnation stop (gain <= 0.1 % over 10
    generations) the run ends in less than half the generations, its hypervolume within 3 %
    of the full run's (2.1 % here: the stop trades the slow tail)."""
    def ev(X):
        return X.copy(), (1.0 - X[:, :1] - X[:, 1:2])
    X0 = np.random.default_rng(3).uniform(0, 1, (40, 2))
    full = N2.minimize(ev, np.zeros(2), np.ones(2), X0, 200, 1)
    early = N2.minimize(ev, np.zeros(2), np.ones(2), X0, 200, 1, N2.Stagnation(10, 1e-3))
    for r in (full, early):
        F = r.F[r.front]
        assert np.all(F.sum(axis=1) >= 1 - 1e-12) and np.all(F.sum(axis=1) <= 1.05)
    assert early.stopped_at and early.n_gen < full.n_gen / 2
    ref = np.array([1.1, 1.1])
    assert N2.hypervolume(early.F[early.front], ref) >= 0.97 * N2.hypervolume(full.F[full.front], ref)
