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
    import tempfile
    from ..db.store import file_attr, file_urdf_text
    from ..errors import RobotError
    from ..model.robot import load_described, load_robot
    desc = file_attr(Path(path), "model")
    if desc:
        try:
            return load_described(json.loads(desc))
        except (RobotError, ValueError, KeyError, TypeError) as e:
            raise DatabaseError(f"{path}: cannot load the robot it was built for ({e}); give --urdf and its "
                                f"options") from None
    text = file_urdf_text(Path(path))
    if text is not None:
        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / "stored.urdf").write_text(text)
            try:
                return load_robot(Path(tmp) / "stored.urdf")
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
@robot_options
@click.option("--force", is_flag=True, help="Overwrite an existing file even if it is not this robot's database.")
@click.option("--quiet", is_flag=True, help="No progress output.")
def build_cmd(step, voxel, out, scheme, threads, workers, scheduler, resume, robot, force, quiet):
    """Build the obstacle (OCQD) and self-collision (SCQD) databases into one HDF5 file.

    Tasks finished by a --resume, --workers or --scheduler build are kept as shards in
    OUT.shards/ (one HDF5 file per q1 value) until the file is assembled, so an interrupted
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
    try:
        rep = build(robot, step, voxel, out, scheme=scheme, threads=threads, progress=not quiet, force=force,
                    workers=workers, scheduler=scheduler, resume=resume)
    except KeyboardInterrupt:
        _interrupted(robot, step, voxel, out)
        raise
    path = rep.path
    extra = f"; {rep.reused} of {rep.n_tasks} tasks reused from shards" if rep.reused else ""
    click.echo(f"wrote {path} ({Path(path).stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - t0:.2f} s{extra}")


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


def _interrupted(robot, step, voxel, out):
    """After Ctrl-C: say what was kept, then let the group print 'error: interrupted'."""
    try:
        from ..db.build import default_db_path
        from ..db.shards import ShardDir
        p = Path(out) if out is not None else default_db_path(robot, step, voxel)
        n = len(ShardDir(p).existing())
    except Exception:  # noqa: BLE001 - only a hint
        return
    if n:
        click.echo(f"{n} finished shards kept in {ShardDir(p).dir}; rerun with --resume to continue", err=True)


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
        click.echo(f"joint grid  step {g.step_deg:g} deg, shape {g.shape} = {g.size:,} configurations")
        for i, vals in enumerate(g.values_deg):
            click.echo(f"  q{i + 1}        {vals[0]:g} .. {vals[-1]:g} deg ({len(vals)} values)")
        order = "Morton order" if v.morton else "x-major order"
        click.echo(f"voxel grid  edge {v.edge * 1000:g} mm, shape {v.shape} = {v.n_voxels:,} voxels (ids in {order}), "
                   f"origin ({', '.join(f'{x:g}' for x in v.origin)}) m")
        n_scqd = int(f["scqd"].attrs.get("count", db.scqd.sum()))
        click.echo(f"scqd        {n_scqd:,} of {g.size:,} configurations ({100 * n_scqd / g.size:.1f} %) in self-collision or below the floor")
        for name in ("layer23", "layer45"):
            ids = f[f"{name}/ids"]
            ip = db.indptr[name]
            rows = int(((ip[1:] - ip[:-1]) > 0).sum())
            click.echo(f"{name:11s} {ids.shape[0]:,} entries in {rows:,} non-empty voxel rows, "
                       f"{ids.id.get_storage_size() / 1e6:.2f} MB stored ({ids.compression or 'none'}; rows "
                       f"{'decoded by armdb' if db.decodes[name] else 'read through libhdf5'})")
        if not no_verify:
            status = verify_checksums(f)
            bad = {k: s for k, s in status.items() if s != "ok"}
            if bad:
                raise DatabaseError(f"{path}: checksum check failed: " + "; ".join(f"{k} {s}" for k, s in bad.items()))
            click.echo(f"checksums   ok ({len(status)} datasets)")
    finally:
        db.close()


COMMANDS = [build_cmd, info_cmd]
