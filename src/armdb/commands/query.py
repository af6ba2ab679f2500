"""``armdb query scene.yaml``: the obstacle-avoiding path and smooth trajectory of a scene."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..errors import ArmdbError
from .model_options import robot_options


def format_table(result) -> str:
    """The path as the paper's Table 4: serial number and joint key points (degrees)."""
    names = [f"q{i + 1}" for i in range(result.waypoints_rad.shape[1])]
    lines = ["  #  " + "".join(f"{n:>9}" for n in names) + "   (deg)"]
    for i, q in enumerate(result.waypoints_deg, 1):
        lines.append(f"{i:3d}  " + "".join(f"{v:9.2f}" for v in q))
    return "\n".join(lines)


PATH_STAGES = ("extract", "ik", "astar", "wrist", "rrt", "ompl", "validate")


def format_summary(result) -> str:
    t = result.timings
    stages = [k for k in PATH_STAGES if k in t]
    parts = ", ".join(f"{k} {t[k] * 1e3:.2f}" for k in stages)
    return (f"time: {t['total'] * 1e3:.2f} ms ({parts} ms)\n"
            f"exact collision checks: {result.n_checks}   rounds: {result.rounds}\n"
            f"end-effector path length: {result.ee_length:.4f} m")


def format_trajectory_extras(metrics: dict) -> str:
    """What the pipeline adds to the trajectory summary: lengths, clearance, checks, time."""
    c = metrics.get("min_clearance_m")
    clear = ("no obstacles" if c is None else
             f"{c * 1e3:.1f} mm at t = {metrics['min_clearance_t_s']:.3f} s "
             f"({metrics['clearance_samples']} samples <= {metrics['clearance_max_step_deg']:.2f} deg apart)")
    if c is not None and metrics.get("margin_m"):
        clear += f"; planned with a {metrics['margin_m'] * 1e3:g} mm margin"
    tm = metrics["timings"]
    plan = sum(v for k, v in tm.items() if k in PATH_STAGES)
    traj = sum(v for k, v in tm.items() if k not in PATH_STAGES and k != "total")
    return "\n".join([
        f"trajectory length: {metrics['trajectory_joint_length_rad']:.4f} rad in joint space, "
        f"{metrics['trajectory_ee_length_m']:.4f} m end-effector "
        f"(path: {metrics['path_joint_length_rad']:.4f} rad, {metrics['path_ee_length_m']:.4f} m)",
        f"minimum clearance: {clear}",
        f"exact collision checks: {metrics['exact_checks']} "
        f"(path {metrics['exact_checks_path']}, trajectory {metrics['exact_checks_trajectory']})",
        f"total time: {tm['total']:.3f} s (path {plan:.3f} s, trajectory {traj:.3f} s)"])


def _objectives(value):
    if value is None:
        return None
    return [x.strip() for x in value.split(",") if x.strip()]


def flag_options(no_optimize: bool, duration, objectives) -> dict:
    """Scene-option overrides from the command-line flags, checked like scene options
    (a bad value is an error naming the flag)."""
    from ..settings import check_option
    out = {}
    for flag, name, value in (("--no-optimize", "optimize", False if no_optimize else None),
                              ("--duration", "duration", duration),
                              ("--objectives", "objectives", _objectives(objectives))):
        if value is not None:
            raw = objectives if name == "objectives" else value
            out[name] = check_option(name, value, label=f"{flag} {raw}")
    return out


def parse_option_flags(values, allowed=None) -> dict:
    """Scene-option overrides from repeated ``--option KEY=VALUE`` flags. VALUE is read as
    YAML (``0.02``, ``true``, ``[jerk, energy]``, ``null``) and checked like the scene
    file's value; allowed: the option names the command uses (others are errors)."""
    import yaml
    from ..settings import check_option
    out = {}
    for raw in values or ():
        key, eq, text = raw.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ArmdbError(f"--option {raw}: expected KEY=VALUE (armdb query --list-options lists the keys)")
        try:
            value = yaml.safe_load(text) if text.strip() else None
        except yaml.YAMLError:
            raise ArmdbError(f"--option {raw}: the value is not valid YAML") from None
        out[key] = check_option(key, value, label=f"--option {raw}")
        if allowed is not None and key not in allowed:
            raise ArmdbError(f"--option {raw}: {key} has no effect here (it sets the trajectory stage)")
    return out


OPTION_HELP = ("Override a scene option, e.g. --option e2=4 --option margin=0.01 (repeatable; the value is "
               "YAML). `armdb query --list-options` lists them.")


def format_options() -> str:
    """Every scene option with its default and meaning, one per line."""
    import textwrap
    from ..settings import OPTION_SPECS, default_options
    defaults = default_options()          # also registers the trajectory stage's options
    lines = []
    for name, spec in OPTION_SPECS.items():
        d = defaults[name]
        d = ",".join(d) if isinstance(d, tuple) else ("none" if d is None else str(d).lower() if isinstance(d, bool) else d)
        lines.append(textwrap.fill(f"{name} (default {d}): {spec.doc}", 100, subsequent_indent="    "))
    return "\n".join(lines)


def _print_options(ctx, _param, value):
    if value and not ctx.resilient_parsing:
        click.echo(format_options())
        ctx.exit(0)


@click.command("query")
@click.option("--list-options", is_flag=True, expose_value=False, is_eager=True, callback=_print_options,
              help="Print every scene option (the scene file's `options:`) with its default, and exit.")
@click.argument("scene_file", metavar="SCENE.yaml", type=click.Path(dir_okay=False))
@robot_options
@click.option("--db", "db_path", type=click.Path(dir_okay=False), default=None,
              help="Database file. Default: the per-user cache for --step/--voxel, built on first use.")
@click.option("--step", type=float, default=20.0, help="Joint grid step (deg) of the default database.")
@click.option("--voxel", type=float, default=20.0, help="Voxel edge (mm) of the default database.")
@click.option("--planner", type=click.Choice(["split", "rrt", "ompl"]), default="split",
              help="split: the two-stage 3-2 planner; rrt: the grid RRT baseline (Algorithm 2); ompl: OMPL's "
                   "RRTConnect in continuous joint space with exact checks (needs the ompl package).")
@click.option("--seed", type=int, default=0, help="Seed of the RRT baseline and of NSGA-II.")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Write the trajectory (format armdb.trajectory/1: samples every <= 5 ms, waypoints, "
                   "scene, URDF, metrics) as JSON.")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False), default=None,
              help="Write the trajectory's samples (t, q, qd, qdd, qddd, tau) as CSV.")
@click.option("--path-out", "path_out", type=click.Path(dir_okay=False), default=None,
              help="Write the discrete path (format armdb.path/1: waypoints, grid path, stage timings, "
                   "check count, TCP path length) as JSON.")
@click.option("--plots", "plots_dir", type=click.Path(file_okay=False), default=None,
              help="Write the trajectory figures (fit, objectives, acceleration, jerk) and scene.png "
                   "(arm, obstacles, end-effector path) into this directory.")
@click.option("--no-trajectory", is_flag=True, default=False,
              help="Plan the discrete path only (no spline, no optimisation); use --path-out to save it.")
@click.option("--no-optimize", is_flag=True, default=False,
              help="Keep the chord-length knot allocation (no NSGA-II). Scene option: optimize.")
@click.option("--duration", type=float, default=None,
              help="Trajectory duration in seconds. Default: 1.2 x the shortest chord-length duration "
                   "within the limits. Scene option: duration.")
@click.option("--objectives", default=None, metavar="LIST",
              help="NSGA-II objectives, comma-separated among jerk, energy, time, work "
                   "(e.g. time,jerk,energy). Default: jerk,energy. Scene option: objectives.")
@click.option("--show", is_flag=True, default=False,
              help="Open the meshcat viewer on the trajectory after planning; serves until Ctrl-C.")
@click.option("--option", "option_flags", multiple=True, metavar="KEY=VALUE", help=OPTION_HELP)
@click.option("--json", "as_json", is_flag=True, help="Print a machine-readable summary (JSON) instead of the tables.")
def query_cmd(scene_file, robot, db_path, step, voxel, planner, seed, out_path, csv_path, path_out, plots_dir,
              no_trajectory, no_optimize, duration, objectives, show, option_flags, as_json):
    """Plan the obstacle-avoiding path and the smooth trajectory of SCENE.yaml.

    Reads the scene, extracts its OCQD subset from the database, finds start and goal
    (Step 1), joints 1-3 (Step 2, A*) and the wrist joints (Step 3; joints 4-5 of the
    shipped arm) and checks every edge against the exact geometry; then fits the quintic
    B-spline through the path, reshapes its knot intervals with NSGA-II (low jerk and
    acceleration within the joint limits) and checks the result exactly again. Prints the path like the paper's Table 4 and
    the trajectory's summary. Nothing is written unless everything succeeded; a
    trajectory that collides or breaks a limit is never written.

    The scene file's `options:` set the planner and the trajectory alike (checked the
    same way; --option KEY=VALUE and the flags below override them), e.g. margin, e1, e2, max_rounds, optimize,
    objectives, duration, pop_size, generations: `armdb query --list-options` lists them
    all. Start equal to goal is an error (there is no motion to plan).
    """
    from ..pipeline import query
    robot = robot.load() if not robot.is_default else None
    if no_trajectory:
        bad = [f for f, v in (("--out", out_path), ("--csv", csv_path), ("--show", show), ("--no-optimize", no_optimize),
                              ("--duration", duration), ("--objectives", objectives)) if v]
        if bad:
            raise ArmdbError(f"{bad[0]} needs the trajectory; it cannot go with --no-trajectory "
                             "(the path alone is written with --path-out)")
    overrides = {**parse_option_flags(option_flags), **flag_options(no_optimize, duration, objectives)}
    q = query(scene_file, out=out_path, plots=plots_dir, seed=seed, db=db_path, robot=robot, options=overrides,
              planner=planner, csv=csv_path, path_out=path_out, trajectory=not no_trajectory, step=step,
              voxel=voxel, progress=True)
    if as_json:
        click.echo(json.dumps(q.summary))
    else:
        result = q.path
        title = q.scene.name or Path(scene_file).name
        click.echo(f"{title}: {len(result.waypoints_rad)} path points, planner {planner}")
        click.echo(format_table(result))
        click.echo(format_summary(result))
        if q.trajectory is not None:
            from ..traj import summary_text
            click.echo("")
            click.echo(summary_text(q.trajectory))
            click.echo(format_trajectory_extras(q.summary["metrics"]))
        for kind in ("trajectory", "csv", "path"):
            if kind in q.files:
                click.echo(f"wrote {q.files[kind]}")
        if "plots" in q.files:
            click.echo(f"wrote {len(q.files['plots'])} figures in {plots_dir}")
    if show:
        from ..viz.meshcat import show as show_viewer
        show_viewer(q.files.get("trajectory") or q.data, block=True, robot=q.robot, obstacles=q.scene.obstacles,
                    echo=lambda m: click.echo(m, err=as_json))


COMMANDS = [query_cmd]
