"""armdb bench: reproducible measurements of the paper's comparisons."""

from __future__ import annotations

import json

import click

from ..errors import ArmdbError
from .model_options import robot_options
from .options import database_options, parse_planners


@click.group("bench")
def bench_group():
    """Benchmarks of the paper's comparisons."""


@bench_group.command("schemes")
@click.option("--voxels", "n_voxels", type=int, default=100, help="Number of random voxels within reach.")
@click.option("--seed", type=int, default=0, help="Seed of the voxel sample.")
@click.option("--step", type=float, default=20.0, help="Joint grid step in degrees.")
@click.option("--voxel", type=float, default=20.0, help="Voxel edge in millimetres.")
@robot_options
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default=None, help="Also write the raw timings here.")
def schemes_cmd(n_voxels, seed, step, voxel, robot, json_out):
    """Figure 7: time per voxel of the 1-23-45 and 1-234-5 schemes and brute force (FCL)."""
    from ..experiments.schemes import TOUCH_TOL, VOXEL_SCHEMES, compare_schemes
    from ..grid import JointGrid, VoxelGrid
    from ..progress import Progress
    if n_voxels < 1:
        raise ArmdbError(f"--voxels must be at least 1, got {n_voxels}")
    robot = robot.load()
    JointGrid.for_robot(robot, step), VoxelGrid.for_robot(robot, voxel)  # validate first
    r = compare_schemes(robot, step, voxel, n_voxels, seed, progress=Progress(n_voxels, "voxels"))
    click.echo(f"{len(r['voxels'])} random voxels within reach (seed {seed}), step {step:g} deg, voxel {voxel:g} mm; "
               f"{r['mean_layer45_entries']:.0f} layer45 entries per voxel on average, {r['empty_voxels']} empty")
    click.echo(f"{'scheme':10s} {'mean ms/voxel':>14s} {'median ms/voxel':>16s}  same sets as {r['agree_with']}")
    for s in VOXEL_SCHEMES:
        same = "yes" if r["agree"][s] else (
            f"yes, but {r['differing_contacts'][s]} contacts within {TOUCH_TOL:g} m of touching" if r["agree_within_tolerance"][s] else "NO")
        click.echo(f"{s:10s} {r['mean_ms'][s]:14.3f} {r['median_ms'][s]:16.3f}  {same}")
    ratio = r["mean_ms"]["1-234-5"] / r["mean_ms"]["1-23-45"]
    click.echo(f"ratio 1-234-5 / 1-23-45 (mean): {ratio:.2f}  (paper: 1-23-45 faster)")
    click.echo(f"ratio brute / 1-23-45 (mean):   {r['mean_ms']['brute'] / r['mean_ms']['1-23-45']:.1f}")
    if json_out:
        with open(json_out, "w") as f:
            json.dump(r, f)
    if not all(r["agree_within_tolerance"].values()):
        raise ArmdbError("the schemes disagree on some voxel's collision set beyond FCL's tolerance")


@bench_group.command("planners")
@click.argument("scene_dir", type=click.Path(file_okay=False))
@click.option("--planners", default=",".join(("split", "rrt", "ompl", "aorrtc")), show_default=True,
              help="Comma-separated planners (armdb query --help lists them).")
@click.option("--rrtc-time", type=click.FloatRange(min=0, min_open=True), default=1.0,
              help="RRTConnect's time limit (s); it runs with OMPL's path simplifier.")
@click.option("--budget", type=click.FloatRange(min=0, min_open=True), default=1.0,
              help="AORRTC's fixed time budget (s).")
@click.option("--seed", type=int, default=0, help="Seed of the planners.")
@click.option("--shortcut", type=click.Choice(("on", "off", "both")), default="on", show_default=True,
              help="The grid planners' shortcut stage (options.shortcut); both: each grid planner with it and, "
                   "as NAME_noshortcut, without it.")
@robot_options
@database_options
@click.option("--no-independent-check", is_flag=True,
              help="Skip the independent check of every returned path (pinocchio + coal, 0.5 deg).")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default="bench_planners.json",
              help="JSON file with the per-family summary and every scene's results.")
@click.option("--png", "png_path", type=click.Path(dir_okay=False), default="bench_planners.png",
              help="Box plots of time and TCP path length per family (as OMPL's Planner Arena).")
def planners_cmd(scene_dir, planners, rrtc_time, budget, seed, shortcut, robot, database, no_independent_check,
                 out_path, png_path):
    """The 3-2 split, the grid RRT, OMPL RRTConnect (simplified) and AORRTC on every scene
    of SCENE_DIR (e.g. from `armdb scenes generate`), with the same exact checks; per scene
    family: success, median and p90 time, joint-space and TCP path length. The grid
    planners' paths are shortcut (--shortcut)."""
    from ..experiments.planner_bench import format_bench, run_bench, scene_files
    from ..pipeline import open_database
    from ..files import atomic_write
    from ..viz.plots import plot_planner_boxes
    names = parse_planners(planners)
    files = scene_files(scene_dir)
    robot = robot.load()
    db, _ = open_database(robot, database) if any(registry_needs_db(p) for p in names) else (None, False)
    out = run_bench(robot, db, files, names, seed, rrtc_time, budget, not no_independent_check,
                    progress=_progress, shortcut=shortcut)
    atomic_write(out_path, json.dumps(out, indent=1) + "\n")
    click.echo(format_bench(out))
    click.echo(f"wrote {out_path}")
    if png_path:
        click.echo(f"wrote {plot_planner_boxes(out, png_path)}")


def registry_needs_db(name: str) -> bool:
    from ..plan import registry
    return registry.get(name).needs_database


def _progress(i, n):
    if i == n or i % 10 == 0:
        click.echo(f"{i}/{n} scenes", err=True)


COMMANDS = [bench_group]
