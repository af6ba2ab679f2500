"""armdb bench: reproducible measurements of the paper's comparisons."""

from __future__ import annotations

import json

import click

from ..errors import ArmdbError
from .model_options import robot_options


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


COMMANDS = [bench_group]
