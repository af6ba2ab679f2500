"""scripts/soak: its independent checks catch what they claim, and a short soak of every
scene kind runs clean."""

import importlib.machinery
import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from armdb.scene import parse_scene

ROOT = Path(__file__).resolve().parent.parent


def _soak():
    loader = importlib.machinery.SourceFileLoader("soak", str(ROOT / "scripts" / "soak"))
    spec = importlib.util.spec_from_loader("soak", loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


soak = _soak()


def _spline(q0, q1, duration):
    """A quintic Bezier at rest at both ends (velocity and acceleration zero) from q0 to q1."""
    ctrl = np.vstack([np.repeat(q0[None], 3, 0), np.repeat(q1[None], 3, 0)])
    return SimpleNamespace(duration=duration, knots=np.r_[np.zeros(6), np.ones(6)], ctrl=ctrl)


def test_limit_check_at_hand_computed_boundaries(robot):
    """Joint 1 moves d along the quintic smoothstep: peak speed 15/8 d/T, peak jerk 60 d/T^3.
    1 % inside either limit passes, 1 % outside fails, naming it."""
    q0 = (robot.lower + robot.upper) / 2
    d = np.radians(30.0)
    q1 = q0.copy()
    q1[0] += d
    names = lambda T: " ".join(soak.limit_violations(robot, soak.spline_dense(_spline(q0, q1, T))))
    t_speed = 15 / 8 * d / robot.velocity[0]
    t_jerk = (60 * d / robot.jerk[0]) ** (1 / 3)
    t_acc = (10 / np.sqrt(3) * d / robot.acceleration[0]) ** 0.5      # smoothstep's peak: 10/sqrt(3) d/T^2
    for T, name in ((t_speed, "speed"), (t_jerk, "jerk"), (t_acc, "acceleration")):
        assert name in names(T * 0.99), (name, T)
        assert name not in names(T * 1.01), (name, T)
    out = q0.copy()
    out[0] = robot.upper[0] + np.radians(1.0)
    assert any("position" in v for v in soak.limit_violations(robot, soak.spline_dense(_spline(q0, out, 60.0))))


def test_oracle_check_finds_a_path_through_an_obstacle(robot):
    """A result whose path passes through a sphere fails; the same path without it passes."""
    from oracle import PinOracle
    q0 = (robot.lower + robot.upper) / 2
    q1 = q0.copy()
    q1[0] += np.radians(60.0)
    mid = robot.tcp((q0 + q1) / 2)
    data = {"name": "t", "obstacles": [{"type": "sphere", "center": [float(x) for x in mid], "radius": 0.04}],
            "start": {"joints_deg": list(np.degrees(q0))}, "goal": {"joints_deg": list(np.degrees(q1))}}
    scene = parse_scene(data, "t")
    path = SimpleNamespace(waypoints_rad=np.array([q0, q1]), clearance={"certified_m": 0.5})
    res = SimpleNamespace(path=path, trajectory=None, summary={})
    row = soak.check_result(robot, scene, res, PinOracle(robot.urdf_path, scene.obstacles), None)
    assert row["path_contact"] and "collision" in soak.failed(row)
    assert "clearance bound" in soak.failed(row)             # a certified 0.5 m beside a contact
    free = parse_scene(dict(data, obstacles=[]), "t")
    path.clearance = {"certified_m": None}
    row = soak.check_result(robot, free, res, PinOracle(robot.urdf_path, ()), None)
    assert soak.failed(row) == []


def test_every_kind_makes_a_valid_scene(robot):
    rng = np.random.default_rng(0)
    for i, kind in enumerate(soak.scene_kinds()):
        data = soak.make_scene(robot, kind, rng, i)
        scene = parse_scene(data, data["name"])
        assert len(scene.obstacles) >= 1


@pytest.mark.slow
def test_short_soak_is_clean(tmp_path):
    out = tmp_path / "soak.json"
    n = len(soak.scene_kinds())
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "soak"), "--count", str(n), "--quick",
                        "--out", str(out)], capture_output=True, text=True, timeout=3600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    s = json.loads(out.read_text())["summary"]
    assert s["scenes"] == n and s["tracebacks"] == 0 and s["collisions"] == 0
    assert s["planned"] >= n // 2
