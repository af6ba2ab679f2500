"""Verification of a trajectory in MuJoCo: contacts, tracking, torques, limits.

The paper checks its trajectories in CoppeliaSim (collision alert between links and with
obstacles) and compares the simulated joint torques with the analytic ones (Figs. 20–21).
Here the same robot is built in MuJoCo from the same URDF, the scene's obstacles and a
floor at z = 0 are added, the arm is driven along the trajectory and everything the
simulation shows is reported.

Control: computed torque with feed-forward from the model,

    tau = M(q) (qdd_ref + Kp (q_ref - q) + Kd (qd_ref - qd)) + c(q, qd),   Kp = wn², Kd = 2 wn,

evaluated with ``mj_inverse`` on a robot-only copy of the model (no contacts, no limits:
a controller does not know where the obstacles are). Why this and not position/velocity
servos: the torques the simulation applies are then the inverse dynamics of the robot
along the actual motion plus a feedback term that stays tiny while nothing disturbs the
arm. That is exactly what the paper compares with its analytic torques, and it makes
the comparison meaningful (a PD servo's torque lags and differs by its own tracking
error). When a link hits something, the feedback term grows and the tracking error and
the torque show the contact too. The motors are limited by the URDF's ``effort``: a
commanded torque beyond it is a limit breach (and is clipped, as a real drive would).

Model choices (``build_model``): inertias, masses and frames come from the URDF through
``MjSpec.from_string``; collision primitives are kept (visual ones discarded); joint
ranges are the URDF's (limited); damping, friction loss and armature are 0 because the
URDF states none and the analytic torques (RNEA over the URDF) contain none — any
armature would show up one-to-one as armature·qdd in the torque comparison. Stiffness
is not a concern: the feedback acts on accelerations, so the closed-loop poles depend on
wn·dt only (0.04 at the defaults), not on the (small) wrist inertias. Time step ≤ 1 ms,
``implicitfast`` integrator.

Contacts are filtered by contype/conaffinity bits so that only the pairs the paper
alerts on can register at all: every link with every obstacle and the floor, and every
pair of links that are not adjacent in the chain. Adjacent links (they always touch at
their joint) and the fixed base with the floor never generate contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import scene as scenes
from ..errors import ArmdbError, SceneError, TrajectoryError
from ..model.robot import RobotModel, load_robot
from ..scene import Obstacle, parse_obstacles
from ..traj.trajfile import TrajectoryFile, read_trajectory

ENV_BIT = 1 << 30             # contype of floor and obstacles
POS_TOL = 1e-3                # rad beyond a joint range before it counts as a breach
REL_TOL = 1e-3                # relative excess over a velocity/acceleration/jerk limit
EFFORT_TOL = 1e-6             # relative excess over the effort limit


# ---------------------------------------------------------------------------------------
# the trajectory (armdb.trajfile reads and checks files and dicts alike)
# ---------------------------------------------------------------------------------------

def robot_for(traj: TrajectoryFile, robot: RobotModel | None = None) -> RobotModel:
    """The robot a trajectory was planned for: the given one, else the file's URDF if it
    exists here, else the shipped arm. Joint names must match."""
    missing = None
    if robot is None:
        if traj.urdf and Path(traj.urdf).is_file():
            robot = load_robot(traj.urdf)
        else:
            missing = traj.urdf
            robot = load_robot()
    if tuple(robot.joint_names) != tuple(traj.joint_names):
        what = traj.source or "trajectory"
        if missing:
            raise TrajectoryError(f"{what}: planned for {missing}, which is not here, and its joints "
                                  f"{list(traj.joint_names)} are not the shipped arm's: give --urdf")
        raise TrajectoryError(f"{what}: joint_names {list(traj.joint_names)} do not match "
                              f"robot {robot.name!r} {list(robot.joint_names)}")
    return robot


# ---------------------------------------------------------------------------------------
# obstacles
# ---------------------------------------------------------------------------------------

def obstacles_from_dict(scene: dict | None, what: str = "scene") -> tuple[Obstacle, ...]:
    """Obstacles of a scene dict as stored in a trajectory file (checked like a scene
    file's; a bad one is a TrajectoryError naming the field)."""
    if not scene:
        return ()
    try:
        return parse_obstacles(scene.get("obstacles"), what)
    except SceneError as e:
        raise TrajectoryError(str(e)) from None


def scene_obstacles(scene_path=None, traj: TrajectoryFile | None = None) -> tuple[tuple[Obstacle, ...], str]:
    """(obstacles, scene name): from a scene file if given, else the trajectory's scene."""
    if scene_path is not None:
        sc = scenes.load_scene(scene_path)
        return tuple(sc.obstacles), sc.name or Path(str(scene_path)).stem
    if traj is not None and traj.scene:
        return obstacles_from_dict(traj.scene, f"{traj.source or 'trajectory'}: scene"), str(traj.scene.get("name") or "")
    return (), ""


def obstacle_label(i: int, ob: Obstacle) -> str:
    return f"obstacle{i}:{ob.kind}"


# ---------------------------------------------------------------------------------------
# MuJoCo model
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SimModel:
    model: object               # mujoco.MjModel
    geom_label: tuple[str, ...]  # per geom: robot body name, 'floor' or obstacle label
    geom_body: tuple[int, ...]   # per geom: robot body index, -1 for the environment
    robot_body_names: tuple[str, ...]


def _contact_bits(robot: RobotModel):
    """(contype, conaffinity) per robot body: a body's own bit; affinity to the environment
    (not for the fixed base) and to every non-adjacent body."""
    nb = robot.dof + 1
    if nb > 30:
        raise ArmdbError(f"robot {robot.name!r}: more than 29 joints are not supported by the simulator")
    ct = [1 << b for b in range(nb)]
    ca = []
    for b in range(nb):
        a = 0 if b == 0 else ENV_BIT
        for c in range(nb):
            if abs(b - c) > 1:
                a |= 1 << c
        ca.append(a)
    return ct, ca


def build_model(robot: RobotModel, obstacles=(), floor: bool = True, timestep: float = 1e-3,
                armature: float = 0.0) -> SimModel:
    """The robot from its URDF plus obstacles (and a floor plane at z = 0), with one torque
    motor per joint limited to the URDF's effort."""
    import mujoco
    if not (0 < timestep <= 1e-3):
        raise ArmdbError(f"timestep {timestep} s: must be in (0, 0.001]")
    spec = mujoco.MjSpec.from_string(robot.urdf_text)
    spec.compiler.fusestatic = False
    spec.compiler.discardvisual = True
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST

    # spec body -> robot body index (a body without a joint belongs to its parent)
    jidx = {n: i for i, n in enumerate(robot.joint_names)}
    body_index = {}
    for b in spec.bodies:
        if b.name == "world":
            continue
        js = [j for j in b.joints]
        if js:
            if js[0].name not in jidx:
                raise ArmdbError(f"URDF joint {js[0].name!r} not in the robot model")
            body_index[b.name] = jidx[js[0].name] + 1
        else:
            p = b.parent
            body_index[b.name] = body_index.get(p.name, 0) if p is not None and p.name != "world" else 0
    ct, ca = _contact_bits(robot)
    names = robot.body_names
    colours = [(0.35, 0.35, 0.4, 1), (0.9, 0.55, 0.1, 1), (0.2, 0.45, 0.8, 1), (0.9, 0.55, 0.1, 1),
               (0.2, 0.45, 0.8, 1), (0.3, 0.7, 0.3, 1)]
    counts: dict[int, int] = {}
    for g in spec.geoms:
        b = body_index[g.parent.name]
        k = counts.get(b, 0)
        counts[b] = k + 1
        g.name = f"{names[b]}/{k}"
        g.contype, g.conaffinity = ct[b], ca[b]
        g.rgba = colours[b % len(colours)]
    for j in spec.joints:
        j.armature = armature
        j.damping = np.zeros(len(j.damping))
        j.frictionloss = 0.0
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    for i, jn in enumerate(robot.joint_names):
        a = spec.add_actuator()
        a.name = f"motor_{jn}"
        a.target = jn
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.gear[0] = 1.0
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [-robot.effort[i], robot.effort[i]]
    wb = spec.worldbody
    if floor:
        wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.05],
                    contype=ENV_BIT, conaffinity=0, rgba=[0.8, 0.8, 0.8, 1])
    for i, ob in enumerate(obstacles):
        c = np.asarray(ob.center, dtype=np.float64)
        if ob.kind == "sphere":
            typ, size = mujoco.mjtGeom.mjGEOM_SPHERE, [ob.radius, 0, 0]
        elif ob.kind == "box":
            typ, size = mujoco.mjtGeom.mjGEOM_BOX, list(np.asarray(ob.size, dtype=np.float64) / 2)
        elif ob.kind == "cylinder":
            typ, size = mujoco.mjtGeom.mjGEOM_CYLINDER, [ob.radius, ob.height / 2, 0]
        else:
            raise ArmdbError(f"obstacle {i}: unknown kind {ob.kind!r}")
        wb.add_geom(name=obstacle_label(i, ob), type=typ, size=size, pos=list(c),
                    contype=ENV_BIT, conaffinity=0, rgba=[0.85, 0.2, 0.2, 0.6])
    model = spec.compile()
    labels, gbody = [], []
    for g in range(model.ngeom):
        nm = model.geom(g).name
        if "/" in nm:
            bn = nm.split("/")[0]
            labels.append(bn)
            gbody.append(names.index(bn))
        else:
            labels.append(nm)
            gbody.append(-1)
    return SimModel(model, tuple(labels), tuple(gbody), tuple(names))


# ---------------------------------------------------------------------------------------
# reference interpolation
# ---------------------------------------------------------------------------------------

def interpolate(traj: TrajectoryFile, times: np.ndarray):
    """q, qd, qdd at ``times`` by quintic Hermite interpolation of the samples (exact for
    a trajectory that is quintic between samples, C2 in general)."""
    t = traj.t
    times = np.clip(np.asarray(times, dtype=np.float64), t[0], t[-1])
    i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
    h = (t[i + 1] - t[i])[:, None]
    s = ((times - t[i])[:, None]) / h
    p0, p1 = traj.q[i], traj.q[i + 1]
    v0, v1 = traj.qd[i] * h, traj.qd[i + 1] * h
    a0, a1 = traj.qdd[i] * h * h, traj.qdd[i + 1] * h * h
    s2, s3, s4, s5 = s * s, s ** 3, s ** 4, s ** 5
    # quintic Hermite basis and its derivatives in s
    H = [1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5, 0.5 * (s2 - 3 * s3 + 3 * s4 - s5),
         0.5 * (s3 - 2 * s4 + s5), -4 * s3 + 7 * s4 - 3 * s5, 10 * s3 - 15 * s4 + 6 * s5]
    dH = [-30 * s2 + 60 * s3 - 30 * s4, 1 - 18 * s2 + 32 * s3 - 15 * s4, 0.5 * (2 * s - 9 * s2 + 12 * s3 - 5 * s4),
          0.5 * (3 * s2 - 8 * s3 + 5 * s4), -12 * s2 + 28 * s3 - 15 * s4, 30 * s2 - 60 * s3 + 30 * s4]
    ddH = [-60 * s + 180 * s2 - 120 * s3, -36 * s + 96 * s2 - 60 * s3, 0.5 * (2 - 18 * s + 36 * s2 - 20 * s3),
           0.5 * (6 * s - 24 * s2 + 20 * s3), -24 * s + 84 * s2 - 60 * s3, 60 * s - 180 * s2 + 120 * s3]
    coef = [p0, v0, a0, a1, v1, p1]
    q = sum(b * c for b, c in zip(H, coef))
    qd = sum(b * c for b, c in zip(dH, coef)) / h
    qdd = sum(b * c for b, c in zip(ddH, coef)) / (h * h)
    return q, qd, qdd


# ---------------------------------------------------------------------------------------
# simulation
# ---------------------------------------------------------------------------------------

@dataclass
class Contact:
    a: str              # robot body
    b: str              # robot body, 'floor' or obstacle label
    kind: str           # 'obstacle' | 'floor' | 'self'
    t_start: float
    t_end: float
    depth: float        # deepest penetration seen (m)
    point: list         # world contact point at the deepest moment

    def as_dict(self):
        return {"a": self.a, "b": self.b, "kind": self.kind, "t_start": round(self.t_start, 6),
                "t_end": round(self.t_end, 6), "depth_m": self.depth, "point": [round(x, 5) for x in self.point]}


@dataclass
class SimResult:
    t: np.ndarray           # (K,)
    q: np.ndarray           # (K, n) simulated
    qd: np.ndarray
    tau: np.ndarray         # applied motor torques (after the effort limit)
    tau_cmd: np.ndarray     # commanded torques (before it)
    q_ref: np.ndarray
    qd_ref: np.ndarray
    contacts: list
    timestep: float
    wn: float


def _pair(labels, gbody, g1, g2):
    b1, b2 = gbody[g1], gbody[g2]
    if b1 < 0 and b2 < 0:
        return None
    if b1 < 0 or (b2 >= 0 and b2 < b1):
        g1, g2, b1, b2 = g2, g1, b2, b1
    other = labels[g2]
    kind = "self" if b2 >= 0 else ("floor" if other == "floor" else "obstacle")
    return labels[g1], other, kind


def simulate(robot: RobotModel, traj: TrajectoryFile, obstacles=(), timestep: float = 1e-3, wn: float = 40.0,
             armature: float = 0.0, floor: bool = True, merge_gap: float = 0.02) -> SimResult:
    """Drive the arm along ``traj`` with computed-torque control (see the module doc).

    Contacts of one pair of bodies that break off for less than ``merge_gap`` seconds
    (chatter while pressing on a surface) are reported as one contact."""
    import mujoco
    if not (0 < timestep <= 1e-3):
        raise ArmdbError(f"timestep {timestep} s: must be in (0, 0.001]")
    n = robot.dof
    T = float(traj.t[-1] - traj.t[0])
    steps = max(1, int(math.ceil(T / timestep - 1e-9)))
    dt = T / steps                        # <= timestep; lands exactly on the last sample
    sm = build_model(robot, obstacles, floor=floor, timestep=dt, armature=armature)
    ctrl = build_model(robot, (), floor=False, timestep=dt, armature=armature).model
    ctrl.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    m = sm.model
    d, dc = mujoco.MjData(m), mujoco.MjData(ctrl)
    # joint qpos addresses in robot order
    qadr = np.array([m.jnt_qposadr[m.joint(jn).id] for jn in robot.joint_names])
    vadr = np.array([m.jnt_dofadr[m.joint(jn).id] for jn in robot.joint_names])
    aid = np.array([m.actuator(f"motor_{jn}").id for jn in robot.joint_names])
    if not (np.array_equal(qadr, np.arange(n)) and np.array_equal(vadr, np.arange(n))
            and np.array_equal(aid, np.arange(n))):
        raise ArmdbError("unexpected MuJoCo joint layout (only serial revolute chains are supported)")
    times = traj.t[0] + np.arange(steps + 1) * dt
    q_ref, qd_ref, qdd_ref = interpolate(traj, times)
    kp, kd = wn * wn, 2.0 * wn
    K = steps + 1
    Q, QD, TAU, CMD = (np.empty((K, n)) for _ in range(4))
    d.qpos[:] = traj.q[0]
    d.qvel[:] = traj.qd[0]
    labels, gbody = sm.geom_label, sm.geom_body
    active: dict = {}
    contacts: list[Contact] = []
    for k in range(K):
        qk, vk = d.qpos.copy(), d.qvel.copy()
        dc.qpos[:] = qk
        dc.qvel[:] = vk
        dc.qacc[:] = qdd_ref[k] + kp * (q_ref[k] - qk) + kd * (qd_ref[k] - vk)
        mujoco.mj_inverse(ctrl, dc)
        cmd = dc.qfrc_inverse.copy()
        d.ctrl[:] = cmd
        if k < K - 1:
            mujoco.mj_step(m, d)          # contacts and actuator forces belong to state k
        else:
            mujoco.mj_forward(m, d)
        Q[k], QD[k], CMD[k], TAU[k] = qk, vk, cmd, d.actuator_force
        seen = set()
        for i in range(d.ncon):
            c = d.contact[i]
            p = _pair(labels, gbody, c.geom1, c.geom2)
            if p is None:
                continue
            depth = max(0.0, -float(c.dist))
            seen.add(p)
            ev = active.get(p)
            if ev is None:
                ev = Contact(p[0], p[1], p[2], float(times[k]), float(times[k]), depth, list(map(float, c.pos)))
                active[p] = ev
                contacts.append(ev)
            ev.t_end = float(times[k])
            if depth > ev.depth:
                ev.depth, ev.point = depth, list(map(float, c.pos))
        for p in list(active):
            if p not in seen and times[k] - active[p].t_end > merge_gap:
                del active[p]
    return SimResult(times, Q, QD, TAU, CMD, q_ref, qd_ref, contacts, dt, wn)


# ---------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------

@dataclass
class Breach:
    quantity: str       # position | velocity | effort | acceleration | jerk
    source: str         # 'sim' or 'trajectory'
    joint: str
    peak: float
    limit: float
    t: float

    def as_dict(self):
        return {"quantity": self.quantity, "source": self.source, "joint": self.joint,
                "peak": self.peak, "limit": self.limit, "t": round(self.t, 6)}


@dataclass
class VerifyReport:
    robot: RobotModel
    traj: TrajectoryFile
    sim: SimResult
    obstacles: tuple
    scene_name: str
    track_max: np.ndarray           # rad, per joint
    track_rms: np.ndarray
    tau_rms: np.ndarray | None      # N m, sim vs analytic at the file's samples, per joint
    tau_sim_at_file: np.ndarray | None
    tau_peak: np.ndarray            # max |commanded torque| per joint
    breaches: list = field(default_factory=list)

    @property
    def contacts(self):
        return self.sim.contacts

    @property
    def collision_free(self) -> bool:
        return not self.sim.contacts

    @property
    def limits_ok(self) -> bool:
        return not self.breaches

    @property
    def ok(self) -> bool:
        return self.collision_free and self.limits_ok

    def summary(self) -> dict:
        r = self.robot
        jn = list(r.joint_names)
        return {
            "ok": self.ok,
            "trajectory": self.traj.source,
            "scene": self.scene_name,
            "obstacles": len(self.obstacles),
            "duration_s": float(self.traj.t[-1] - self.traj.t[0]),
            "timestep_s": self.sim.timestep,
            "control": {"type": "computed-torque", "wn_rad_s": self.sim.wn},
            "collision_free": self.collision_free,
            "contacts": [c.as_dict() for c in self.contacts],
            "limits_ok": self.limits_ok,
            "breaches": [b.as_dict() for b in self.breaches],
            "joints": jn,
            "tracking_max_rad": self.track_max.tolist(),
            "tracking_rms_rad": self.track_rms.tolist(),
            "torque_rms_error_Nm": None if self.tau_rms is None else self.tau_rms.tolist(),
            "torque_peak_Nm": self.tau_peak.tolist(),
            "effort_Nm": r.effort.tolist(),
        }


def _peak_breach(values, limit, times, names, quantity, source, rel):
    out = []
    a = np.abs(values)
    for j in range(a.shape[1]):
        k = int(np.argmax(a[:, j]))
        if a[k, j] > limit[j] * (1 + rel):
            out.append(Breach(quantity, source, names[j], float(values[k, j]), float(limit[j]), float(times[k])))
    return out


def check_limits(robot: RobotModel, traj: TrajectoryFile, sim: SimResult) -> list[Breach]:
    names = robot.joint_names
    out = []
    for src, t, q in (("trajectory", traj.t, traj.q), ("sim", sim.t, sim.q)):
        for j in range(robot.dof):
            lo = q[:, j] < robot.lower[j] - POS_TOL
            hi = q[:, j] > robot.upper[j] + POS_TOL
            if lo.any() or hi.any():
                k = int(np.argmax(lo | hi))
                out.append(Breach("position", src, names[j], float(q[k, j]),
                                  float(robot.lower[j] if lo[k] else robot.upper[j]), float(t[k])))
    out += _peak_breach(traj.qd, robot.velocity, traj.t, names, "velocity", "trajectory", REL_TOL)
    out += _peak_breach(sim.qd, robot.velocity, sim.t, names, "velocity", "sim", REL_TOL)
    out += _peak_breach(traj.qdd, robot.acceleration, traj.t, names, "acceleration", "trajectory", REL_TOL)
    out += _peak_breach(traj.qddd, robot.jerk, traj.t, names, "jerk", "trajectory", REL_TOL)
    out += _peak_breach(sim.tau_cmd, robot.effort, sim.t, names, "effort", "sim", EFFORT_TOL)
    return out


def verify(trajectory, scene=None, robot: RobotModel | None = None, obstacles=None, timestep: float = 1e-3,
           wn: float = 40.0, armature: float = 0.0) -> VerifyReport:
    """Simulate a trajectory (path, dict or TrajectoryFile) among the obstacles of ``scene`` (a
    scene file path) or, given explicitly, ``obstacles``; else those of the trajectory's
    own scene. Returns the full report."""
    traj = read_trajectory(trajectory)
    robot = robot_for(traj, robot)
    if obstacles is not None:
        obstacles, name = tuple(obstacles), ""
    else:
        obstacles, name = scene_obstacles(scene, traj)
    sim = simulate(robot, traj, obstacles, timestep=timestep, wn=wn, armature=armature)
    err = sim.q_ref - sim.q
    track_max = np.max(np.abs(err), axis=0)
    track_rms = np.sqrt(np.mean(err ** 2, axis=0))
    tau_at = np.stack([np.interp(traj.t, sim.t, sim.tau[:, j]) for j in range(robot.dof)], axis=1)
    tau_rms = np.sqrt(np.mean((tau_at - traj.tau) ** 2, axis=0))
    rep = VerifyReport(robot, traj, sim, obstacles, name, track_max, track_rms, tau_rms, tau_at,
                       np.max(np.abs(sim.tau_cmd), axis=0))
    rep.breaches = check_limits(robot, traj, sim)
    return rep


def format_report(rep: VerifyReport, max_contacts: int = 20) -> str:
    """Human-readable report."""
    r, s = rep.robot, rep.sim
    jn = list(r.joint_names)
    w = max(8, max(len(x) for x in jn) + 1)
    lines = [f"trajectory {rep.traj.source or '(in memory)'}: {rep.traj.t[-1] - rep.traj.t[0]:.3f} s, "
             f"scene {rep.scene_name or '-'!s} with {len(rep.obstacles)} obstacle(s)",
             f"simulated in MuJoCo: {len(s.t) - 1} steps of {s.timestep * 1e3:.3f} ms, computed-torque control "
             f"(wn = {s.wn:g} rad/s)"]
    if rep.contacts:
        lines.append(f"contacts: {len(rep.contacts)}")
        for c in rep.contacts[:max_contacts]:
            lines.append(f"  t = {c.t_start:.3f}..{c.t_end:.3f} s  {c.kind:8s} {c.a} <-> {c.b}  "
                         f"depth {c.depth * 1e3:.1f} mm at ({c.point[0]:.3f}, {c.point[1]:.3f}, {c.point[2]:.3f})")
        if len(rep.contacts) > max_contacts:
            lines.append(f"  ... {len(rep.contacts) - max_contacts} more (see --json)")
    else:
        lines.append("contacts: none")
    head = "".ljust(26) + "".join(x.rjust(w) for x in jn)
    lines.append(head)

    def row(label, vals, fmt):
        return label.ljust(26) + "".join(format(v, fmt).rjust(w) for v in vals)
    lines.append(row("tracking max (deg)", np.degrees(rep.track_max), ".4f"))
    lines.append(row("tracking rms (deg)", np.degrees(rep.track_rms), ".4f"))
    if rep.tau_rms is not None:
        lines.append(row("torque rms sim-analytic", rep.tau_rms, ".4f"))
    lines.append(row("torque peak (N m)", rep.tau_peak, ".3f"))
    lines.append(row("effort limit (N m)", r.effort, ".3f"))
    if rep.breaches:
        lines.append(f"limit breaches: {len(rep.breaches)}")
        for b in rep.breaches:
            lines.append(f"  {b.source} {b.quantity} {b.joint}: {b.peak:.4g} beyond {b.limit:.4g} at t = {b.t:.3f} s")
    else:
        kinds = [k for k, lim in (("position", r.upper), ("velocity", r.velocity), ("acceleration", r.acceleration),
                                  ("jerk", r.jerk), ("effort", r.effort)) if np.isfinite(lim).any()]
        unset = [k for k in ("acceleration", "jerk") if k not in kinds]
        lines.append(f"limits: {', '.join(kinds[:-1])} and {kinds[-1]} all met"
                     + (f" ({' and '.join(unset)}: no limit given)" if unset else ""))
    lines.append("result: " + ("ok" if rep.ok else "FAILED (" + ", ".join(
        x for x, bad in (("contact", not rep.collision_free), ("limit breach", not rep.limits_ok)) if bad) + ")"))
    return "\n".join(lines)
