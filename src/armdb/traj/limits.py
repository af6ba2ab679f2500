"""Sampling a family of timed splines, the paper's objectives, limit checks, durations.

A trajectory is a quintic B-spline in the normalised parameter u in [0, 1] (see
bspline.py) run over a duration T: t = T u, so the k-th time derivative is the k-th
u-derivative over T^k. Velocity, acceleration and jerk scale as 1/T, 1/T^2, 1/T^3;
torque is g(q) + h/T^2 per sample.

Samples: S equal steps inside every knot span (spans differ in length, so a short span
is sampled as densely as a long one) plus the end point. With S a multiple of 6 the
composite 6-panel closed Newton–Cotes rule integrates polynomials up to degree 7 exactly
on each span, so the paper's f1 (jerk^2: degree 4) and f2 (acceleration^2: degree 6)
are exact, not approximations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core
from ..errors import PlanningError
from ..model.dynamics import GRAVITY, inverse_dynamics
from ..model.robot import RobotModel
from ..settings import DEFAULT_SLACK
from . import bspline as bs

SAMPLES_PER_SPAN = 6           # the optimiser's (f1, f2 stay exact; peaks: CONSTRAINT_MARGIN, the final check)
REPORT_SAMPLES_PER_SPAN = 48   # metrics and the final limit check
LIMIT_KINDS = ("velocity", "acceleration", "jerk", "torque", "position")

_NC6 = np.array([41.0, 216.0, 27.0, 272.0, 27.0, 216.0, 41.0]) / 140.0


def span_grid(knots, S: int = SAMPLES_PER_SPAN):
    """Sample parameters x (B, M), their spans (M,) (the same for every row) and quadrature
    weights w (B, M) over [0, 1] for knot vectors (B, m); M = (number of spans) * S + 1."""
    if S % 6:
        raise ValueError("samples per span must be a multiple of 6")
    knots = np.atleast_2d(knots)
    B, m = knots.shape
    n = m - bs.DEGREE - 1
    spans = np.arange(bs.DEGREE, n)                          # nonempty spans
    a, b = knots[:, spans], knots[:, spans + 1]               # (B, ns)
    frac = np.arange(S) / S
    x = (a[:, :, None] + (b - a)[:, :, None] * frac).reshape(B, -1)
    x = np.concatenate([x, knots[:, -1:]], axis=1)
    span = np.concatenate([np.repeat(spans, S), [n - 1]])
    wl = np.zeros(S + 1)
    for k in range(S // 6):
        wl[6 * k:6 * k + 7] += _NC6
    wl /= S
    w = np.zeros((B, len(spans), S + 1))
    w[:] = wl
    w *= (b - a)[:, :, None]
    wf = np.zeros((B, x.shape[1]))
    wf[:, :-1] = w[:, :, :S].reshape(B, -1)
    wf[:, S::S] += w[:, :, S]                                 # shared span ends
    return x, span, wf


@dataclass
class Samples:
    """Time-domain samples of B trajectories: u, w (B, M); T (B,); q.. (B, M, J)."""

    u: np.ndarray
    w: np.ndarray
    T: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    tau: np.ndarray | None = None


def compiled_dynamics(robot: RobotModel, gravity=GRAVITY):
    """The robot's chain for the C++ kernels (armdb._core.Dynamics, cpp/traj.cpp)."""
    bodies = robot.bodies[1:robot.dof + 1]
    return _core.Dynamics(robot.joint_origins, robot.joint_axes, np.array([b.mass for b in bodies]),
                          np.array([b.com for b in bodies]), np.array([b.inertia for b in bodies]),
                          np.asarray(gravity, dtype=np.float64))

def sample_family(knots, ctrl, T, S: int = SAMPLES_PER_SPAN, robot: RobotModel | None = None,
                  tau_stride: int = 1, evaluation: str = "cpp") -> Samples:
    """Samples of splines (knots (B, m), ctrl (B, n, J)) run over durations T (B,).

    With a robot, torques are computed at every tau_stride-th sample (tau then has
    (M - 1) / stride + 1 columns; S must be a multiple of the stride, so every span end
    is among them). evaluation "cpp": the C++ core (cpp/traj.cpp); "numpy": the reference."""
    if S % tau_stride:
        raise ValueError("samples per span must be a multiple of the torque stride")
    if evaluation == "cpp":
        T = np.ascontiguousarray(np.broadcast_to(np.asarray(T, dtype=np.float64), (len(ctrl),)))
        dyn = compiled_dynamics(robot) if robot is not None else None
        u, w, q, qd, qdd, qddd, tau = _core.spline_samples(np.atleast_2d(knots), ctrl, T, S, dyn, tau_stride)
        return Samples(u, w, T, q, qd, qdd, qddd, tau)
    _, _, w = span_grid(knots, S)
    x, D = bs.sample_spans(knots, ctrl, S, 3)
    T = np.broadcast_to(np.asarray(T, dtype=np.float64), (len(x),))
    Ti = 1.0 / T[:, None, None]
    s = Samples(x, w, T, D[0], D[1] * Ti, D[2] * Ti ** 2, D[3] * Ti ** 3)
    if robot is not None:
        sl = slice(None, None, tau_stride)
        s.tau = inverse_dynamics(robot, s.q[:, sl], s.qd[:, sl], s.qdd[:, sl])
    return s


def timed_samples(robot: RobotModel, spline: bs.QuinticBSpline, T: float, u) -> Samples:
    """Samples of one spline run over T at parameters u (M,), torques included (w = 0);
    evaluated in the C++ core."""
    u = np.asarray(u, dtype=np.float64)
    D = _core.spline_eval(spline.knots, spline.ctrl, np.clip(u, 0.0, 1.0), 3)
    q, qd, qdd, qddd = D[0], D[1] / T, D[2] / T ** 2, D[3] / T ** 3
    tau = _core.rnea(compiled_dynamics(robot), q, qd, qdd)
    return Samples(u[None], np.zeros((1, len(u))), np.array([T]), q[None], qd[None], qdd[None],
                   qddd[None], tau[None])


# -- objectives ------------------------------------------------------------------------------
def rms_sum(v, w) -> np.ndarray:
    """Sum over joints of sqrt((1/T) int v^2 dt) = sqrt(int_0^1 v^2 du): (B,)."""
    return np.sqrt(np.einsum("bm,bmj->bj", w, v * v)).sum(axis=-1)


def mech_energy(s: Samples, stride: int = 1) -> np.ndarray:
    """int_0^T sum_i |tau_i omega_i| dt (J) by the trapezoid rule on the torque samples: (B,)."""
    p = np.abs(s.tau * s.qd[:, ::stride]).sum(axis=-1)        # (B, M')
    u = s.u[:, ::stride]
    return s.T * np.sum(0.5 * (p[:, 1:] + p[:, :-1]) * np.diff(u, axis=1), axis=1)


# -- limits -------------------------------------------------------------------------------------
def limit_ratios(robot: RobotModel, s: Samples) -> dict[str, np.ndarray]:
    """Peak |value| / limit per joint, (B, J) per kind; position: the largest excursion
    beyond a bound as a fraction of the joint range plus 1 (so <= 1 means inside)."""
    out = {
        "velocity": np.abs(s.qd).max(axis=1) / robot.velocity,
        "acceleration": np.abs(s.qdd).max(axis=1) / robot.acceleration,
        "jerk": np.abs(s.qddd).max(axis=1) / robot.jerk,
    }
    if s.tau is not None:
        out["torque"] = np.abs(s.tau).max(axis=1) / robot.effort
    rng = robot.upper - robot.lower
    exc = np.maximum(s.q.max(axis=1) - robot.upper, robot.lower - s.q.min(axis=1))
    out["position"] = 1.0 + exc / rng
    return out


def peaks(v) -> np.ndarray:
    """Per-joint peak |v| over samples: (..., J)."""
    return np.abs(v).max(axis=-2)


# -- duration ---------------------------------------------------------------------------------
DURATION_ROUND_UP = 1e-9       # min_duration returns the boundary times (1 + this)
REFINE_WITHIN = 0.05           # torque: refine every sampled local minimum within 5 % of the least
GOLDEN_XTOL = 1e-12            # ... to a parameter bracket this narrow


def real_root_candidates(P) -> np.ndarray:
    """Real parts of the roots of the polynomials P (K, k) (ascending coefficients), as
    numpy.roots finds them (eigenvalues of the companion matrix after dropping leading
    zero coefficients), batched by degree: (K, k - 1), NaN where a row has fewer roots."""
    K, k = P.shape
    out = np.full((K, max(k - 1, 0)), np.nan)
    nz = P != 0
    deg = np.where(nz.any(axis=1), k - 1 - np.argmax(nz[:, ::-1], axis=1), 0)
    for g in range(1, k):
        rows = np.flatnonzero(deg == g)
        if not len(rows):
            continue
        p = P[rows, g::-1]                                # descending, leading coefficient nonzero
        A = np.zeros((len(rows), g, g))
        A[:, 0, :] = -p[:, 1:] / p[:, :1]
        A[:, np.arange(1, g), np.arange(g - 1)] = 1.0
        out[rows, :g] = np.linalg.eigvals(A).real
    return out


def kinematic_peaks(spline: bs.QuinticBSpline) -> np.ndarray:
    """Exact peaks (3, J) of the first three parameter derivatives' magnitudes over [0, 1].

    On each knot span the d-th derivative is a polynomial of degree 5 - d in the span
    coordinate; its largest magnitude is at an end of the span or at a root of the next
    derivative (real_root_candidates, every span and joint at once). Real parts of complex
    roots are tried as well (a near-double root); extra candidates can only bring the
    maximum closer to the truth."""
    e, _, h = _core.spline_power_form(spline.knots, spline.ctrl)      # bspline.span_polynomials, in C++
    c = np.moveaxis(e, 1, -1)                             # (ns, J, 6), ascending powers of tau
    ns, J, _ = c.shape
    out = np.zeros((3, J))
    for d in (1, 2, 3):
        c = c[..., 1:] * np.arange(1, c.shape[-1])        # the d-th derivative (in tau)
        dc = c[..., 1:] * np.arange(1, c.shape[-1])
        roots = real_root_candidates(dc.reshape(ns * J, -1)).reshape(ns, J, -1)
        tau = np.concatenate([np.zeros((ns, J, 1)), np.ones((ns, J, 1)),
                              np.clip(np.nan_to_num(roots, nan=0.0), 0.0, 1.0)], axis=-1)
        vals = np.zeros_like(tau)
        for k in range(c.shape[-1] - 1, -1, -1):          # Horner
            vals = vals * tau + c[..., k:k + 1]
        out[d - 1] = (np.abs(vals).max(axis=-1) / h[:, None] ** d).max(axis=0)
    return out


def _torque_s_max(robot: RobotModel, spline: bs.QuinticBSpline, S: int) -> float:
    """The largest feasible 1/T^2 for the torque limits. Exactly, tau = g(q) + hdyn / T^2 with
    hdyn the inverse dynamics of (q, dq/du, d2q/du2) without gravity, so joint j allows
    1/T^2 up to s_j(u) (_core.torque_bounds). Sampled at S points per span, then every sampled
    local minimum of s within REFINE_WITHIN of the least is refined by a golden-section
    search over its two neighbouring sample intervals to GOLDEN_XTOL (_core.least_torque_bound)."""
    dyn = compiled_dynamics(robot)
    u = span_grid(spline.knots[None], S)[0][0]
    g, s = _core.torque_bounds(dyn, robot.effort, spline.knots, spline.ctrl, u)      # (M, J)
    if np.any(np.abs(g) > robot.effort):
        i, j = np.unravel_index(np.argmax(np.abs(g) / robot.effort), g.shape)
        raise PlanningError(f"gravity alone needs {abs(g[i, j]):.2f} N m at joint {j + 1}, "
                            f"above its {robot.effort[j]:g} N m limit")
    best = float(s.min())
    if not np.isfinite(best):
        return best
    pad = np.full((1, s.shape[1]), np.inf)
    padded = np.concatenate([pad, s, pad])
    i, j = np.nonzero((s <= padded[:-2]) & (s <= padded[2:]) & (s <= best * (1 + REFINE_WITHIN)))
    lo, hi = u[np.maximum(i - 1, 0)], u[np.minimum(i + 1, len(u) - 1)]
    return min(best, _core.least_torque_bound(dyn, robot.effort, spline.knots, spline.ctrl, lo, hi,
                                              j.astype(np.int32), GOLDEN_XTOL))


def min_duration(robot: RobotModel, spline: bs.QuinticBSpline, S: int = REPORT_SAMPLES_PER_SPAN) -> float:
    """Shortest T for which this spline meets the velocity, acceleration, jerk and torque
    limits everywhere (position limits do not depend on T), rounded up by DURATION_ROUND_UP.

    Kinematic limits: exact (peaks scale as 1/T, 1/T^2, 1/T^3; kinematic_peaks finds them
    from the roots of the next derivative on every span). Torque: each joint torque is
    g(q(u)) + hdyn(u) / T^2, so feasibility is monotone in T and the bound is the least
    s_max over u (_torque_s_max: sampling, then a root-finding refinement of its minima)."""
    P = kinematic_peaks(spline)
    T_kin = max(float(np.max(P[0] / robot.velocity)), float(np.sqrt(np.max(P[1] / robot.acceleration))),
                float(np.cbrt(np.max(P[2] / robot.jerk))))
    s_max = _torque_s_max(robot, spline, S)
    T_tau = 0.0 if not np.isfinite(s_max) else (np.inf if s_max <= 0 else 1.0 / np.sqrt(s_max))
    return max(T_kin, T_tau, 1e-9) * (1.0 + DURATION_ROUND_UP)


# -- reporting a single trajectory --------------------------------------------------------------
@dataclass
class Metrics:
    """Paper objectives, energy, peaks and limit margins of one timed trajectory."""

    duration: float
    f1: float                   # sum_i RMS jerk (rad/s^3), Eq. 15
    f2: float                   # sum_i RMS acceleration (rad/s^2), Eq. 16
    energy: float               # int sum_i |tau_i omega_i| dt (J)
    peak_velocity: np.ndarray   # (J,)
    peak_acceleration: np.ndarray
    peak_jerk: np.ndarray
    peak_torque: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    margins: dict               # kind -> {"abs", "rel", "joint"} smallest margin over joints

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("duration", "f1", "f2", "energy")}
        for k in ("peak_velocity", "peak_acceleration", "peak_jerk", "peak_torque", "q_min", "q_max"):
            d[k] = getattr(self, k).tolist()
        d["margins"] = self.margins
        return d


def margins(robot: RobotModel, pv, pa, pj, pt, qmin, qmax) -> dict:
    out = {}
    for kind, peak, lim in (("velocity", pv, robot.velocity), ("acceleration", pa, robot.acceleration),
                            ("jerk", pj, robot.jerk), ("torque", pt, robot.effort)):
        fin = np.isfinite(lim)
        if not fin.any():               # no limit given for any joint (e.g. no <name>.limits.yaml)
            out[kind] = {"abs": np.inf, "rel": np.inf, "joint": None}
            continue
        m = lim - peak
        rel = np.where(fin, m / np.where(fin, lim, 1.0), np.inf)
        j = int(np.argmin(rel))
        out[kind] = {"abs": float(m[j]), "rel": float(rel[j]), "joint": j + 1}
    m = np.minimum(qmin - robot.lower, robot.upper - qmax)
    rel = m / (robot.upper - robot.lower)
    j = int(np.argmin(rel))
    out["position"] = {"abs": float(m[j]), "rel": float(rel[j]), "joint": j + 1}
    return out


def metrics_of(robot: RobotModel, spline: bs.QuinticBSpline, T: float,
               S: int = REPORT_SAMPLES_PER_SPAN, extra: Samples | None = None) -> Metrics:
    """Metrics on S samples per span (exact f1, f2); peaks also over `extra` samples."""
    s = sample_family(spline.knots[None], spline.ctrl[None], T, S, robot)
    f1, f2 = float(rms_sum(s.qddd, s.w)[0]), float(rms_sum(s.qdd, s.w)[0])
    energy = float(mech_energy(s)[0])
    cat = [s] if extra is None else [s, extra]
    pv = np.max([peaks(c.qd[0]) for c in cat], axis=0)
    pa = np.max([peaks(c.qdd[0]) for c in cat], axis=0)
    pj = np.max([peaks(c.qddd[0]) for c in cat], axis=0)
    pt = np.max([peaks(c.tau[0]) for c in cat if c.tau is not None], axis=0)
    qmin = np.min([c.q[0].min(axis=0) for c in cat], axis=0)
    qmax = np.max([c.q[0].max(axis=0) for c in cat], axis=0)
    return Metrics(float(T), f1, f2, energy, pv, pa, pj, pt, qmin, qmax,
                   margins(robot, pv, pa, pj, pt, qmin, qmax))
