"""``armdb bench planners``: the grid planners and OMPL's side by side on scene families.

Every planner gets the same scene, the same exact checker (the one ``plan_path`` makes)
and, for the grid planners, one extraction of the scene's C-obstacle, timed once and
added to each grid planner's time. Times are wall times of ``plan_path`` (Step 1,
search, exact validation), after one untimed warm-up of every planner on the first scene.
RRTConnect runs with OMPL's path simplifier and a time limit (``rrtc_time_s``), AORRTC
for its fixed budget (``budget_s``); the grid planners run without the fallback to OMPL
(``fallback: none``), so their successes are their own, and with their paths shortcut
(armdb.plan.shortcut) unless ``shortcut`` is "off"; "both" adds a row ``NAME_noshortcut``
per grid planner, the same planner without it. Every returned path is checked
again by an independent checker (armdb.verify.oracle: pinocchio + coal, every joint
sampled at most 0.5 deg apart); a path it finds in contact counts as a failure and is
reported.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..errors import ArmdbError, SceneError
from ..pipeline import plan_path
from ..pipeline.trajectory import joint_length
from ..plan import registry
from ..scene import grown, load_scene
from ..settings import Settings
from ..verify.oracle import PathOracle

PLANNERS = ("split", "rrt", "ompl", "aorrtc")
FORMAT = "armdb.bench_planners/1"
SHORTCUT_MODES = ("on", "off", "both")
RAW = "_noshortcut"                   # the key suffix of a grid planner's row without the shortcut
ORACLE_STEP_RAD = float(np.radians(0.5))
# "no longer" up to this (m): TCP lengths are summed over samples at most 1 deg apart per edge, so
# the same straight motion split into pieces (the shortcut's) measures up to ~1e-7 m apart
TCP_TOL_M = 1e-6


def family_of(scene) -> str:
    """A benchmark scene's family: its name up to the last '-' (``bookshelf_tall-007``)."""
    name = scene.name or Path(scene.source).stem
    return name.rsplit("-", 1)[0] if "-" in name else name


def scene_files(directory) -> list[Path]:
    d = Path(directory)
    if not d.is_dir():
        raise SceneError(f"{directory}: not a directory of scene files")
    files = sorted(d.glob("*.yaml"))
    if not files:
        raise SceneError(f"{directory}: holds no scene files (*.yaml)")
    return files


def _overrides(planner: str, rrtc_time_s: float, budget_s: float) -> dict:
    return {"split": {"fallback": "none"}, "rrt": {"fallback": "none"},
            "ompl": {"ompl_simplify": True, "ompl_time": rrtc_time_s},
            "aorrtc": {"aorrtc_time": budget_s}}.get(planner, {})


def variants(planners, shortcut: str = "on") -> list[tuple[str, str, dict]]:
    """(row key, planner, options) of every row: each grid planner with the shortcut stage
    on or off, or both (the row without it keyed ``NAME_noshortcut``)."""
    if shortcut not in SHORTCUT_MODES:
        raise ArmdbError(f"shortcut must be one of {', '.join(SHORTCUT_MODES)}, got {shortcut!r}")
    out = []
    for p in planners:
        if not registry.get(p).needs_database:
            out.append((p, p, {}))
            continue
        if shortcut in ("on", "both"):
            out.append((p, p, {"shortcut": True}))
        if shortcut in ("off", "both"):
            out.append((p + RAW if shortcut == "both" else p, p, {"shortcut": False}))
    return out


def label(key: str) -> str:
    """How tables name a row: the planner's short name, ``(no sc)`` without the shortcut."""
    name = key.removesuffix(RAW)
    short = registry.PLANNERS[name].short if name in registry.PLANNERS else name
    return short + (" (no sc)" if key.endswith(RAW) else "")


def _run(robot, cspace, scene, planner, settings, seed, oracle, extract_s) -> dict:
    grid = registry.get(planner).needs_database
    t = time.perf_counter()
    try:
        res = plan_path(robot, cspace if grid else None, scene, settings, planner=planner, seed=seed)
    except ArmdbError as e:
        return {"ok": False, "time_s": time.perf_counter() - t + (extract_s if grid else 0.0), "error": str(e)}
    dt = time.perf_counter() - t + (extract_s if grid else 0.0)
    row = {"ok": True, "time_s": dt, "joint_length_rad": joint_length(res.waypoints_rad),
           "tcp_length_m": float(res.ee_length), "points": int(len(res.waypoints_rad))}
    if oracle is not None:
        bad = oracle.first_contact(res.waypoints_rad, ORACLE_STEP_RAD)
        row["oracle_free"] = bad is None
        if bad is not None:
            row.update(ok=False, error="the independent check finds a contact at q = "
                       f"{np.round(np.degrees(bad), 3).tolist()} deg")
    return row


def run_bench(robot, db, files, planners=PLANNERS, seed: int = 0, rrtc_time_s: float = 1.0,
              budget_s: float = 1.0, independent: bool = True, progress=None, shortcut: str = "on") -> dict:
    """Plan every scene file with every planner (``variants``); JSON-ready rows and
    per-family summary."""
    rows, runs = [], variants(planners, shortcut)
    for i, f in enumerate(files):
        scene = load_scene(f)
        base = Settings.build(scene.options, where=f"{f}: options")
        cspace, extract_s = None, 0.0
        if any(registry.get(p).needs_database for p in planners):
            t = time.perf_counter()
            cspace = db.extract(grown(scene.obstacles, base.check.margin_m))
            extract_s = time.perf_counter() - t
        oracle = PathOracle(robot, scene.obstacles) if independent else None
        row = {"scene": scene.name, "file": str(f), "family": family_of(scene), "extract_s": extract_s}
        for key, p, extra in runs:
            settings = base.with_options(f"{f}: options", **_overrides(p, rrtc_time_s, budget_s), **extra)
            if i == 0:          # warm-up, untimed: one-time imports and caches
                _run(robot, cspace, scene, p, settings, seed, None, 0.0)
            row[key] = _run(robot, cspace, scene, p, settings, seed + i, oracle, extract_s)
        rows.append(row)
        if progress:
            progress(i + 1, len(files))
    keys = [k for k, _, _ in runs]
    out = {"format": FORMAT, "seed": seed, "planners": keys, "shortcut": shortcut, "rrtc_time_s": rrtc_time_s,
           "aorrtc_budget_s": budget_s, "independent_check": bool(independent), "robot": robot.name,
           "families": summarize(rows, keys), "scenes": rows}
    return out


def _stats(v) -> dict:
    v = np.asarray(v, dtype=np.float64)
    if not len(v):
        return {"median": None, "p90": None}
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))}


def _targets(rows, ref="split", base="ompl") -> dict | None:
    """The issue's targets for ``ref`` against ``base`` on these rows."""
    if not rows or ref not in rows[0] or base not in rows[0]:
        return None
    solved_base = [r for r in rows if r[base]["ok"]]
    both = [r for r in solved_base if r[ref]["ok"]]
    share = len(both) / len(solved_base) if solved_base else None
    t_ref = _stats([r[ref]["time_s"] for r in rows if r[ref]["ok"]])["median"]
    t_base = _stats([r[base]["time_s"] for r in solved_base])["median"]
    l_ref = _stats([r[ref]["tcp_length_m"] for r in both])["median"]
    l_base = _stats([r[base]["tcp_length_m"] for r in both])["median"]
    return {"solved_share": share, "solved_share_ok": share is not None and share >= 0.95,
            "median_time_ok": None if t_ref is None or t_base is None else t_ref < t_base,
            "median_tcp_both": [l_ref, l_base],
            "median_tcp_ok": None if l_ref is None or l_base is None else l_ref <= l_base + TCP_TOL_M}


def summarize(rows, planners) -> dict:
    fams = {}
    for fam in list(dict.fromkeys(r["family"] for r in rows)) + ["all"]:
        sub = [r for r in rows if fam in ("all", r["family"])]
        s = {"n": len(sub)}
        for p in planners:
            ok = [r[p] for r in sub if r[p]["ok"]]
            s[p] = {"success": len(ok) / len(sub), "time_s": _stats([x["time_s"] for x in ok]),
                    "joint_length_rad": _stats([x["joint_length_rad"] for x in ok]),
                    "tcp_length_m": _stats([x["tcp_length_m"] for x in ok]),
                    "oracle_contacts": sum(1 for r in sub if r[p].get("oracle_free") is False)}
        s["targets"] = _targets(sub)
        fams[fam] = s
    return fams


def _ms(x):
    return f"{x * 1e3:8.1f}" if x is not None else "       -"


def _num(x, f="{:6.2f}"):
    return f.format(x) if x is not None else "     -"


def format_bench(out: dict) -> str:
    """The per-family table: success, median and p90 time, median joint and TCP length."""
    names = {p: label(p) for p in out["planners"]}
    w = max(12, max(len(n) for n in names.values()) + 2)
    nosc = "; (no sc): without the shortcut stage" if any(p.endswith(RAW) for p in names) else ""
    lines = [f"{out['robot']}: RRTConnect (simplified) limit {out['rrtc_time_s']:g} s, AORRTC budget "
             f"{out['aorrtc_budget_s']:g} s; times in ms; lengths: joint rad, TCP m (medians){nosc}",
             f"{'family':18}{'planner':{w}}{'n':>4}{'success':>9}{'median':>9}{'p90':>9}{'joint':>8}{'TCP':>8}"
             f"{'contacts':>9}"]
    for fam, s in out["families"].items():
        for p in out["planners"]:
            x = s[p]
            lines.append(f"{fam:18}{names[p]:{w}}{s['n']:4d}{100 * x['success']:8.0f}%{_ms(x['time_s']['median'])} "
                         f"{_ms(x['time_s']['p90'])}{_num(x['joint_length_rad']['median'], '{:8.2f}')}"
                         f"{_num(x['tcp_length_m']['median'], '{:8.3f}')}{x['oracle_contacts']:9d}")
        t = s.get("targets")
        if t is not None and t["solved_share"] is not None:
            lines.append(f"{'':18}targets: split solves {100 * t['solved_share']:.0f}% of RRTConnect's "
                         f"({'ok' if t['solved_share_ok'] else 'SHORT'}), median time "
                         f"{'ok' if t['median_time_ok'] else 'SHORT'}, median TCP path "
                         f"{'ok' if t['median_tcp_ok'] else 'SHORT'}")
    return "\n".join(lines)
