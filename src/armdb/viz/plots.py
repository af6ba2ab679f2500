"""PNG figures of a planned trajectory (the paper's Figures 10–13), matplotlib Agg.

``write_plots(result, directory)`` writes
  fit.png           waypoints and the fitted B-spline of every joint (Fig. 10)
  objectives.png    objective values over the generations and the Pareto front (Fig. 11)
  acceleration.png  joint accelerations before and after optimisation (Fig. 12)
  jerk.png          joint jerks before and after optimisation (Fig. 13)
and returns their paths (objectives.png only when the optimiser ran). Figures are drawn on Figure objects with the Agg canvas, so no
pyplot state or global backend is touched.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import TrajectoryError
from ..traj.befores import BEFORES, LABELS, reduction

_NAMES = {"jerk": "f1: sum of RMS jerk (rad/s³)", "energy": "f2: sum of RMS acceleration (rad/s²)",
          "time": "duration T (s)", "work": "energy ∫Σ|τω|dt (J)"}
_TITLES = {"jerk": "f1 (impact, jerk)", "energy": "f2 (energy proxy, acceleration)", "time": "duration T",
           "work": "mechanical energy"}
_BEFORE = dict(color="tab:gray", lw=1.2, ls="--")
_AFTER = dict(color="tab:blue", lw=1.4)


def _figure(**kw):
    from matplotlib.figure import Figure      # matplotlib only when drawing
    return Figure(**kw)


def _save(fig, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


_BEFORE_STYLES = {"chord": _BEFORE, "uniform": dict(color="tab:orange", lw=1.1, ls=":"),
                  "centripetal": dict(color="tab:green", lw=1.0, ls="-.")}


def _before(result, n=2000, spline=None):
    T = result.duration_before
    u = np.linspace(0.0, 1.0, n)
    D = (spline or result.before_spline).derivatives(u, 3)
    return u * T, D[0], D[1] / T, D[2] / T ** 2, D[3] / T ** 3


def _joint_axes(fig, n):
    axes = fig.subplots(n, 1, sharex=True)
    return np.atleast_1d(axes)


def plot_fit(result, path) -> Path:
    n = result.q.shape[1]
    fig = _figure(figsize=(8, 2.0 * n + 0.8), layout="constrained")
    axes = _joint_axes(fig, n)
    tw = result.waypoint_times
    Wd = np.degrees(result.waypoints)
    given = np.zeros(len(Wd), dtype=bool)
    # mark which fitted waypoints were given (repair midpoints are drawn hollow)
    W0 = np.degrees(result.input_waypoints)
    k = 0
    for i in range(len(Wd)):
        if k < len(W0) and np.allclose(Wd[i], W0[k], atol=1e-9):
            given[i] = True
            k += 1
    tb, qb = _before(result)[:2]
    optimised = result.chosen >= 0
    for j, ax in enumerate(axes):
        if optimised:
            ax.plot(tb, np.degrees(qb[:, j]), label="chord-length (before)", **_BEFORE)
        ax.plot(result.t, np.degrees(result.q[:, j]),
                label="optimised B-spline" if optimised else "B-spline, chord-length knots", **_AFTER)
        ax.plot(tw[given], Wd[given, j], "o", color="tab:red", ms=4, label="waypoints")
        if (~given).any():
            ax.plot(tw[~given], Wd[~given, j], "o", mfc="none", color="tab:red", ms=4,
                    label="inserted waypoints")
        ax.set_ylabel(f"q{j + 1} (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)" + ("  [waypoints at the optimised times]" if optimised else ""))
    fig.suptitle("Quintic B-spline through the path points (cf. paper Fig. 10)")
    return _save(fig, path)


def plot_objectives(result, path) -> Path:
    objs = list(result.objectives)
    h = result.history
    m = len(objs)
    fig = _figure(figsize=(4.2 * (m + 1), 4.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, m + 1))
    g = h["n_gen"]
    for i, (ax, o) in enumerate(zip(axes[:m], objs)):
        ax.plot(g, h["F_min"][:, i], color="tab:blue", label="best feasible")
        ax.plot(g, h["F_mean"][:, i], color="tab:orange", label="population mean (feasible)")
        ax.set_xlabel("generation")
        ax.set_ylabel(_NAMES[o])
        ax.set_title(f"{_TITLES[o]} over the generations", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax = axes[-1]
    F = result.pareto_F
    opt = result.optimization
    ci = None                                     # colour axis (3+ objectives)
    if m > 2 and "time" in objs:                  # the time / first-other trade-off, coloured
        others = [i for i, o in enumerate(objs) if o != "time"]
        ij, ci = [objs.index("time"), others[0]], others[1]
    else:
        ij = list(range(min(2, m)))
        ci = 2 if m > 2 else None
    if len(F) and len(ij) == 2:
        a, b = ij
        if ci is not None:
            sc = ax.scatter(F[:, a], F[:, b], c=F[:, ci], cmap="viridis", s=18, label="Pareto front")
            fig.colorbar(sc, ax=ax, label=_NAMES[objs[ci]])
            ax.set_yscale("log")
        else:
            ax.scatter(F[:, a], F[:, b], s=18, color="tab:blue", label="Pareto front")
        if opt is not None:
            fb = opt.F_before
            span = np.ptp(F[:, [a, b]], axis=0) + 1e-12
            far = np.any((fb[[a, b]] - F[:, [a, b]].max(axis=0)) > 2 * span)
            if far:       # keep the front readable; name the before point instead
                ax.plot([], [], "x", color="tab:red", ms=9, mew=2,
                        label=f"before (off scale): {fb[a]:.4g}, {fb[b]:.4g}")
            else:
                ax.plot(fb[a], fb[b], "x", color="tab:red", ms=9, mew=2, label="chord-length (before)")
        if result.chosen >= 0:
            ax.plot(F[result.chosen, a], F[result.chosen, b], "*", color="gold", mec="k", ms=15,
                    label="chosen")
        ax.set_xlabel(_NAMES[objs[a]])
        ax.set_ylabel(_NAMES[objs[b]])
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no Pareto front", ha="center", va="center", transform=ax.transAxes)
    ax.set_title("final Pareto front")
    ax.grid(alpha=0.3)
    fig.suptitle("NSGA-II over the knot intervals (cf. paper Fig. 11)")
    return _save(fig, path)


def _before_after(result, path, which: int, name: str, unit: str, fig_no: int, note: str = "") -> Path:
    """Joint accelerations (which = 3) or jerks (4) after, and each before at the same T
    (result.befores: uniform, chord-length, centripetal knots) with the peak reductions."""
    n = result.q.shape[1]
    fig = _figure(figsize=(8.5, 2.2 * n + 1.0), layout="constrained")
    axes = _joint_axes(fig, n)
    after = result.qdd if which == 3 else result.qddd
    attr = "peak_acceleration" if which == 3 else "peak_jerk"
    befores = {k: result.befores[k] for k in BEFORES if k in result.befores} or {"chord": None}
    curves = {k: _before(result, spline=None if b is None else b.spline) for k, b in befores.items()}
    peak_after = getattr(result.after, attr)
    for j, ax in enumerate(axes):
        for k, c in curves.items():
            ax.plot(c[0], c[which][:, j], label=f"before: {LABELS[k]}", **_BEFORE_STYLES[k])
        ax.plot(result.t, after[:, j], label="after (NSGA-II)" if result.chosen >= 0 else "after (chord-length)",
                **_AFTER)
        red = [f"{float(reduction(getattr(b.metrics, attr)[j], peak_after[j])):.1f}% vs {k}"
               for k, b in befores.items() if b is not None]
        ax.set_ylabel(f"joint {j + 1} ({unit})")
        ax.set_title(f"joint {j + 1}: peak |{name}| reduced by " + ", ".join(red), fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=7)
    axes[-1].set_xlabel(f"time (s); every before at T = {result.duration_before:.3f} s, "
                        f"after at T = {result.duration:.3f} s")
    fig.suptitle(f"Joint {name} before and after optimisation (cf. paper Fig. {fig_no})" + (f"\n{note}" if note else ""),
                 fontsize=10)
    return _save(fig, path)


def write_plots(result, directory, note: str = "") -> list[Path]:
    """Write fit.png, objectives.png (only when NSGA-II ran), acceleration.png and jerk.png
    into directory; returns the paths written. note: a line added to the captions of the
    before/after figures (e.g. about the path they show)."""
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise TrajectoryError(f"{d}: cannot create plot directory ({e.strerror})") from None
    out = [plot_fit(result, d / "fit.png")]
    if result.optimization is not None:
        out.append(plot_objectives(result, d / "objectives.png"))
    out.append(_before_after(result, d / "acceleration.png", 3, "acceleration", "rad/s²", 12, note))
    out.append(_before_after(result, d / "jerk.png", 4, "jerk", "rad/s³", 13, note))
    return out


def plot_planner_boxes(out: dict, path) -> Path:
    """Box plots per scene family (columns) of planning time (log scale) and TCP path
    length (rows), one box per planner over the scenes it solved, its success rate
    beneath (as OMPL's Planner Arena shows a benchmark); ``out`` is run_bench's result."""
    planners, fams = out["planners"], [f for f in out["families"] if f != "all"]
    fig = _figure(figsize=(2.3 * len(fams) + 1.0, 6.4))
    axes = np.atleast_2d(fig.subplots(2, len(fams), squeeze=False))
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    for c, fam in enumerate(fams):
        rows = [r for r in out["scenes"] if r["family"] == fam]
        for r_i, (key, scale, label) in enumerate((("time_s", 1e3, "time (ms)"), ("tcp_length_m", 1.0, "TCP path (m)"))):
            ax = axes[r_i, c]
            data = [[r[p][key] * scale for r in rows if r[p]["ok"]] or [np.nan] for p in planners]
            bp = ax.boxplot(data, patch_artist=True, widths=0.6, showfliers=True, flierprops=dict(markersize=2))
            for patch, col in zip(bp["boxes"], colours):
                patch.set_facecolor(col)
                patch.set_alpha(0.55)
            ax.set_xticks(range(1, len(planners) + 1))
            succ = [out["families"][fam][p]["success"] for p in planners]
            ax.set_xticklabels([f"{p}\n{100 * s:.0f}%" if r_i else p for p, s in zip(planners, succ)], fontsize=7)
            if key == "time_s":
                ax.set_yscale("log")
                ax.set_title(f"{fam} ({len(rows)})", fontsize=9)
            if c == 0:
                ax.set_ylabel(label)
            ax.tick_params(axis="y", labelsize=7)
            ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{out['robot']}: planners on scene families (success rate under the boxes)", fontsize=10)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.1, top=0.9, wspace=0.35, hspace=0.25)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, path)
