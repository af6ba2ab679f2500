"""The paper's Table 6 experiment: 3-2 split planner vs grid RRT on random scenes.

Each scene has one cube and one sphere of random size (or ``pairs`` of each) and random
feasible start and end points (see ``random_scene``). Every planner gets the same scene,
CSpace (extracted once) and Step 1; times are per planner call on the extracted CSpace
(``total``: Step 1 + search + exact validation) and without the shared Step 1
(``search``), after one untimed warm-up run of each planner. The path-length ratio is the
TCP path length of a baseline (RRT, OMPL's RRTConnect) over the 3-2 split's, on the scenes
both solve (the paper's Figure 9 measure). The grid planners' paths are not shortcut
(``PAPER_METHOD``: options.shortcut false unless ``--option shortcut=true``), so the 100
Table 6 paths are the paper's method's.
"""

from __future__ import annotations

import time

import numpy as np

from ..cspace.exact import Checker, scene_checker
from ..errors import ArmdbError
from ..pipeline import plan_path
from ..plan import registry
from ..plan.ik import resolve_endpoint
from ..scene import check_scene, grown, parse_scene
from ..settings import DEFAULT_MARGIN_M, Settings

CUBE_EDGE = (0.05, 0.15)       # m
SPHERE_RADIUS = (0.03, 0.08)   # m
MIN_START_GOAL = 0.3           # m between start and goal positions
PAPER_METHOD = {"shortcut": False}   # the paper's planners: their grid paths as validated, not shortcut


def _random_config(robot, rng):
    while True:
        q = robot.lower + (robot.upper - robot.lower) * rng.random(robot.dof)
        p = robot.tcp(q)
        if p[2] >= 0.03 and np.hypot(p[0], p[1]) >= 0.2:
            return q, p


def _r4(x):
    return [round(float(v), 4) for v in x]


def random_scene(robot, db, rng, index: int = 0, max_tries: int = 500, pairs: int = 1, margin: float = DEFAULT_MARGIN_M,
                 collision_check: str = "certified"):
    """(scene, cspace) of a random feasible scene.

    Start and end are the TCP positions of two random configurations (z >= 3 cm, >= 20 cm
    from the base axis, >= MIN_START_GOAL apart). ``pairs`` cubes and as many spheres (the
    paper: one of each) are centred on the TCP's path of the straight joint motion between
    those configurations (at random fractions 0.25-0.75, shifted by up to 3 cm), so that a
    scene needs avoidance rather than being solved by the straight move. A scene is kept
    when Step 1 succeeds for both ends (collision-free IK solutions that snap to free grid
    points). With a ``margin`` (m) the CSpace and that check use the grown obstacles
    (the snapping edges keep the margin; collision_check: how they are checked).
    """
    for _ in range(max_tries):
        qa, pa = _random_config(robot, rng)
        qb, pb = _random_config(robot, rng)
        if np.linalg.norm(pa - pb) < MIN_START_GOAL:
            continue
        obstacles = []
        for _k in range(pairs):
            t = rng.uniform(0.25, 0.75, size=2)
            c = [robot.tcp(qa + ti * (qb - qa)) + rng.uniform(-0.03, 0.03, 3) for ti in t]
            obstacles += [{"type": "box", "center": _r4(c[0]), "size": round(float(rng.uniform(*CUBE_EDGE)), 4)},
                          {"type": "sphere", "center": _r4(c[1]),
                           "radius": round(float(rng.uniform(*SPHERE_RADIUS)), 4)}]
        data = {"name": f"random-{index}", "obstacles": obstacles,
                "start": {"position": _r4(pa)}, "goal": {"position": _r4(pb)}}
        scene = parse_scene(data, data["name"])
        try:
            check_scene(robot, scene)
        except ArmdbError:
            continue
        cspace = db.extract(grown(scene.obstacles, margin))
        checker = Checker(robot, scene.obstacles, margin=margin, mode=collision_check)
        try:
            resolve_endpoint(robot, cspace.grid, cspace.blocked, checker, scene.start, "start")
            resolve_endpoint(robot, cspace.grid, cspace.blocked, checker, scene.goal, "goal")
        except ArmdbError:
            continue
        return scene, cspace
    raise ArmdbError("could not make a feasible random scene")


def run_compare(robot, db, n_scenes: int = 100, seed: int = 0, planners=(registry.DEFAULT, registry.PAPER_BASELINE),
                progress=None, pairs: int = 1, options: dict | None = None) -> dict:
    """Run the experiment; returns a JSON-ready dict (``summary`` per planner, ``scenes``).
    options: planner options (scene options) for every scene and planner, over
    PAPER_METHOD (the shortcut stage off unless options turn it on)."""
    options = dict(options or {})
    plan_options = {**PAPER_METHOD, **options}
    check = Settings.build(plan_options).check
    margin = check.margin_m
    rng = np.random.default_rng(seed)
    rows = []

    def checker(scene):
        return scene_checker(robot, scene.obstacles, check)

    for i in range(n_scenes):
        scene, cspace = random_scene(robot, db, rng, i, pairs=pairs, margin=margin,
                                     collision_check=check.mode)
        row = {"scene": scene.raw}
        if i == 0:      # warm-up, untimed: one-time imports and caches are not a planner's cost
            for pl in planners:
                try:
                    plan_path(robot, cspace, scene, plan_options, planner=pl, seed=seed, checker=checker(scene))
                except ArmdbError:
                    pass
        for pl in planners:
            ch = checker(scene)
            t = time.perf_counter()
            try:
                res = plan_path(robot, cspace, scene, plan_options, planner=pl, seed=seed + i, checker=ch)
                dt = time.perf_counter() - t
                row[pl] = {"ok": True, "time_s": dt, "search_s": dt - res.timings.get("ik", 0.0),
                           "stages_s": {k: v for k, v in res.timings.items() if k not in ("total", "extract")},
                           "ee_length_m": res.ee_length, "points": len(res.waypoints_rad),
                           "waypoints_deg": np.degrees(res.waypoints_rad).round(9).tolist(),
                           "n_checks": res.n_checks, "rounds": res.rounds}
                if "iterations" in res.info:
                    row[pl]["iterations"] = int(sum(res.info["iterations"]))
            except ArmdbError as e:
                row[pl] = {"ok": False, "time_s": time.perf_counter() - t, "error": str(e)}
        rows.append(row)
        if progress:
            progress(i + 1, n_scenes)
    out = summarize(rows, planners, seed)
    out["pairs"] = int(pairs)
    out["options"] = options
    return out


def _mean(rows, key):
    v = [x[key] for x in rows if key in x]
    return float(np.mean(v)) if v else None


def _mean_stages(rows):
    """Mean time (s) of each stage a planner reports, and ``other``: the rest of its time."""
    rows = [x for x in rows if "stages_s" in x]
    if not rows:
        return None
    names = list(dict.fromkeys(k for x in rows for k in x["stages_s"]))
    out = {k: float(np.mean([x["stages_s"].get(k, 0.0) for x in rows])) for k in names}
    out["other"] = float(np.mean([x["time_s"] - sum(x["stages_s"].values()) for x in rows]))
    return out


def summarize(rows, planners, seed) -> dict:
    summary = {}
    for pl in planners:
        r = [row[pl] for row in rows]
        ok = [x for x in r if x["ok"]]
        t = np.array([x["time_s"] for x in ok]) if ok else np.zeros(0)
        s = np.array([x["search_s"] for x in ok]) if ok else np.zeros(0)
        summary[pl] = {
            "success_rate": len(ok) / max(len(r), 1),
            "mean_time_s": float(t.mean()) if len(t) else None,
            "median_time_s": float(np.median(t)) if len(t) else None,
            "mean_search_s": float(s.mean()) if len(s) else None,
            "median_search_s": float(np.median(s)) if len(s) else None,
            "p90_search_s": float(np.percentile(s, 90)) if len(s) else None,
            "max_search_s": float(s.max()) if len(s) else None,
            "mean_points": float(np.mean([x["points"] for x in ok])) if ok else None,
            "mean_stages_s": _mean_stages(ok),
            "mean_checks": _mean(ok, "n_checks"),
            "mean_rounds": _mean(ok, "rounds"),
        }
        if ok and all("iterations" in x for x in ok):
            summary[pl]["mean_iterations"] = _mean(ok, "iterations")
            summary[pl]["median_iterations"] = float(np.median([x["iterations"] for x in ok]))
    out = {"format": "armdb.compare/1", "seed": seed, "n_scenes": len(rows), "summary": summary, "scenes": rows}
    out["vs_split"] = {}
    ref = registry.DEFAULT
    for pl in planners:
        if pl == ref or ref not in planners:
            continue
        both = [row for row in rows if row[ref]["ok"] and row[pl]["ok"] and row[ref]["ee_length_m"] > 0]
        ratio = np.array([row[pl]["ee_length_m"] / row[ref]["ee_length_m"] for row in both])
        ms, mp = summary[ref]["mean_time_s"], summary[pl]["mean_time_s"]
        ss, sp_ = summary[ref]["mean_search_s"], summary[pl]["mean_search_s"]
        out["vs_split"][pl] = {
            "length_ratio": {"mean": float(ratio.mean()) if len(ratio) else None,
                             "median": float(np.median(ratio)) if len(ratio) else None, "n": int(len(ratio))},
            "speedup_mean_time": (mp / ms) if ms and mp else None,
            "speedup_mean_search": (sp_ / ss) if ss and sp_ else None}
    if registry.PAPER_BASELINE in out["vs_split"]:         # the paper's Table 6 figures
        v = out["vs_split"][registry.PAPER_BASELINE]
        out["length_ratio_rrt_over_split"] = v["length_ratio"]
        out["speedup_mean_time"], out["speedup_mean_search"] = v["speedup_mean_time"], v["speedup_mean_search"]
    return out


def _title(pl: str) -> str:
    return registry.PLANNERS[pl].title if pl in registry.PLANNERS else pl


def _short(pl: str) -> str:
    return registry.PLANNERS[pl].short if pl in registry.PLANNERS else pl


def format_compare(out: dict) -> str:
    k = out.get("pairs", 1)
    what = "one cube, one sphere" if k == 1 else f"{k} cubes, {k} spheres"
    opts = out.get("options") or {}
    with_opts = "; options " + ", ".join(f"{k}={v}" for k, v in opts.items()) if opts else ""
    lines = [f"{out['n_scenes']} random scenes ({what}), seed {out['seed']}{with_opts}; "
             "search = without the shared Step 1",
             f"{'':24}{'mean time':>12}{'median':>10}{'search':>10}{'p90':>10}{'max':>10}{'success':>9}{'points':>8}"]
    for pl, s in out["summary"].items():
        f = (lambda x: f"{x * 1e3:7.2f} ms" if x is not None else "      -   ")
        lines.append(f"{_title(pl):24}{f(s['mean_time_s']):>12}{f(s['median_time_s']):>10}"
                     f"{f(s['mean_search_s']):>10}{f(s.get('p90_search_s')):>10}{f(s.get('max_search_s')):>10}"
                     f"{s['success_rate'] * 100:8.0f}%"
                     f"{(s['mean_points'] or 0):8.1f}")
    for pl, s in out["summary"].items():
        st = s.get("mean_stages_s")
        if st:
            parts = ", ".join(f"{k} {v * 1e3:.2f}" for k, v in st.items())
            extra = (f"; iterations median {s['median_iterations']:.0f}, mean {s['mean_iterations']:.0f}"
                     if s.get("mean_iterations") is not None else "")
            lines.append(f"  {_short(pl)} stages (mean ms): {parts}; {s['mean_checks']:.0f} exact checks, "
                         f"{s['mean_rounds']:.2f} rounds{extra}")
    for pl, v in out.get("vs_split", {}).items():
        r, name, ref = v["length_ratio"], _short(pl), _short(registry.DEFAULT)
        if r["mean"] is not None:
            lines.append(f"end-effector path length ratio {name} / {ref}: mean {r['mean']:.3f}, "
                         f"median {r['median']:.3f} (over {r['n']} scenes both solved)")
        if v["speedup_mean_time"] and v["speedup_mean_search"]:
            lines.append(f"mean time {name} / {ref}: {v['speedup_mean_time']:.2f} "
                         f"({v['speedup_mean_search']:.2f} without the shared Step 1; > 1: the {ref} is faster)")
    return "\n".join(lines)
