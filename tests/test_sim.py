"""MuJoCo verification (armdb.verify.sim, ``armdb verify``). Independent truths: pinocchio's RNEA
for the torques, python-fcl on the URDF primitives and hand-placed obstacles for contacts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from armdb.verify import sim
from armdb.cli import main
from armdb.errors import ArmdbError, TrajectoryError
from armdb.model.robot import load_robot
from armdb.scene import Obstacle, Scene, Endpoint

from sim_helpers import TABLE4_DEG, fcl_clearance, fcl_contacts, quintic_trajectory, rnea_torques, write

ROBOT = load_robot()

# obstacles of the paper's Table 2 scene; the Table 4 path on this arm clears them (checked
# with FCL below)
TABLE2_OBSTACLES = (
    Obstacle("sphere", np.array([0.25, 0.15, 0.25]), radius=0.05),
    Obstacle("box", np.array([0.30, 0.10, 0.10]), size=np.array([0.1, 0.1, 0.1])),
    Obstacle("cylinder", np.array([0.35, 0.30, 0.20]), radius=0.05, height=0.15),
)
TABLE2_DICT = {"name": "table2", "obstacles": [
    {"type": "sphere", "center": [0.25, 0.15, 0.25], "radius": 0.05},
    {"type": "box", "center": [0.30, 0.10, 0.10], "size": [0.1, 0.1, 0.1]},
    {"type": "cylinder", "center": [0.35, 0.30, 0.20], "radius": 0.05, "height": 0.15}],
    "start": {"joints_deg": [-5, 0, 0, 0, 0]}, "goal": {"joints_deg": [30, -30, 10, -15, -20]}, "options": {}}

# bounds asserted for a clean run (measured: tracking max 3.3e-5 rad, torque RMS <= 4e-4 N m).
# The controller uses the very model the analytic torques come from, so what remains is the
# 1 ms zero-order hold of the commanded acceleration and the integrator: tracking error
# ~ jerk * dt^2 scale, torque error ~ M * (Kp e + Kd e'). 2e-4 rad (0.01 deg) and 0.01 N m
# (< 0.1 % of the largest torque, 12 N m on joint 2, and 0.02 % of the 45.65 N m limit)
# leave a factor >= 6 for other paths while still catching a wrong mass, frame or sign
# (any of those gives errors of 0.1-10 N m).
TRACK_MAX_RAD = 2e-4
TORQUE_RMS_NM = 1e-2


@pytest.fixture(scope="module")
def table4():
    return quintic_trajectory(ROBOT, TABLE4_DEG, scene=TABLE2_DICT)


def cli(*args):
    r = CliRunner().invoke(main, list(map(str, args)))
    return r.exit_code, r.output


# -- the model ---------------------------------------------------------------------------

def test_model_from_urdf_matches_pinocchio():
    import mujoco
    sm = sim.build_model(ROBOT, TABLE2_OBSTACLES)
    m = sm.model
    assert m.opt.timestep <= 1e-3
    assert m.nu == ROBOT.dof and m.njnt == ROBOT.dof
    np.testing.assert_allclose(m.jnt_range, np.stack([ROBOT.lower, ROBOT.upper], 1))
    assert m.jnt_limited.all()
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], ROBOT.effort)
    # every collision primitive of the URDF, the floor and the three obstacles
    assert m.ngeom == len(ROBOT.geoms) + 1 + 3
    assert sorted(set(sm.geom_label)) == sorted(set(ROBOT.body_names) | {"floor", "obstacle0:sphere",
                                                                          "obstacle1:box", "obstacle2:cylinder"})
    for b, body in enumerate(ROBOT.bodies):
        assert m.body(body.name).mass[0] == pytest.approx(body.mass)
    # inverse dynamics of the MuJoCo model equals pinocchio's RNEA on the URDF
    ctrl = sim.build_model(ROBOT, (), floor=False).model
    ctrl.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(ctrl)
    rng = np.random.default_rng(1)
    q = rng.uniform(ROBOT.lower, ROBOT.upper, (20, 5))
    qd, qdd = rng.normal(size=(20, 5)) * 2, rng.normal(size=(20, 5)) * 5
    ref = rnea_torques(ROBOT, q, qd, qdd)
    for k in range(20):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(ctrl, d)
        np.testing.assert_allclose(d.qfrc_inverse, ref[k], atol=1e-9)


def test_contact_filter_excludes_adjacent_links_and_base_floor():
    m = sim.build_model(ROBOT, TABLE2_OBSTACLES).model
    sm = sim.build_model(ROBOT, TABLE2_OBSTACLES)
    ct, ca, gb = m.geom_contype, m.geom_conaffinity, sm.geom_body
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            can = bool((ct[g1] & ca[g2]) or (ct[g2] & ca[g1]))
            b1, b2 = gb[g1], gb[g2]
            if b1 >= 0 and b2 >= 0:
                expect = abs(b1 - b2) > 1        # same body or adjacent: never
            elif b1 < 0 and b2 < 0:
                expect = False                   # floor and obstacles among themselves
            else:
                expect = max(b1, b2) >= 1        # moving links with the environment, not the base
            assert can == expect, (sm.geom_label[g1], sm.geom_label[g2])


def test_interpolation_is_exact_on_quintics():
    tr = sim.read_trajectory(quintic_trajectory(ROBOT, TABLE4_DEG[:3], dt=0.005))   # files: steps <= 5 ms
    # the min-jerk segments are quintic between samples, so Hermite-5 reproduces them
    fine = quintic_trajectory(ROBOT, TABLE4_DEG[:3], dt=0.001)
    t = np.array(fine["t"])
    q, qd, qdd = sim.interpolate(tr, t)
    T = tr.t[-1]
    ok = t <= T
    np.testing.assert_allclose(q[ok], np.array(fine["q"])[ok], atol=1e-9)
    np.testing.assert_allclose(qd[ok], np.array(fine["qd"])[ok], atol=1e-8)
    np.testing.assert_allclose(qdd[ok], np.array(fine["qdd"])[ok], atol=1e-7)


# -- clean trajectory --------------------------------------------------------------------

def test_clean_trajectory_verifies(table4, tmp_path):
    q = np.array(table4["q"])
    # independent check that the obstacles really are clear of the path
    assert min(fcl_clearance(ROBOT, q[k], TABLE2_OBSTACLES) for k in range(0, len(q), 4)) > 0.02
    assert all(not fcl_contacts(ROBOT, q[k]) for k in range(0, len(q), 10))
    rep = sim.verify(table4)
    assert len(rep.obstacles) == 3                # from the trajectory's own scene
    assert rep.ok, sim.format_report(rep)
    assert rep.contacts == [] and rep.breaches == []
    assert np.all(rep.track_max < TRACK_MAX_RAD), rep.track_max
    assert np.all(rep.track_rms <= rep.track_max)
    assert np.all(rep.tau_rms < TORQUE_RMS_NM), rep.tau_rms
    assert np.all(rep.tau_peak < ROBOT.effort)
    # the simulated torques follow the analytic ones over the whole motion (not only on average)
    assert np.max(np.abs(rep.tau_sim_at_file - np.array(table4["tau"]))) < 0.05
    s = rep.summary()
    assert s["ok"] and s["collision_free"] and s["limits_ok"] and len(s["torque_rms_error_Nm"]) == 5

    path = write(table4, tmp_path / "clean.json")
    code, out = cli("verify", path, "--json")
    assert code == 0, out
    js = json.loads(out)
    assert js["ok"] and js["contacts"] == [] and js["obstacles"] == 3
    assert max(js["tracking_max_rad"]) < TRACK_MAX_RAD


def test_plots_are_written(tmp_path):
    tr = quintic_trajectory(ROBOT, TABLE4_DEG[:4], scene=TABLE2_DICT)
    path = write(tr, tmp_path / "t.json")
    code, out = cli("verify", path, "--plots", tmp_path / "plots")
    assert code == 0, out
    for name in ("positions", "velocities", "torques", "tracking_error", "ee_path"):
        p = tmp_path / "plots" / f"{name}.png"
        assert p.stat().st_size > 10_000
        assert f"wrote {p}" in out


# -- contacts ----------------------------------------------------------------------------

def _first_contact_time(traj, obstacles, pair):
    """First sample time at which FCL sees ``pair`` along the planned motion."""
    q, t = np.array(traj["q"]), np.array(traj["t"])
    for k in range(len(t)):
        if pair in fcl_contacts(ROBOT, q[k], obstacles):
            return t[k]
    return None


def test_obstacle_on_the_path_is_reported(tmp_path):
    tr = quintic_trajectory(ROBOT, TABLE4_DEG[2:6])
    t, q = np.array(tr["t"]), np.array(tr["q"])
    k = len(t) // 2
    # a small sphere around the centre of the wrist block at mid-motion
    F = ROBOT.fk(q[k])
    centre = (F[5] @ ROBOT.geoms[5].pose)[:3, 3]
    ob = Obstacle("sphere", centre, radius=0.03)
    t_truth = _first_contact_time(tr, [ob], ("link5", "obstacle0:sphere"))
    assert t_truth is not None and t_truth < t[k]

    rep = sim.verify(tr, obstacles=[ob])
    assert not rep.ok and not rep.collision_free
    hits = [c for c in rep.contacts if c.kind == "obstacle"]
    assert hits and {c.b for c in hits} == {"obstacle0:sphere"}
    assert {c.a for c in hits} <= {"link4", "link5"} and "link5" in {c.a for c in hits}
    c5 = min((c for c in hits if c.a == "link5"), key=lambda c: c.t_start)
    assert abs(c5.t_start - t_truth) <= 0.02          # FCL on the planned motion, 5 ms samples
    assert c5.t_end > c5.t_start and c5.depth > 0
    # the arm is stopped by the sphere: the tracking error shows the collision too
    assert np.max(rep.track_max) > 0.05
    assert not [c for c in rep.contacts if c.kind != "obstacle"]

    # the same through the CLI, obstacle from the trajectory's scene: exit 1, bodies and time
    tr["scene"] = {"name": "blocked", "obstacles": [{"type": "sphere", "center": centre.tolist(), "radius": 0.03}]}
    code, out = cli("verify", write(tr, tmp_path / "hit.json"))
    assert code == 1, out
    assert "link5 <-> obstacle0:sphere" in out and f"t = {c5.t_start:.3f}" in out
    assert "result: FAILED (contact" in out


def test_self_collision_reports_non_adjacent_pair():
    goal = (0, 60, 140, 100, 0)
    tr = quintic_trajectory(ROBOT, [(0, 0, 90, 60, 0), goal])
    # independent truth: FCL says only links 1 and 5 meet, at the end of the motion
    assert fcl_contacts(ROBOT, np.radians(goal)) == {("link1", "link5")}
    t_truth = _first_contact_time(tr, [], ("link1", "link5"))
    rep = sim.verify(tr, obstacles=[])
    assert not rep.ok
    pairs = {(c.a, c.b, c.kind) for c in rep.contacts}
    assert pairs == {("link1", "link5", "self")}, pairs
    assert abs(rep.contacts[0].t_start - t_truth) <= 0.02


def test_floor_contact_is_reported():
    tr = quintic_trajectory(ROBOT, [(0, 30, 30, 0, 0), (0, 90, 90, 0, 0)])
    rep = sim.verify(tr, obstacles=[])
    got = {(c.a, c.b) for c in rep.contacts}
    assert ("link5", "floor") in got and all(c.kind == "floor" for c in rep.contacts)
    assert ("base_link", "floor") not in got


def test_effort_and_trajectory_limit_breaches(tmp_path):
    # a 90 deg shoulder swing in 0.15 s: far beyond the acceleration, jerk and effort limits
    tr = quintic_trajectory(ROBOT, [(0, 0, 0, 0, 0), (0, 90, 0, 0, 0)], jerk_frac=200.0, min_T=0.15)
    rep = sim.verify(tr, obstacles=[])
    kinds = {(b.quantity, b.source, b.joint) for b in rep.breaches}
    assert ("effort", "sim", "joint2") in kinds
    assert ("acceleration", "trajectory", "joint2") in kinds and ("jerk", "trajectory", "joint2") in kinds
    assert np.all(np.abs(rep.sim.tau) <= ROBOT.effort + 1e-9)      # the drive clips at the limit
    assert rep.collision_free and not rep.ok
    code, out = cli("verify", write(tr, tmp_path / "fast.json"))
    assert code == 1 and "sim effort joint2" in out


# -- scene selection and bad input ---------------------------------------------------------

def test_scene_option_overrides_the_embedded_scene(table4, tmp_path, monkeypatch):
    import armdb.scene
    seen = []

    def fake_load_scene(path):
        seen.append(str(path))
        return Scene(obstacles=(Obstacle("box", np.array([5.0, 5.0, 0.5]), size=np.array([0.1, 0.1, 0.1])),),
                     start=Endpoint(), goal=Endpoint(), name="far")
    monkeypatch.setattr(armdb.scene, "load_scene", fake_load_scene, raising=False)
    tr = quintic_trajectory(ROBOT, TABLE4_DEG[:3], scene=TABLE2_DICT)
    code, out = cli("verify", write(tr, tmp_path / "t.json"), "--scene", tmp_path / "s.yaml", "--json")
    assert code == 0, out
    js = json.loads(out)
    assert seen == [str(tmp_path / "s.yaml")] and js["scene"] == "far" and js["obstacles"] == 1


@pytest.mark.parametrize("content, message", [
    (None, "cannot read trajectory file"),
    ("{not json", "not valid JSON"),
    (json.dumps(dict(quintic_trajectory(ROBOT, TABLE4_DEG[:2]), format="something/9")), "'something/9'"),
    ("[1, 2]", "expected a JSON object"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, content, message):
    p = tmp_path / "bad.json"
    if content is not None:
        p.write_text(content)
    code, out = cli("verify", p)
    assert code == 2
    assert out.strip().startswith("error: ") and message in out and len(out.strip().splitlines()) == 1


def test_bad_arrays_and_names_are_errors(table4):
    bad = dict(table4, q=table4["q"][:-1])
    with pytest.raises(TrajectoryError, match="'q' has shape"):
        sim.read_trajectory(bad)
    with pytest.raises(TrajectoryError, match="not strictly increasing"):
        sim.read_trajectory(dict(table4, t=[0.0] * len(table4["t"])))
    with pytest.raises(TrajectoryError, match="joint_names"):
        sim.verify(dict(table4, joint_names=["a", "b", "c", "d", "e"]))
    with pytest.raises(TrajectoryError, match="obstacles\\[0\\]"):
        sim.verify(dict(table4, scene={"obstacles": [{"type": "cone", "center": [0, 0, 0]}]}))
    with pytest.raises(ArmdbError, match="timestep"):
        sim.verify(table4, timestep=0.002)


def test_verify_help_shows_defaults():
    code, out = cli("verify", "--help")
    flat = " ".join(out.split())
    assert code == 0 and "--plots" in flat and "[default: 0.001]" in flat and "[default: 40.0]" in flat


def test_scene_file_from_the_examples(table4):
    import armdb.scene
    if not hasattr(armdb.scene, "load_scene"):
        pytest.skip("armdb.scene.load_scene not written yet")
    path = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "paper_exp4.yaml"
    if not path.exists():
        pytest.skip("examples/scenes/paper_exp4.yaml not written yet")
    scene = armdb.scene.load_scene(path)
    rep = sim.verify(table4, scene=path)
    assert len(rep.obstacles) == len(scene.obstacles) and rep.scene_name == scene.name
    # FCL along the planned motion: the first contact (pair and time) is the simulator's first
    q, t = np.array(table4["q"]), np.array(table4["t"])
    first = next(((t[k], fcl_contacts(ROBOT, q[k], scene.obstacles)) for k in range(len(t))
                  if fcl_contacts(ROBOT, q[k], scene.obstacles)), None)
    if first is None:
        assert rep.collision_free
    else:
        c = min(rep.contacts, key=lambda c: c.t_start)
        assert abs(c.t_start - first[0]) <= 0.02 and (c.a, c.b) in first[1]
