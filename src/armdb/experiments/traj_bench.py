"""Benchmark: NSGA-II on the paper's Table 4 path (``run``; scripts/bench_traj prints it).

Prints population, generations, the wall time of the whole optimisation (median of 3
runs), the time of one vectorised population evaluation (median), and the per-joint
peak acceleration and jerk reductions of the planned trajectory (plan_trajectory: knee
point, final check) against each "before" at the same T (uniform, chord-length and
centripetal knots) beside the paper's, for Table 4 as printed and with its row 15
corrected (paper.TABLE4_NOTE); then the three-objective (time, jerk, energy) run; then
today's NSGA-II (query_bench.TODAY: pymoo, numpy evaluation, 40 x 60) against the
default one on the same path: CPU medians, their ratio and the hypervolume ratio.
``--plots DIR`` writes the Figs. 12-13 of both into DIR/table4 and DIR/table4_corrected.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np
import pymoo

from ..model.robot import load_robot
from ..settings import DEFAULT_GENERATIONS, DEFAULT_POP, TrajectorySettings
from ..traj import bspline as bs
from ..traj import limits as L
from ..traj import nsga2 as N2
from ..traj import plan_trajectory
from ..traj.befores import BEFORES, LABELS, reduction
from .query_bench import SEARCH_KEYS, TODAY
from ..traj.optimize import KnotProblem, initial_population, optimize_knots
from ..viz.plots import write_plots
from .paper import PAPER_ACC_REDUCTION_PCT, PAPER_JERK_REDUCTION_PCT, TABLE4_DEG, TABLE4_NOTE, table4_rad


def _reductions(robot, P, opt, chord, T_ref):
    i = int(opt.order[0])
    after = L.metrics_of(robot, bs.fit(P, opt.U[i]), float(opt.T[i]))
    before = L.metrics_of(robot, chord, T_ref)
    return before, after, reduction(before.peak_acceleration, after.peak_acceleration), \
        reduction(before.peak_jerk, after.peak_jerk)


def reduction_rows(result) -> list[str]:
    """Per joint: peak acceleration and jerk reductions against each before, and the paper's."""
    kinds = [k for k in BEFORES if k in result.befores]
    short = {"uniform": "unif.", "chord": "chord", "centripetal": "centr."}
    cols = "".join(f"{short[k]:>8}" for k in kinds) + f"{'paper':>8}"
    width = 8 * (len(kinds) + 1)
    out = [f"  {'joint':>5}  {'peak acc reduction % vs':<{width}}    {'peak jerk reduction % vs':<{width}}",
           f"  {'':>5}  {cols}    {cols}"]
    a, b = result.after, result.befores
    for j in range(len(a.peak_jerk)):
        ra = [float(reduction(b[k].metrics.peak_acceleration[j], a.peak_acceleration[j])) for k in kinds]
        rj = [float(reduction(b[k].metrics.peak_jerk[j], a.peak_jerk[j])) for k in kinds]
        out.append(f"  {j + 1:>5}  " + "".join(f"{v:8.1f}" for v in ra + [PAPER_ACC_REDUCTION_PCT[j]]) +
                   "    " + "".join(f"{v:8.1f}" for v in rj + [PAPER_JERK_REDUCTION_PCT[j]]))
    out.append(f"  (every before at T = {result.duration_before:.3f} s; " + ", ".join(
        f"{LABELS[k]} {'within' if b[k].within_limits else 'beyond'} the limits" for k in kinds) + ")")
    return out


def against_today(robot, P, T_ref, runs, seed) -> list[str]:
    """Today's NSGA-II settings against the defaults on one path, seeds seed .. seed+runs-1
    each: CPU medians, and the hypervolumes of all the fronts measured with one reference
    (every front normalised by the ideal and nadir points of their union, 1.1 each)."""
    today = {k: v for k, v in TODAY.items() if k in SEARCH_KEYS}
    cpu = {"today": [], "default": []}
    fronts = {"today": [], "default": []}
    gens = {}
    for s in range(seed, seed + runs):
        for label, kw in (("today", today), ("default", {})):
            c = time.process_time()
            r = optimize_knots(robot, P, T_ref, seed=s, **kw)
            cpu[label].append(time.process_time() - c)
            fronts[label].append(r.F)
            gens[label] = r.n_gen
    union = np.concatenate(fronts["today"] + fronts["default"])
    ideal, nadir = union.min(axis=0), union.max(axis=0)
    hv = {k: [N2.normalised_hv(F, ideal, nadir) for F in v] for k, v in fronts.items()}
    mt, md = statistics.median(cpu["today"]), statistics.median(cpu["default"])
    ht, hd = statistics.median(hv["today"]), statistics.median(hv["default"])
    return [f"today's NSGA-II ({', '.join(f'{k} {v}' for k, v in today.items())}) against the defaults, "
            f"seeds {seed}..{seed + runs - 1}, load {os.getloadavg()[0]:.1f}",
            f"  CPU median: today {1e3 * mt:.1f} ms ({gens['today']} generations), default {1e3 * md:.1f} ms "
            f"({gens['default']} generations): {mt / md:.1f}x",
            f"  hypervolume, one reference for all fronts: median default / median today {hd / ht:.4f} "
            f"(today {min(hv['today']) / ht:.3f}..{max(hv['today']) / ht:.3f}, default "
            f"{min(hv['default']) / ht:.3f}..{max(hv['default']) / ht:.3f} of today's median)"]


def paper_paths(robot, pop_size, generations, seed, plots=None) -> list[str]:
    """Reductions of the planned trajectory on Table 4 as printed and corrected."""
    out = []
    for corrected, name in ((False, "table4"), (True, "table4_corrected")):
        settings = TrajectorySettings(pop_size=pop_size, generations=generations)
        r = plan_trajectory(robot, table4_rad(corrected), settings, seed=seed)
        what = "row 15 corrected to (50 -40 -20 -20 -20)" if corrected else "as printed (row 15 = (90 -40 -20 -20 -20))"
        out += [f"Table 4 path {what}: T = {r.duration:.3f} s, f1 {r.before.f1:.4f} -> {r.after.f1:.4f} "
                f"(chord-length), {r.befores['uniform'].metrics.f1:.4f} -> {r.after.f1:.4f} (uniform)"]
        out += reduction_rows(r) + [""]
        if plots:
            note = ("Table 4 path, row 15 corrected to (50 -40 -20 -20 -20)" if corrected else
                    "Table 4 path as printed; " + TABLE4_NOTE.split("; ")[0])
            write_plots(r, os.path.join(plots, name), note=note)
    return out


def run(pop_size=DEFAULT_POP, generations=DEFAULT_GENERATIONS, runs=3, seed=0, plots=None) -> str:
    robot = load_robot()
    P = np.radians(TABLE4_DEG)
    chord = bs.fit(P)
    T_ref = L.DEFAULT_SLACK * L.min_duration(robot, chord)
    out = [f"armdb trajectory bench: NSGA-II over the knot intervals, paper Table 4 path ({len(P)} waypoints)",
           f"machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
           f"python {platform.python_version()}, numpy {np.__version__}, pymoo {pymoo.__version__}",
           f"duration T = {L.DEFAULT_SLACK} x shortest feasible chord-length T = {T_ref:.3f} s",
           ""]

    prob = KnotProblem(robot, P, T_ref)
    X = initial_population(prob, pop_size, seed)
    prob.evaluate_batch(X)
    ev = []
    for _ in range(21):
        t0 = time.perf_counter()
        prob.evaluate_batch(X)
        ev.append(time.perf_counter() - t0)
    out += against_today(robot, P, T_ref, runs, seed) + [""]
    walls, opt = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        opt = optimize_knots(robot, P, T_ref, pop_size=pop_size, generations=generations, seed=seed)
        walls.append(time.perf_counter() - t0)
    before, after, _, _ = _reductions(robot, P, opt, chord, T_ref)
    out += ["two objectives (f1 jerk, f2 acceleration), T fixed",
            f"  population {pop_size}, generations {generations}, evaluations {opt.n_eval}, seed {seed}",
            f"  wall time, whole optimisation, median of {runs}: {statistics.median(walls):.3f} s "
            f"(runs: {', '.join(f'{w:.3f}' for w in walls)}; target <= 2 s)",
            f"  one population evaluation ({pop_size} individuals, {prob.S} samples per span), median of "
            f"{len(ev)}: {1e3 * statistics.median(ev):.2f} ms",
            f"  Pareto front: {len(opt.F)} solutions; chosen: knee point",
            f"  f1 sum RMS jerk (rad/s^3):         {before.f1:.4f} -> {after.f1:.4f}  (chord-length before)",
            f"  f2 sum RMS acceleration (rad/s^2): {before.f2:.4f} -> {after.f2:.4f}",
            f"  energy int sum|tau*omega| dt (J):  {before.energy:.3f} -> {after.energy:.3f}",
            "",
            f"planned trajectories (plan_trajectory, knee point), reductions against each before; {TABLE4_NOTE}",
            ""]
    out += paper_paths(robot, pop_size, generations, seed, plots)

    t0 = time.perf_counter()
    opt3 = optimize_knots(robot, P, T_ref, objectives=("time", "jerk", "energy"), pop_size=pop_size,
                          generations=generations, seed=seed)
    w3 = time.perf_counter() - t0
    b3, a3, ra3, rj3 = _reductions(robot, P, opt3, chord, T_ref)
    out += ["three objectives (time, jerk, energy), T a decision variable",
            f"  population {pop_size}, generations {generations}: wall {w3:.3f} s, front {len(opt3.F)} solutions, "
            f"T on the front {opt3.T.min():.2f} .. {opt3.T.max():.2f} s",
            f"  knee point: T {T_ref:.3f} -> {a3.duration:.3f} s, f1 {b3.f1:.4f} -> {a3.f1:.4f}, "
            f"f2 {b3.f2:.4f} -> {a3.f2:.4f}, energy {b3.energy:.3f} -> {a3.energy:.3f} J",
            f"  peak acc reduction % vs chord-length at {T_ref:.3f} s:  {' '.join(f'{v:6.1f}' for v in ra3)}",
            f"  peak jerk reduction % vs chord-length at {T_ref:.3f} s: {' '.join(f'{v:6.1f}' for v in rj3)}"]
    return "\n".join(out)
