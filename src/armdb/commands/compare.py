"""``armdb compare``: the paper's Table 6, 3-2 split planner vs grid RRT on random scenes."""

from __future__ import annotations

import json
import sys

import click

from .model_options import robot_options
from .options import database_options, parse_planners, planners_option


def _progress(i, n, tty=None):
    tty = sys.stderr.isatty() if tty is None else tty
    if tty:
        click.echo(f"\r{i}/{n} scenes", nl=(i == n), err=True)
    elif i == n or i % 10 == 0:
        click.echo(f"{i}/{n} scenes", err=True)


@click.command("compare")
@click.option("--scenes", "n_scenes", type=click.IntRange(1, 100000), default=100, help="Number of random scenes.")
@click.option("--seed", type=int, default=0, help="Seed of the scenes and of the RRT.")
@planners_option
@click.option("--pairs", type=click.IntRange(1, 20), default=1,
              help="Cubes (and as many spheres) per scene; the paper's experiment has one of each.")
@robot_options
@database_options
@click.option("--option", "option_flags", multiple=True, metavar="KEY=VALUE",
              help="A planner option for every scene, e.g. --option rrt_goal_bias=0.02 (repeatable; the value is "
                   "YAML). `armdb query --list-options` lists them.")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default="compare.json",
              help="JSON file with the summary and every scene's results.")
def compare_cmd(n_scenes, seed, planners, pairs, robot, database, option_flags, out_path):
    """Compare the 3-2 split planner with the grid RRT (paper Table 6): mean and median
    time, success rate and the mean end-effector path-length ratio of each other planner /
    3-2 split. --planners adds others from `armdb query --help` (OMPL's RRTConnect and
    AORRTC in continuous joint space with exact checks). The paper's method: the grid
    planners' paths are not shortcut (options.shortcut off; --option shortcut=true turns
    it on)."""
    from ..experiments.compare import format_compare, run_compare
    from ..pipeline import open_database
    from ..settings import PLANNER_OPTIONS
    from ..files import atomic_write
    from .options import parse_option_flags
    names = parse_planners(planners)
    options = parse_option_flags(option_flags, allowed=PLANNER_OPTIONS)
    robot = robot.load()
    db, _ = open_database(robot, database)
    out = run_compare(robot, db, n_scenes, seed, names, progress=_progress, pairs=pairs, options=options)
    if out_path:
        atomic_write(out_path, json.dumps(out, indent=1) + "\n")
    click.echo(format_compare(out))
    if out_path:
        click.echo(f"wrote {out_path}")


COMMANDS = [compare_cmd]
