"""The paper's four simulation experiments (Table 7) end to end (``armdb experiments``).

For each of examples/scenes/paper_exp1..4.yaml: plan (``armdb.pipeline.run_query``: path,
not shortcut, as in the paper; trajectory, optimisation), verify in MuJoCo (``armdb.verify.sim.verify``; PD servos with the
analytic torque fed forward unless --control says otherwise, see below), then print a summary
table, the peak reductions of each trajectory against the uniform, chord-length and
centripetal "befores" at its T (the paper's Figs. 12-13 figures, from the trajectory's
metrics), and write the figures of the paper's simulation section:

    fig16_exp1.png … fig19_exp4.png   joint positions, velocities, torques, end-effector path
    fig20_torque_expK.png             each joint's torque, MuJoCo vs analytic (paper: exp. 4)
    fig21_rms.png                     RMS torque error per joint over the four experiments
    expK/scene.png                    the arm along its path among the obstacles
    summary.json, summary.txt

Control: the paper checks its planned motions in CoppeliaSim; here a PD servo with feed-
forward (servo-ff) follows them to about 1e-6 rad, and its torques are the analytic
ones plus the feedback that MuJoCo's dynamics make necessary. ``--control servo`` (armdb
verify's default) drops the feed-forward: the arm then sags by tau / Kp (up to ~1.4 deg
on the wrist), enough to touch where a plan leaves less than a millimetre.

Planning and optimisation times come from the query's summary: ``summary["timings"]`` maps
stage names to seconds; stages whose name contains "optim" or "nsga" count as
optimisation, all others but the setup (robot, scene, database) as planning.
"""

from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import click

from .. import scene as scene_mod
from ..errors import ArmdbError
from ..pipeline import run_query
from .compare import PAPER_METHOD
from ..traj.befores import BEFORES, LABELS
from ..verify.plots import write_experiment_figure, write_rms_figure, write_torque_comparison
from ..verify.sim import Control, verify
from ..viz.plots3d import write_scene_png

EXPERIMENTS = ("paper_exp1", "paper_exp2", "paper_exp3", "paper_exp4")


def default_scenes_dir() -> Path:
    here = Path("examples/scenes")
    if here.is_dir():
        return here
    return Path(__file__).resolve().parents[3] / "examples" / "scenes"


def find_scenes(scenes_dir=None) -> list[Path]:
    d = Path(scenes_dir) if scenes_dir is not None else default_scenes_dir()
    paths = [d / f"{name}.yaml" for name in EXPERIMENTS]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise ArmdbError(f"{missing[0]}: scene file not found" + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    return paths


def default_runner():
    """``run_query`` with the paper's method: the split's path not shortcut (PAPER_METHOD)."""
    return functools.partial(run_query, options=PAPER_METHOD)


def stage_times(summary: dict | None, metrics: dict | None = None) -> tuple[float | None, float | None]:
    """(planning s, optimisation s) from ``timings`` in the query summary or the
    trajectory's metrics."""
    for src in (summary or {}, metrics or {}):
        tm = src.get("timings") if isinstance(src, dict) else None
        if isinstance(tm, dict) and tm:
            plan = opt = 0.0
            for k, v in tm.items():
                if not isinstance(v, (int, float)):
                    continue
                if "optim" in k.lower() or "nsga" in k.lower():
                    opt += float(v)
                elif k.lower() not in ("total", "total_s", "setup"):
                    plan += float(v)
            return plan, opt
    return None, None


def run_experiments(out, scenes=None, seed: int = 0, runner=None, echo=click.echo, control=None) -> list[dict]:
    """Plan, verify (``control``: armdb.verify.sim.Control, default servo-ff) and draw each
    experiment. Returns one row per experiment."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scenes = [Path(s) for s in (scenes if scenes is not None else find_scenes())]
    control = control or Control("servo-ff")
    runner = runner or default_runner()
    rows, reports = [], []
    for k, scene_path in enumerate(scenes, 1):
        name = f"exp{k}"
        d = out / name
        d.mkdir(parents=True, exist_ok=True)
        row = {"experiment": k, "name": name, "scene": str(scene_path), "planned": False, "error": None,
               "trajectory": None, "collision_free": None, "limits_ok": None, "torque_rms_error_Nm": None,
               "plan_s": None, "optimize_s": None, "query_s": None, "duration_s": None, "contacts": [],
               "breaches": [], "figures": []}
        rows.append(row)
        echo(f"[{k}/{len(scenes)}] {scene_path}: planning ...")
        t0 = time.perf_counter()
        try:
            traj_path, summary = runner(scene_path, out=d / "trajectory.json", plots=d / "query_plots", seed=seed)
        except ArmdbError as e:
            row["error"] = str(e)
            reports.append(None)
            echo(f"[{k}/{len(scenes)}] not planned: {e}")
            continue
        row["query_s"] = time.perf_counter() - t0
        row["planned"] = True
        row["trajectory"] = str(traj_path)
        echo(f"[{k}/{len(scenes)}] verifying {traj_path} in MuJoCo ...")
        rep = verify(traj_path, control=control)     # among the obstacles of the scene the planner read
        if not rep.obstacles and hasattr(scene_mod, "load_scene"):
            rep = verify(traj_path, scene=scene_path, control=control)
        reports.append(rep)
        row["plan_s"], row["optimize_s"] = stage_times(summary if isinstance(summary, dict) else None,
                                                      rep.traj.metrics)
        s = rep.summary()
        row.update(collision_free=s["collision_free"], limits_ok=s["limits_ok"],
                   torque_rms_error_Nm=s["torque_rms_error_Nm"], duration_s=s["duration_s"],
                   contacts=s["contacts"], breaches=s["breaches"], tracking_max_rad=s["tracking_max_rad"],
                   control=s["control"]["type"], reductions=reductions_of(rep.traj.metrics))
        title = f"Experiment {k} ({Path(scene_path).stem})"
        fig = f"fig{15 + k}_{name}.png" if k <= 4 else f"fig_{name}.png"
        figs = [write_experiment_figure(rep, out / fig, title=title),
                write_torque_comparison(rep, out / f"fig20_torque_{name}.png", title=f"{title}: torque comparison"),
                write_scene_png(rep.robot, rep.traj.q, rep.obstacles, d / "scene.png", title=title)]
        row["figures"] = [str(p) for p in figs]
    done = [(r, rep) for r, rep in zip(rows, reports) if rep is not None and rep.tau_rms is not None]
    if done:
        p = write_rms_figure([f"exp {r['experiment']}" for r, _ in done], [rep.tau_rms for _, rep in done],
                             list(done[0][1].robot.joint_names), out / "fig21_rms.png",
                             title=f"RMS torque error per joint, MuJoCo ({control.mode}) vs analytic RNEA")
        for r, _ in done:
            r["figures"].append(str(p))
    (out / "summary.json").write_text(json.dumps(rows, indent=2))
    (out / "summary.txt").write_text(summary_table(rows) + "\n")
    return rows


def reductions_of(metrics) -> dict | None:
    """{before: {"T_s", "acc", "jerk"}} from a trajectory file's metrics (armdb.traj.befores)."""
    b = (metrics or {}).get("befores") if isinstance(metrics, dict) else None
    if not b:
        return None
    return {k: {"T_s": v["duration_s"], "acc": v["acc_reduction_pct"], "jerk": v["jerk_reduction_pct"]}
            for k, v in b.items()}


def reduction_table(rows) -> list[str]:
    """The paper's Figs. 12-13 figures per experiment: peak reductions against each before."""
    done = [r for r in rows if r.get("reductions")]
    if not done:
        return []
    n = len(next(iter(done[0]["reductions"].values()))["acc"])
    js = " ".join(f"{f'J{j + 1}':>6}" for j in range(n))
    lines = ["peak reduction % after NSGA-II (paper Figs. 12-13), against each before at the experiment's T",
             f"{'exp':>3}  {'before':<19} {'T s':>7}  acc {js}   jerk {js}"]
    for r in done:
        for k in BEFORES:
            v = r["reductions"].get(k)
            if v is not None:
                lines.append(f"{r['experiment']:>3}  {LABELS[k]:<19} {v['T_s']:7.2f}      "
                             + " ".join(f"{x:6.1f}" for x in v["acc"]) + "        "
                             + " ".join(f"{x:6.1f}" for x in v["jerk"]))
    return lines


def _yn(v):
    return "-" if v is None else ("yes" if v else "NO")


def summary_table(rows) -> str:
    n = max((len(r["torque_rms_error_Nm"] or []) for r in rows), default=5) or 5
    head = ["exp", "planned", "collision-free", "limits met"] + [f"RMS tau J{j + 1}" for j in range(n)] + \
           ["plan s", "optimize s", "motion s"]
    lines = []
    body = []
    for r in rows:
        rms = r["torque_rms_error_Nm"] or [None] * n
        cells = [str(r["experiment"]), _yn(r["planned"]), _yn(r["collision_free"]), _yn(r["limits_ok"])]
        cells += ["-" if v is None else f"{v:.3g}" for v in rms]
        cells += ["-" if r[k] is None else f"{r[k]:.2f}" for k in ("plan_s", "optimize_s", "duration_s")]
        body.append(cells)
    w = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    lines.append("  ".join(h.rjust(w[i]) for i, h in enumerate(head)))
    for b in body:
        lines.append("  ".join(c.rjust(w[i]) for i, c in enumerate(b)))
    for r in rows:
        if r["error"]:
            lines.append(f"exp {r['experiment']}: not planned: {r['error']}")
        for c in r["contacts"][:5]:
            lines.append(f"exp {r['experiment']}: contact {c['a']} <-> {c['b']} at t = {c['t_start']:.3f} s")
        for b in r["breaches"][:5]:
            lines.append(f"exp {r['experiment']}: {b['source']} {b['quantity']} {b['joint']} "
                         f"{b['peak']:.4g} beyond {b['limit']:.4g}")
    ctl = sorted({r["control"] for r in rows if r.get("control")})
    lines.append(f"RMS tau: MuJoCo{' (' + ', '.join(ctl) + ' control)' if ctl else ''} vs analytic joint torques, "
                 "N m (paper Fig. 21)")
    red = reduction_table(rows)
    return "\n".join(lines + ([""] + red if red else []))


def all_ok(rows) -> bool:
    return bool(rows) and all(r["planned"] and r["collision_free"] and r["limits_ok"] for r in rows)
