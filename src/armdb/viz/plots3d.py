"""Static 3-D pictures (matplotlib, PNG): the arm's collision primitives at a few poses
along a path, the obstacles and the end-effector path.

Everything is drawn as shaded polygons (Poly3DCollection) from the same shapes the
planner and the simulator use (Shape.polygons): robot.geoms posed by robot.fk, the
scene's obstacles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model.robot import RobotModel

OBSTACLE_COLOUR = (0.85, 0.2, 0.2)


def robot_polys(robot: RobotModel, q):
    """Polygons of every collision primitive of the arm at q, with the body index of each."""
    F = robot.fk(np.asarray(q, dtype=float))
    polys, bodies = [], []
    for g in robot.geoms:
        p = g.shape.polygons(F[g.body])
        polys += p
        bodies += [g.body] * len(p)
    return polys, bodies


def obstacle_polys(ob):
    return ob.shape.polygons()


# -- drawing onto a matplotlib 3-D axes ---------------------------------------------------

def draw_polys(ax, polys, colour, alpha=1.0, edge=None, lw=0.2):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    if not polys:
        return None
    pc = Poly3DCollection(polys, facecolors=[colour], alpha=alpha, shade=True, lightsource=None,
                          edgecolors=edge if edge is not None else [tuple(0.5 * np.asarray(colour[:3]))],
                          linewidths=lw)
    ax.add_collection3d(pc, autolim=False)      # limits are set by set_equal
    return pc


def draw_robot(ax, robot: RobotModel, q, colour=(0.25, 0.45, 0.8), alpha=1.0):
    polys, _ = robot_polys(robot, q)
    draw_polys(ax, polys, colour, alpha)
    return np.concatenate(polys)


def draw_obstacles(ax, obstacles, colour=OBSTACLE_COLOUR, alpha=0.45):
    pts = []
    for ob in obstacles:
        p = obstacle_polys(ob)
        draw_polys(ax, p, colour, alpha, lw=0.0 if len(p) > 100 else 0.3)   # no edges on fine tessellations
        pts.append(np.concatenate(p))
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def draw_floor(ax, lo, hi):
    """A faint grid at z = 0 over the x-y extent [lo, hi]."""
    xs = np.linspace(lo[0], hi[0], 9)
    ys = np.linspace(lo[1], hi[1], 9)
    for x in xs:
        ax.plot([x, x], [ys[0], ys[-1]], [0, 0], color="0.8", lw=0.5, zorder=0)
    for y in ys:
        ax.plot([xs[0], xs[-1]], [y, y], [0, 0], color="0.8", lw=0.5, zorder=0)


def set_equal(ax, pts, pad=0.05):
    """Equal scale on all axes around the points, floor included."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 3)
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    lo[2] = min(lo[2], 0.0)
    c, h = (lo + hi) / 2, np.max(hi - lo) / 2
    ax.set_xlim(c[0] - h, c[0] + h)
    ax.set_ylim(c[1] - h, c[1] + h)
    ax.set_zlim(max(c[2] - h, -0.02), max(c[2] - h, -0.02) + 2 * h)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    return c - h, c + h


def pose_colours(k):
    """Light to dark blue for poses from start to goal."""
    from matplotlib import colormaps
    cm = colormaps["Blues"]
    return [cm(0.35 + 0.6 * i / max(1, k - 1))[:3] for i in range(k)]


def draw_scene(ax, robot: RobotModel, path_q, obstacles=(), n_poses=4, path_label="end-effector path",
               extra_paths=()):
    """Arm at ``n_poses`` poses along path_q (first and last included), obstacles, TCP path."""
    path_q = np.atleast_2d(np.asarray(path_q, dtype=float))
    idx = np.unique(np.linspace(0, len(path_q) - 1, max(1, n_poses)).round().astype(int))
    pts = [draw_obstacles(ax, obstacles)]
    for c, i in zip(pose_colours(len(idx)), idx):
        a = 1.0 if i in (idx[0], idx[-1]) else 0.55
        pts.append(draw_robot(ax, robot, path_q[i], colour=c, alpha=a))
    tcp = robot.tcp(path_q)
    ax.plot(tcp[:, 0], tcp[:, 1], tcp[:, 2], color="black", lw=1.6, label=path_label, zorder=10)
    ax.scatter(*tcp[0], color="green", s=30, depthshade=False, label="start", zorder=11)
    ax.scatter(*tcp[-1], color="purple", s=30, depthshade=False, label="goal", zorder=11)
    for xyz, style in extra_paths:
        ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], zorder=10, **style)
    pts.append(tcp)
    lo, hi = set_equal(ax, np.concatenate(pts))
    draw_floor(ax, lo, hi)
    return tcp


def write_scene_png(robot: RobotModel, path_q_rad, obstacles, filename, n_poses: int = 4, title: str | None = None,
                    dpi: int = 110) -> Path:
    """PNG of the arm at ``n_poses`` poses along ``path_q_rad`` (M, n), the obstacles and
    the end-effector path: a perspective view and a top view side by side."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(12, 6), dpi=dpi)
    for k, (elev, azim, name) in enumerate(((24, -52, "perspective"), (89, -90, "top view"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        draw_scene(ax, robot, path_q_rad, obstacles, n_poses)
        ax.view_init(elev=elev, azim=azim)
        if elev > 80:
            ax.set_proj_type("ortho")
            ax.set_zticks([])
            ax.set_zlabel("")
        ax.set_title(name, fontsize=10)
        if k == 0:
            ax.legend(loc="upper left", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.04, top=0.92, wspace=0.05)
    filename = Path(filename)
    filename.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(filename)
    return filename
