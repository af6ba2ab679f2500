"""The trajectory stage: a smooth trajectory through a path (armdb.traj.plan_trajectory)
and its clearance report (stage ``clearance``: the certified lower bound of the obstacle
clearance over the whole spline, and the smallest distance at its samples)."""

from __future__ import annotations

import numpy as np

from ..clock import StageClock
from ..cspace.exact import REPORT_MAX_EVALS_SPLINE, REPORT_TIGHT_M, certifies
from ..errors import PlanningError
from ..plan.validate import path_is_free
from ..settings import TrajectorySettings
from .search import PathResult

CLEARANCE_STEP_RAD = float(np.radians(1.0))   # clearance samples at most this far apart (every joint)
NO_CLEARANCE = {"min_clearance_m": None, "min_clearance_t_s": None, "clearance_samples": 0,
                "clearance_max_step_deg": None, "certified_clearance_m": None, "clearance_evaluations": 0}


def joint_length(qs) -> float:
    """Length (rad) of the joint-space polyline through qs (M, n)."""
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    return float(np.linalg.norm(np.diff(qs, axis=0), axis=1).sum()) if len(qs) > 1 else 0.0


def spaced_indices(q, max_step_rad: float) -> np.ndarray:
    """Indices into the samples q (N, n), first and last included, such that no joint moves
    much more than max_step_rad between consecutive chosen samples (a sample is kept where
    the cumulative largest-joint travel enters a new multiple of max_step_rad)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    if len(q) < 3:
        return np.arange(len(q))
    travel = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(q, axis=0)).max(axis=1))])
    bucket = np.floor(travel / max_step_rad).astype(np.int64)
    keep = np.flatnonzero(np.diff(bucket) > 0) + 1
    idx = np.concatenate([[0], keep, [len(q) - 1]])      # increasing; the last may repeat
    return idx[np.r_[True, idx[1:] != idx[:-1]]]          # not np.unique: it imports numpy.ma (~15 ms)


def clearance_along(checker, t, q, max_step_rad: float = CLEARANCE_STEP_RAD) -> dict:
    """Smallest obstacle distance (m) on samples of the trajectory at most about
    max_step_rad apart in every joint (an upper bound of the true minimum)."""
    idx = spaced_indices(q, max_step_rad)
    c = np.asarray(checker.clearance(np.ascontiguousarray(q[idx])), dtype=np.float64).reshape(-1)
    k = int(np.argmin(c))
    step = float(np.degrees(np.abs(np.diff(q[idx], axis=0)).max())) if len(idx) > 1 else 0.0
    return {"min_clearance_m": float(c[k]), "min_clearance_t_s": float(t[idx[k]]),
            "clearance_samples": int(len(idx)), "clearance_max_step_deg": step}


def trajectory_clearance(checker, tr) -> dict:
    """``clearance_along`` the trajectory's samples, plus the certified lower bound of its
    clearance over the whole spline (``certified_clearance_m``, None when not certified or
    without a certifying checker; ``certified`` says which) and ``clearance_evaluations``."""
    n0 = checker.n_checks
    out = clearance_along(checker, tr.t, tr.q)
    out["certified"] = out["certified_clearance_m"] = None
    if hasattr(checker, "certify_spline"):
        c = checker.certify_spline(tr.knots, tr.ctrl, tight=REPORT_TIGHT_M, max_evals=REPORT_MAX_EVALS_SPLINE)
        if not c.ok:                     # the tighter bound ran out of budget: the guarantee alone
            c = checker.certify_spline(tr.knots, tr.ctrl)
        out["certified"] = bool(c.ok)
        out["certified_clearance_m"] = float(c.clearance) if c.ok and np.isfinite(c.clearance) else None
    out["clearance_evaluations"] = int(checker.n_checks - n0)
    return out


def interior_limit_points(robot, waypoints_rad) -> bool:
    """Whether a waypoint other than the first and last has a joint exactly at a limit."""
    lo, hi = _on_limits(robot, np.asarray(waypoints_rad)[1:-1])
    return bool((lo | hi).any())


def _on_limits(robot, w) -> tuple[np.ndarray, np.ndarray]:
    return (np.isclose(w, robot.lower, rtol=0, atol=1e-9), np.isclose(w, robot.upper, rtol=0, atol=1e-9))


def _off_limit_moves(robot, W, k, pull_rad: float, tries: int):
    """Replacements of waypoint k off the limits it lies on: pulled straight into the range,
    or moved toward its neighbours' midpoint, each by shrinking amounts."""
    lo, hi = _on_limits(robot, W[k])
    mid = 0.5 * (W[k - 1] + W[k + 1])
    for s in 0.5 ** np.arange(tries + 1):
        for w in (W[k] + s * pull_rad * (lo.astype(float) - hi), W[k] + 0.5 * s * (mid - W[k])):
            w = np.clip(w, robot.lower, robot.upper)
            on = _on_limits(robot, w)
            if not ((on[0] & lo) | (on[1] & hi)).any():
                yield w


def pull_off_limits(robot, checker, waypoints_rad, step_rad: float, pull_rad: float, tries: int = 4):
    """The path with its interior waypoints that have a joint on a limit moved off it, and how
    many moved; None when none could. A waypoint moves pull_rad straight into the range or
    halfway toward its neighbours' midpoint (each halved up to ``tries`` times), the first
    such move whose two segments are free by the exact checker (sampled every step_rad);
    failing those, it is dropped when the segment joining its neighbours is free. An
    interpolating spline passes an interior waypoint with some speed, so one on a limit
    overshoots it; moved inside by more than the overshoot it does not, and an overshoot
    left over is next to no limit point, where subdividing helps."""
    W = [np.array(w, dtype=np.float64) for w in waypoints_rad]
    moved, k = 0, 1
    while k < len(W) - 1:
        lo, hi = _on_limits(robot, W[k])
        if (lo | hi).any():
            for w in _off_limit_moves(robot, W, k, pull_rad, tries):
                if path_is_free(checker, np.stack([W[k - 1], w, W[k + 1]]), step_rad):
                    W[k], moved = w, moved + 1
                    break
            else:
                if path_is_free(checker, np.stack([W[k - 1], W[k + 1]]), step_rad):
                    del W[k]
                    moved += 1
                    continue
        k += 1
    return (np.array(W), moved) if moved else None


def trajectory_stage(robot, scene, path: PathResult, checker, settings: TrajectorySettings, seed: int,
                     where: str, clock: StageClock):
    """(TrajectoryResult, metrics) of the path with the planning checker (its clearances are
    to the obstacles as given). The stages go on ``clock``; an attempt that finds nothing
    goes on it as ``optimize_rejected`` (its work, mostly NSGA-II) and raises PlanningError."""
    from ..traj import plan_trajectory      # here, not above: the path alone needs no armdb.traj
    if len(path.waypoints_rad) < 2:
        raise PlanningError(f"{where}: start and goal are the same configuration; there is no motion to plan")
    attempt = StageClock(checker)
    try:
        with attempt.stage("optimize_rejected"):
            tr = plan_trajectory(robot, path.waypoints_rad, settings, checker=checker, seed=seed)
    except PlanningError as e:
        clock.merge(attempt)
        raise PlanningError(f"{where}: trajectory: {e}") from None
    clock.merge(tr.clock)
    with clock.stage("clearance"):
        clear = trajectory_clearance(checker, tr) if len(scene.obstacles) else \
            dict(NO_CLEARANCE, certified=certifies(checker))
    # the trajectory stage checked it exactly; touching here, or failing certification when the
    # stage certified it, is a bug, never a result
    if clear["min_clearance_m"] is not None and not clear["min_clearance_m"] > 0:
        raise PlanningError(f"{where}: the trajectory touches an obstacle at t = {clear['min_clearance_t_s']:.3f} s "
                            "although it passed the exact check (not written)")
    if certifies(checker) and clear["certified"] is False:
        raise PlanningError(f"{where}: the trajectory could not be certified again (not written)")
    return tr, _metrics(robot, path, tr, clear, seed)


def _metrics(robot, path: PathResult, tr, clear: dict, seed: int) -> dict:
    return {
        "planner": path.planner, "seed": int(seed),
        "path_points": int(len(path.waypoints_rad)),
        "path_joint_length_rad": joint_length(path.waypoints_rad),
        "path_ee_length_m": float(path.ee_length),
        "trajectory_joint_length_rad": joint_length(tr.q),
        "trajectory_ee_length_m": float(np.linalg.norm(np.diff(robot.tcp(tr.q), axis=0), axis=1).sum()),
        "exact_checks_path": int(path.n_checks),
        "exact_checks_trajectory": int(tr.n_checked),
        **clear,
        "optimize_eval_s": float(tr.timings.get("nsga2_eval", 0.0)),
        "path": {k: v for k, v in path.to_dict().items()
                 if k in ("grid_path", "start", "goal", "rounds", "options", "info")},
    }
