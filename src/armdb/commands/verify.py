"""``armdb verify traj.json``: simulate a trajectory in MuJoCo and report contacts,
tracking, torques (sim vs analytic) and limits. Exit 1 on a contact or limit breach."""

from __future__ import annotations

import json
import sys

import click


@click.command("verify")
@click.argument("trajectory", type=click.Path(dir_okay=False))
@click.option("--urdf", type=click.Path(dir_okay=False), default=None,
              help="Robot URDF (default: the one the trajectory file names, if it is here; else the shipped arm).")
@click.option("--scene", "scene", type=click.Path(dir_okay=False), default=None,
              help="Scene file whose obstacles to simulate (default: the scene stored in the trajectory).")
@click.option("--plots", "plots", type=click.Path(file_okay=False), default=None,
              help="Write PNG figures (positions, velocities, torques sim vs analytic, end-effector path) here.")
@click.option("--json", "as_json", is_flag=True, default=False, help="Print the report as JSON.")
@click.option("--timestep", type=float, default=1e-3, show_default=True,
              help="Simulation time step in seconds (at most 0.001).")
@click.option("--wn", type=float, default=40.0, show_default=True,
              help="Bandwidth of the computed-torque feedback, rad/s (Kp = wn^2, Kd = 2 wn).")
def verify_cmd(trajectory, scene, urdf, plots, as_json, timestep, wn):
    """Simulate TRAJECTORY in MuJoCo among the scene's obstacles and a floor at z = 0.

    Reports every contact between the arm and an obstacle or the floor and between
    non-adjacent links (time and bodies), the tracking error, the simulated torques
    against the file's analytic ones, and any limit breach. Exits 1 when a contact or a
    breach is found, 0 when the trajectory is clean.
    """
    from ..errors import ArmdbError
    from ..verify.sim import format_report, verify
    if not wn > 0:
        raise ArmdbError(f"--wn {wn}: must be positive")
    from ..model.robot import load_robot
    robot = load_robot(urdf) if urdf is not None else None
    rep = verify(trajectory, scene=scene, robot=robot, timestep=timestep, wn=wn)
    written = []
    if plots:
        from ..verify.plots import write_verify_plots
        written = write_verify_plots(rep, plots)
    if as_json:
        s = rep.summary()
        s["plots"] = [str(p) for p in written]
        click.echo(json.dumps(s, indent=2))
    else:
        click.echo(format_report(rep))
        for p in written:
            click.echo(f"wrote {p}")
    sys.exit(0 if rep.ok else 1)


COMMANDS = [verify_cmd]
