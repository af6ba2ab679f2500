"""armdb.trajectory/1 files: round trip, CSV, atomic writes and one-line validation errors."""

import json
import os

import numpy as np
import pytest

import armdb
from armdb.model.dynamics import inverse_dynamics
from armdb.errors import TrajectoryError
from armdb.traj import TrajectorySettings, plan_trajectory
from armdb.traj.trajfile import FORMAT, KEYS, read_trajectory, trajectory_dict, write_csv, write_trajectory

PATH_DEG = [[0, 0, 0, 0, 0], [20, 10, -10, 0, 5], [40, 20, -20, -10, 5], [50, 30, -20, -20, 0]]


@pytest.fixture(scope="module")
def result(robot):
    return plan_trajectory(robot, np.radians(PATH_DEG), TrajectorySettings(pop_size=8, generations=3), seed=1)


@pytest.fixture
def written(tmp_path, result, robot):
    scene = {"name": "t", "obstacles": [{"type": "sphere", "center": [0.3, 0, 0.3], "radius": 0.05}]}
    p = write_trajectory(tmp_path / "traj.json", result, robot, scene=scene,
                         metrics={"path_length_tcp_m": 0.42, "min_clearance_m": np.float64(0.01)})
    return p, scene


def test_round_trip(written, result, robot):
    p, scene = written
    f = read_trajectory(p)
    assert f.format == FORMAT and f.armdb_version == armdb.__version__
    assert f.urdf == robot.urdf_path and f.joint_names == robot.joint_names
    assert f.scene == scene
    for k in ("t", "q", "qd", "qdd", "qddd", "tau"):
        np.testing.assert_array_equal(getattr(f, k), getattr(result, k))   # JSON floats round-trip
    np.testing.assert_allclose(f.waypoints_deg, np.degrees(result.waypoints))
    m = f.metrics
    assert m["path_length_tcp_m"] == 0.42 and m["min_clearance_m"] == 0.01
    for k in ("timings", "duration", "f1_before", "f1_after", "f2_before", "f2_after", "acc_reduction_pct",
              "jerk_reduction_pct", "limit_margins", "energy_before_J", "energy_after_J"):
        assert k in m
    assert m["duration"] == pytest.approx(f.duration)
    assert np.diff(f.t).max() <= 0.005 + 1e-12
    np.testing.assert_allclose(f.tau, inverse_dynamics(robot, f.q, f.qd, f.qdd), atol=1e-9)
    assert sorted(os.listdir(p.parent)) == ["traj.json"]          # no temp file left behind


def test_csv(tmp_path, result):
    p = write_csv(tmp_path / "traj.csv", result)
    header = p.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "q1", "q2"] and header[-1] == "tau5" and len(header) == 26
    data = np.loadtxt(p, delimiter=",", skiprows=1)
    assert data.shape == (len(result.t), 26)
    np.testing.assert_allclose(data[:, 0], result.t, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(data[:, 1:6], result.q, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(data[:, 21:26], result.tau, rtol=1e-10, atol=1e-12)


def _rewrite(p, tmp_path, fn):
    d = json.loads(p.read_text())
    fn(d)
    q = tmp_path / "bad.json"
    q.write_text(json.dumps(d))
    return q


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("qd"), "missing key 'qd'"),
    (lambda d: d.pop("metrics"), "missing key 'metrics'"),
    (lambda d: d.update(format="armdb.trajectory/2"), "not supported"),
    (lambda d: d.update(q=d["q"][:-1]), "'q' has shape"),
    (lambda d: d.update(tau=[r[:4] for r in d["tau"]]), "'tau' has shape"),
    (lambda d: d.update(qdd=[1.0, 2.0]), "'qdd' has shape"),
    (lambda d: d["q"][3].__setitem__(2, float("nan")), "NaN"),
    (lambda d: d.update(t=[x * 2 for x in d["t"]]), "step"),
    (lambda d: d["t"].__setitem__(2, d["t"][1]), "strictly increasing"),
    (lambda d: d.update(joint_names="joint1"), "joint_names"),
    (lambda d: d.update(waypoints_deg=[[0, 0, 0]]), "waypoints_deg"),
    (lambda d: d.update(scene=[1, 2]), "scene"),
    (lambda d: d["qddd"].__setitem__(0, [1, 2, "x", 4, 5]), "numeric"),
])
def test_validation_errors_are_one_line(written, tmp_path, edit, message):
    p, _ = written
    bad = _rewrite(p, tmp_path, edit)
    with pytest.raises(TrajectoryError, match=message) as e:
        read_trajectory(bad)
    assert "\n" not in str(e.value) and str(bad) in str(e.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(TrajectoryError, match="cannot read"):
        read_trajectory(tmp_path / "missing.json")
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(TrajectoryError, match="not valid JSON"):
        read_trajectory(p)
    p.write_text("[1, 2]")
    with pytest.raises(TrajectoryError, match="JSON object"):
        read_trajectory(p)


def test_failed_write_keeps_the_old_file(written, result, robot):
    p, _ = written
    before = p.read_bytes()
    with pytest.raises(TypeError):
        write_trajectory(p, result, robot, metrics={"bad": object()})
    assert p.read_bytes() == before
    assert sorted(os.listdir(p.parent)) == ["traj.json"]


def test_writer_refuses_non_finite_samples(tmp_path, result, robot):
    import copy
    r = copy.copy(result)
    r.q = result.q.copy()
    r.q[5, 1] = np.nan
    with pytest.raises(TrajectoryError, match="non-finite"):
        write_trajectory(tmp_path / "t.json", r, robot)
    assert not (tmp_path / "t.json").exists()


def test_dict_has_exactly_the_format_keys(result, robot):
    d = trajectory_dict(result, robot)
    assert set(d) == set(KEYS) | {"model"}
    assert d["model"]["urdf"] == robot.urdf_path and d["model"]["key"] == robot.sha256
    assert d["scene"] is None
    json.dumps(d, allow_nan=False)


def test_interrupted_rename_leaves_old_file_and_no_temp(written, result, robot, monkeypatch):
    p, _ = written
    before = p.read_bytes()

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(TrajectoryError, match="cannot write"):
        write_trajectory(p, result, robot)
    assert p.read_bytes() == before
    assert sorted(os.listdir(p.parent)) == ["traj.json"]
