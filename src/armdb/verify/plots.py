"""PNG figures of a simulated trajectory (``armdb verify --plots``) and of the paper's
experiments (``armdb experiments``: Figs. 16–21): joint positions, velocities, torques
(simulated vs analytic), the end-effector path, and the RMS torque error per joint."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..viz.plots3d import draw_scene

JOINT_COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink"]


def _figure(w, h):
    from matplotlib.figure import Figure
    return Figure(figsize=(w, h), dpi=100)


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def _per_joint(t, curves, names, ylabel, title, path):
    """One row per joint; curves: list of (Y (K, n), times, label, style dict)."""
    n = len(names)
    fig = _figure(9, 1.7 * n + 0.8)
    axes = fig.subplots(n, 1, sharex=True)
    for j, ax in enumerate(np.atleast_1d(axes)):
        for Y, tt, label, style in curves:
            ax.plot(tt, Y[:, j], label=label if j == 0 else None, **style)
        vals = np.concatenate([Y[:, j] for Y, *_ in curves])
        if np.ptp(vals) < 1e-6:                        # a joint that does not move: no noise zoom
            m = float(np.mean(vals))
            ax.set_ylim(m - 1, m + 1)
        ax.set_ylabel(f"{names[j]}\n{ylabel}", fontsize=8)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[-1].set_xlabel("t (s)")
    np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=8, ncol=len(curves), framealpha=0.8)
    fig.suptitle(title, fontsize=9, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return _save(fig, path)


def _tcp(robot, q):
    return robot.tcp(q)


def draw_ee_path(ax, rep, n_poses=3):
    """Arm poses along the simulated motion, obstacles, planned and simulated TCP paths,
    contact points."""
    sim, traj, robot = rep.sim, rep.traj, rep.robot
    planned = _tcp(robot, traj.q)
    draw_scene(ax, robot, sim.q, rep.obstacles, n_poses=n_poses, path_label="simulated TCP",
               extra_paths=[(planned, {"color": "orange", "lw": 1.0, "ls": "--", "label": "planned TCP"})])
    if traj.waypoints_deg is not None:
        w = _tcp(robot, np.radians(traj.waypoints_deg))
        ax.scatter(w[:, 0], w[:, 1], w[:, 2], s=8, color="0.2", depthshade=False, label="waypoints")
    if rep.contacts:
        P = np.array([c.point for c in rep.contacts])
        ax.scatter(P[:, 0], P[:, 1], P[:, 2], s=60, marker="x", color="red", depthshade=False, label="contacts")


def write_verify_plots(rep, outdir) -> list[Path]:
    """positions.png, velocities.png, torques.png, torque_difference.png, tracking_error.png,
    ee_path.png."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sim, traj, robot = rep.sim, rep.traj, rep.robot
    names = list(robot.joint_names)
    ref = {"color": "0.3", "ls": "--", "lw": 1.0}
    simst = {"color": "tab:blue", "lw": 1.2}
    out = [
        _per_joint(sim.t, [(np.degrees(traj.q), traj.t, "trajectory", ref), (np.degrees(sim.q), sim.t, "MuJoCo", simst)],
                   names, "deg", "joint positions", outdir / "positions.png"),
        _per_joint(sim.t, [(np.degrees(traj.qd), traj.t, "trajectory", ref),
                           (np.degrees(sim.qd), sim.t, "MuJoCo", simst)],
                   names, "deg/s", "joint velocities", outdir / "velocities.png"),
    ]
    mode = sim.control.mode
    curves = [(sim.tau, sim.t, f"MuJoCo, applied ({mode})", simst)]
    if traj.tau is not None:
        curves.append((traj.tau, traj.t, "analytic RNEA (file)", {"color": "tab:red", "ls": "--", "lw": 1.0}))
    title = f"joint torques: MuJoCo ({sim.control.describe()}) vs analytic"
    if rep.tau_rms is not None:
        title += "\nRMS difference per joint: " + ", ".join(f"{v:.3g}" for v in rep.tau_rms) + " N m"
    out.append(_per_joint(sim.t, curves, names, "N m", title, outdir / "torques.png"))
    if rep.tau_sim_at_file is not None:
        out.append(_per_joint(traj.t, [(rep.tau_sim_at_file - traj.tau, traj.t, "MuJoCo - analytic", simst)],
                              names, "N m", f"torque difference, MuJoCo ({mode}) - analytic RNEA",
                              outdir / "torque_difference.png"))
    out.append(_per_joint(sim.t, [(np.degrees(sim.q_ref - sim.q), sim.t, "reference - simulated", simst)],
                          names, "deg", f"tracking error ({mode}; max per joint "
                          + ", ".join(f"{v:.3g}" for v in np.degrees(rep.track_max)) + " deg)",
                          outdir / "tracking_error.png"))
    fig = _figure(8, 7)
    ax = fig.add_subplot(projection="3d")
    draw_ee_path(ax, rep)
    ax.view_init(elev=24, azim=-52)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("end-effector path" + ("" if rep.collision_free else f"  ({len(rep.contacts)} contact(s))"))
    fig.tight_layout()
    out.append(_save(fig, outdir / "ee_path.png"))
    return out


def write_experiment_figure(rep, path, title="") -> Path:
    """The paper's Figs. 16–19: positions, velocities, torques and the end-effector path."""
    sim, traj, robot = rep.sim, rep.traj, rep.robot
    names = list(robot.joint_names)
    fig = _figure(13, 9.5)
    for k, (Y, unit, name) in enumerate(((np.degrees(sim.q), "deg", "joint positions"),
                                         (np.degrees(sim.qd), "deg/s", "joint velocities"),
                                         (sim.tau, "N m", "joint torques (solid: MuJoCo, dashed: analytic)"))):
        ax = fig.add_subplot(2, 2, k + 1)
        for j in range(robot.dof):
            c = JOINT_COLOURS[j % len(JOINT_COLOURS)]
            ax.plot(sim.t, Y[:, j], color=c, lw=1.2, label=names[j])
            if k == 2 and traj.tau is not None:
                ax.plot(traj.t, traj.tau[:, j], color=c, lw=0.9, ls="--")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(unit)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        if k == 0:       # one legend for the joints, above the plots (not over the curves)
            fig.legend(*ax.get_legend_handles_labels(), loc="upper center", ncol=robot.dof, fontsize=8,
                       frameon=False, bbox_to_anchor=(0.5, 0.955))
    ax = fig.add_subplot(2, 2, 4, projection="3d")
    draw_ee_path(ax, rep)
    ax.view_init(elev=24, azim=-52)
    ax.set_title("end-effector path", fontsize=10)
    ax.legend(loc="upper left", fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return _save(fig, path)


def write_torque_comparison(rep, path, title="") -> Path:
    """The paper's Fig. 20: each joint's torque, MuJoCo vs analytic."""
    sim, traj = rep.sim, rep.traj
    curves = [(sim.tau, sim.t, f"MuJoCo ({sim.control.mode})", {"color": "tab:blue", "lw": 1.2})]
    if traj.tau is not None:
        curves.append((traj.tau, traj.t, "analytic", {"color": "tab:red", "ls": "--", "lw": 1.0}))
    return _per_joint(sim.t, curves, list(rep.robot.joint_names), "N m", title or "torque comparison", path)


def write_rms_figure(labels, rms, joint_names, path, title="RMS torque error per joint") -> Path:
    """The paper's Fig. 21: RMS (sim - analytic) per joint for each experiment (bars) and
    each joint's trend across the experiments (lines). rms: (experiments, joints)."""
    rms = np.asarray(rms, dtype=float).reshape(len(labels), len(joint_names))
    fig = _figure(12, 4.5)
    a1, a2 = fig.subplots(1, 2)
    E, n = rms.shape
    w = 0.8 / max(1, E)
    x = np.arange(n)
    for e in range(E):
        a1.bar(x + (e - (E - 1) / 2) * w, np.nan_to_num(rms[e]), w, label=labels[e])
    a1.set_xticks(x, joint_names)
    a1.set_ylabel("RMS error (N m)")
    a1.set_title("per joint", fontsize=10)
    a1.legend(fontsize=8)
    a1.grid(axis="y", alpha=0.3)
    for j in range(n):
        a2.plot(np.arange(E), rms[:, j], marker="o", color=JOINT_COLOURS[j % len(JOINT_COLOURS)], label=joint_names[j])
    a2.set_xticks(np.arange(E), labels)
    a2.set_ylabel("RMS error (N m)")
    a2.set_title("trend over the experiments", fontsize=10)
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    pos = rms[np.isfinite(rms) & (rms > 0)]
    if pos.size and pos.max() / pos.min() > 100:         # clean and failed runs side by side
        a1.set_yscale("log")
        a2.set_yscale("log")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)
