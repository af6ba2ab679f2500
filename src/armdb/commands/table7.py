"""``armdb experiments``: the paper's four simulation experiments (Table 7); the work is
armdb.experiments.table7."""

from __future__ import annotations

import json
import sys

import click

from ..verify.sim import CONTROLS


@click.command("experiments")
@click.option("--out", "out", type=click.Path(file_okay=False), default="out/experiments", show_default=True,
              help="Directory for trajectories, figures and the summary.")
@click.option("--scenes-dir", type=click.Path(file_okay=False), default=None,
              help="Directory holding paper_exp1..4.yaml (default: examples/scenes).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the planner and optimiser.")
@click.option("--control", type=click.Choice(CONTROLS), default="servo-ff", show_default=True,
              help="How MuJoCo drives the joints (see `armdb verify --help`; the paper checks the planned motion, "
                   "which a servo with feed-forward follows to ~1e-6 rad).")
@click.option("--json", "as_json", is_flag=True, default=False, help="Print the summary rows as JSON.")
def experiments_cmd(out, scenes_dir, seed, control, as_json):
    """Run the paper's four experiments (Table 7): plan (the paper's method: the path is
    not shortcut), optimise, verify in MuJoCo.

    Prints a summary table (planned, collision-free in simulation, limits met, RMS
    torque error per joint, planning and optimisation times) and the peak reductions
    against uniform and chord-length knots, and writes the figures of the paper's Figs.
    16-21 under --out. Exits 1 unless every experiment is planned and verifies clean."""
    from ..experiments.table7 import all_ok, default_runner, find_scenes, run_experiments, summary_table
    from ..verify.sim import Control
    scenes = find_scenes(scenes_dir)
    runner = default_runner()
    rows = run_experiments(out, scenes, seed=seed, runner=runner, control=Control(control),
                           echo=(lambda m: click.echo(m, err=True)) if as_json else click.echo)
    if as_json:
        click.echo(json.dumps(rows, indent=2))
    else:
        click.echo(summary_table(rows))
        click.echo(f"figures and summary in {out}")
    sys.exit(0 if all_ok(rows) else 1)


COMMANDS = [experiments_cmd]
