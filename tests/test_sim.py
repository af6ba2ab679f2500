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

# bounds for computed torque (MuJoCo's inverse dynamics of the same URDF): what remains is the
# integrator's error (second order in the 1 ms step; measured: tracking 1e-8 rad, torque RMS
# <= 8e-5 N m and max 1.4e-3 N m at the kinks of the min-jerk segments, where the torque's
# slope jumps). 1e-6 rad and 1e-3 N m RMS (< 0.01 % of the 12 N m shoulder torque) still
# catch a wrong mass, frame or sign (any of those gives errors of 0.1-10 N m).
TRACK_MAX_RAD = 1e-6
TORQUE_RMS_NM = 1e-3
PIN = None


def pin_model():
    global PIN
    if PIN is None:
        import pinocchio as pin
        m = pin.buildModelFromUrdf(ROBOT.urdf_path)
        PIN = (pin, m, m.createData())
    return PIN


def pin_inertia_diag(q):
    """Diagonal of the joint-space inertia M(q) by pinocchio's CRBA: (K, n)."""
    pin, m, d = pin_model()
    return np.array([np.diag(pin.crba(m, d, qk)) for qk in q])


def quasi_static_deflection(traj, kp):
    """e* = (Kp + dtau/dq)^-1 tau_ref at each sample: how far a PD servo without feed-forward
    runs behind a slow reference (its torque Kp e must equal the motion's, taken at the
    deflected configuration). Pinocchio's RNEA derivatives."""
    pin, m, d = pin_model()
    q, qd, qdd, tau = (np.array(traj[k]) for k in ("q", "qd", "qdd", "tau"))
    out = np.empty_like(q)
    for k in range(len(q)):
        pin.computeRNEADerivatives(m, d, q[k], qd[k], qdd[k])
        out[k] = np.linalg.solve(np.diag(kp) + d.dtau_dq, tau[k])
    return out


def rest_segments(traj):
    """Durations of the rest-to-rest segments of a sim_helpers trajectory."""
    t, qd = np.array(traj["t"]), np.array(traj["qd"])
    rest = t[np.abs(qd).max(axis=1) < 1e-12]
    d = np.diff(rest)
    return d[d > 0.01]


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
    np.testing.assert_allclose(m.actuator_forcerange, np.stack([-ROBOT.effort, ROBOT.effort], 1))
    assert m.actuator_forcelimited.all() and not m.actuator_ctrllimited.any()
    assert not m.actuator_biasprm.any()                    # torque motors (computed torque)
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

def test_servo_actuators_are_pd_with_the_effort_as_force_range():
    """MuJoCo's own actuator force on a hand-set state is the PD law, clipped at the effort."""
    import mujoco
    kp, kd = np.array([100.0, 200, 300, 40, 5]), np.array([1.0, 2, 3, 0.4, 0.05])
    m = sim.build_model(ROBOT, (), kp=kp, kd=kd).model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    for _ in range(5):
        d.qpos[:], d.qvel[:] = rng.uniform(-1, 1, 5), rng.uniform(-1, 1, 5)
        d.ctrl[:] = rng.uniform(-300, 300, 5)
        mujoco.mj_forward(m, d)
        want = np.clip(d.ctrl - kp * d.qpos - kd * d.qvel, -ROBOT.effort, ROBOT.effort)
        np.testing.assert_allclose(d.actuator_force, want, atol=1e-12)


def test_clean_trajectory_verifies(table4, tmp_path):
    q = np.array(table4["q"])
    # independent check that the obstacles really are clear of the path
    assert min(fcl_clearance(ROBOT, q[k], TABLE2_OBSTACLES) for k in range(0, len(q), 4)) > 0.02
    assert all(not fcl_contacts(ROBOT, q[k]) for k in range(0, len(q), 10))
    rep = sim.verify(table4)                          # the default: PD servos
    assert len(rep.obstacles) == 3                    # from the trajectory's own scene
    assert rep.ok, sim.format_report(rep)
    assert rep.contacts == [] and rep.breaches == [] and not rep.saturation_s.any()
    assert np.all(rep.track_rms <= rep.track_max)
    assert np.all(rep.tau_peak < ROBOT.effort)
    s = rep.summary()
    assert s["ok"] and s["collision_free"] and s["limits_ok"] and len(s["torque_rms_error_Nm"]) == 5
    assert s["control"]["type"] == "servo" and s["control"]["bandwidth_hz"] == sim.DEFAULT_BANDWIDTH_HZ

    path = write(table4, tmp_path / "clean.json")
    code, out = cli("verify", path, "--json")
    assert code == 0, out
    js = json.loads(out)
    assert js["ok"] and js["contacts"] == [] and js["obstacles"] == 3
    assert js["tracking_max_rad"] == pytest.approx(rep.track_max.tolist(), rel=1e-9)
    code, out = cli("verify", path)
    assert code == 0 and "position/velocity servo (PD, no feed-forward), bandwidth 10 Hz" in out
    assert "saturated (s)" in out and "result: ok" in out


def test_computed_torque_reproduces_rnea(table4):
    """Computed torque applies MuJoCo's inverse dynamics of the same URDF: its torques are the
    analytic RNEA torques (the file's, by pinocchio) up to the integrator's error."""
    rep = sim.verify(table4, control=sim.Control("computed-torque"))
    assert rep.ok, sim.format_report(rep)
    assert np.all(rep.track_max < TRACK_MAX_RAD), rep.track_max
    assert np.all(rep.tau_rms < TORQUE_RMS_NM), rep.tau_rms
    assert np.max(rep.tau_max_diff) < 0.01 and np.max(np.abs(rep.tau_sim_at_file - np.array(table4["tau"]))) < 0.01
    np.testing.assert_allclose(rep.sim.kp, (2 * np.pi * sim.DEFAULT_BANDWIDTH_HZ) ** 2)


def test_pd_servo_torques_differ_from_the_analytic_ones_by_its_deflection(tmp_path):
    """Without feed-forward a PD servo needs an error to make torque: it holds the arm at rest
    with Kp e = g(q_ref - e) and follows a slow motion about e* = (Kp + dtau/dq)^-1 tau_ref
    behind, so the torque it applies (at the deflected configuration) is not the analytic
    torque of the reference. Gains, deflection and torques against pinocchio."""
    pin, m, d = pin_model()
    tr = quintic_trajectory(ROBOT, TABLE4_DEG[8:16])      # starts loaded: shoulder at 60 deg
    rep = sim.verify(tr, obstacles=[])
    s, kp, kd = rep.sim, rep.sim.kp, rep.sim.kd
    wn = 2 * np.pi * sim.DEFAULT_BANDWIDTH_HZ
    inertia = pin_inertia_diag(np.array(tr["q"])).max(axis=0)           # largest along the motion
    np.testing.assert_allclose(kp, wn ** 2 * inertia, rtol=1e-9)
    np.testing.assert_allclose(kd, 2 * wn * inertia, rtol=1e-9)
    # the torques reported are those the steps applied: pinocchio's forward dynamics of them
    # gives MuJoCo's accelerations
    for k in range(50, len(s.t) - 1, 500):
        acc = pin.aba(m, d, s.q[k], s.qd[k], s.tau[k])
        np.testing.assert_allclose(acc, (s.qd[k + 1] - s.qd[k]) / s.timestep, atol=1e-8)
    # held at rest at the start: the exact static deflection and the gravity torque it costs
    q0, zero = np.array(tr["q"][0]), np.zeros(5)
    e = np.zeros(5)
    for _ in range(100):
        e = pin.rnea(m, d, q0 - e, zero, zero) / kp
    np.testing.assert_allclose(s.start_offset, e, atol=1e-12)
    assert np.abs(e).max() > np.radians(0.1)
    # (the first step already starts the motion: Kd qd_ref(dt/2) is 4e-5 N m on joint 1)
    np.testing.assert_allclose(rep.tau_sim_at_file[0] - tr["tau"][0],
                               pin.rnea(m, d, q0 - e, zero, zero) - pin.rnea(m, d, q0, zero, zero), atol=1e-4)
    # along the motion: the largest tracking error is the quasi-static deflection's, to the
    # neglected dynamics: the servo's time constant Kd/Kp over the shortest segment
    eps = (kd / kp).max() / rest_segments(tr).min()
    e_star = np.abs(quasi_static_deflection(tr, kp)).max(axis=0)
    moving = e_star > 1e-6
    assert moving[:4].all()
    np.testing.assert_allclose(rep.track_max[moving], e_star[moving], rtol=eps)
    # measurable: far above the simulator's own error (computed torque on the same motion)
    floor = sim.verify(tr, obstacles=[], control=sim.Control("computed-torque"))
    assert np.all(rep.tau_rms[moving] > 10 * floor.tau_rms[moving]), (rep.tau_rms, floor.tau_rms)
    assert np.all(rep.tau_max_diff[moving] > 10 * floor.tau_max_diff[moving])
    # and the report shows it
    code, out = cli("verify", write(tr, tmp_path / "pd.json"), "--json")
    js = json.loads(out)
    assert code == 0 and js["control"]["type"] == "servo"
    np.testing.assert_allclose(js["torque_rms_error_Nm"], rep.tau_rms, rtol=1e-9)
    np.testing.assert_allclose(js["control"]["kp"], kp, rtol=1e-12)
    code, out = cli("verify", tmp_path / "pd.json")
    row = next(line for line in out.splitlines() if line.startswith("torque sim-analytic rms"))
    np.testing.assert_allclose([float(x) for x in row.split()[3:]], rep.tau_rms, atol=5e-5)


def test_feed_forward_removes_the_deflection():
    """The analytic torque fed forward supplies what the PD error had to: on the same motion
    the tracking error and the torque difference drop by two orders of magnitude."""
    tr = quintic_trajectory(ROBOT, TABLE4_DEG[8:16])
    pd = sim.verify(tr, obstacles=[])
    ff = sim.verify(tr, obstacles=[], control=sim.Control("servo-ff"))
    assert ff.ok and pd.ok
    np.testing.assert_array_equal(ff.sim.kp, pd.sim.kp)
    moving = pd.track_max > 1e-6
    assert moving[:4].all()
    assert np.all(ff.track_max[moving] < 0.01 * pd.track_max[moving]), (ff.track_max, pd.track_max)
    assert np.all(ff.track_rms[moving] < 0.01 * pd.track_rms[moving])
    assert np.all(ff.tau_rms[moving] < 0.05 * pd.tau_rms[moving])
    assert np.abs(ff.sim.start_offset).max() < 1e-9           # nothing to deflect at the start


def test_plots_are_written(tmp_path):
    tr = quintic_trajectory(ROBOT, TABLE4_DEG[:4], scene=TABLE2_DICT)
    path = write(tr, tmp_path / "t.json")
    code, out = cli("verify", path, "--plots", tmp_path / "plots")
    assert code == 0, out
    for name in ("positions", "velocities", "torques", "torque_difference", "tracking_error", "ee_path"):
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


def test_torque_limits_bind(tmp_path):
    """A 90 deg shoulder swing in 0.15 s: far beyond the acceleration, jerk and effort limits.
    The servo asks for more than the drive has; MuJoCo applies exactly the effort (the forward
    dynamics of the applied torque, by pinocchio, is the motion), the report says for how long."""
    pin, m, d = pin_model()
    tr = quintic_trajectory(ROBOT, [(0, 0, 0, 0, 0), (0, 90, 0, 0, 0)], jerk_frac=200.0, min_T=0.15)
    for control in (sim.Control("servo"), sim.Control("computed-torque")):
        rep = sim.verify(tr, obstacles=[], control=control)
        kinds = {(b.quantity, b.source, b.joint) for b in rep.breaches}
        assert ("effort", "sim", "joint2") in kinds
        assert ("acceleration", "trajectory", "joint2") in kinds and ("jerk", "trajectory", "joint2") in kinds
        s = rep.sim
        assert np.all(np.abs(s.tau) <= ROBOT.effort + 1e-9)            # the drive clips at the limit
        over = np.abs(s.tau_cmd[:, 1]) > ROBOT.effort[1]
        assert over.sum() > 10
        np.testing.assert_allclose(np.abs(s.tau[over, 1]), ROBOT.effort[1], rtol=1e-12)
        assert rep.saturation_s[1] == pytest.approx(over.sum() * s.timestep)
        assert 0 < rep.saturation_s[1] < s.t[-1] and rep.collision_free and not rep.ok
        for k in np.flatnonzero(over)[::5]:
            if k + 1 < len(s.t):
                acc = pin.aba(m, d, s.q[k], s.qd[k], s.tau[k])
                np.testing.assert_allclose(acc, (s.qd[k + 1] - s.qd[k]) / s.timestep, atol=1e-8)
    code, out = cli("verify", write(tr, tmp_path / "fast.json"))
    assert code == 1 and "sim effort joint2" in out
    row = next(line for line in out.splitlines() if line.startswith("saturated (s)"))
    assert float(row.split()[3]) > 0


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
    assert code == 0 and "--plots" in flat and "[default: 0.001]" in flat and "[default: servo]" in flat
    assert "--bandwidth FLOAT" in flat and "[default: 10.0]" in flat and "--kp LIST" in flat


@pytest.mark.parametrize("args, message", [
    (["--kp", "1,2,3"], "--kp 1.0,2.0,3.0: need 5 non-negative numbers"),
    (["--kd", "a,b"], "--kd a,b: expected comma-separated numbers"),
    (["--control", "computed-torque", "--kp", "1,1,1,1,1"], "--kp sets servo gains"),
    (["--bandwidth", "0"], "bandwidth 0.0: must be a positive number"),
])
def test_bad_control_options(table4, tmp_path, args, message):
    code, out = cli("verify", write(table4, tmp_path / "t.json"), *args)
    assert code == 2 and out.startswith("error: ") and message in out and len(out.strip().splitlines()) == 1


def test_given_gains_are_used(tmp_path):
    tr = quintic_trajectory(ROBOT, TABLE4_DEG[8:10])
    code, out = cli("verify", write(tr, tmp_path / "t.json"), "--kp", "4000,4000,4000,100,10", "--json")
    js = json.loads(out)
    assert code == 0 and js["control"]["kp"] == [4000, 4000, 4000, 100, 10]
    inertia = np.array(js["control"]["inertia_kg_m2"])
    np.testing.assert_allclose(js["control"]["kd"], 2 * np.sqrt(np.array([4000, 4000, 4000, 100, 10]) * inertia))
    assert js["control"]["gains_from"] == "given"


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
    # FCL along the simulated motion (5 ms apart): the first contact (pair and time) is the
    # simulator's first
    q, t = rep.sim.q[::5], rep.sim.t[::5]
    first = next(((t[k], fcl_contacts(ROBOT, q[k], scene.obstacles)) for k in range(len(t))
                  if fcl_contacts(ROBOT, q[k], scene.obstacles)), None)
    if first is None:
        assert rep.collision_free
    else:
        c = min(rep.contacts, key=lambda c: c.t_start)
        assert abs(c.t_start - first[0]) <= 0.02 and (c.a, c.b) in first[1]
