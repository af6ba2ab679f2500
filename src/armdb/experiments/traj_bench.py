"""Benchmark: NSGA-II on the paper's Table 4 path (``run``; scripts/bench_traj prints it).

Prints population, generations, the wall time of the whole optimisation (median of 3
runs), the time of one vectorised population evaluation (median), and the per-joint
peak acceleration and jerk reductions beside the paper's, then the same for the
three-objective (time, jerk, energy) run with the mechanical energy from the dynamics.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np
import pymoo

from ..model.robot import load_robot
from ..settings import DEFAULT_GENERATIONS, DEFAULT_POP
from ..traj import bspline as bs
from ..traj import limits as L
from ..traj.optimize import KnotProblem, initial_population, optimize_knots
from .paper import PAPER_ACC_REDUCTION_PCT, PAPER_JERK_REDUCTION_PCT, TABLE4_DEG


def _reductions(robot, P, opt, chord, T_ref):
    i = int(opt.order[0])
    after = L.metrics_of(robot, bs.fit(P, opt.U[i]), float(opt.T[i]))
    before = L.metrics_of(robot, chord, T_ref)
    ra = 100 * (before.peak_acceleration - after.peak_acceleration) / before.peak_acceleration
    rj = 100 * (before.peak_jerk - after.peak_jerk) / before.peak_jerk
    return before, after, ra, rj


def run(pop_size=DEFAULT_POP, generations=DEFAULT_GENERATIONS, runs=3, seed=0) -> str:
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
    walls, opt = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        opt = optimize_knots(robot, P, T_ref, pop_size=pop_size, generations=generations, seed=seed)
        walls.append(time.perf_counter() - t0)
    before, after, ra, rj = _reductions(robot, P, opt, chord, T_ref)
    out += ["two objectives (f1 jerk, f2 acceleration), T fixed",
            f"  population {pop_size}, generations {generations}, evaluations {opt.n_eval}, seed {seed}",
            f"  wall time, whole optimisation, median of {runs}: {statistics.median(walls):.3f} s "
            f"(runs: {', '.join(f'{w:.3f}' for w in walls)}; target <= 2 s)",
            f"  one population evaluation ({pop_size} individuals, {prob.S} samples per span), median of "
            f"{len(ev)}: {1e3 * statistics.median(ev):.2f} ms",
            f"  Pareto front: {len(opt.F)} solutions; chosen: knee point",
            "",
            "  joint   peak acc reduction %      peak jerk reduction %",
            "          armdb      paper          armdb      paper"]
    for j in range(len(ra)):
        out.append(f"  {j + 1:>5}   {ra[j]:6.1f}     {PAPER_ACC_REDUCTION_PCT[j]:6.1f}          "
                   f"{rj[j]:6.1f}     {PAPER_JERK_REDUCTION_PCT[j]:6.1f}")
    out += ["",
            f"  f1 sum RMS jerk (rad/s^3):         {before.f1:.4f} -> {after.f1:.4f}",
            f"  f2 sum RMS acceleration (rad/s^2): {before.f2:.4f} -> {after.f2:.4f}",
            f"  energy int sum|tau*omega| dt (J):  {before.energy:.3f} -> {after.energy:.3f}",
            ""]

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
            f"  peak acc reduction %:  {' '.join(f'{v:6.1f}' for v in ra3)}",
            f"  peak jerk reduction %: {' '.join(f'{v:6.1f}' for v in rj3)}"]
    return "\n".join(out)

