"""``armdb scenes generate``: seeded benchmark scene families for any arm."""

from __future__ import annotations

import click

from .model_options import robot_options


@click.group("scenes")
def scenes_group():
    """Benchmark scenes."""


@scenes_group.command("generate")
@click.option("--family", "families", multiple=True, default=("all",), metavar="NAME",
              help="table_pick, table_under_pick, box, bookshelf_small (alias shelf), bookshelf_tall, "
                   "bookshelf_thin, cage, or all. Repeatable.")
@click.option("--count", type=click.IntRange(1, 100000), default=100, help="Scenes per family.")
@click.option("--seed", type=int, default=0, help="Seed of the layouts, starts and goals.")
@robot_options
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Directory for the scene files (<family>-<index>.yaml).")
@click.option("--png", is_flag=True, help="Also draw each family's first scene as <family>.png in --out.")
def generate_cmd(families, count, seed, robot, out_dir, png):
    """Scene families like MotionBenchMaker's, scaled to the arm's reach, with random
    collision-free start and goal configurations found by IK (written as joints_deg)."""
    from ..experiments.scenegen import generate, write_scenes
    from ..scene.families import FAMILIES, family_name
    names = FAMILIES if "all" in families else tuple(dict.fromkeys(family_name(f) for f in families))
    robot = robot.load()
    scenes = generate(robot, names, count, seed, progress=_progress)
    files = write_scenes(scenes, out_dir)
    click.echo(f"wrote {len(files)} scenes ({count} of each of {', '.join(names)}) to {out_dir}")
    if png:
        from ..experiments.scenegen import draw_family
        for fam in names:
            click.echo(f"wrote {draw_family(robot, scenes[fam][0], out_dir)}")


def _progress(family, i, n):
    if i == n or i % 25 == 0:
        click.echo(f"{family}: {i}/{n}", err=True)


COMMANDS = [scenes_group]
