"""Whole-query benchmark (issue 17, part 2): ``armdb query`` with the optimized trajectory
under today's trajectory settings (TODAY: pymoo's NSGA2, numpy evaluation, 40 x 60, no
early stop, no warm start) and under the defaults, in one run (``run``;
scripts/bench_query_full prints it).

1. In process: ``pipeline.query`` of every scene (the paper's five, random Table 6
   scenes made like experiments.compare's) under both settings, alternating per scene;
   wall and CPU time, and the stage split.
2. The Pareto fronts: on each scene's final waypoints and T (the default run's), today's
   NSGA-II against the default one. The hypervolume ratio default / today uses one
   reference point per scene: both fronts are normalised by the ideal and nadir points of
   their union and measured to 1.1 in every objective (nsga2.normalised_hv).
3. Fresh processes: ``armdb query SCENE`` on the paper's scenes, median wall time.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import ArmdbError
from ..model.robot import load_robot
from ..pipeline import PATH_STAGES, DatabaseSource, QueryRequest, open_database, query
from ..scene import load_scene
from ..traj import nsga2 as N2
from ..traj.optimize import optimize_knots
from .compare import random_scene

TODAY = {"nsga2": "pymoo", "evaluation": "numpy", "warm_start": False, "stop_window": 0, "pop_size": 40,
         "generations": 60, "repair_first": False}
SEARCH_KEYS = ("nsga2", "evaluation", "warm_start", "stop_window", "stop_tol", "pop_size", "generations")
SCENES_DIR = Path(__file__).resolve().parents[3] / "examples" / "scenes"


def bench_scenes(robot, db, n_random: int, seed: int) -> list[tuple[str, str, object]]:
    """(set, name, scene or scene file) of the paper's five scenes and n_random Table 6 scenes."""
    out = [("paper", p.stem, str(p)) for p in sorted(SCENES_DIR.glob("paper_*.yaml"))]
    rng = np.random.default_rng(seed)
    for i in range(n_random):
        sc, _ = random_scene(robot, db, rng, i)
        out.append(("table6", sc.name, sc))
    return out


def timed_query(scene, db, robot, options: dict) -> dict:
    """One in-process query: wall and CPU seconds, stage timings, the trajectory (or the error)."""
    t, c = time.perf_counter(), time.process_time()
    try:
        q = query(scene, QueryRequest(options=options, database=DatabaseSource(db=db)), robot=robot)
    except ArmdbError as e:
        return {"wall": time.perf_counter() - t, "cpu": time.process_time() - c, "error": str(e)}
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    tm = dict(q.summary["timings"])
    return {"wall": wall, "cpu": cpu, "timings": tm, "traj": q.trajectory, "error": None}


def hv_ratio(robot, tr, new_options: dict) -> tuple[float, float] | None:
    """(today's HV, the default's HV) on tr's final waypoints and T, normalised together;
    None when that round did not optimise or a front is empty."""
    opt = tr.optimization
    if opt is None:
        return None
    search = {k: v for k, v in TODAY.items() if k in SEARCH_KEYS}
    today = optimize_knots(robot, tr.waypoints, tr.duration_before, objectives=tr.objectives, **search).F
    if not (len(today) and len(opt.F)):
        return None
    return hv_pair(today, opt.F)


def hv_pair(today, mine) -> tuple[float, float]:
    """Hypervolumes of two fronts with one reference: both normalised by the ideal and nadir
    points of their union, reference nsga2.HV_REFERENCE in every objective."""
    both = np.concatenate([today, mine])
    ideal, nadir = both.min(axis=0), both.max(axis=0)
    return N2.normalised_hv(today, ideal, nadir), N2.normalised_hv(mine, ideal, nadir)


def fresh_process(files, options: dict, repeat: int) -> list[float]:
    """Wall seconds of `armdb query FILE` in a new process, repeat x every file."""
    exe = Path(sys.executable).with_name("armdb")
    flags = [a for k, v in options.items() for a in ("--option", f"{k}={str(v).lower()}")]
    out = []
    for _ in range(repeat):
        for f in files:
            t = time.perf_counter()
            subprocess.run([str(exe), "query", f, *flags], check=True, capture_output=True, env=os.environ.copy())
            out.append(time.perf_counter() - t)
    return out


def _stage_row(r: dict) -> dict:
    tm = r["timings"]
    row = {"path": sum(tm.get(k, 0.0) for k in PATH_STAGES)}
    for k in ("duration", "optimize", "check", "metrics", "clearance"):
        row[k] = tm.get(k, 0.0)
    row["optimize"] += tm.get("optimize_rejected", 0.0)
    row["rest"] = r["wall"] - sum(row.values())
    return row


def _pct(v, q):
    return float(np.percentile(v, q)) if len(v) else float("nan")


def _set_lines(name: str, rows: dict) -> list[str]:
    """Median/p90 wall, median CPU and the median stage split of one scene set, per setting."""
    out = []
    for label, rs in rows.items():
        ok = [r for r in rs if r["error"] is None]
        wall = [r["wall"] for r in ok]
        split = [_stage_row(r) for r in ok]
        stages = "  ".join(f"{k} {1e3 * statistics.median([s[k] for s in split]):.0f}" for k in split[0]) if split else ""
        out.append(f"  {label:<8} {name:<7} {len(ok):>3}/{len(rs):<3} wall median {1e3 * _pct(wall, 50):7.1f} ms  "
                   f"p90 {1e3 * _pct(wall, 90):7.1f}  max {1e3 * max(wall, default=float('nan')):7.1f}  "
                   f"cpu median {1e3 * _pct([r['cpu'] for r in ok], 50):7.1f}   stages (median ms): {stages}")
    return out


def _hv_lines(name: str, pairs: list) -> list[str]:
    r = np.array([b / a for a, b in pairs if a > 0])
    if not len(r):
        return [f"  {name:<7} no scene with two fronts"]
    worst = np.argsort(r)[:3]
    return [f"  {name:<7} {len(r)} scenes: HV default / today median {np.median(r):.4f}, p10 {_pct(r, 10):.4f}, "
            f"worst {r.min():.4f} (three lowest: {', '.join(f'{r[i]:.4f}' for i in worst)}); "
            f">= 0.99 in {int((r >= 0.99).sum())}"]


def run(n_random: int = 100, seed: int = 0, repeat_fresh: int = 3, options: dict | None = None) -> str:
    robot = load_robot()
    new = dict(options or {})
    db, _ = open_database(robot)
    lines = [f"# scripts/bench_query_full --scenes {n_random} --seed {seed}  ({time.strftime('%Y-%m-%d %H:%M')}, "
             f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f})",
             f"today: {TODAY}", f"default: {new or 'the option defaults'}"]
    scenes = bench_scenes(robot, db, n_random, seed)
    rows = {s: {"today": [], "default": []} for s in ("paper", "table6")}
    hv = {"paper": [], "table6": []}
    for i, (kind, name, sc) in enumerate(scenes):
        order = (("today", TODAY), ("default", new)) if i % 2 else (("default", new), ("today", TODAY))
        for label, opts in order:
            r = timed_query(sc, db, robot, opts)
            rows[kind][label].append(r)
            if label == "default" and r["error"] is None:
                h = hv_ratio(robot, r["traj"], new)
                if h is not None:
                    hv[kind].append(h)
    db.close()
    lines += ["", "## in process: pipeline.query with the trajectory (path + trajectory + metrics + file content)"]
    for kind in rows:
        lines += _set_lines(kind, rows[kind])
    d = [r["wall"] / t["wall"] for k in rows for r, t in zip(rows[k]["default"], rows[k]["today"])]
    lines += [f"  ratio today / default, per scene: median {1 / statistics.median(d):.1f}x"]
    lines += ["", "## Pareto front hypervolume on the default run's final waypoints and T (one reference per scene)"]
    lines += _hv_lines("paper", hv["paper"]) + _hv_lines("table6", hv["table6"])
    if repeat_fresh > 0:
        files = [sc for kind, _, sc in scenes if kind == "paper"]
        lines += ["", f"## fresh processes: armdb query on the five paper scenes, {repeat_fresh} x each"]
        for label, opts in (("today", TODAY), ("default", new)):
            w = fresh_process(files, opts, repeat_fresh)
            lines.append(f"  {label:<8} wall median {1e3 * statistics.median(w):.0f} ms  (min {1e3 * min(w):.0f}, "
                         f"max {1e3 * max(w):.0f})")
    return "\n".join(lines)
