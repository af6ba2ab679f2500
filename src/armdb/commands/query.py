"""``armdb query scene.yaml``: the obstacle-avoiding path and smooth trajectory of a scene."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..errors import ArmdbError
from .model_options import robot_options
from .options import database_options, list_options_option, output_options, override_options, planner_option


def format_table(result) -> str:
    """The path as the paper's Table 4: serial number and joint key points (degrees)."""
    names = [f"q{i + 1}" for i in range(result.waypoints_rad.shape[1])]
    lines = ["  #  " + "".join(f"{n:>9}" for n in names) + "   (deg)"]
    for i, q in enumerate(result.waypoints_deg, 1):
        lines.append(f"{i:3d}  " + "".join(f"{v:9.2f}" for v in q))
    return "\n".join(lines)


def format_clearance(certified_m, certified, sampled_m, margin_m, where: str = "", what="sampled minimum") -> str:
    """'>= 9.6 mm certified (sampled minimum 10.4 mm); margin 10 mm' and its variants."""
    if sampled_m is None and certified_m is None and certified is not False:
        text = "no obstacles" if certified else "not certified (no certifying checker)"
    else:
        first = f">= {certified_m * 1e3:.1f} mm certified" if certified_m is not None else "not certified"
        text = first + (f" ({what} {sampled_m * 1e3:.1f} mm{where})" if sampled_m is not None else "")
    return text + (f"; margin {margin_m * 1e3:g} mm" if margin_m else "; margin 0 (planned to contact)")


def format_summary(result) -> str:
    from ..pipeline import PATH_STAGES
    t = result.timings
    stages = [k for k in PATH_STAGES if k in t]
    parts = ", ".join(f"{k} {t[k] * 1e3:.2f}" for k in stages)
    c = result.clearance
    lines = [f"time: {t['total'] * 1e3:.2f} ms ({parts} ms)",
             f"exact collision checks: {result.n_checks} ({result.options['collision_check']})   "
             f"rounds: {result.rounds}",
             f"end-effector path length: {result.ee_length:.4f} m"]
    if c:
        lines.append("path clearance: " + format_clearance(c["certified_m"], c["certified"], c["closest_m"],
                                                           c["margin_m"], what="closest found"))
    return "\n".join(lines)


def format_trajectory_extras(metrics: dict) -> str:
    """What the pipeline adds to the trajectory summary: lengths, clearance, checks, time."""
    from ..pipeline import PATH_STAGES, SETUP_STAGE
    c = metrics.get("min_clearance_m")
    where = ("" if c is None else f" at t = {metrics['min_clearance_t_s']:.3f} s, {metrics['clearance_samples']} "
             f"samples <= {metrics['clearance_max_step_deg']:.2f} deg apart")
    clear = format_clearance(metrics.get("certified_clearance_m"), metrics.get("certified"), c,
                             metrics.get("margin_m", 0.0), where)
    tm = metrics["timings"]
    plan = sum(v for k, v in tm.items() if k in PATH_STAGES)
    traj = sum(v for k, v in tm.items() if k not in PATH_STAGES and k not in (SETUP_STAGE, "total"))
    return "\n".join([
        f"trajectory length: {metrics['trajectory_joint_length_rad']:.4f} rad in joint space, "
        f"{metrics['trajectory_ee_length_m']:.4f} m end-effector "
        f"(path: {metrics['path_joint_length_rad']:.4f} rad, {metrics['path_ee_length_m']:.4f} m)",
        f"minimum clearance: {clear}",
        f"exact collision checks: {metrics['exact_checks']} "
        f"(path {metrics['exact_checks_path']}, trajectory {metrics['exact_checks_trajectory']})",
        f"total time: {tm['total']:.3f} s (setup {tm.get(SETUP_STAGE, 0.0):.3f} s: robot, scene, database; "
        f"path {plan:.3f} s, trajectory {traj:.3f} s)"])


def _check_no_trajectory(outputs, show: bool, overrides) -> None:
    given = [f for f, v in (("--out", outputs.trajectory), ("--csv", outputs.csv), ("--show", show)) if v]
    bad = given + list(overrides.flags)
    if bad:
        raise ArmdbError(f"{bad[0]} needs the trajectory; it cannot go with --no-trajectory "
                         "(the path alone is written with --path-out)")


def _echo_tables(q, scene_file, plots_dir) -> None:
    result = q.path
    title = q.scene.name or Path(scene_file).name
    click.echo(f"{title}: {len(result.waypoints_rad)} path points, planner {result.planner}")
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


@click.command("query")
@list_options_option
@click.argument("scene_file", metavar="SCENE.yaml", type=click.Path(dir_okay=False))
@robot_options
@database_options
@planner_option
@click.option("--seed", type=int, default=0, help="Seed of the RRT baseline and of NSGA-II.")
@output_options
@click.option("--no-trajectory", is_flag=True, default=False,
              help="Plan the discrete path only (no spline, no optimisation); use --path-out to save it.")
@override_options
@click.option("--show", is_flag=True, default=False,
              help="Open the meshcat viewer on the trajectory after planning; serves until Ctrl-C.")
@click.option("--json", "as_json", is_flag=True, help="Print a machine-readable summary (JSON) instead of the tables.")
@click.option("--scene", "moveit_scene", type=click.Path(dir_okay=False), default=None,
              help="A MoveIt planning scene (YAML); SCENE.yaml is then a MoveIt motion-plan request "
                   "(start_state, goal_constraints.joint_constraints).")
def query_cmd(scene_file, robot, database, planner, seed, outputs, no_trajectory, overrides, show, as_json,
              moveit_scene):
    """Plan the obstacle-avoiding path and the smooth trajectory of SCENE.yaml.

    Reads the scene, extracts its OCQD subset from the database, finds start and goal
    (Step 1), joints 1-3 (Step 2, A*) and the wrist joints (Step 3; joints 4-5 of the
    shipped arm), certifies every edge against the exact geometry and shortcuts the path
    with certified straight edges (options.shortcut; off in the paper's method); then
    fits the quintic B-spline through it, reshapes its knot intervals with NSGA-II (low
    jerk and acceleration within the joint limits) and certifies the result again.
    Prints the path like the paper's Table 4 and the trajectory's summary. Nothing is
    written unless everything succeeded; a trajectory that collides or breaks a limit is
    never written.

    The scene file's `options:` set the planner and the trajectory alike (checked the
    same way; --option KEY=VALUE and the flags below override them), e.g. margin, e1, e2, max_rounds, optimize,
    objectives, duration, pop_size, generations: `armdb query --list-options` lists them
    all. Start equal to goal is an error (there is no motion to plan).

    With --scene MOVEIT_SCENE.yaml, SCENE.yaml is a MoveIt motion-plan request: its
    start_state and first goal's joint_constraints, by joint name (armdb.scene.moveit).
    """
    from ..pipeline import QueryRequest, query
    from ..plan.registry import DEFAULT
    robot = robot.load() if not robot.is_default else None
    if no_trajectory:
        _check_no_trajectory(outputs, show, overrides)
    request = QueryRequest(planner or DEFAULT, seed, not no_trajectory, overrides.options, outputs, database)
    scene = scene_file
    if moveit_scene is not None:
        from ..model.robot import load_robot
        from ..scene.moveit import load_moveit
        scene = load_moveit(scene_file, moveit_scene, robot if robot is not None else load_robot())
    q = query(scene, request, robot)
    if as_json:
        click.echo(json.dumps(q.summary))
    else:
        _echo_tables(q, scene_file, outputs.plots)
    if show:
        from ..viz.meshcat import show as show_viewer
        show_viewer(q.files.get("trajectory") or q.data, block=True, robot=q.robot, obstacles=q.scene.obstacles,
                    echo=lambda m: click.echo(m, err=as_json))


COMMANDS = [query_cmd]
