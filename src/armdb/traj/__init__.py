"""Smooth, limit-respecting, exactly checked trajectories through a discrete joint path.

``plan_trajectory(robot, waypoints_rad, settings)`` is the entry point the pipeline calls
(settings: armdb.settings.TrajectorySettings; the names below are its fields):

1. fit the rest-to-rest quintic B-spline at chord-length parameters (bspline.py);
2. choose the duration T: ``duration_s`` if given, else ``slack`` (1.2) x the shortest
   T at which the chord-length spline meets every limit (limits.min_duration);
3. unless ``optimize=False``, run NSGA-II on the knot intervals (optimize.py) — objectives
   ("jerk", "energy") = the paper's f1, f2; add "time" to make T a decision variable
   (then T may range over TIME_BOUNDS x the T of step 2); "work" is the mechanical energy;
4. take the front in preference order (knee point, or the weighted choice; at most
   ``max_candidates``) and accept the first solution that passes the final check: every
   limit on the delivered samples and on REPORT_SAMPLES_PER_SPAN samples per knot span,
   and — with a ``checker`` — certified collision-free (armdb.cspace.exact.Checker.certify_spline:
   the whole spline, not samples of it), or with a sampling checker no collision on samples
   at most MAX_CHECK_STEP_RAD apart in every joint;
5. if none passes and a failure is localised (a collision, or leaving the joint range
   other than next to an interior waypoint that lies on the limit crossed), repair: insert
   the midpoint of every straight waypoint segment (collision-free by contract) on which
   the most preferred such solution failed, and go back to 1; at most ``repair_rounds``
   repair rounds. Otherwise, and in the last round, the plain chord-length
   allocation is tried too. Failing all that: PlanningError with the reason.

The "before" of the reductions (paper Figs. 12–13) is each of three fits of the same
waypoints at the T of step 2: uniform, chord-length (the optimiser's start) and
centripetal knots (befores.py); ``before`` is the chord-length one.
The default population and generations (40 x 60) run the Table 4 path in about 1 s on
two cores (scripts/bench_traj).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..clock import StageClock
from ..cspace.exact import certifies
from ..errors import PlanningError, TrajectoryError
from ..model.robot import RobotModel
from ..settings import TrajectorySettings
from . import befores as BF
from . import bspline as bs
from . import limits as L
from .limits import Metrics
from .optimize import OptimizationResult, optimize_knots

MAX_CHECK_STEP_RAD = float(np.radians(0.5))

__all__ = ["plan_trajectory", "summary_text", "TrajectoryResult", "TrajectorySettings", "MAX_CHECK_STEP_RAD"]


@dataclass
class TrajectoryResult:
    """A checked trajectory and how it came about. Arrays in SI units, radians."""

    t: np.ndarray                 # (N,) s, every <= dt
    q: np.ndarray                 # (N, J) rad
    qd: np.ndarray                # rad/s
    qdd: np.ndarray               # rad/s^2
    qddd: np.ndarray              # rad/s^3
    tau: np.ndarray               # N m
    duration: float               # s
    knots: np.ndarray             # normalised knot vector (f + 12,); times = knots * duration
    params: np.ndarray            # (f,) waypoint parameters; waypoint times = params * duration
    ctrl: np.ndarray              # (f + 6, J) control points
    waypoints: np.ndarray         # (f, J) rad, the path fitted (input plus repair midpoints)
    input_waypoints: np.ndarray   # (f0, J) rad, as given
    objectives: tuple
    before: Metrics               # chord-length allocation at duration_before
    after: Metrics                # the returned trajectory
    duration_before: float
    before_spline: bs.QuinticBSpline
    pareto_F: np.ndarray          # (K, n_obj) final front ((0, n_obj) without optimisation)
    pareto_X: np.ndarray          # (K, n_var) its decision vectors
    pareto_T: np.ndarray          # (K,) durations
    chosen: int                   # index into the front, -1 = chord-length allocation
    history: dict                 # per generation: n_gen, n_eval, n_feasible, F_min, F_mean
    clock: StageClock             # seconds per stage; configurations sent to the exact checker
    rounds: int = 0               # repair rounds used
    max_check_step_rad: float = 0.0   # sampled checks: their largest joint step (0 when certified)
    rejected: list = field(default_factory=list)   # one-line reasons of rejected candidates
    optimization: OptimizationResult | None = None
    befores: dict = field(default_factory=dict)    # kind -> befores.Before, all at duration_before

    @property
    def timings(self) -> dict:
        """Seconds per stage, ``total``, and ``nsga2_eval`` (NSGA-II's objective evaluations)."""
        out = self.clock.timings()
        if self.optimization is not None:
            out["nsga2_eval"] = self.optimization.eval_seconds
        return out

    @property
    def n_checked(self) -> int:
        return self.clock.n_checks()

    @property
    def acc_reduction_pct(self) -> np.ndarray:
        return _reduction(self.before.peak_acceleration, self.after.peak_acceleration)

    @property
    def jerk_reduction_pct(self) -> np.ndarray:
        return _reduction(self.before.peak_jerk, self.after.peak_jerk)

    @property
    def waypoint_times(self) -> np.ndarray:
        return self.params * self.duration

    def metrics(self) -> dict:
        """Plain-data metrics for the trajectory file."""
        return {
            "duration": self.duration,
            "duration_before": self.duration_before,
            "objectives": list(self.objectives),
            "f1_before": self.before.f1, "f1_after": self.after.f1,
            "f2_before": self.before.f2, "f2_after": self.after.f2,
            "energy_before_J": self.before.energy, "energy_after_J": self.after.energy,
            "peak_acceleration_before": self.before.peak_acceleration.tolist(),
            "peak_acceleration_after": self.after.peak_acceleration.tolist(),
            "acc_reduction_pct": self.acc_reduction_pct.tolist(),
            "peak_jerk_before": self.before.peak_jerk.tolist(),
            "peak_jerk_after": self.after.peak_jerk.tolist(),
            "jerk_reduction_pct": self.jerk_reduction_pct.tolist(),
            "peak_velocity": self.after.peak_velocity.tolist(),
            "peak_torque": self.after.peak_torque.tolist(),
            "limit_margins": self.after.margins,
            "limit_margins_before": self.before.margins,
            "befores": {k: BF.as_dict(b, self.after) for k, b in self.befores.items()},
            "pareto_size": int(len(self.pareto_F)),
            "chosen": self.chosen,
            "repair_rounds": self.rounds,
            "n_waypoints_fitted": int(len(self.waypoints)),
            "exact_checks": self.n_checked,
            "max_check_step_deg": float(np.degrees(self.max_check_step_rad)),
            "timings": dict(self.timings),
        }


_reduction = BF.reduction


# -- input checks ----------------------------------------------------------------------------
def _waypoints(robot: RobotModel, waypoints) -> np.ndarray:
    try:
        W = np.array(waypoints, dtype=np.float64)
    except (TypeError, ValueError):
        raise TrajectoryError("waypoints must be a list of joint vectors (rad)") from None
    if W.ndim != 2 or W.shape[1] != robot.dof:
        raise TrajectoryError(f"waypoints need shape (N, {robot.dof}), got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise TrajectoryError("waypoints contain NaN or infinity")
    out = ~robot.within_limits(W)
    if out.any():
        i = int(np.argmax(out))
        j = int(np.argmax((W[i] < robot.lower - 1e-9) | (W[i] > robot.upper + 1e-9)))
        raise TrajectoryError(f"waypoint {i} joint {j + 1} = {np.degrees(W[i, j]):.3f} deg is outside "
                              f"[{np.degrees(robot.lower[j]):.1f}, {np.degrees(robot.upper[j]):.1f}] deg")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(W, axis=0), axis=1) > 1e-12])
    W = W[keep]
    if len(W) < 2:
        raise TrajectoryError("need at least two distinct waypoints")
    return W


# -- the final check ---------------------------------------------------------------------------
@dataclass
class _Check:
    ok: bool
    reason: str
    bad_u: np.ndarray             # parameters of offending samples (collision / position)
    grid: L.Samples | None        # delivered samples
    dense: L.Samples | None
    n_checked: int = 0
    max_step_rad: float = 0.0
    joint: int = -1               # the joint that leaves its range (position failures)


def _final_check(robot, spline, T, dt, checker) -> _Check:
    N = int(np.ceil(T / dt - 1e-9)) + 1
    u = np.linspace(0.0, 1.0, N)
    grid = L.timed_samples(robot, spline, T, u)
    dense = L.sample_family(spline.knots[None], spline.ctrl[None], T, L.REPORT_SAMPLES_PER_SPAN, robot)
    for name, s in (("delivered samples", grid), ("dense samples", dense)):
        r = L.limit_ratios(robot, s)
        if np.any(r["position"][0] > 1.0 + 1e-9):
            j = int(np.argmax(r["position"][0]))
            qs = s.q[0, :, j]
            hit = (qs > robot.upper[j] + 1e-12) | (qs < robot.lower[j] - 1e-12)
            return _Check(False, f"joint {j + 1} leaves its position range", s.u[0][hit], grid, dense, joint=j)
        worst = max(L.LIMIT_KINDS[:4], key=lambda k: r[k][0].max())
        v = r[worst][0]
        if v.max() > 1.0 + 1e-9:
            j = int(np.argmax(v))
            return _Check(False, f"joint {j + 1} {worst} reaches {100 * v[j]:.1f}% of its limit "
                          f"on the {name}", np.zeros(0), grid, dense)
    n_checked, step = 0, 0.0
    if checker is not None and certifies(checker):
        cert = checker.certify_spline(spline.knots, spline.ctrl)
        if not cert.ok:
            what = ("an obstacle (contact or closer than the margin)", "self-collision", "the floor")[cert.fail_kind]
            return _Check(False, f"not certified collision-free at t = {cert.fails[0] * T:.3f} s: {what}",
                          cert.fails, grid, dense, cert.evals)
        return _Check(True, "", np.zeros(0), grid, dense, cert.evals)
    if checker is not None:
        vpeak = max(np.abs(grid.qd).max(), np.abs(dense.qd).max())
        lim = MAX_CHECK_STEP_RAD
        if vpeak * T / (N - 1) <= lim / 1.05:
            uc, qc = u, grid.q[0]
        else:
            Nc = int(np.ceil(1.05 * vpeak * T / lim)) + 1
            uc = np.linspace(0.0, 1.0, Nc)
            qc = spline(uc)
        step = float(np.abs(np.diff(qc, axis=0)).max()) if len(qc) > 1 else 0.0
        if step > lim * (1 + 1e-9):                   # cannot happen given vpeak; be safe
            Nc = int(np.ceil(len(uc) * step / lim * 1.1)) + 1
            uc = np.linspace(0.0, 1.0, Nc)
            qc = spline(uc)
            step = float(np.abs(np.diff(qc, axis=0)).max())
        hits = np.asarray(checker.collides(np.ascontiguousarray(qc)), dtype=bool).reshape(-1)
        if hits.shape != (len(qc),):
            raise TypeError(f"checker.collides returned shape {hits.shape} for {len(qc)} configurations")
        n_checked = len(qc)
        if hits.any():
            k = int(np.argmax(hits))
            return _Check(False, f"collision at t = {uc[k] * T:.3f} s", uc[hits], grid, dense, n_checked, step)
    return _Check(True, "", np.zeros(0), grid, dense, n_checked, step)


def _segments(W, params, bad_u) -> set:
    return set(np.clip(np.searchsorted(params, bad_u, side="right") - 1, 0, len(W) - 2).tolist())


def _held_at_limit(robot, W, params, chk: _Check) -> int | None:
    """For a position failure: an interior waypoint at the limit the spline crosses, next to
    every offending segment, or None. The spline passes such a waypoint with some speed, so it
    overshoots there; subdividing keeps the waypoint and cannot help."""
    if chk.joint < 0:
        return None
    j, lim = chk.joint, (robot.lower[chk.joint], robot.upper[chk.joint])
    held = None
    for i in sorted(_segments(W, params, chk.bad_u)):
        ends = [k for k in (i, i + 1) if 0 < k < len(W) - 1 and np.isclose(W[k, j], lim, rtol=0, atol=1e-9).any()]
        if not ends:
            return None
        held = ends[0] if held is None else held
    return held


def _subdivide(W, params, bad_u) -> np.ndarray:
    """Insert the midpoint of every waypoint segment that holds one of the parameters bad_u."""
    seg = _segments(W, params, bad_u)
    out = []
    for i in range(len(W) - 1):
        out.append(W[i])
        if i in seg:
            out.append(0.5 * (W[i] + W[i + 1]))
    out.append(W[-1])
    return np.array(out)


# -- the entry point -----------------------------------------------------------------------------
def plan_trajectory(robot: RobotModel, waypoints_rad, settings: TrajectorySettings = TrajectorySettings(), *,
                    checker=None, seed: int = 0) -> TrajectoryResult:
    """Plan a rest-to-rest trajectory through waypoints (N, dof) in rad; see the module doc.

    settings: armdb.settings.TrajectorySettings (checked when made). checker:
    armdb.cspace.exact.Checker (certifies the spline in its mode "certified"), or any object
    with ``collides(q (M, dof)) -> bool (M,)`` (checked on samples).
    Raises TrajectoryError for bad waypoints, PlanningError when no trajectory is found."""
    run = _Run(robot, settings, checker, seed, _waypoints(robot, waypoints_rad))
    W = run.W0
    for rnd in range(settings.repair_rounds + 1):
        with run.clock.stage("fit"):
            chord = bs.fit(W)
        with run.clock.stage("duration"):
            T_ref = settings.duration_s if settings.duration_s is not None else \
                settings.slack * L.min_duration(robot, chord)
        opt, front = run.front(W, T_ref)
        accepted, failures, repairable = run.candidates(W, chord, T_ref, front, rnd)
        if accepted is not None:
            return run.result(W, chord, T_ref, opt, rnd, *accepted)
        if repairable and rnd < settings.repair_rounds:
            spline, chk, _ = repairable[0]
            W = _subdivide(W, spline.params, chk.bad_u)
            continue
        raise _no_trajectory(failures, repairable, rnd, T_ref, settings)


class _Run:
    """One plan_trajectory call: its inputs, clock and rejected candidates."""

    def __init__(self, robot, settings: TrajectorySettings, checker, seed: int, W0):
        self.robot, self.s, self.checker, self.seed, self.W0 = robot, settings, checker, seed, W0
        self.clock = StageClock(stages=("fit", "duration", "optimize", "check"))
        self.rejected: list[str] = []

    def front(self, W, T_ref):
        """NSGA-II's front as (front index, params, T) in preference order (empty without it)."""
        s = self.s
        if not (s.optimize and (len(W) > 2 or "time" in s.objectives)):
            return None, []
        with self.clock.stage("optimize"):
            opt = optimize_knots(self.robot, W, T_ref, objectives=s.objectives, weights=s.weights,
                                 pop_size=s.pop_size, generations=s.generations, seed=self.seed)
        return opt, [(int(i), opt.U[i], float(opt.T[i])) for i in opt.order[:s.max_candidates]]

    def candidates(self, W, chord, T_ref, front, rnd):
        """The front in preference order, then (unless a failure can be localised and
        repaired) the chord-length allocation. Returns ((spline, T, check, index) of the
        first that passes or None, failures, repairable failures)."""
        failures, repairable = [], []
        for stage in (front, [(-1, chord.params, T_ref)]):
            for idx, U, T in stage:
                with self.clock.stage("check"):
                    spline = chord if idx < 0 else bs.fit(W, U)
                    chk = _final_check(self.robot, spline, T, self.s.dt_s, self.checker)
                self.clock.add("check", checks=chk.n_checked)
                if chk.ok:
                    return (spline, T, chk, idx), failures, repairable
                self.rejected.append(f"round {rnd} {'chord-length' if idx < 0 else f'front #{idx}'}: {chk.reason}")
                failures.append((spline, chk, _held_at_limit(self.robot, W, spline.params, chk)))
            repairable = [f for f in failures if len(f[1].bad_u) and f[2] is None]
            if repairable and rnd < self.s.repair_rounds:
                break
        return None, failures, repairable

    def result(self, W, chord, T_ref, opt, rnd, spline, T, chk, idx) -> TrajectoryResult:
        robot = self.robot
        with self.clock.stage("metrics"):
            g = chk.grid
            # befores and after alike: S samples per knot span plus the uniform delivered-rate grid
            n_before = int(np.ceil(T_ref / (T / (len(g.u[0]) - 1)) - 1e-9)) + 1
            befores = BF.make_befores(robot, W, T_ref, n_before, chord=chord)
            after = L.metrics_of(robot, spline, T, extra=g)
        nobj = len(self.s.objectives)
        return TrajectoryResult(
            t=g.u[0] * T, q=g.q[0], qd=g.qd[0], qdd=g.qdd[0], qddd=g.qddd[0], tau=g.tau[0], duration=float(T),
            knots=spline.knots, params=spline.params, ctrl=spline.ctrl, waypoints=W, input_waypoints=self.W0,
            objectives=self.s.objectives, before=befores["chord"].metrics, after=after, duration_before=float(T_ref),
            before_spline=chord, pareto_F=opt.F if opt is not None else np.zeros((0, nobj)),
            pareto_X=opt.X if opt is not None else np.zeros((0, 0)),
            pareto_T=opt.T if opt is not None else np.zeros(0),
            chosen=idx, history=opt.history if opt is not None else {}, clock=self.clock.stop(), rounds=rnd,
            max_check_step_rad=chk.max_step_rad, rejected=self.rejected, optimization=opt, befores=befores)


def _no_trajectory(failures, repairable, rnd, T_ref, settings) -> PlanningError:
    _, chk, k = failures[-1]                          # the chord-length allocation's
    if not len(chk.bad_u):                            # a limit no subdivision fixes
        hint = "; give a longer duration" if settings.duration_s is not None else ""
        return PlanningError(f"no trajectory within the limits at T = {T_ref:.3f} s: {chk.reason}{hint}")
    if k is not None and not repairable:
        return PlanningError(f"no safe trajectory after {rnd} repair rounds: {chk.reason} at waypoint {k}, "
                             "which lies on that limit (no subdivision moves it off)")
    return PlanningError(f"no safe trajectory after {rnd} repair rounds: {chk.reason}")


def summary_text(result: TrajectoryResult) -> str:
    """Peaks and objectives after and against each before (befores.format_befores), limit
    margins, repair rounds and timings."""
    a = result.after
    lines = [f"trajectory: {len(result.waypoints)} waypoints, T = {result.duration:.3f} s "
             f"(before: {result.duration_before:.3f} s), {len(result.t)} samples, objectives "
             f"{'/'.join(result.objectives)}, " +
             ("chord-length allocation" if result.chosen < 0 else
              f"front solution {result.chosen} of {len(result.pareto_F)}"),
             ""]
    lines += BF.format_befores(result.befores, a, "after" if result.chosen >= 0 else "chord")
    lines += ["", "smallest margin to each limit (after):"]
    units = {"velocity": "rad/s", "acceleration": "rad/s^2", "jerk": "rad/s^3", "torque": "N m", "position": "rad"}
    for kind, m in a.margins.items():
        if m["joint"] is None:
            lines.append(f"  {kind:<13} no limit given")
            continue
        lines.append(f"  {kind:<13} {m['abs']:9.4f} {units[kind]:<8} ({100 * m['rel']:5.1f}% of the "
                     f"{'range' if kind == 'position' else 'limit'}, joint {m['joint']})")
    if result.rounds or result.rejected:
        lines += ["", f"repair rounds: {result.rounds}; rejected candidates: {len(result.rejected)}"]
    tm = ", ".join(f"{k} {v:.3f}" for k, v in result.timings.items())
    lines += ["", f"timings (s): {tm}"]
    return "\n".join(lines)
