"""Point-cloud obstacles (type: points): files (PLY, PCD, NPY, inline), sensor pose, voxels
against a scipy KD-tree, exact checks against python-fcl/coal spheres, downsampling, cropping to
the reach, and bad input."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from armdb.cspace.exact import Checker
from armdb.errors import SceneError
from armdb.grid import VoxelGrid
from armdb.model.shapes import downsample_points
from armdb.scene import fit_scene, parse_obstacles, parse_scene
from armdb.scene.points import MAX_POINTS

from oracle import distance, link_objects, obj, touches

GRID = VoxelGrid(np.array([-0.2, -0.2, -0.2]), 0.02, (20, 20, 20))


def _box_point_distance(lo, hi, p):
    return np.linalg.norm(np.maximum(0, np.maximum(lo - p, p - hi)), axis=-1)


def _kdtree_voxels(world, r, grid):
    """Voxels some ball meets: KD-tree candidates near each voxel centre, then exact box distances."""
    ids = grid.all_ids()
    lo, hi = grid.box(ids)
    tree = cKDTree(world)
    near = tree.query_ball_point(grid.centers(ids), r + grid.edge * np.sqrt(3) / 2 + 1e-9)
    dist = np.array([_box_point_distance(lo[v], hi[v], world[c]).min() if c else np.inf for v, c in enumerate(near)])
    return ids, dist


@pytest.mark.parametrize("r", [0.003, 0.006, 0.013, 0.031])
def test_point_voxels_match_kdtree(rng, r):
    pts = rng.normal(0, 0.07, (3000, 3))
    rpy = [float(x) for x in rng.uniform(-90, 90, 3)]
    (ob,) = parse_obstacles([{"type": "points", "points": pts.tolist(), "radius": r, "center": [0.01, 0.02, -0.03],
                              "rpy_deg": rpy}])
    world = pts @ ob.pose[:3, :3].T + ob.pose[:3, 3]
    ids, dist = _kdtree_voxels(world, r, GRID)
    got = np.isin(ids, ob.shape.voxelize(GRID))
    clear = np.abs(dist - r) > 1e-7                       # not on a ball's surface
    np.testing.assert_array_equal(got[clear], (dist <= r)[clear])
    assert 50 < got.sum() < len(ids) - 50


def test_files_and_inline_agree(tmp_path, rng):
    pts = rng.uniform(-0.1, 0.1, (500, 3))
    np.save(tmp_path / "c.npy", pts)
    trimesh.PointCloud(pts).export(tmp_path / "c.ply")
    with open(tmp_path / "c.pcd", "w") as f:             # PCL's ASCII PCD, written by hand
        f.write("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                f"WIDTH {len(pts)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(pts)}\nDATA ascii\n")
        f.writelines(f"{x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in pts.astype(np.float32))
    obs = parse_obstacles([{"type": "points", "file": f"c.{s}", "radius": 0.01} for s in ("npy", "ply", "pcd")]
                          + [{"type": "points", "points": pts.tolist(), "radius": 0.01}], "s.yaml", tmp_path)
    for ob in obs:
        np.testing.assert_allclose(np.sort(ob.cloud.points, axis=0), np.sort(pts, axis=0), atol=1e-7)


def _ball(p, r):
    T = np.eye(4)
    T[:3, 3] = p
    return obj(0, [r, 0, 0], T)


def test_point_checks_match_python_fcl(robot, rng):
    hits = 0
    for _ in range(4):
        c = rng.uniform([-0.3, -0.3, 0.2], [0.3, 0.3, 0.45])
        pts = c + rng.normal(0, 0.06, (150, 3))
        (ob,) = parse_obstacles([{"type": "points", "points": pts.tolist(), "radius": 0.015,
                                  "orientation": [1, 0, 0, 0]}])
        balls = [_ball(p, 0.015) for p in pts]
        q = rng.uniform(robot.lower, robot.upper, (25, robot.dof))
        ch = Checker(robot, [ob])
        got, clear = ch.obstacle_hits(q), ch.clearance(q)
        np.testing.assert_array_equal(Checker(robot, [ob], mode="sampled").obstacle_hits(q), got)
        grown = Checker(robot, [ob], margin=0.01).obstacle_hits(q)
        assert np.all(grown[got]) and np.all(grown == (clear <= 0.01))
        for x, g, d in zip(q, got, clear):
            links = [a for _, a in link_objects(robot, x)]
            want = any(touches(a, b) for a in links for b in balls)
            assert g == want
            dist = 0.0 if want else min(distance(a, b) for a in links for b in balls)
            assert abs(d - dist) < 1e-6
            hits += want
    assert 3 < hits < 97


def test_downsampling_is_conservative(rng):
    pts = rng.normal(0, 0.02, (20000, 3))
    small, r = downsample_points(pts, 0.004, 0.01)
    assert len(small) < len(pts) / 4 and 0.004 < r <= 0.004 + 0.01 * np.sqrt(3) / 2 + 1e-12
    d, _ = cKDTree(small).query(pts)
    assert np.all(d + 0.004 <= r + 1e-12)                  # each original ball inside a new one
    (ob,) = parse_obstacles([{"type": "points", "points": pts.tolist(), "radius": 0.004, "downsample": 0.01}])
    assert len(ob.cloud.points) == len(small) and ob.radius == pytest.approx(r)


def test_crop_to_reach_keeps_what_the_arm_can_meet(robot, rng):
    pts = rng.uniform(-3, 3, (4000, 3))
    data = {"obstacles": [{"type": "points", "points": pts.tolist(), "radius": 0.01}],
            "start": {"joints_deg": [0] * robot.dof}, "goal": {"joints_deg": [0] * robot.dof}}
    scene = parse_scene(data)
    cropped = fit_scene(robot, scene)
    kept = cropped.obstacles[0].cloud.points
    assert 0 < len(kept) < len(pts) / 4
    q = rng.uniform(robot.lower, robot.upper, (300, robot.dof))
    np.testing.assert_array_equal(Checker(robot, scene.obstacles).obstacle_hits(q),
                                  Checker(robot, cropped.obstacles).obstacle_hits(q))


def _ply_header(n):
    return f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\n" \
           "property float z\nend_header\n"


@pytest.mark.parametrize("make, msg", [
    (lambda d: np.save(d / "c.npy", np.array([[0, 0, 0], [np.nan, 0, 0]])), "point 1 is not finite"),
    (lambda d: np.save(d / "c.npy", np.zeros((0, 3))), "no points"),
    (lambda d: np.save(d / "c.npy", np.zeros((4, 2))), "shape"),
    (lambda d: (d / "c.ply").write_bytes(b"not a ply"), "cannot read"),
    (lambda d: (d / "c.ply").write_text(_ply_header(0)), "no points"),
    (lambda d: (d / "c.ply").write_bytes(_ply_header(10_000_000).encode() + b"\0" * 64), "more than armdb reads"),
    (lambda d: (d / "c.ply").write_bytes(_ply_header(10).encode() + b"\0" * 8), "cannot read"),
    (lambda d: (d / "c.pcd").write_text("VERSION 0.7\nFIELDS x y z\nPOINTS 10000000\nDATA ascii\n"),
     "more than armdb reads"),
    (lambda d: (d / "c.xyz").write_text("0 0 0\n"), "unknown point cloud format"),
])
def test_bad_clouds_are_one_line(tmp_path, make, msg):
    make(tmp_path)
    name = next(p.name for p in tmp_path.iterdir())
    with pytest.raises(SceneError, match=msg) as e:
        parse_obstacles([{"type": "points", "file": name, "radius": 0.01}], "s.yaml", tmp_path)
    assert "\n" not in str(e.value) and "obstacles[0]" in str(e.value)


def test_bad_inline_points():
    with pytest.raises(SceneError, match=r"points\[1\]: must be a list of 3"):
        parse_obstacles([{"type": "points", "points": [[0, 0, 0], [0, 0]], "radius": 0.01}])
    with pytest.raises(SceneError, match="not finite"):
        parse_obstacles([{"type": "points", "points": [[0, 0, float("inf")]], "radius": 0.01}])
    (ob,) = parse_obstacles([{"type": "points", "points": [[0, 0, 0], [0, 0, float("nan")]], "radius": 0.01,
                              "skip_nonfinite": True}])
    assert len(ob.cloud.points) == 1
    assert MAX_POINTS < 10 ** 7


@pytest.mark.parametrize("make, msg", [
    (lambda d: (d / "c.ply").write_bytes(_ply_header(10_000_000).encode() + b"\0" * 64), "more than armdb reads"),
    (lambda d: np.save(d / "c.npy", np.array([[0.3, 0, 0.3], [np.inf, 0, 0]])), "not finite"),
    (lambda d: np.save(d / "c.npy", np.zeros((0, 3))), "no points"),
])
def test_query_refuses_bad_clouds_and_writes_nothing(tmp_path, make, msg):
    import yaml
    from click.testing import CliRunner
    from armdb.cli import main
    make(tmp_path)
    name = next(p.name for p in tmp_path.iterdir())
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"obstacles": [{"type": "points", "file": name, "radius": 0.01}],
                                                     "start": {"joints_deg": [0, 0, 0, 0, 0]},
                                                     "goal": {"joints_deg": [30, 0, 0, 0, 0]}}))
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["query", str(tmp_path / "s.yaml"), "--out", str(out / "t.json"),
                                  "--path-out", str(out / "p.json")])
    assert r.exit_code == 2 and msg in r.output and len(r.output.strip().splitlines()) == 1
    assert not out.exists()
