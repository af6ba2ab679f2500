"""URDF -> RobotModel: the planned chain, limits, collision geometry and inertia.

The URDF is the single source of truth for the robot (model/urdf.py reads it: meshes,
branched trees, held and mimic joints). Fixed joints are folded into the moving body they
hang from, so body ``i`` (``0`` = base) is the body moved by joint ``i``. The tool point
(TCP) is the origin of the tool link (``--tool``, default the link named ``tool``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ..errors import RobotError
from .acm import ACM
from .compile import compile_chain, with_acm
from .shapes import BOX, CYLINDER, KIND_CODES, MESH, SPHERE, MeshData, Shape  # noqa: F401 - re-exported
from .armcache import load_arm
from .urdf import Arm, MimicBody, ModelChoices, parse_urdf

GEOM_KINDS = {k: v for k, v in KIND_CODES.items()}
KIND_NAMES = {v: k for k, v in KIND_CODES.items()}


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


@dataclass(frozen=True)
class Geometry:
    """One collision shape of a link, posed in its body frame."""

    body: int
    shape: Shape
    link: str = ""

    @property
    def kind(self) -> int:
        return self.shape.code

    @property
    def pose(self) -> np.ndarray:
        return self.shape.pose

    @property
    def size(self) -> np.ndarray:
        return self.shape.size

    @property
    def mesh(self) -> MeshData | None:
        return self.shape.mesh

    @property
    def bounding_radius(self) -> float:
        return self.shape.bounding_radius


@dataclass(frozen=True)
class Body:
    name: str
    mass: float
    com: np.ndarray          # in body frame
    inertia: np.ndarray      # 3x3 about the com, axes of the body frame


@dataclass(frozen=True)
class RobotModel:
    """What the robot is. Read-only; scratch for computations lives with the caller. The
    compiled C++ chain is made once (``chain``) and is not pickled: a worker that gets the
    model builds its own."""

    name: str
    urdf_path: str
    urdf_text: str
    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    joint_origins: np.ndarray   # (n, 4, 4) parent body frame -> joint frame at q = 0
    joint_axes: np.ndarray      # (n, 3) unit axis in the joint frame
    lower: np.ndarray           # rad
    upper: np.ndarray
    velocity: np.ndarray        # rad/s
    effort: np.ndarray          # N m
    acceleration: np.ndarray    # rad/s^2
    jerk: np.ndarray            # rad/s^3
    bodies: tuple[Body, ...]    # n + 1, base first
    geoms: tuple[Geometry, ...]
    tool: np.ndarray            # 4x4 pose of the TCP in the last body frame
    sha256: str = field(default="")      # the model key: URDF, meshes and choices
    tool_link: str = "tool"
    mimic: tuple[MimicBody, ...] = ()    # bodies n+1..: mimic joints that follow a chain joint
    held: tuple[tuple[str, float], ...] = ()   # joints off the chain and their values
    choices: ModelChoices = field(default_factory=ModelChoices)
    acm: ACM = field(default_factory=ACM)
    urdf_sha256: str = ""                # of the URDF text alone
    package_paths: tuple[str, ...] = ()  # where its package:// URIs were looked up

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def has_meshes(self) -> bool:
        return any(g.kind == MESH for g in self.geoms)

    # -- the C++ core ----------------------------------------------------------------------
    def geom_arrays(self):
        """(body, kind, pose, size) arrays of all collision shapes."""
        g = self.geoms
        return (np.array([x.body for x in g], dtype=np.int32),
                np.array([x.kind for x in g], dtype=np.int32),
                np.array([x.pose for x in g], dtype=np.float64).reshape(-1, 4, 4),
                np.array([x.size for x in g], dtype=np.float64).reshape(-1, 3))

    @property
    def chain(self):
        """The compiled chain with the real geometry and the ACM's self pairs (made once)."""
        c = self.__dict__.get("_chain")
        if c is None:
            c = compile_chain(self)
            object.__setattr__(self, "_chain", c)
        return c

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_chain")}

    def __setstate__(self, state):
        self.__dict__.update(state)

    # -- reference kinematics (numpy; the C++ core has the fast one) ----------------------
    def fk(self, q) -> np.ndarray:
        """Body frames in the world, (..., bodies, 4, 4), for joint angles q (..., n) in rad:
        the chain's n + 1 bodies, then the mimic bodies."""
        q = np.asarray(q, dtype=np.float64)
        shape = q.shape[:-1]
        T = np.broadcast_to(np.eye(4), shape + (4, 4)).copy()
        out = [T]
        for i in range(self.dof):
            R = axis_angle(self.joint_axes[i], q[..., i])
            J = np.broadcast_to(np.eye(4), shape + (4, 4)).copy()
            J[..., :3, :3] = R
            T = T @ self.joint_origins[i] @ J
            out.append(T)
        for m in self.mimic:
            v = m.multiplier * q[..., m.leader] + m.offset
            M = np.broadcast_to(np.eye(4), shape + (4, 4)).copy()
            if m.prismatic:
                M[..., :3, 3] = v[..., None] * m.axis
            else:
                M[..., :3, :3] = axis_angle(m.axis, v)
            out.append(out[m.parent] @ m.origin @ M)
        return np.stack(out, axis=-3)

    def tcp(self, q) -> np.ndarray:
        """TCP positions (..., 3) for q (..., n)."""
        return (self.fk(q)[..., self.dof, :, :] @ self.tool)[..., :3, 3]

    def within_limits(self, q, tol: float = 1e-9) -> np.ndarray:
        q = np.asarray(q)
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)

    def reach_radius(self) -> float:
        """Upper bound of the distance of any collision point from joint 1's frame origin."""
        r = 0.0
        chain = 0.0
        for b in range(1, self.dof + 1):
            if b >= 2:
                chain += float(np.linalg.norm(self.joint_origins[b - 1][:3, 3]))
            for g in self.geoms:
                if g.body == b:
                    r = max(r, chain + float(np.linalg.norm(g.pose[:3, 3])) + g.bounding_radius)
        for g in self.geoms:
            if g.body > self.dof:
                r = max(r, self.frame_distance(1, g.body) + float(np.linalg.norm(g.pose[:3, 3])) + g.bounding_radius)
        return r

    def frame_distance(self, a: int, b: int) -> float:
        """Upper bound of the distance between the frame origins of bodies a and b (the
        steps along the tree path between them)."""
        n = self.dof

        def up(x):
            if x <= n:
                return x - 1, float(np.linalg.norm(self.joint_origins[x - 1][:3, 3]))
            m = self.mimic[x - n - 1]
            return m.parent, m.reach(self.lower, self.upper)
        d = 0.0
        while a != b:
            if a > b:
                a, s = up(a)
            else:
                b, s = up(b)
            d += s
        return d


def axis_angle(axis, angle) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about a unit axis (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    t = np.asarray(angle, dtype=np.float64)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s, c = np.sin(t)[..., None, None], np.cos(t)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def default_urdf() -> Path:
    # the package's own directory, not importlib.resources: that and the tempfile it imports
    # cost a fresh process ~10 ms, and a package with a compiled core never runs from a zip
    return Path(__file__).parent.parent / "robots" / "arm5.urdf"


def load_robot(path: str | Path | None = None, choices: ModelChoices | None = None,
               package_paths=(), acm: ACM | None = None) -> RobotModel:
    """Load a URDF as published (meshes resolved through ``package_paths``, see
    model.urdf.PackageResolver) with the given choices (tool, held joints, ranges, SRDF).

    Limits the URDF lacks (acceleration, jerk) come from ``<name>.limits.yaml`` beside it.
    ``acm``: the allowed-collision matrix if known (a database stores it); otherwise it is
    computed (model/acm.py) and cached under the armdb cache directory."""
    path = Path(path) if path is not None else default_urdf()
    try:
        text = path.read_text()
    except OSError as e:
        raise RobotError(f"{path}: cannot read URDF ({e.strerror})") from None
    return robot_from_text(text, path, choices, package_paths, acm)


def robot_from_text(text: str, path: str | Path, choices: ModelChoices | None = None,
                    package_paths=(), acm: ACM | None = None) -> RobotModel:
    """load_robot of URDF ``text`` already read; ``path`` names it in messages and is where
    relative mesh files and the limits file are looked for."""
    path = Path(path)
    choices = choices or ModelChoices()
    package_paths = tuple(str(p) for p in package_paths)
    arm = load_arm(text, path, choices, package_paths)
    extra = _extra_limits(path, arm.joint_names)
    robot = dataclasses.replace(robot_from_arm(arm, text, path, extra, choices), package_paths=package_paths)
    return with_acm(robot, acm, list(arm.joints))


def urdf_joint_types(path) -> dict[str, str]:
    """{joint name: URDF type} of a URDF file (to read command-line values in its units)."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise RobotError(f"{path}: cannot read URDF ({e.strerror})") from None
    return {j.name: j.type for j in parse_urdf(text, str(path)).joints}


def describe(robot: RobotModel) -> dict:
    """What it takes to load this model again (stored with databases and trajectories)."""
    c = robot.choices
    return {"urdf": robot.urdf_path, "key": robot.sha256, "tool": c.tool, "hold": [list(h) for h in c.hold],
            "ranges": [list(r) for r in c.ranges], "srdf": c.srdf, "acm_samples": c.acm_samples,
            "occupancy": c.occupancy, "package_paths": list(robot.package_paths),
            "tool_link": robot.tool_link, "held": [list(h) for h in robot.held], "acm": robot.acm.as_json()}


def load_described(d: dict, urdf=None) -> RobotModel:
    """The model ``describe`` described (its URDF at ``urdf`` if given), with its ACM."""
    choices = ModelChoices(tool=d.get("tool"), hold=tuple(tuple(h) for h in d.get("hold", ())),
                           ranges=tuple(tuple(r) for r in d.get("ranges", ())), srdf=d.get("srdf"),
                           acm_samples=int(d.get("acm_samples", 10000)), occupancy=d.get("occupancy", "auto"))
    acm = ACM.from_json(d["acm"]) if "acm" in d else None
    return load_robot(urdf or d["urdf"], choices, d.get("package_paths", ()), acm=acm)


def _extra_limits(path: Path, names) -> tuple[np.ndarray, np.ndarray]:
    limits_file = path.with_name(path.stem + ".limits.yaml")
    n = len(names)
    acc, jerk = np.full(n, np.inf), np.full(n, np.inf)
    if limits_file.exists():
        try:
            extra = yaml.safe_load(limits_file.read_text()) or {}
            acc = np.array(extra.get("acceleration", acc), dtype=np.float64)
            jerk = np.array(extra.get("jerk", jerk), dtype=np.float64)
        except (yaml.YAMLError, ValueError, TypeError) as e:
            raise RobotError(f"{limits_file}: {e}".splitlines()[0]) from None
        if acc.shape != (n,) or jerk.shape != (n,) or np.any(acc <= 0) or np.any(jerk <= 0):
            raise RobotError(f"{limits_file}: acceleration and jerk need {n} positive values each")
    return acc, jerk


def model_key(urdf_sha: str, arm: Arm, choices: ModelChoices) -> str:
    """The key of everything that shapes the geometry: the URDF alone when it has no
    meshes and nothing was chosen (so the shipped arm keeps its key), else a hash of the
    URDF, the mesh files and the choices."""
    meshes = sorted({g.shape.mesh.sha256 for g in arm.geoms if g.shape.mesh is not None})
    if not meshes and choices == ModelChoices():
        return urdf_sha
    desc = {"urdf": urdf_sha, "meshes": meshes, "tool": arm.tool_link, "hold": [list(h) for h in arm.held],
            "ranges": [[k, repr(a), repr(b)] for k, a, b in choices.ranges],
            "srdf": hashlib.sha256(choices.srdf.encode()).hexdigest() if choices.srdf else None,
            "acm_samples": choices.acm_samples, "occupancy": choices.occupancy}
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()


def robot_from_arm(arm: Arm, text: str, path: Path, extra, choices: ModelChoices) -> RobotModel:
    acc, jerk = extra
    urdf_sha = hashlib.sha256(text.encode()).hexdigest()
    n = len(arm.joint_names)
    bodies = tuple(Body(arm.body_names[b], m, com, I) for b, (m, com, I) in enumerate(arm.inertia))
    geoms = tuple(Geometry(g.body, g.shape, g.link) for g in arm.geoms)
    return RobotModel(
        name=arm.name, urdf_path=str(path.resolve()), urdf_text=text, joint_names=arm.joint_names,
        body_names=arm.body_names, joint_origins=arm.joint_origins, joint_axes=arm.joint_axes,
        lower=arm.lower, upper=arm.upper, velocity=arm.velocity, effort=arm.effort, acceleration=acc, jerk=jerk,
        bodies=bodies[: n + 1], geoms=geoms, tool=arm.tool, sha256=model_key(urdf_sha, arm, choices),
        tool_link=arm.tool_link, mimic=arm.mimic, held=arm.held, choices=choices, urdf_sha256=urdf_sha)
