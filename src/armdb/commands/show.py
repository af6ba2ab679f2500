"""``armdb show traj.json``: the trajectory in a meshcat viewer in the browser."""

from __future__ import annotations

import click

from .model_options import robot_options


@click.command("show")
@click.argument("trajectory", type=click.Path(dir_okay=False))
@robot_options
@click.option("--scene", "scene", type=click.Path(dir_okay=False), default=None,
              help="Scene file whose obstacles to draw (default: the scene stored in the trajectory).")
@click.option("--voxels", is_flag=True, default=False,
              help="Also draw the voxels the obstacles occupy, in the database grid of --voxel.")
@click.option("--voxel", type=float, default=20.0, show_default=True,
              help="Voxel edge in millimetres of the database whose grid --voxels draws (as armdb build --voxel).")
@click.option("--port", type=int, default=None, help="Web port of the viewer (default: the first free one from 7000).")
@click.option("--fps", type=int, default=30, show_default=True, help="Frames per second of the animation.")
@click.option("--loop", is_flag=True, default=False, help="Repeat the animation instead of playing it once.")
def show_cmd(trajectory, scene, robot, voxels, voxel, port, fps, loop):
    """Show TRAJECTORY in a meshcat viewer: the arm's collision geometry (primitives and
    meshes), the obstacles, the end-effector path and the waypoints, with the motion as an
    animation. Prints the web address and serves until Ctrl-C."""
    from ..errors import ArmdbError
    from ..viz.meshcat import show
    if not voxel > 0:
        raise ArmdbError(f"--voxel {voxel}: must be a positive number of millimetres")
    if not fps > 0:
        raise ArmdbError(f"--fps {fps}: must be positive")
    if port is not None and not 0 < port < 65536:
        raise ArmdbError(f"--port {port}: must be between 1 and 65535")
    robot = robot.load() if not robot.is_default else None
    show(trajectory, scene=scene, block=True, voxel_mm=voxel if voxels else None, port=port, fps=fps, robot=robot,
         repetitions=1_000_000 if loop else 1, echo=click.echo)


COMMANDS = [show_cmd]
