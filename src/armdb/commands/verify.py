"""``armdb verify traj.json``: simulate a trajectory in MuJoCo and report contacts,
tracking, torques (sim vs analytic) and limits. Exit 1 on a contact or limit breach."""

from __future__ import annotations

import json
import sys

import click

from ..errors import ArmdbError
from .model_options import robot_options
from ..verify.sim import CONTROLS, DEFAULT_BANDWIDTH_HZ, DEFAULT_DAMPING_RATIO


def _gains(value, flag):
    if value is None:
        return None
    try:
        return tuple(float(x) for x in value.split(","))
    except ValueError:
        raise ArmdbError(f"{flag} {value}: expected comma-separated numbers, one per joint") from None


@click.command("verify")
@click.argument("trajectory", type=click.Path(dir_okay=False))
@robot_options
@click.option("--scene", "scene", type=click.Path(dir_okay=False), default=None,
              help="Scene file whose obstacles to simulate (default: the scene stored in the trajectory).")
@click.option("--plots", "plots", type=click.Path(file_okay=False), default=None,
              help="Write PNG figures (positions, velocities, torques sim vs analytic, end-effector path) here.")
@click.option("--json", "as_json", is_flag=True, default=False, help="Print the report as JSON.")
@click.option("--timestep", type=float, default=1e-3, show_default=True,
              help="Simulation time step in seconds (at most 0.001).")
@click.option("--control", type=click.Choice(CONTROLS), default="servo", show_default=True,
              help="servo: PD position/velocity servos on the set-points, no model (the torques are MuJoCo's "
                   "measurement, independent of the analytic ones); servo-ff: the same plus the analytic RNEA "
                   "torque as feed-forward; computed-torque: MuJoCo's inverse dynamics of the same URDF "
                   "(agrees with the analytic torques by construction).")
@click.option("--bandwidth", type=float, default=DEFAULT_BANDWIDTH_HZ, show_default=True,
              help="Closed-loop bandwidth in Hz: servo gains Kp = I wn^2, Kd = 2 zeta I wn from each joint's "
                   "largest inertia I along the motion, wn = 2 pi bandwidth (computed torque: Kp = wn^2, Kd = 2 zeta wn).")
@click.option("--damping-ratio", type=float, default=DEFAULT_DAMPING_RATIO, show_default=True,
              help="Damping ratio zeta of the feedback.")
@click.option("--kp", default=None, metavar="LIST", help="Servo Kp per joint, N m/rad, comma-separated (overrides).")
@click.option("--kd", default=None, metavar="LIST",
              help="Servo Kd per joint, N m s/rad, comma-separated (default with --kp: 2 zeta sqrt(Kp I)).")
def verify_cmd(trajectory, scene, robot, plots, as_json, timestep, control, bandwidth, damping_ratio, kp, kd):
    """Simulate TRAJECTORY in MuJoCo among the scene's obstacles and a floor at z = 0.

    The joints are driven by position/velocity servos (PD gains from the inertia and
    --bandwidth, torques clipped to the URDF's effort) unless --control says otherwise.
    Reports every contact between the arm and an obstacle or the floor and between
    non-adjacent links (time and bodies), the tracking error, the applied torques against
    the file's analytic ones, the time spent at the torque limit, and any limit breach.
    Exits 1 when a contact or a breach is found, 0 when the trajectory is clean.
    """
    from ..verify.sim import Control, format_report, verify
    ctl = Control(control, bandwidth, damping_ratio, _gains(kp, "--kp"), _gains(kd, "--kd"))
    robot = robot.load() if not robot.is_default else None
    rep = verify(trajectory, scene=scene, robot=robot, timestep=timestep, control=ctl)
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
