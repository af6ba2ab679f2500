"""Quintic interpolating B-spline (armdb.traj.bspline) against independent truths:
scipy's BSpline / make_interp_spline / PPoly, and hand-derivable cases."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.interpolate import BSpline, PPoly, make_interp_spline
from scipy.linalg import solve_banded

from armdb.errors import TrajectoryError
from armdb.traj import bspline as bs
from armdb.experiments.paper import table4_rad


def _points(rng, f, J=5):
    return np.cumsum(rng.normal(size=(f, J)), axis=0)


def _random_params(rng, f):
    return bs.params_from_intervals(rng.uniform(0.05, 1.0, f - 1))


ZERO_BC = ([(1, 0.0), (2, 0.0), (3, 0.0)], [(1, 0.0), (2, 0.0), (3, 0.0)])


@pytest.mark.parametrize("f", [2, 3, 4, 7, 19])
def test_interpolates_every_waypoint_and_rests_at_both_ends(rng, f):
    P = _points(rng, f)
    for params in (None, _random_params(rng, f)):
        s = bs.fit(P, params)
        ref = BSpline(s.knots, s.ctrl, 5)        # scipy evaluates the same knots and ctrl
        assert np.abs(ref(s.params) - P).max() < 1e-9
        assert np.abs(s(s.params) - P).max() < 1e-9
        for d in (1, 2, 3):
            dd = ref.derivative(d)
            scale = np.abs(dd(np.linspace(0, 1, 2001))).max()
            assert np.abs(dd(np.array([0.0, 1.0]))).max() <= 1e-9 * max(scale, 1.0)


@pytest.mark.parametrize("f", [2, 3, 6, 19])
def test_control_points_equal_scipy_make_interp_spline(rng, f):
    """scipy solves its own collocation system on our knots with the same six end rows."""
    P = _points(rng, f)
    s = bs.fit(P, _random_params(rng, f))
    bc = ([(d, np.zeros(5)) for d in (1, 2, 3)], [(d, np.zeros(5)) for d in (1, 2, 3)])
    ref = make_interp_spline(s.params, P, k=5, t=s.knots, bc_type=bc)
    assert np.abs(ref.c - s.ctrl).max() <= 1e-9 * np.abs(ref.c).max()


def test_nonzero_end_derivatives_are_met(rng):
    P = _points(rng, 6, 3)
    ends = rng.normal(size=(2, 3, 3))
    s = bs.fit(P, ends=ends)
    ref = BSpline(s.knots, s.ctrl, 5)
    for d in (1, 2, 3):
        np.testing.assert_allclose(ref.derivative(d)(0.0), ends[0, d - 1], atol=1e-8)
        np.testing.assert_allclose(ref.derivative(d)(1.0), ends[1, d - 1], atol=1e-8)
    assert np.abs(ref(s.params) - P).max() < 1e-9


@pytest.mark.parametrize("f", [2, 5, 19])
def test_derivatives_agree_with_scipy(rng, f):
    P = _points(rng, f)
    s = bs.fit(P, _random_params(rng, f))
    u = np.concatenate([rng.uniform(0, 1, 300), s.knots[6:-6], [0.0, 1.0]])
    D = s.derivatives(u, 4)
    ref = BSpline(s.knots, s.ctrl, 5)
    for d in range(5):
        r = ref.derivative(d)(u) if d else ref(u)
        assert np.abs(D[d] - r).max() <= 1e-10 * max(1.0, np.abs(r).max())


def test_power_basis_samples_agree_with_scipy(rng):
    P = table4_rad()
    U = np.stack([bs.chord_params(P), _random_params(rng, len(P))])
    knots, ctrl = bs.fit_batch(P, U)
    x, D = bs.sample_spans(knots, ctrl, 12, 3)
    for b in range(2):
        ref = BSpline(knots[b], ctrl[b], 5)
        for d in range(4):
            r = ref.derivative(d)(x[b]) if d else ref(x[b])
            assert np.abs(D[d, b] - r).max() <= 1e-10 * max(1.0, np.abs(r).max())


@pytest.mark.parametrize("f", [2, 3, 8])
def test_continuous_through_fourth_derivative_at_interior_knots(rng, f):
    P = _points(rng, f)
    s = bs.fit(P, _random_params(rng, f))
    interior = s.knots[6:-6]
    assert len(interior) == f
    fifth = []
    for j in range(P.shape[1]):
        pp = PPoly.from_spline(BSpline(s.knots, s.ctrl[:, j], 5))
        for tk in interior:
            i = int(np.searchsorted(pp.x, tk)) - 1          # interval ending at tk
            assert np.isclose(pp.x[i + 1], tk)
            h = pp.x[i + 1] - pp.x[i]
            left, right = np.poly1d(pp.c[:, i]), np.poly1d(pp.c[:, i + 1])
            jumps = [abs(left.deriv(d)(h) - right.deriv(d)(0.0)) / max(1.0, abs(right.deriv(d)(0.0)))
                     for d in range(1, 6)]
            jumps.insert(0, abs(left(h) - right(0.0)))
            assert max(jumps[:5]) < 1e-8, jumps
            fifth.append(jumps[5])
    # the comparison is between genuinely different pieces: the 5th derivative does jump
    assert max(fifth) > 1e-6


def test_knot_vector_layout():
    u = np.array([0.0, 0.1, 0.5, 0.6, 1.0])
    k = bs.knots_from_params(u)
    assert len(k) == len(u) + 12
    assert np.all(k[:6] == 0) and np.all(k[-6:] == 1)
    inner = k[6:-6]
    assert np.all(np.diff(inner) > 0)
    np.testing.assert_allclose(inner, [0.05, 0.1, 0.5, 0.6, 0.8])   # extra knots mid first/last span
    k2 = bs.knots_from_params(np.array([0.0, 1.0]))
    np.testing.assert_allclose(k2[6:-6], [1 / 3, 2 / 3])


def test_constant_joint_stays_constant_and_reversal_mirrors(rng):
    P = _points(rng, 7, 2)
    P[:, 1] = 0.3
    s = bs.fit(P)
    u = np.linspace(0, 1, 501)
    assert np.abs(s(u)[:, 1] - 0.3).max() < 1e-12
    r = bs.fit(P[::-1], 1.0 - s.params[::-1])
    np.testing.assert_allclose(r(u), s(1.0 - u), atol=1e-10)


def test_two_points_symmetric_midpoint():
    s = bs.fit(np.array([[0.0], [2.0]]))
    assert abs(s(np.array([0.5]))[0, 0] - 1.0) < 1e-12      # symmetric knots and data
    D = s.derivatives(np.array([0.0, 1.0]), 3)
    assert np.abs(D[1:]).max() < 1e-9


def test_batch_solver_matches_scipy_solve_banded(rng):
    B, n = 4, 12
    A = np.zeros((B, n, n))
    for k in range(-3, 4):
        for b in range(B):
            A[b] += np.diag(rng.uniform(-1, 1, n - abs(k)), k)
    A += 8 * np.eye(n)                                         # no pivoting needed
    rhs = rng.normal(size=(B, n, 3))
    x = bs.solve_banded_batch(A, rhs)
    for b in range(B):
        np.testing.assert_allclose(x[b], solve_banded((3, 3), _to_band(A[b]), rhs[b]), atol=1e-12)


def _to_band(A, l=3, u=3):
    """Dense (n, n) -> LAPACK band storage (l + u + 1, n), as scipy's solve_banded wants."""
    n = len(A)
    ab = np.zeros((l + u + 1, n))
    for k in range(-l, u + 1):                  # diagonal k: A[i, i + k]
        d = np.diagonal(A, offset=k)
        if k >= 0:
            ab[u - k, k:] = d
        else:
            ab[u - k, :n + k] = d
    return ab


def test_a_fit_solves_as_scipy_s_banded_solver(rng):
    """A single fit's dense solve: the control points scipy's solve_banded gives for the
    same collocation system, with end derivatives, for a few sizes."""
    for f in (2, 3, 7, 25):
        P = rng.normal(size=(f, 4))
        u = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.05, 0.95, f - 2)]))
        ends = rng.normal(size=(2, 3, 4))
        s = bs.fit(P, u, ends)
        _, A = bs.collocation_matrix(u[None])
        want = solve_banded((3, 3), _to_band(A[0]), bs._rhs(P, ends))
        np.testing.assert_allclose(s.ctrl, want, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(s(u), P, atol=1e-9)


def test_fit_batch_matches_single_fits(rng):
    P = table4_rad()
    U = np.stack([_random_params(rng, len(P)) for _ in range(5)])
    knots, ctrl = bs.fit_batch(P, U)
    for b in range(5):
        s = bs.fit(P, U[b])
        np.testing.assert_allclose(knots[b], s.knots)
        assert np.abs(ctrl[b] - s.ctrl).max() <= 1e-9 * np.abs(s.ctrl).max()


def test_bad_input_raises_one_line_errors():
    with pytest.raises(TrajectoryError, match="coincide"):
        bs.fit(np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(TrajectoryError):
        bs.fit(np.zeros((1, 5)))
    with pytest.raises(TrajectoryError, match="increase"):
        bs.fit(np.arange(6.0).reshape(3, 2), params=np.array([0.0, 0.7, 0.5]))


@settings(max_examples=25, deadline=None)
@given(f=st.integers(2, 14), seed=st.integers(0, 2 ** 31 - 1))
def test_property_interpolates_any_increasing_params(f, seed):
    rng = np.random.default_rng(seed)
    P = _points(rng, f, 3)
    u = bs.params_from_intervals(rng.uniform(0.01, 1.0, f - 1))
    s = bs.fit(P, u)
    ref = BSpline(s.knots, s.ctrl, 5)
    assert np.abs(ref(u) - P).max() <= 1e-9 * max(1.0, np.abs(P).max())
