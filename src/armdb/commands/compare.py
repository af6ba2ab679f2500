"""``armdb compare``: the paper's Table 6, 3-2 split planner vs grid RRT on random scenes."""

from __future__ import annotations

import json
import sys

import click

from .model_options import robot_options


@click.command("compare")
@click.option("--scenes", "n_scenes", type=click.IntRange(1, 100000), default=100, help="Number of random scenes.")
@click.option("--seed", type=int, default=0, help="Seed of the scenes and of the RRT.")
@click.option("--planners", default="split,rrt", show_default=True, metavar="LIST",
              help="Comma-separated among split, rrt, ompl (OMPL's RRTConnect; needs the ompl package).")
@click.option("--pairs", type=click.IntRange(1, 20), default=1,
              help="Cubes (and as many spheres) per scene; the paper's experiment has one of each.")
@robot_options
@click.option("--db", "db_path", type=click.Path(dir_okay=False), default=None,
              help="Database file. Default: the per-user cache for --step/--voxel, built on first use.")
@click.option("--step", type=float, default=20.0, help="Joint grid step (deg) of the default database.")
@click.option("--voxel", type=float, default=20.0, help="Voxel edge (mm) of the default database.")
@click.option("--option", "option_flags", multiple=True, metavar="KEY=VALUE",
              help="A planner option for every scene, e.g. --option rrt_goal_bias=0.02 (repeatable; the value is "
                   "YAML). `armdb query --list-options` lists them.")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default="compare.json",
              help="JSON file with the summary and every scene's results.")
def compare_cmd(n_scenes, seed, planners, pairs, robot, db_path, step, voxel, option_flags, out_path):
    """Compare the 3-2 split planner with the grid RRT (paper Table 6): mean and median
    time, success rate and the mean end-effector path-length ratio RRT / 3-2 split.
    --planners split,rrt,ompl adds OMPL's RRTConnect (continuous joint space, exact checks)."""
    from ..errors import ArmdbError
    from ..pipeline import PLANNERS, open_database
    from ..experiments.compare import format_compare, run_compare
    names = [x.strip() for x in planners.split(",") if x.strip()]
    bad = [x for x in names if x not in PLANNERS]
    if bad or not names or len(set(names)) != len(names):
        raise ArmdbError(f"--planners {planners}: give distinct names among {', '.join(PLANNERS)}")
    if "ompl" in names:
        from ..plan.ompl import available
        if not available():
            raise ArmdbError("--planners: ompl needs the ompl package (pip install ompl)")
    from ..settings import PLANNER_OPTIONS
    from .query import parse_option_flags
    options = parse_option_flags(option_flags, allowed=PLANNER_OPTIONS)
    from ..traj.trajfile import atomic_write
    robot = robot.load()
    db, _ = open_database(robot, db_path, step, voxel, progress=True)
    tty = sys.stderr.isatty()

    def progress(i, n):
        if tty:
            click.echo(f"\r{i}/{n} scenes", nl=(i == n), err=True)
        elif i == n or i % 10 == 0:
            click.echo(f"{i}/{n} scenes", err=True)

    out = run_compare(robot, db, n_scenes, seed, tuple(names), progress=progress, pairs=pairs,
                      options=options)
    if out_path:
        atomic_write(out_path, json.dumps(out, indent=1) + "\n")
    click.echo(format_compare(out))
    if out_path:
        click.echo(f"wrote {out_path}")


COMMANDS = [compare_cmd]
