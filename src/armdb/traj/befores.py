"""The "before" of the reductions (paper Figs. 12–13): the waypoints fitted with uniform,
chord-length and centripetal parameters (hence knots), all run over the same duration T.

The paper does not say what its "before" was. The chord-length spline (the optimiser's
starting point) has very short end spans on paths whose first and last moves are small,
so its end accelerations and jerks are large and the reductions against it look big; a
uniform-knot spline is the textbook "non-optimised" fit. Reporting both (and the
centripetal one) makes the reductions comparable with other work. A before need not meet
the limits at T: ``min_duration`` says at which T it would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PlanningError
from ..model.robot import RobotModel
from . import bspline as bs
from . import limits as L

BEFORES = ("uniform", "chord", "centripetal")
LABELS = {"uniform": "uniform knots", "chord": "chord-length knots", "centripetal": "centripetal knots"}


@dataclass(frozen=True)
class Before:
    kind: str                      # uniform | chord | centripetal
    spline: bs.QuinticBSpline
    duration: float                # the T it is run over (s)
    metrics: L.Metrics
    min_duration: float            # shortest T at which it meets every limit but position (s)

    @property
    def within_limits(self) -> bool:
        return self.min_duration <= self.duration * (1 + 1e-9) and self.metrics.margins["position"]["abs"] >= 0


def reduction(before, after) -> np.ndarray:
    """100 (before - after) / before, elementwise; 0 where before is 0."""
    before = np.asarray(before, dtype=np.float64)
    return np.where(before > 0, 100.0 * (before - np.asarray(after)) / np.where(before > 0, before, 1), 0.0)


def make_before(robot: RobotModel, waypoints, kind: str, T: float, n_grid: int = 0,
                spline: bs.QuinticBSpline | None = None, t_min: float | None = None) -> Before:
    """One before: the rest-to-rest fit with ``kind`` parameters at duration T; its metrics
    on S samples per span plus, with n_grid, a uniform grid of n_grid samples (as the
    delivered trajectory is sampled). t_min: the fit's min_duration, if known."""
    W = np.asarray(waypoints, dtype=np.float64)
    s = spline if spline is not None else bs.fit(W, bs.PARAMETERISATIONS[kind](W))
    extra = None
    if n_grid > 1:
        u = np.linspace(0.0, 1.0, n_grid)
        extra = L.timed_samples(robot, s, T, u)
    if t_min is None:
        try:
            t_min = L.min_duration(robot, s)
        except PlanningError:      # gravity alone beyond an effort somewhere on this curve
            t_min = float("inf")
    return Before(kind, s, float(T), L.metrics_of(robot, s, T, extra=extra), t_min)


def make_befores(robot: RobotModel, waypoints, T: float, n_grid: int = 0, chord=None,
                 chord_min_duration: float | None = None) -> dict[str, Before]:
    """Every before of BEFORES at duration T (``chord``: the chord-length fit, if made, and
    its min_duration, if known)."""
    return {k: make_before(robot, waypoints, k, T, n_grid, *((chord, chord_min_duration) if k == "chord" else ()))
            for k in BEFORES}


def as_dict(b: Before, after: L.Metrics) -> dict:
    """Plain data for the trajectory file's metrics."""
    m = b.metrics
    return {"duration_s": b.duration, "params": b.spline.params.tolist(),
            "f1": m.f1, "f2": m.f2, "energy_J": m.energy,
            "peak_acceleration": m.peak_acceleration.tolist(), "peak_jerk": m.peak_jerk.tolist(),
            "acc_reduction_pct": reduction(m.peak_acceleration, after.peak_acceleration).tolist(),
            "jerk_reduction_pct": reduction(m.peak_jerk, after.peak_jerk).tolist(),
            "f1_reduction_pct": float(reduction(m.f1, after.f1)), "f2_reduction_pct": float(reduction(m.f2, after.f2)),
            "min_duration_s": b.min_duration if np.isfinite(b.min_duration) else None,
            "within_limits": b.within_limits}


def _cell(before, after) -> str:
    return f"{before:10.4f} ({float(reduction(before, after)):6.1f}%)"


def format_befores(befores: dict, after: L.Metrics, after_label: str = "after") -> list[str]:
    """Per-joint peak acceleration and jerk, and f1, f2, energy: after, and each before with
    the reduction against it (the paper's Figs. 12–13 and its reduction figures)."""
    kinds = [k for k in BEFORES if k in befores]
    if not kinds:
        return []
    T = befores[kinds[0]].duration
    head = f"{'joint':>6}  {after_label:>10}" + "".join(f"  {LABELS[k]:>20}" for k in kinds)
    lines = [f"reductions against three \"befores\": the same waypoints with uniform, chord-length and "
             f"centripetal knots, each at T = {T:.3f} s (after: T = {after.duration:.3f} s)"]
    for name, attr, unit in (("acceleration", "peak_acceleration", "rad/s^2"), ("jerk", "peak_jerk", "rad/s^3")):
        lines += ["", f"peak |{name}| ({unit}), reduction in brackets", head]
        a = getattr(after, attr)
        for j in range(len(a)):
            lines.append(f"{j + 1:>6}  {a[j]:10.4f}" + "".join(
                f"  {_cell(getattr(befores[k].metrics, attr)[j], a[j])}" for k in kinds))
    lines += ["", f"{'':>6}  {after_label:>10}" + "".join(f"  {LABELS[k]:>20}" for k in kinds)]
    for label, attr in (("f1", "f1"), ("f2", "f2"), ("E (J)", "energy")):
        lines.append(f"{label:>6}  {getattr(after, attr):10.4f}" + "".join(
            f"  {_cell(getattr(befores[k].metrics, attr), getattr(after, attr))}" for k in kinds))
    ok = ", ".join(f"{LABELS[k]} {'yes' if befores[k].within_limits else 'no'}"
                   + (f" (needs T >= {befores[k].min_duration:.3f} s)"
                      if befores[k].min_duration > T * (1 + 1e-9) and np.isfinite(befores[k].min_duration) else "")
                   for k in kinds)
    lines.append(f"(f1: sum of RMS jerks, f2: sum of RMS accelerations, E: mechanical energy; "
                 f"befores within every limit at T: {ok})")
    return lines
