"""``armdb query scene.yaml``: the obstacle-avoiding discrete joint path of a scene."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..errors import ArmdbError


def format_table(result) -> str:
    """The path as the paper's Table 4: serial number and joint key points (degrees)."""
    names = [f"q{i + 1}" for i in range(result.waypoints_rad.shape[1])]
    lines = ["  #  " + "".join(f"{n:>9}" for n in names) + "   (deg)"]
    for i, q in enumerate(result.waypoints_deg, 1):
        lines.append(f"{i:3d}  " + "".join(f"{v:9.2f}" for v in q))
    return "\n".join(lines)


def format_summary(result) -> str:
    t = result.timings
    stages = [k for k in ("extract", "ik", "astar", "wrist", "rrt", "validate") if k in t]
    parts = ", ".join(f"{k} {t[k] * 1e3:.2f}" for k in stages)
    return (f"time: {t['total'] * 1e3:.2f} ms ({parts} ms)\n"
            f"exact collision checks: {result.n_checks}   rounds: {result.rounds}\n"
            f"end-effector path length: {result.ee_length:.4f} m")


def open_database(robot, db_path, step, voxel, progress=True):
    from .. import db as dbmod
    if db_path is None:
        db_path = dbmod.ensure_db(robot, step_deg=step, voxel_mm=voxel, progress=progress)
    return dbmod.open_db(db_path)


def write_json(path, data) -> None:
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        tmp.replace(p)
    except OSError as e:
        raise ArmdbError(f"{path}: cannot write ({e.strerror or e})") from None


@click.command("query")
@click.argument("scene_file", metavar="SCENE.yaml", type=click.Path(dir_okay=False))
@click.option("--db", "db_path", type=click.Path(dir_okay=False), default=None,
              help="Database file. Default: the per-user cache for --step/--voxel, built on first use.")
@click.option("--step", type=float, default=20.0, help="Joint grid step (deg) of the default database.")
@click.option("--voxel", type=float, default=20.0, help="Voxel edge (mm) of the default database.")
@click.option("--planner", type=click.Choice(["split", "rrt"]), default="split",
              help="split: the two-stage 3-2 planner; rrt: the grid RRT baseline (Algorithm 2).")
@click.option("--seed", type=int, default=0, help="Seed of the RRT baseline.")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Write the path, stage timings, check count and TCP path length as JSON.")
@click.option("--json", "as_json", is_flag=True, help="Print machine-readable JSON on stdout instead of the table.")
def query_cmd(scene_file, db_path, step, voxel, planner, seed, out_path, as_json):
    """Plan the obstacle-avoiding discrete joint path of SCENE.yaml.

    Reads the scene, extracts its OCQD subset from the database, finds start and goal
    (Step 1), joints 1-3 (Step 2, A*) and joints 4-5 (Step 3), checks every edge against
    the exact geometry and prints the path like the paper's Table 4.
    """
    from ..pipeline import plan_path
    from ..robot import load_robot
    from ..scene import check_scene, load_scene
    robot = load_robot()
    scene = load_scene(scene_file)
    check_scene(robot, scene)
    db = open_database(robot, db_path, step, voxel, progress=True)
    result = plan_path(robot, db, scene, planner=planner, seed=seed)

    # ---- TRAJECTORY HOOK (wired by the lead): ------------------------------------------
    # traj = armdb.traj.plan_trajectory(robot, result.waypoints_rad, checker=..., ...)
    # and the --plots/--csv/--show/--no-optimize options go here; `data` below is the
    # discrete-path part of the trajectory file.
    # -------------------------------------------------------------------------------------
    data = result.to_dict()
    data["urdf"] = robot.urdf_path
    data["joint_names"] = list(robot.joint_names)
    if out_path:
        write_json(out_path, data)
    if as_json:
        click.echo(json.dumps(data))
        return
    title = scene.name or Path(scene_file).name
    click.echo(f"{title}: {len(result.waypoints_rad)} path points, planner {planner}")
    click.echo(format_table(result))
    click.echo(format_summary(result))
    if out_path:
        click.echo(f"wrote {out_path}")


COMMANDS = [query_cmd]
