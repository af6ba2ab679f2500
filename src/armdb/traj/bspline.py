"""Quintic interpolating B-splines (paper Eq. 6–14), batched where it matters.

Parameterisation
----------------
``f`` waypoints ``P_0 .. P_{f-1}`` get parameters ``0 = u_0 < u_1 < ... < u_{f-1} = 1``
(chord length by default; the optimiser moves them). Conditions: ``f`` interpolation
rows plus six boundary rows (1st, 2nd, 3rd derivative at both ends, zero by default),
so ``n = f + 6`` control points (the paper's ``n = f + k + 1`` with ``k = 5``) and a knot
vector of ``n + k + 1 = f + 12`` entries. The clamped ends take ``k + 1 = 6`` knots each
(Eq. 8), leaving ``f`` interior knots. We use

    {0 x6,  e_0,  u_1, ..., u_{f-2},  e_1,  1 x6}

i.e. the interior waypoint parameters themselves plus one extra knot inside the first
span, ``e_0 = u_0 + a (u_1 - u_0)``, and one inside the last span,
``e_1 = u_{f-1} - a (u_{f-1} - u_{f-2})`` with ``a = 1/2`` (``a = 1/3`` when ``f = 2``, so
the two extra knots stay distinct). Every interior knot is simple, so the curve is C^4
everywhere, and the Schoenberg–Whitney condition holds for any increasing parameters:
the system is square and nonsingular for every ``f >= 2``.

Linear system
-------------
Rows are ordered  [C(0), C'(0), C''(0), C'''(0), C(u_1) ... C(u_{f-2}), C'''(1), C''(1),
C'(1), C(1)], which makes the matrix banded with 3 sub- and 3 super-diagonals. A single
fit solves it densely (``numpy.linalg.solve``, partial pivoting; the matrix is small, and
scipy.linalg would cost a fresh process ~0.2 s to import); the optimiser's batch of fits uses
:func:`solve_banded_batch`, a vectorised banded elimination without pivoting. That is
stable here: the leading 4x4 block is lower triangular, the trailing one upper
triangular and the middle block is a B-spline collocation matrix at increasing sites,
which is totally positive (de Boor), so every pivot is nonzero.

Derivatives are analytic: the d-th derivative of a degree-5 spline is a degree-(5-d)
spline on the knots ``knots[d:-d]`` with difference control points; the lower-degree
basis values come out of the same Cox–de Boor triangle as the quintic ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TrajectoryError

DEGREE = 5
BAND = (3, 3)   # (lower, upper) bandwidth of the interpolation matrix


# -- parameters and knots --------------------------------------------------------------
def chord_params(points) -> np.ndarray:
    """Chord-length parameters (f,) in [0, 1] of waypoints (f, J) (Euclidean in joint space)."""
    P = np.asarray(points, dtype=np.float64)
    d = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if np.any(d <= 0):
        i = int(np.argmin(d))
        raise TrajectoryError(f"waypoints {i} and {i + 1} coincide; consecutive waypoints must differ")
    u = np.concatenate([[0.0], np.cumsum(d)])
    return u / u[-1]


def centripetal_params(points) -> np.ndarray:
    """Centripetal parameters (f,): intervals proportional to the square root of the
    joint-space chord lengths (Lee 1989)."""
    h = np.sqrt(np.diff(chord_params(points)))
    return params_from_intervals(h)


def uniform_params(points) -> np.ndarray:
    """Equally spaced parameters (f,): uniform interior knots."""
    f = len(np.asarray(points))
    if f < 2:
        raise TrajectoryError(f"need at least 2 waypoints, got {f}")
    return np.linspace(0.0, 1.0, f)


PARAMETERISATIONS = {"uniform": uniform_params, "chord": chord_params, "centripetal": centripetal_params}


def params_from_intervals(h) -> np.ndarray:
    """Parameters (..., f) from positive interval lengths (..., f-1), normalised to [0, 1]."""
    h = np.asarray(h, dtype=np.float64)
    c = np.cumsum(h, axis=-1)
    u = np.concatenate([np.zeros(h.shape[:-1] + (1,)), c], axis=-1)
    return u / c[..., -1:]


def knots_from_params(u) -> np.ndarray:
    """Clamped quintic knot vector (..., f + 12) for waypoint parameters u (..., f)."""
    u = np.asarray(u, dtype=np.float64)
    f = u.shape[-1]
    if f < 2:
        raise TrajectoryError(f"need at least 2 waypoints, got {f}")
    a = 0.5 if f >= 3 else 1.0 / 3.0
    e0 = u[..., :1] + a * (u[..., 1:2] - u[..., :1])
    e1 = u[..., -1:] - a * (u[..., -1:] - u[..., -2:-1])
    lead = u.shape[:-1]
    zeros = np.broadcast_to(u[..., :1], lead + (DEGREE + 1,))
    ones = np.broadcast_to(u[..., -1:], lead + (DEGREE + 1,))
    return np.concatenate([zeros, e0, u[..., 1:-1], e1, ones], axis=-1)


# -- basis functions ----------------------------------------------------------------------
def find_span(knots, x) -> np.ndarray:
    """Knot span index s with knots[s] <= x < knots[s+1], in [p, n-1]; batched over rows.

    knots (m,) or (B, m); x (M,) or (B, M). Returns int array shaped like x."""
    knots = np.asarray(knots)
    x = np.asarray(x, dtype=np.float64)
    m = knots.shape[-1]
    n = m - DEGREE - 1
    if knots.ndim == 1:
        s = np.searchsorted(knots, x, side="right") - 1
    else:
        s = np.sum(knots[:, None, :] <= x[..., None], axis=-1) - 1
    return np.clip(s, DEGREE, n - 1)


def basis_triangle(knots, span, x):
    """Nonzero B-spline basis values of every degree 0..5 at x.

    knots (B, m); x (B, M); span (B, M), or (M,) when all rows share the spans. Returns a
    list N where N[d] has shape (B, M, d + 1) and N[d][..., r] is the degree-d basis
    function number ``span - d + r`` on these knots (equivalently, function
    ``span - 5 + r`` of the degree-d spline on knots[5-d : m-5+d])."""
    if span.ndim == 1:
        def kt(i):
            return knots[:, i]
    else:
        def kt(i):
            return np.take_along_axis(knots, i, axis=1)
    left = [None] + [x - kt(span + 1 - j) for j in range(1, DEGREE + 1)]
    right = [None] + [kt(span + j) - x for j in range(1, DEGREE + 1)]
    out = [np.ones(x.shape + (1,))]
    prev = [np.ones_like(x)]
    for j in range(1, DEGREE + 1):
        cur = []
        saved = np.zeros_like(x)
        for r in range(j):
            temp = prev[r] / (right[r + 1] + left[j - r])
            cur.append(saved + right[r + 1] * temp)
            saved = left[j - r] * temp
        cur.append(saved)
        out.append(np.stack(cur, axis=-1))
        prev = cur
    return out


def derivative_ctrl(knots, ctrl, nder: int):
    """Control points of derivatives 0..nder: list of (B, n - d, J) arrays.

    knots (B, m); ctrl (B, n, J). The d-th derivative spline has degree 5 - d and knots
    knots[d : m - d]."""
    out = [ctrl]
    Q = ctrl
    n = ctrl.shape[1]
    for d in range(1, nder + 1):
        p = DEGREE - d + 1                       # degree of the spline being differentiated
        i = np.arange(n - d)
        den = knots[:, i + DEGREE + 1] - knots[:, i + d]
        Q = p * np.diff(Q, axis=1) / den[:, :, None]
        out.append(Q)
    return out


def evaluate_batch(knots, ctrl, x, nder: int = 3, span=None) -> np.ndarray:
    """Derivatives 0..nder (with respect to the parameter) at x.

    knots (B, m); ctrl (B, n, J); x (B, M); span as for basis_triangle (found if None).
    Returns (nder + 1, B, M, J)."""
    knots = np.asarray(knots, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if span is None:
        span = find_span(knots, x)
    span = np.asarray(span)
    N = basis_triangle(knots, span, x)
    Qd = derivative_ctrl(knots, ctrl, nder)
    B, M = x.shape
    J = ctrl.shape[2]
    res = np.zeros((nder + 1, B, M, J))
    bidx = np.arange(B)[:, None]
    for d in range(nder + 1):
        deg = DEGREE - d
        Nd = N[deg]
        for r in range(deg + 1):
            i = span - DEGREE + r
            Qr = Qd[d][:, i] if span.ndim == 1 else Qd[d][bidx, i]     # (B, M, J)
            res[d] += Nd[..., r, None] * Qr
    return res


def span_polynomials(knots, ctrl):
    """Power-basis form of each nonempty knot span.

    Returns e (B, ns, 6, J), a (B, ns), h (B, ns) such that on span s, with
    u = a_s + h_s * tau and tau in [0, 1], C(u) = sum_k e[:, s, k] tau^k."""
    knots = np.atleast_2d(knots)
    m = knots.shape[1]
    n = m - DEGREE - 1
    spans = np.arange(DEGREE, n)
    a = knots[:, spans]
    h = knots[:, spans + 1] - a
    D = evaluate_batch(knots, ctrl, a, DEGREE, spans)                 # (6, B, ns, J)
    fact = np.array([1.0, 1.0, 2.0, 6.0, 24.0, 120.0])
    hk = h[None, :, :, None] ** np.arange(DEGREE + 1)[:, None, None, None]
    e = np.moveaxis(D * hk / fact[:, None, None, None], 0, 2)        # (B, ns, 6, J)
    return e, a, h


def sample_spans(knots, ctrl, S: int, nder: int = 3):
    """Derivatives 0..nder (w.r.t. u) at S equal steps inside every span plus u = 1.

    Returns x (B, M) and D (nder + 1, B, M, J), M = ns * S + 1; a few small matrix
    products on the power-basis form instead of a basis evaluation per sample."""
    e, a, h = span_polynomials(knots, ctrl)
    B, ns, _, J = e.shape
    tau = np.arange(S + 1) / S
    k = np.arange(DEGREE + 1)
    x = (a[:, :, None] + h[:, :, None] * tau[:S]).reshape(B, -1)
    x = np.concatenate([x, (a[:, -1] + h[:, -1])[:, None]], axis=1)
    D = np.empty((nder + 1, B, ns * S + 1, J))
    et = np.swapaxes(e, 2, 3)                                       # (B, ns, J, 6)
    fall = np.ones(DEGREE + 1)                                      # k! / (k - d)!
    for d in range(nder + 1):
        kd = np.clip(k - d, 0, None)
        V = np.where(k[:, None] >= d, fall[:, None] * tau[None, :] ** kd[:, None], 0.0)  # (6, S+1)
        vals = (et @ V) / h[:, :, None, None] ** d                   # (B, ns, J, S+1)
        D[d, :, :-1] = np.swapaxes(vals[..., :S], 2, 3).reshape(B, ns * S, J)
        D[d, :, -1] = vals[:, -1, :, S]
        fall = fall * np.clip(k - d, 0, None)
    return x, D


# -- interpolation --------------------------------------------------------------------------
def _boundary_rows(knots, n, nder=3):
    """Coefficient rows (B, nder, n) of C^(d)(0) and C^(d)(1), d = 1..nder, in the ctrl points."""
    B = knots.shape[0]
    eye = np.broadcast_to(np.eye(n), (B, n, n))
    Qd = derivative_ctrl(knots, eye, nder)      # Qd[d] (B, n-d, n): rows = derivative ctrl pts
    start = np.stack([Qd[d][:, 0, :] for d in range(1, nder + 1)], axis=1)
    end = np.stack([Qd[d][:, -1, :] for d in range(1, nder + 1)], axis=1)
    return start, end


def collocation_matrix(u) -> tuple[np.ndarray, np.ndarray]:
    """Knots (B, f+12) and the dense interpolation matrix (B, f+6, f+6) for parameters (B, f)."""
    u = np.atleast_2d(np.asarray(u, dtype=np.float64))
    B, f = u.shape
    knots = knots_from_params(u)
    n = f + 6
    A = np.zeros((B, n, n))
    start, end = _boundary_rows(knots, n)
    A[:, 0, 0] = 1.0
    A[:, 1:4, :] = start                         # C', C'', C''' at u = 0
    if f > 2:
        xi = u[:, 1:-1]
        span = DEGREE + 1 + np.arange(1, f - 1)                  # u_j = knots[6 + j]
        N5 = basis_triangle(knots, span, xi)[DEGREE]             # (B, f-2, 6)
        rows = 3 + np.arange(1, f - 1)
        cols = (span - DEGREE)[:, None] + np.arange(DEGREE + 1)
        A[:, rows[:, None], cols] = N5
    A[:, n - 4, :] = end[:, 2]                   # C''' at 1
    A[:, n - 3, :] = end[:, 1]                   # C''
    A[:, n - 2, :] = end[:, 0]                   # C'
    A[:, n - 1, n - 1] = 1.0
    return knots, A


def _rhs(points, ends):
    """Right-hand side (f + 6, J) for waypoints (f, J) and end derivatives ends (2, 3, J)."""
    P = np.asarray(points, dtype=np.float64)
    f, J = P.shape
    K = np.zeros((f + 6, J))
    K[0] = P[0]
    K[1:4] = ends[0]
    K[4:f + 2] = P[1:-1]
    K[f + 2] = ends[1][2]
    K[f + 3] = ends[1][1]
    K[f + 4] = ends[1][0]
    K[f + 5] = P[-1]
    return K


def solve_banded_batch(A, b, lu=BAND) -> np.ndarray:
    """Solve A x = b for a batch (B, n, n) of banded matrices, b (B, n, J).

    Gaussian elimination without pivoting restricted to the band (O(n l u) per system),
    vectorised over the batch. Valid for the B-spline systems built here (see module doc)."""
    l, up = lu
    A = np.array(A, dtype=np.float64, copy=True)
    x = np.array(b, dtype=np.float64, copy=True)
    n = A.shape[-1]
    for k in range(n - 1):
        r1 = min(n, k + l + 1)
        c1 = min(n, k + up + 1)
        piv = A[:, k, k]
        fac = A[:, k + 1:r1, k] / piv[:, None]                       # (B, rows)
        A[:, k + 1:r1, k:c1] -= fac[:, :, None] * A[:, None, k, k:c1]
        x[:, k + 1:r1] -= fac[:, :, None] * x[:, None, k]
    for k in range(n - 1, -1, -1):
        c1 = min(n, k + up + 1)
        if c1 > k + 1:
            x[:, k] -= (A[:, k, k + 1:c1, None] * x[:, k + 1:c1]).sum(axis=1)
        x[:, k] /= A[:, k, k][:, None]
    return x


@dataclass(frozen=True)
class QuinticBSpline:
    """A fitted quintic B-spline over the normalised parameter u in [0, 1].

    knots (f + 12,), ctrl (f + 6, J), params (f,) = the waypoint parameters."""

    knots: np.ndarray
    ctrl: np.ndarray
    params: np.ndarray

    def derivatives(self, u, nder: int = 3) -> np.ndarray:
        """(nder + 1, M, J): value and parameter derivatives at u (M,)."""
        u = np.clip(np.asarray(u, dtype=np.float64).ravel(), 0.0, 1.0)
        return evaluate_batch(self.knots[None], self.ctrl[None], u[None], nder)[:, 0]

    def __call__(self, u) -> np.ndarray:
        return self.derivatives(u, 0)[0]


def fit(points, params=None, ends=None) -> QuinticBSpline:
    """Interpolate waypoints (f, J) at parameters (f,) (chord length if None).

    ends: (2, 3, J) end derivatives [[C'(0), C''(0), C'''(0)], [C'(1), C''(1), C'''(1)]]
    with respect to u; zero (rest to rest) if None."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or len(P) < 2:
        raise TrajectoryError(f"waypoints need shape (f >= 2, joints), got {P.shape}")
    u = chord_params(P) if params is None else np.asarray(params, dtype=np.float64)
    _check_params(u, len(P))
    ends = np.zeros((2, 3, P.shape[1])) if ends is None else np.asarray(ends, dtype=np.float64)
    knots, A = collocation_matrix(u[None])
    ctrl = np.linalg.solve(A[0], _rhs(P, ends))
    return QuinticBSpline(knots[0], ctrl, u)


def fit_batch(points, params) -> tuple[np.ndarray, np.ndarray]:
    """Rest-to-rest fits of the same waypoints (f, J) at B parameter vectors (B, f).

    Returns knots (B, f + 12) and control points (B, f + 6, J)."""
    P = np.asarray(points, dtype=np.float64)
    u = np.atleast_2d(params)
    knots, A = collocation_matrix(u)
    K = _rhs(P, np.zeros((2, 3, P.shape[1])))
    ctrl = solve_banded_batch(A, np.broadcast_to(K, (len(u),) + K.shape))
    return knots, ctrl


def _check_params(u, f):
    if u.shape != (f,):
        raise TrajectoryError(f"params need shape ({f},), got {u.shape}")
    if not np.all(np.isfinite(u)) or u[0] != 0.0 or u[-1] != 1.0 or np.any(np.diff(u) <= 0):
        raise TrajectoryError("params must increase strictly from 0 to 1")
