"""Verification of a trajectory in MuJoCo: contacts, tracking, torques, limits.

The paper checks its trajectories in CoppeliaSim (collision alert between links and with
obstacles) and compares the simulated joint torques with the analytic ones (Figs. 20–21).
Here the same robot is built in MuJoCo from the same URDF, the scene's obstacles and a
floor at z = 0 are added, the arm is driven along the trajectory by a controller and
everything the simulation shows is reported.

Control (``Control``; ``armdb verify --control``):

  servo (default)  a position/velocity servo per joint, as a drive given only the set-points:
                   tau = Kp (q_ref - q) + Kd (qd_ref - qd), clipped to the URDF's effort.
  servo-ff         the same plus feed-forward of the analytic RNEA torque of the reference
                   (armdb.dynamics, the planner's model): tau = tau_ff + Kp e + Kd e'.
  computed-torque  tau = M(q) (qdd_ref + Kp e + Kd e') + c(q, qd) by ``mj_inverse`` on a
                   robot-only copy of the model (MuJoCo's own inverse dynamics).

Why servo is the default: it uses no dynamic model at all, so the torques MuJoCo applies
are a measurement of what the motion needs, independent of the analytic RNEA they are
compared with (Figs. 20–21); tracking error is the price (about tau / Kp per joint). With
feed-forward the applied torque contains the analytic torque itself and the comparison
shows only the feedback correction; computed torque applies MuJoCo's inverse dynamics of
the same URDF, so its agreement with the RNEA holds by construction (kept as a check of
the model conversion).

Servo gains (``servo_gains``): each joint's largest effective inertia I_j = max M_jj(q)
along the reference, Kp_j = I_j wn^2, Kd_j = 2 zeta I_j wn with wn = 2 pi bandwidth. Taken
alone (other joints fixed) joint j then closes a loop of natural frequency at least wn and
damping ratio at least zeta wherever its inertia is smaller. --kp / --kd override them. A
servo is a MuJoCo ``general`` actuator with gain 1 and affine bias (-Kp q - Kd qd), whose
control is Kp q_ref + Kd qd_ref (+ tau_ff) from the reference alone: the feedback is
computed by MuJoCo from its own state at every step (and integrated implicitly by
``implicitfast``), and ``forcerange`` = +-effort clips the sum as a real drive would. A
servo run starts with the arm held at the start point (the static deflection under
gravity of the PD law), not dropped from it.

Model choices (``build_model``): inertias, masses and frames come from the URDF through
``MjSpec.from_string``; collision primitives are kept (visual ones discarded); joint
ranges are the URDF's (limited); damping, friction loss and armature are 0 because the
URDF states none and the analytic torques (RNEA over the URDF) contain none. Time step
<= 1 ms, ``implicitfast`` integrator.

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
from ..model.dynamics import inverse_dynamics
from ..model.robot import RobotModel, load_described, load_robot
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
        if traj.model and Path(traj.model.get("urdf", "")).is_file():
            robot = load_described(traj.model)
        elif traj.urdf and Path(traj.urdf).is_file():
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


def _robot_spec(robot: RobotModel):
    """The robot as an MjSpec: its URDF when MuJoCo reads it as armdb does (no meshes,
    nothing held off the chain), else built from the model: one body per body, a hinge
    per joint, the URDF's inertia, the geometry through Shape.add_to_mujoco (MuJoCo
    collides a mesh as its convex hull)."""
    import mujoco
    if not robot.has_meshes and not robot.held and not robot.mimic:
        return mujoco.MjSpec.from_string(robot.urdf_text)
    if robot.mimic:
        raise ArmdbError(f"robot {robot.name!r}: the simulator does not model mimic joints that follow a chain joint "
                         f"({', '.join(m.name for m in robot.mimic)})")
    spec = mujoco.MjSpec()
    spec.compiler.degree = False

    def quat(T):
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).ravel())
        return list(q)
    base = robot.body_names[0]
    bodies = [spec.worldbody.add_body(name=base if base != "world" else "world_base")]   # MuJoCo's own is 'world'
    for i in range(robot.dof):
        T = robot.joint_origins[i]
        b = bodies[i].add_body(name=robot.body_names[i + 1], pos=list(T[:3, 3]), quat=quat(T))
        b.add_joint(name=robot.joint_names[i], type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(robot.joint_axes[i]),
                    range=[float(robot.lower[i]), float(robot.upper[i])])
        bodies.append(b)
    for body, inert in zip(bodies, robot.bodies):
        if inert.mass > 0:
            I = inert.inertia
            body.explicitinertial = True
            body.mass, body.ipos = inert.mass, list(inert.com)
            body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    for k, g in enumerate(robot.geoms):
        g.shape.add_to_mujoco(spec, bodies[g.body], f"geom{k}")
    return spec


def build_model(robot: RobotModel, obstacles=(), floor: bool = True, timestep: float = 1e-3,
                armature: float = 0.0, kp=None, kd=None) -> SimModel:
    """The robot from its URDF plus obstacles (and a floor plane at z = 0), with one
    actuator per joint whose force is clipped to the URDF's effort: a torque motor, or with
    gains kp, kd (n,) a PD servo (force = ctrl - kp q - kd qd, see the module doc)."""
    import mujoco
    if not (0 < timestep <= 1e-3):
        raise ArmdbError(f"timestep {timestep} s: must be in (0, 0.001]")
    spec = _robot_spec(robot)
    spec.compiler.fusestatic = False
    spec.compiler.discardvisual = True
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST

    body_index = _spec_body_index(spec, robot)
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
    _add_actuators(spec, robot, kp, kd)
    wb = spec.worldbody
    if floor:
        wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.05],
                    contype=ENV_BIT, conaffinity=0, rgba=[0.8, 0.8, 0.8, 1])
    for i, ob in enumerate(obstacles):
        ob.shape.add_to_mujoco(spec, wb, obstacle_label(i, ob), contype=ENV_BIT, conaffinity=0,
                               rgba=[0.85, 0.2, 0.2, 0.6])
    model = spec.compile()
    labels, gbody = _geom_labels(model, names)
    return SimModel(model, labels, gbody, tuple(names))


def _spec_body_index(spec, robot: RobotModel) -> dict:
    """Spec body name -> robot body index (a body without a joint belongs to its parent)."""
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
    return body_index


def _geom_labels(model, names) -> tuple[tuple, tuple]:
    """Per compiled geom: its label (the robot body's name, or the obstacle's or floor's)
    and its robot body index (-1 for the environment)."""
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
    return tuple(labels), tuple(gbody)


def _add_actuators(spec, robot: RobotModel, kp, kd) -> None:
    import mujoco
    n = robot.dof
    kp = np.zeros(n) if kp is None else np.asarray(kp, dtype=np.float64)
    kd = np.zeros(n) if kd is None else np.asarray(kd, dtype=np.float64)
    for i, jn in enumerate(robot.joint_names):
        a = spec.add_actuator()
        a.name = f"motor_{jn}"
        a.target = jn
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.gear[0] = 1.0
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.gainprm[0] = 1.0
        if kp[i] or kd[i]:
            a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            a.biasprm[:3] = [0.0, -kp[i], -kd[i]]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-robot.effort[i], robot.effort[i]]


# ---------------------------------------------------------------------------------------
# control
# ---------------------------------------------------------------------------------------

CONTROLS = ("servo", "servo-ff", "computed-torque")
DEFAULT_BANDWIDTH_HZ = 10.0
DEFAULT_DAMPING_RATIO = 1.0


@dataclass(frozen=True)
class Control:
    """How the simulated drives follow the reference (see the module doc). kp, kd: servo
    gains per joint (N m/rad, N m s/rad) replacing the ones derived from the inertia."""

    mode: str = "servo"
    bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ
    damping_ratio: float = DEFAULT_DAMPING_RATIO
    kp: tuple | None = None
    kd: tuple | None = None

    @property
    def wn(self) -> float:
        return 2.0 * math.pi * self.bandwidth_hz

    @property
    def servo(self) -> bool:
        return self.mode != "computed-torque"

    def check(self, n: int) -> None:
        if self.mode not in CONTROLS:
            raise ArmdbError(f"control {self.mode!r}: choose one of {', '.join(CONTROLS)}")
        for name, v, lo in (("bandwidth", self.bandwidth_hz, 0.0), ("damping ratio", self.damping_ratio, 0.0)):
            if not (math.isfinite(v) and v > lo):
                raise ArmdbError(f"{name} {v}: must be a positive number")
        for name, g in (("kp", self.kp), ("kd", self.kd)):
            if g is None:
                continue
            if not self.servo:
                raise ArmdbError(f"--{name} sets servo gains; computed torque takes --bandwidth and --damping-ratio")
            if len(g) != n or not all(math.isfinite(x) and x >= 0 for x in g):
                raise ArmdbError(f"--{name} {','.join(map(str, g))}: need {n} non-negative numbers, one per joint")

    def describe(self) -> str:
        what = {"servo": "position/velocity servo (PD, no feed-forward)",
                "servo-ff": "position/velocity servo (PD) with analytic RNEA feed-forward",
                "computed-torque": "computed torque (MuJoCo inverse dynamics)"}[self.mode]
        return f"{what}, bandwidth {self.bandwidth_hz:g} Hz, damping ratio {self.damping_ratio:g}"


def joint_inertias(robot: RobotModel, q) -> np.ndarray:
    """Diagonal of the joint-space inertia matrix M(q) at configurations q (K, n): (K, n)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    z = np.zeros_like(q)
    out = np.empty_like(q)
    for j in range(robot.dof):
        e = np.zeros_like(q)
        e[:, j] = 1.0
        out[:, j] = inverse_dynamics(robot, q, z, e, gravity=np.zeros(3))[:, j]
    return out


def servo_gains(robot: RobotModel, q_ref, control: Control, armature: float = 0.0):
    """(kp, kd, inertia) per joint for the reference configurations q_ref (K, n): see the
    module doc. Given kp without kd: kd = 2 zeta sqrt(kp I)."""
    inertia = joint_inertias(robot, q_ref).max(axis=0) + armature
    wn, z = control.wn, control.damping_ratio
    kp = inertia * wn * wn if control.kp is None else np.asarray(control.kp, dtype=np.float64)
    if control.kd is not None:
        kd = np.asarray(control.kd, dtype=np.float64)
    elif control.kp is None:
        kd = 2.0 * z * inertia * wn
    else:
        kd = 2.0 * z * np.sqrt(kp * inertia)
    return kp, kd, inertia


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
    control: Control
    kp: np.ndarray          # servo: N m/rad; computed torque: 1/s^2 (an acceleration gain)
    kd: np.ndarray          # servo: N m s/rad; computed torque: 1/s
    inertia: np.ndarray | None = None     # servo: the inertia the gains were derived from (kg m^2)
    start_offset: np.ndarray | None = None    # q_ref - q at t = 0 (the servo's static deflection)
    hull_contacts: list = field(default_factory=list)   # self contacts of hulls only (``hull_only_self_contacts``)

    @property
    def wn(self) -> float:
        return self.control.wn


def _pair(labels, gbody, g1, g2):
    b1, b2 = gbody[g1], gbody[g2]
    if b1 < 0 and b2 < 0:
        return None
    if b1 < 0 or (b2 >= 0 and b2 < b1):
        g1, g2, b1, b2 = g2, g1, b2, b1
    other = labels[g2]
    kind = "self" if b2 >= 0 else ("floor" if other == "floor" else "obstacle")
    return labels[g1], other, kind


class _ContactLog:
    """Contact events of body pairs; a pair that breaks off for less than merge_gap seconds
    (chatter while pressing on a surface) stays one event."""

    def __init__(self, sm: SimModel, merge_gap: float):
        self.labels, self.gbody, self.merge_gap = sm.geom_label, sm.geom_body, merge_gap
        self.active: dict = {}
        self.events: list[Contact] = []

    def update(self, d, t: float) -> None:
        seen = set()
        for i in range(d.ncon):
            c = d.contact[i]
            p = _pair(self.labels, self.gbody, c.geom1, c.geom2)
            if p is None:
                continue
            depth = max(0.0, -float(c.dist))
            seen.add(p)
            ev = self.active.get(p)
            if ev is None:
                ev = Contact(p[0], p[1], p[2], t, t, depth, list(map(float, c.pos)))
                self.active[p] = ev
                self.events.append(ev)
            ev.t_end = t
            if depth > ev.depth:
                ev.depth, ev.point = depth, list(map(float, c.pos))
        for p in list(self.active):
            if p not in seen and t - self.active[p].t_end > self.merge_gap:
                del self.active[p]


def _robot_only(robot: RobotModel, dt: float, armature: float):
    """A copy of the robot without obstacles, floor, contacts or joint limits (what a
    controller knows), and its MjData."""
    import mujoco
    m = build_model(robot, (), floor=False, timestep=dt, armature=armature).model
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return m, mujoco.MjData(m)


def _held_start(robot, m, d, q0, kp, ff0):
    """Where the servo holds the arm at rest with set-point q0: kp (q0 - q) + ff0 = g(q), by
    fixed-point iteration on MuJoCo's gravity torques; None if it cannot hold it there."""
    import mujoco
    if np.any(kp <= 0):
        return None
    q = q0.copy()
    for _ in range(200):
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(m, d)
        nxt = q0 + (ff0 - d.qfrc_bias) / kp
        done = np.max(np.abs(nxt - q)) < 1e-13
        q = nxt
        if done:
            break
    hold = kp * (q0 - q) + ff0
    return q if np.all(np.abs(hold) <= robot.effort) and np.all(np.isfinite(q)) else None


def _check_layout(m, robot):
    n = robot.dof
    qadr = np.array([m.jnt_qposadr[m.joint(jn).id] for jn in robot.joint_names])
    vadr = np.array([m.jnt_dofadr[m.joint(jn).id] for jn in robot.joint_names])
    aid = np.array([m.actuator(f"motor_{jn}").id for jn in robot.joint_names])
    if not (np.array_equal(qadr, np.arange(n)) and np.array_equal(vadr, np.arange(n))
            and np.array_equal(aid, np.arange(n))):
        raise ArmdbError("unexpected MuJoCo joint layout (only serial revolute chains are supported)")


@dataclass
class _Drive:
    """What simulate needs from a controller: the model to step, the commands per step
    (ctrl, explicit torque), the implicit damping gains and the initial configuration."""

    sm: SimModel
    command: object             # (k, q, qd) -> (ctrl (n,), torque commanded at the state (n,))
    kp: np.ndarray
    kd: np.ndarray
    implicit_kd: np.ndarray     # damping MuJoCo integrates implicitly (servo: kd; motor: 0)
    inertia: np.ndarray | None = None
    start: np.ndarray | None = None


def _servo_drive(robot, traj, obstacles, floor, dt, times, ref, control, armature) -> _Drive:
    """PD servos (+ feed-forward). MuJoCo integrates the damping implicitly, i.e. on the
    velocity at the end of the step, half a step after t_k (semi-implicit Euler carries
    velocities half a step apart from positions): the velocity set-point is taken there."""
    q_ref, qd_ref, qdd_ref = ref
    kp, kd, inertia = servo_gains(robot, traj.q, control, armature)
    ff = inverse_dynamics(robot, q_ref, qd_ref, qdd_ref) if control.mode == "servo-ff" else np.zeros_like(q_ref)
    sm = build_model(robot, obstacles, floor=floor, timestep=dt, armature=armature, kp=kp, kd=kd)
    set_point = kp * q_ref + kd * interpolate(traj, times + 0.5 * dt)[1] + ff

    def command(k, q, qd):
        return set_point[k], set_point[k] - kp * q - kd * qd
    start = None
    if np.abs(traj.qd[0]).max() < 1e-9 and np.abs(traj.qdd[0]).max() < 1e-9:
        start = _held_start(robot, *_robot_only(robot, dt, armature), q_ref[0], kp, ff[0])
    return _Drive(sm, command, kp, kd, kd, inertia, start)


def _computed_torque_drive(robot, traj, obstacles, floor, dt, times, ref, control, armature) -> _Drive:
    """mj_inverse of the feedback acceleration on a robot-only copy; the velocity error is
    taken against the reference half a step back, where MuJoCo's velocity belongs."""
    import mujoco
    q_ref, _, qdd_ref = ref
    vd_ref = interpolate(traj, times - 0.5 * dt)[1]
    kp = np.full(robot.dof, control.wn ** 2)
    kd = np.full(robot.dof, 2.0 * control.damping_ratio * control.wn)
    mc, dc = _robot_only(robot, dt, armature)

    def command(k, q, qd):
        dc.qpos[:], dc.qvel[:] = q, qd
        dc.qacc[:] = qdd_ref[k] + kp * (q_ref[k] - q) + kd * (vd_ref[k] - qd)
        mujoco.mj_inverse(mc, dc)
        return dc.qfrc_inverse.copy(), dc.qfrc_inverse.copy()
    sm = build_model(robot, obstacles, floor=floor, timestep=dt, armature=armature)
    return _Drive(sm, command, kp, kd, np.zeros(robot.dof))


def simulate(robot: RobotModel, traj: TrajectoryFile, obstacles=(), timestep: float = 1e-3,
             control: Control | None = None, armature: float = 0.0, floor: bool = True,
             merge_gap: float = 0.02) -> SimResult:
    """Drive the arm along ``traj`` with ``control`` (default: the PD servo; see the module
    doc) and record the motion, the torques and the contacts (``_ContactLog``).

    Torques are those the integration step applied: for an unsaturated servo MuJoCo's
    explicit actuator force minus the implicitly integrated damping kd (v_k+1 - v_k); at the
    effort limit the clipped force (MuJoCo then drops the implicit term)."""
    import mujoco
    control = control or Control()
    control.check(robot.dof)
    if not (0 < timestep <= 1e-3):
        raise ArmdbError(f"timestep {timestep} s: must be in (0, 0.001]")
    T = float(traj.t[-1] - traj.t[0])
    steps = max(1, int(math.ceil(T / timestep - 1e-9)))
    dt = T / steps                        # <= timestep; lands exactly on the last sample
    times = traj.t[0] + np.arange(steps + 1) * dt
    ref = interpolate(traj, times)
    make = _servo_drive if control.servo else _computed_torque_drive
    drv = make(robot, traj, obstacles, floor, dt, times, ref, control, armature)
    m = drv.sm.model
    _check_layout(m, robot)
    d = mujoco.MjData(m)
    d.qpos[:] = traj.q[0] if drv.start is None else drv.start
    d.qvel[:] = traj.qd[0]
    K, n = steps + 1, robot.dof
    Q, QD, TAU, CMD = (np.empty((K, n)) for _ in range(4))
    log = _ContactLog(drv.sm, merge_gap)
    for k in range(K):
        qk, vk = d.qpos.copy(), d.qvel.copy()
        d.ctrl[:], cmd = drv.command(k, qk, vk)
        if k < K - 1:
            mujoco.mj_step(m, d)          # contacts and actuator forces belong to state k
        else:
            mujoco.mj_forward(m, d)
        clipped = np.abs(cmd) > robot.effort
        eff = np.where(clipped, d.actuator_force, d.actuator_force - drv.implicit_kd * (d.qvel - vk))
        Q[k], QD[k], TAU[k], CMD[k] = qk, vk, eff, np.where(clipped, cmd, eff)
        log.update(d, float(times[k]))
    contacts, hulls = hull_only_self_contacts(robot, log.events, times, Q)
    return SimResult(times, Q, QD, TAU, CMD, ref[0], ref[1], contacts, dt, control, drv.kp, drv.kd,
                     drv.inertia, ref[0][0] - Q[0], hulls)


def hull_only_self_contacts(robot: RobotModel, events: list, times, Q) -> tuple[list, list]:
    """(contacts, hull contacts): MuJoCo collides a mesh as its convex hull, so two of a
    mesh arm's own links can touch there while their meshes are apart. A self contact is a
    hull contact when FCL's contact test of the two links' own geometry (meshes as BVH
    models, armdb's self check) finds them apart at every simulated configuration of the
    event; every other contact stands."""
    if not robot.has_meshes:
        return list(events), []
    names = list(robot.body_names)
    contacts, hulls = [], []
    for e in events:
        pairs = []
        if e.kind == "self" and e.a in names and e.b in names:
            ia, ib = names.index(e.a), names.index(e.b)
            pairs = [(i, j) for i, gi in enumerate(robot.geoms) for j, gj in enumerate(robot.geoms)
                     if gi.body == ia and gj.body == ib]
        if pairs:
            k = (times >= e.t_start - 1e-12) & (times <= e.t_end + 1e-12)
            hit = robot.chain.pair_contacts(np.ascontiguousarray(Q[k]), np.array(pairs, dtype=np.int64), 0)
            if not np.asarray(hit).any():
                hulls.append(e)
                continue
        contacts.append(e)
    return contacts, hulls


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
    tau_rms: np.ndarray | None      # N m, applied vs analytic at the file's samples, per joint
    tau_sim_at_file: np.ndarray | None
    tau_peak: np.ndarray            # max |commanded torque| per joint
    tau_max_diff: np.ndarray | None = None   # N m, max |applied - analytic| at the file's samples
    saturation_s: np.ndarray | None = None   # s per joint with the commanded torque beyond the effort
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

    def control_summary(self) -> dict:
        s, c = self.sim, self.sim.control
        out = {"type": c.mode, "bandwidth_hz": c.bandwidth_hz, "damping_ratio": c.damping_ratio,
               "wn_rad_s": c.wn, "kp": s.kp.tolist(), "kd": s.kd.tolist()}
        if c.servo:
            out.update(kp_units="N m/rad", kd_units="N m s/rad", inertia_kg_m2=s.inertia.tolist(),
                       gains_from="given" if c.kp is not None or c.kd is not None else "inertia and bandwidth",
                       start_offset_rad=s.start_offset.tolist())
        else:
            out.update(kp_units="1/s^2", kd_units="1/s")
        return out

    def summary(self) -> dict:
        r = self.robot
        return {
            "ok": self.ok,
            "trajectory": self.traj.source,
            "scene": self.scene_name,
            "obstacles": len(self.obstacles),
            "duration_s": float(self.traj.t[-1] - self.traj.t[0]),
            "timestep_s": self.sim.timestep,
            "control": self.control_summary(),
            "collision_free": self.collision_free,
            "contacts": [c.as_dict() for c in self.contacts],
            "hull_contacts": [c.as_dict() for c in self.sim.hull_contacts],
            "limits_ok": self.limits_ok,
            "breaches": [b.as_dict() for b in self.breaches],
            "joints": list(r.joint_names),
            "tracking_max_rad": self.track_max.tolist(),
            "tracking_rms_rad": self.track_rms.tolist(),
            "torque_rms_error_Nm": None if self.tau_rms is None else self.tau_rms.tolist(),
            "torque_max_error_Nm": None if self.tau_max_diff is None else self.tau_max_diff.tolist(),
            "torque_peak_Nm": self.tau_peak.tolist(),
            "saturation_s": self.saturation_s.tolist(),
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
           control: Control | None = None, armature: float = 0.0) -> VerifyReport:
    """Simulate a trajectory (path, dict or TrajectoryFile) among the obstacles of ``scene`` (a
    scene file path) or, given explicitly, ``obstacles``; else those of the trajectory's
    own scene. ``control`` defaults to the PD servo. Returns the full report."""
    traj = read_trajectory(trajectory)
    robot = robot_for(traj, robot)
    if obstacles is not None:
        obstacles, name = tuple(obstacles), ""
    else:
        obstacles, name = scene_obstacles(scene, traj)
    sim = simulate(robot, traj, obstacles, timestep=timestep, control=control, armature=armature)
    err = sim.q_ref - sim.q
    track_max = np.max(np.abs(err), axis=0)
    track_rms = np.sqrt(np.mean(err ** 2, axis=0))
    tau_at = np.stack([np.interp(traj.t, sim.t, sim.tau[:, j]) for j in range(robot.dof)], axis=1)
    diff = tau_at - traj.tau
    saturated = np.abs(sim.tau_cmd) > robot.effort * (1 + EFFORT_TOL)
    rep = VerifyReport(robot, traj, sim, obstacles, name, track_max, track_rms, np.sqrt(np.mean(diff ** 2, axis=0)),
                       tau_at, np.max(np.abs(sim.tau_cmd), axis=0), np.max(np.abs(diff), axis=0),
                       saturated.sum(axis=0) * sim.timestep)
    rep.breaches = check_limits(robot, traj, sim)
    return rep


def _control_lines(rep: VerifyReport) -> list[str]:
    s, c = rep.sim, rep.sim.control
    lines = [f"control: {c.describe()}"]
    if not c.servo:
        lines.append(f"  acceleration feedback Kp = {s.kp[0]:.4g} 1/s^2, Kd = {s.kd[0]:.4g} 1/s")
        return lines
    lines.append("  gains " + ("as given" if c.kp is not None or c.kd is not None else
                               "from each joint's largest inertia along the motion (Kp = I wn^2, Kd = 2 zeta I wn)"))
    off = float(np.degrees(np.abs(s.start_offset).max()))
    if off > 1e-4:
        lines.append(f"  the servo holds the arm at the start point with a static deflection of up to {off:.3g} deg")
    if c.mode == "servo":
        lines.append("  (without feed-forward a PD servo runs about tau / Kp behind its set-point; "
                     "--control servo-ff feeds the analytic torque forward)")
    return lines


def _table(rep: VerifyReport) -> list[str]:
    r, s = rep.robot, rep.sim
    jn = list(r.joint_names)
    w = max(9, max(len(x) for x in jn) + 1)
    rows = []
    if s.control.servo:
        rows += [("Kp (N m/rad)", s.kp, ".4g"), ("Kd (N m s/rad)", s.kd, ".4g")]
    rows += [("tracking max (deg)", np.degrees(rep.track_max), ".3g"),
             ("tracking rms (deg)", np.degrees(rep.track_rms), ".3g")]
    if rep.tau_rms is not None:
        rows += [("torque sim-analytic rms", rep.tau_rms, ".3g"), ("torque sim-analytic max", rep.tau_max_diff, ".3g")]
    rows += [("torque peak (N m)", rep.tau_peak, ".3f"), ("effort limit (N m)", r.effort, ".3f"),
             ("saturated (s)", rep.saturation_s, ".3f")]
    out = ["".ljust(26) + "".join(x.rjust(w) for x in jn)]
    out += [label.ljust(26) + "".join(format(v, fmt).rjust(w) for v in vals) for label, vals, fmt in rows]
    return out


def format_report(rep: VerifyReport, max_contacts: int = 20) -> str:
    """Human-readable report."""
    r, s = rep.robot, rep.sim
    lines = [f"trajectory {rep.traj.source or '(in memory)'}: {rep.traj.t[-1] - rep.traj.t[0]:.3f} s, "
             f"scene {rep.scene_name or '-'!s} with {len(rep.obstacles)} obstacle(s)",
             f"simulated in MuJoCo: {len(s.t) - 1} steps of {s.timestep * 1e3:.3f} ms"]
    lines += _control_lines(rep)
    if rep.contacts:
        lines.append(f"contacts: {len(rep.contacts)}")
        for c in rep.contacts[:max_contacts]:
            lines.append(f"  t = {c.t_start:.3f}..{c.t_end:.3f} s  {c.kind:8s} {c.a} <-> {c.b}  "
                         f"depth {c.depth * 1e3:.1f} mm at ({c.point[0]:.3f}, {c.point[1]:.3f}, {c.point[2]:.3f})")
        if len(rep.contacts) > max_contacts:
            lines.append(f"  ... {len(rep.contacts) - max_contacts} more (see --json)")
    else:
        lines.append("contacts: none")
    if s.hull_contacts:
        lines.append(f"hull contacts: {len(s.hull_contacts)} (MuJoCo's convex hulls of two links touch; FCL finds "
                     "their meshes apart at every simulated configuration of the contact: not a collision)")
        for c in s.hull_contacts[:max_contacts]:
            lines.append(f"  t = {c.t_start:.3f}..{c.t_end:.3f} s  {c.a} <-> {c.b}")
    lines += _table(rep)
    lines.append("  (torque sim-analytic: the torques MuJoCo applied against the trajectory's analytic RNEA "
                 "torques, N m, at its samples)")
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
