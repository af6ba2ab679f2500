"""Moving obstacles: keyframed poses over time, and an open database's incremental
extraction (only what changed) against a fresh full extraction of every scene."""

import numpy as np
import pytest

from armdb.db import open_db
from armdb.errors import SceneError
from armdb.scene import obstacles_at, parse_obstacles, parse_scene
from armdb.scene.motion import motion_end
from armdb.scene.poses import rpy_matrix

MOVING = {"type": "box", "center": [0.3, 0, 0.2], "size": [0.1, 0.05, 0.2],
          "motion": [{"t": 0, "center": [0.3, -0.2, 0.2]}, {"t": 2, "center": [0.3, 0.2, 0.4], "rpy_deg": [0, 0, 90]}]}


def test_keyframes_interpolate():
    (ob,) = parse_obstacles([MOVING])
    a, b, c, d = (obstacles_at([ob], t)[0] for t in (-1.0, 0.0, 1.0, 5.0))
    np.testing.assert_allclose(a.center, [0.3, -0.2, 0.2])
    np.testing.assert_allclose(c.center, [0.3, 0.0, 0.3])
    np.testing.assert_allclose(d.center, [0.3, 0.2, 0.4])
    np.testing.assert_allclose(b.pose[:3, :3], np.eye(3), atol=1e-12)           # its own orientation at t = 0
    np.testing.assert_allclose(c.pose[:3, :3], rpy_matrix(0, 0, np.pi / 4), atol=1e-12)   # half way: slerp
    np.testing.assert_allclose(d.pose[:3, :3], rpy_matrix(0, 0, np.pi / 2), atol=1e-12)
    scene = parse_scene({"obstacles": [MOVING, {"type": "sphere", "center": [0, 0.3, 0.3], "radius": 0.05}],
                         "start": {"joints_deg": [0] * 5}, "goal": {"joints_deg": [0] * 5}})
    assert motion_end(scene) == 2.0
    assert obstacles_at(scene, 1.0)[1] is scene.obstacles[1]                     # still: the same object


@pytest.mark.parametrize("motion, msg", [
    ([{"t": 0}], "at least 2"),
    ([{"t": 1}, {"t": 0.5}], "must increase"),
    ([{"t": 0}, {"center": [0, 0, 0]}], "with t"),
    ([{"t": 0}, {"t": 1, "orientation": [0, 0, 0, 0]}], "zero length"),
])
def test_bad_motion(motion, msg):
    with pytest.raises(SceneError, match=msg):
        parse_obstacles([{**MOVING, "motion": motion}])


def test_incremental_extraction_equals_full(robot, db20_path, rng):
    live, fresh = open_db(db20_path, robot), open_db(db20_path, robot)
    pts = rng.normal(0, 0.04, (3000, 3))
    still = parse_obstacles([{"type": "cylinder", "center": [-0.3, 0.1, 0.2], "radius": 0.04, "height": 0.3,
                              "axis": [1, 0, 1]}])
    cloud_spec = {"type": "points", "points": pts.tolist(), "radius": 0.01,
                  "motion": [{"t": 0, "center": [0.3, -0.3, 0.2]}, {"t": 1, "center": [0.2, 0.3, 0.35],
                                                                      "rpy_deg": [40, 0, 0]}]}
    moving = parse_obstacles([MOVING, cloud_spec])
    n_changed = 0
    for k, t in enumerate(np.r_[np.linspace(0, 2, 12), rng.uniform(0, 2, 3), [2.0, 2.0]]):
        obs = still + obstacles_at(moving, float(t))
        if k % 9 == 4:
            obs = obs[:2] + obs[:1]                  # an obstacle gone, one twice
        got = live.extract(obs)
        fresh._live, fresh._extracted = None, False
        want = fresh.extract(obs)
        np.testing.assert_array_equal(got.blocked, want.blocked)
        np.testing.assert_array_equal(got.obstacle_voxels, want.obstacle_voxels)
        n_changed += int(got.blocked.sum() != want.base.sum())
    assert live._live is not None and n_changed > 10
    assert live.extract([]).blocked.sum() == live.scqd.sum()
    live.close()
    fresh.close()


def test_query_refuses_a_moving_scene(tmp_path):
    import yaml
    from click.testing import CliRunner
    from armdb.cli import main
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"obstacles": [MOVING], "start": {"joints_deg": [0] * 5},
                                                     "goal": {"joints_deg": [30, 0, 0, 0, 0]}}))
    r = CliRunner().invoke(main, ["query", str(tmp_path / "s.yaml"), "--no-trajectory"])
    assert r.exit_code == 2 and "obstacles[0].motion" in r.output and len(r.output.strip().splitlines()) == 1
