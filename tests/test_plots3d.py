"""Static 3-D pictures (armdb.viz.plots3d): the primitives' polygons are where the geometry
is, and the PNG shows the arm, the obstacles and the path."""

from __future__ import annotations

import numpy as np
import pytest

from armdb.viz import plots3d
from armdb.model.robot import BOX, CYLINDER, SPHERE, load_robot
from armdb.model.shapes import Shape
from armdb.scene import Obstacle

from sim_helpers import TABLE4_DEG

ROBOT = load_robot()
OBSTACLES = (
    Obstacle("sphere", np.array([0.25, 0.15, 0.25]), radius=0.05),
    Obstacle("box", np.array([0.30, 0.10, 0.10]), size=np.array([0.1, 0.1, 0.1])),
    Obstacle("cylinder", np.array([0.35, 0.30, 0.20]), radius=0.05, height=0.15),
)


def _random_pose(rng):
    from armdb.model.robot import rpy_matrix
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*rng.uniform(-np.pi, np.pi, 3))
    T[:3, 3] = rng.uniform(-1, 1, 3)
    return T


@pytest.mark.parametrize("kind, size", [(CYLINDER, (0.035, 0.36, 0)), (BOX, (0.09, 0.04, 0.03)),
                                        (SPHERE, (0.05, 0, 0))])
def test_polygons_lie_on_the_primitive(kind, size):
    T = _random_pose(np.random.default_rng(kind))
    polys = Shape(["sphere", "box", "cylinder"][kind], T, np.array(size)).polygons()
    assert all(p.shape == (4, 3) for p in polys)          # quads only (no ragged face arrays)
    P = np.concatenate(polys)
    local = (P - T[:3, 3]) @ T[:3, :3]                     # back into the primitive's frame
    if kind == CYLINDER:
        r = np.hypot(local[:, 0], local[:, 1])
        assert np.all(r <= size[0] + 1e-12) and np.all(np.abs(local[:, 2]) <= size[1] / 2 + 1e-12)
        side = np.abs(np.abs(local[:, 2]) - size[1] / 2) > 1e-9
        np.testing.assert_allclose(r[side], size[0])       # side vertices on the mantle
        np.testing.assert_allclose(np.ptp(local[:, 2]), size[1])
    elif kind == BOX:
        np.testing.assert_allclose(np.abs(local), np.broadcast_to(np.array(size) / 2, local.shape), atol=1e-12)
    else:
        np.testing.assert_allclose(np.linalg.norm(P - T[:3, 3], axis=1), size[0])


def test_robot_polygons_follow_the_kinematics():
    # arm straight up at q = 0: link2's cylinder spans its URDF extent along z
    g2 = [g for g in ROBOT.geoms if g.body == 2][0]
    z0 = ROBOT.fk(np.zeros(5))[2][2, 3] + g2.pose[2, 3]
    polys, bodies = plots3d.robot_polys(ROBOT, np.zeros(5))
    P = np.array([p for p, b in zip(polys, bodies) if b == 2]).reshape(-1, 3)
    np.testing.assert_allclose([P[:, 2].min(), P[:, 2].max()], [z0 - g2.size[1] / 2, z0 + g2.size[1] / 2], atol=1e-12)
    np.testing.assert_allclose(np.hypot(P[:, 0], P[:, 1]).max(), g2.size[0])
    # posed: the gripper's polygons span its boxes along link 5's axis, the TCP beyond
    q = np.radians([30, 40, 20, -30, 10])
    F5 = ROBOT.fk(q)[5]
    polys, bodies = plots3d.robot_polys(ROBOT, q)
    P5 = np.array([p for p, b in zip(polys, bodies) if b == 5]).reshape(-1, 3)
    local = (P5 - F5[:3, 3]) @ F5[:3, :3]
    g5 = [g for g in ROBOT.geoms if g.body == 5]
    lo = min(g.pose[2, 3] - g.size[2] / 2 for g in g5)
    hi = max(g.pose[2, 3] + g.size[2] / 2 for g in g5)
    np.testing.assert_allclose([local[:, 2].min(), local[:, 2].max()], [lo, hi], atol=1e-12)
    np.testing.assert_allclose((ROBOT.tcp(q) - F5[:3, 3]) @ F5[:3, :3], ROBOT.tool[:3, 3], atol=1e-12)
    assert set(bodies) == set(range(ROBOT.dof + 1))


def test_write_scene_png(tmp_path):
    from PIL import Image
    W = np.radians(TABLE4_DEG)
    path = np.concatenate([np.linspace(W[i], W[i + 1], 8, endpoint=False) for i in range(len(W) - 1)] + [W[-1:]])
    f = plots3d.write_scene_png(ROBOT, path, OBSTACLES, tmp_path / "sub" / "scene.png", n_poses=4, title="Table 4")
    assert f.exists()
    img = np.asarray(Image.open(f).convert("RGB")).astype(int)
    assert img.shape == (660, 1320, 3)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert len({tuple(c) for c in img.reshape(-1, 3) // 16}) > 40
    assert np.sum((r - g > 60) & (r - b > 60)) > 500        # the obstacles (red)
    assert np.sum((b - r > 60) & (b > 120)) > 1500          # the arm (blues)
    assert np.sum((r < 40) & (g < 40) & (b < 40)) > 300     # the end-effector path (black)


def test_draw_scene_draws_the_requested_poses():
    from matplotlib.figure import Figure
    ax = Figure().add_subplot(projection="3d")
    W = np.radians(TABLE4_DEG[:5])
    tcp = plots3d.draw_scene(ax, ROBOT, W, OBSTACLES, n_poses=3)
    np.testing.assert_allclose(tcp, ROBOT.tcp(W))
    # one collection per obstacle and one per drawn pose
    assert len(ax.collections) - 2 == len(OBSTACLES) + 3     # + start and goal markers
