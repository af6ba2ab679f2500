"""armdb build / armdb info."""

from __future__ import annotations

from pathlib import Path

import click

import numpy as np

from ..errors import ArmdbError, DatabaseError
from .model_options import robot_options


def _stored_robot(path):
    """The model a database was built for (its stored description: URDF path, choices,
    ACM), or, for files without one, the robot of the URDF text it stores; the shipped arm
    when neither loads (opening the database then says what is wrong)."""
    import json
    from ..db.store import file_model, file_urdf_text
    from ..errors import RobotError
    from ..model.robot import load_described, load_robot, robot_from_text
    desc = file_model(Path(path))
    if desc:
        try:
            return load_described(json.loads(desc))
        except (RobotError, ValueError, KeyError, TypeError) as e:
            raise DatabaseError(f"{path}: cannot load the robot it was built for ({e}); give --urdf and its "
                                f"options") from None
    text = file_urdf_text(Path(path))
    if text is not None:
        try:
            return robot_from_text(text, Path(path).with_suffix(".stored.urdf"))
        except RobotError:
            pass
    return load_robot(None)


@click.command("build")
@click.option("--step", "step", type=float, default=20.0, help="Joint grid step in degrees.")
@click.option("--voxel", "voxel", type=float, default=20.0, help="Voxel edge in millimetres.")
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None,
              help="Output file. Default: the per-user cache ($ARMDB_CACHE or ~/.cache/armdb), where `armdb query` looks.")
@click.option("--scheme", type=click.Choice(["raster", "1-23-45", "1-234-5", "brute"]), default="raster",
              help="Discrimination scheme; all give identical databases. raster (configuration-centric) is fastest.")
@click.option("--threads", type=int, default=0, help="Worker threads of an in-process build (0 = all cores).")
@click.option("--workers", type=int, default=0,
              help="Run the tasks (one per q1 value) on a local Dask cluster of this many processes (0 = in-process).")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Run the tasks on an existing Dask cluster. Its workers need armdb and must share the "
                   "filesystem of the output's shard directory.")
@click.option("--resume", is_flag=True,
              help="Build through shards in OUT.shards/ and reuse the valid ones an interrupted build left there. "
                   "Give it on the first run as well to make an in-process build resumable "
                   "(--workers/--scheduler builds always keep their shards until the file is assembled).")
@click.option("--layout", type=click.Choice(["full", "q1-slice"]), default=None,
              help="OCQD layout: every configuration (full), or one q1 slice that queries turn the obstacles "
                   "into (q1-slice: joint 1's symmetry, a fraction of the size and build time). "
                   "Default: q1-slice for grids finer than step 20 / voxel 20 when joint 1 turns every moving "
                   "body, else full.")
@click.option("--storage", default="auto", metavar="auto|deflate|plain",
              help="How the OCQD ids are stored: deflate (compressed chunks, each checksummed; decoded per "
                   "query) or plain (uncompressed, read in place from a memory map: a query's first extraction "
                   "is about 5 times as fast, the file about 7 times the size, 214 MB instead of 32 MB at step 20 "
                   "/ voxel 20; each 1 KiB block of ids checked by its CRC-32 when first read). Default auto: "
                   "plain while the ids take at most 256 MiB, else deflate.")
@robot_options
@click.option("--force", is_flag=True, help="Overwrite an existing file even if it is not this robot's database.")
@click.option("--quiet", is_flag=True, help="No progress output.")
def build_cmd(step, voxel, out, scheme, threads, workers, scheduler, resume, layout, storage, robot, force, quiet):
    """Build the obstacle (OCQD) and self-collision (SCQD) databases into one HDF5 file.

    Tasks finished by a --resume, --workers or --scheduler build are kept as shards in
    OUT.shards/ (one HDF5 file per task) until the file is assembled, so an interrupted
    build continues with --resume. Builds too big for memory go through shards by themselves.
    """
    import time
    from ..db.build import build
    if threads < 0:
        raise ArmdbError(f"--threads must be >= 0, got {threads}")
    if workers < 0:
        raise ArmdbError(f"--workers must be >= 0, got {workers}")
    robot = robot.load()
    t0 = time.perf_counter()
    rep = build(robot, step, voxel, out, scheme=scheme, threads=threads, progress=not quiet, force=force,
                workers=workers, scheduler=scheduler, resume=resume, layout=layout, storage=storage)
    path = rep.path
    extra = f"; {rep.reused} of {rep.n_tasks} tasks reused from shards" if rep.reused else ""
    click.echo(f"wrote {path} ({Path(path).stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - t0:.2f} s{extra}")


def _layout_line(db) -> str:
    lay = db.layout
    if not lay.sliced:
        return "full (the OCQD of every configuration)"
    q1 = db.grid.values_deg[0][lay.slice]
    scqd = "for that slice (q1-invariant)" if lay.scqd_invariant else "for every configuration"
    return (f"q1-slice (the OCQD of q1 = {q1:g} deg, index {lay.slice}; queries turn the obstacles into it; "
            f"SCQD {scqd})")


def _reader(db, layer) -> str:
    if db.mapped[layer]:
        return "mapped by armdb"
    return "decoded by armdb" if db.decodes[layer] else "read through libhdf5"


def _echo_model(robot):
    from ..model.compile import link_pairs
    from ..model.acm import acm_summary
    c = robot.choices
    click.echo(f"chain       {robot.dof} joints, root -> tool link {robot.tool_link!r}"
               + (f", {len(robot.mimic)} mimic bodies" if robot.mimic else ""))
    if robot.held:
        held = ", ".join(f"{k}={v:g}" for k, v in robot.held)
        click.echo(f"held        {held} (rad; m for prismatic joints)")
    if c.ranges:
        click.echo("ranges      " + ", ".join(f"{k}={np.degrees(a):g}:{np.degrees(b):g} deg" for k, a, b in c.ranges))
    meshes = sum(1 for g in robot.geoms if g.mesh is not None)
    if meshes:
        click.echo(f"geometry    {len(robot.geoms)} shapes, {meshes} meshes; database occupancy {c.occupancy}")
    click.echo(f"acm         {acm_summary(robot.acm, len(link_pairs(robot)))}" + (" + SRDF" if c.srdf else ""))


@click.command("info")
@click.argument("path", type=click.Path(dir_okay=False))
@robot_options
@click.option("--no-verify", is_flag=True, help="Skip reading every dataset to check its checksums.")
def info_cmd(path, robot, no_verify):
    """Describe a database: robot model (tool, held joints, ranges, allowed-collision
    matrix), grid, dataset sizes, entry counts, build time, checksum status. The robot is
    the one stored in the database unless the robot options name another."""
    from ..db.database import open_db
    from ..db.store import verify_checksums
    robot = robot.load() if not robot.is_default else _stored_robot(path)
    db = open_db(path, robot)
    try:
        a, g, v, f = db.attrs, db.grid, db.voxels, db.f
        click.echo(f"file        {db.path} ({db.path.stat().st_size / 1e6:.2f} MB)")
        click.echo(f"format      {a['format']}  (armdb {a['armdb_version']}, created {a['created']})")
        click.echo(f"robot       {a['robot_name']}  model key {a['urdf_sha256'][:16]}…  ({robot.urdf_path})")
        _echo_model(robot)
        click.echo(f"scheme      {a['scheme']}, built in {a['build_seconds']:.2f} s")
        click.echo(f"layout      {_layout_line(db)}")
        click.echo(f"storage     {a.get('storage', 'deflate')} (OCQD ids)")
        click.echo(f"joint grid  step {g.step_deg:g} deg, shape {g.shape} = {g.size:,} configurations")
        for i, vals in enumerate(g.values_deg):
            click.echo(f"  q{i + 1}        {vals[0]:g} .. {vals[-1]:g} deg ({len(vals)} values)")
        order = "Morton order" if v.morton else "x-major order"
        click.echo(f"voxel grid  edge {v.edge * 1000:g} mm, shape {v.shape} = {v.n_voxels:,} voxels (ids in {order}), "
                   f"origin ({', '.join(f'{x:g}' for x in v.origin)}) m")
        n_scqd = int(db.scqd.sum())
        click.echo(f"scqd        {n_scqd:,} of {g.size:,} configurations ({100 * n_scqd / g.size:.1f} %) in self-collision or below the floor")
        for name in ("layer23", "layer45"):
            ids = f[f"{name}/ids"]
            ip = db.indptr[name]
            rows = int(((ip[1:] - ip[:-1]) > 0).sum())
            click.echo(f"{name:11s} {ids.shape[0]:,} entries in {rows:,} non-empty voxel rows, "
                       f"{ids.id.get_storage_size() / 1e6:.2f} MB stored ({ids.compression or 'none'}; rows "
                       f"{_reader(db, name)})")
        if not no_verify:
            status = verify_checksums(f)
            bad = {k: s for k, s in status.items() if s != "ok"}
            if bad:
                raise DatabaseError(f"{path}: checksum check failed: " + "; ".join(f"{k} {s}" for k, s in bad.items()))
            click.echo(f"checksums   ok ({len(status)} datasets)")
    finally:
        db.close()


COMMANDS = [build_cmd, info_cmd]
