"""URDF -> RobotModel: the serial chain, limits, collision geometry and inertia.

The URDF is the single source of truth for the robot. Fixed joints are folded into the
moving body they hang from, so body ``i`` (``0`` = base) is the body moved by joint ``i``.
The tool point (TCP) is the origin of the link named ``tool``.
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from ..errors import RobotError

SPHERE, BOX, CYLINDER = 0, 1, 2
GEOM_KINDS = {"sphere": SPHERE, "box": BOX, "cylinder": CYLINDER}


def _floats(text: str | None, n: int, what: str) -> np.ndarray:
    try:
        vals = [float(x) for x in (text or "").split()]
    except ValueError:
        raise RobotError(f"{what}: expected {n} numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise RobotError(f"{what}: expected {n} finite numbers, got {text!r}")
    return np.array(vals)


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _origin(el, what: str) -> np.ndarray:
    T = np.eye(4)
    o = el.find("origin") if el is not None else None
    if o is not None:
        T[:3, 3] = _floats(o.get("xyz", "0 0 0"), 3, f"{what} origin xyz")
        T[:3, :3] = rpy_matrix(*_floats(o.get("rpy", "0 0 0"), 3, f"{what} origin rpy"))
    return T


@dataclass(frozen=True)
class Geometry:
    """One collision primitive, posed in its body frame.

    size: sphere (r, 0, 0); box (sx, sy, sz) full edges; cylinder (r, length, 0), axis z.
    """

    body: int
    kind: int
    pose: np.ndarray
    size: np.ndarray

    @property
    def bounding_radius(self) -> float:
        if self.kind == SPHERE:
            return float(self.size[0])
        if self.kind == BOX:
            return float(np.linalg.norm(self.size) / 2)
        return float(math.hypot(self.size[0], self.size[1] / 2))


@dataclass(frozen=True)
class Body:
    name: str
    mass: float
    com: np.ndarray          # in body frame
    inertia: np.ndarray      # 3x3 about the com, axes of the body frame


@dataclass(frozen=True)
class RobotModel:
    """What the robot is. Read-only; scratch for computations lives with the caller."""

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
    sha256: str = field(default="")

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    # -- arrays for the C++ core -------------------------------------------------------
    def geom_arrays(self):
        """(body, kind, pose, size) arrays of all collision primitives."""
        g = self.geoms
        return (np.array([x.body for x in g], dtype=np.int32),
                np.array([x.kind for x in g], dtype=np.int32),
                np.array([x.pose for x in g], dtype=np.float64).reshape(-1, 4, 4),
                np.array([x.size for x in g], dtype=np.float64).reshape(-1, 3))

    # -- reference kinematics (numpy; the C++ core has the fast one) ----------------------
    def fk(self, q) -> np.ndarray:
        """Body frames in the world, (..., n + 1, 4, 4), for joint angles q (..., n) in rad."""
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
        return np.stack(out, axis=-3)

    def tcp(self, q) -> np.ndarray:
        """TCP positions (..., 3) for q (..., n)."""
        return (self.fk(q)[..., -1, :, :] @ self.tool)[..., :3, 3]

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
        return r


def axis_angle(axis, angle) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about a unit axis (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    t = np.asarray(angle, dtype=np.float64)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s, c = np.sin(t)[..., None, None], np.cos(t)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def default_urdf() -> Path:
    return Path(str(resources.files("armdb") / "robots" / "arm5.urdf"))


def load_robot(path: str | Path | None = None) -> RobotModel:
    """Load a serial-arm URDF (revolute joints, primitive collision geometry).

    Limits the URDF lacks (acceleration, jerk) come from ``<name>.limits.yaml`` beside it.
    """
    path = Path(path) if path is not None else default_urdf()
    try:
        text = path.read_text()
    except OSError as e:
        raise RobotError(f"{path}: cannot read URDF ({e.strerror})") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise RobotError(f"{path}: not valid XML ({e})") from None
    if root.tag != "robot":
        raise RobotError(f"{path}: root element is <{root.tag}>, expected <robot>")
    links = {l.get("name"): l for l in root.findall("link")}
    joints = root.findall("joint")
    by_parent: dict[str, list] = {}
    children = set()
    for j in joints:
        p, c = j.find("parent"), j.find("child")
        if p is None or c is None:
            raise RobotError(f"{path}: joint {j.get('name')!r} lacks parent or child")
        by_parent.setdefault(p.get("link"), []).append(j)
        children.add(c.get("link"))
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise RobotError(f"{path}: expected one root link, found {roots}")
    if "tool" not in links:
        raise RobotError(f"{path}: no link named 'tool' (the TCP frame)")

    # walk root -> tool
    chain = []
    name = roots[0]
    while name != "tool":
        nxt = by_parent.get(name, [])
        if len(nxt) != 1:
            raise RobotError(f"{path}: link {name!r} has {len(nxt)} child joints; only serial chains are supported")
        chain.append(nxt[0])
        name = nxt[0].find("child").get("link")

    body_names = [roots[0]]
    body_links: list[list[tuple[str, np.ndarray]]] = [[(roots[0], np.eye(4))]]
    origins, axes, jnames, lo, hi, vel, eff = [], [], [], [], [], [], []
    fixed = np.eye(4)   # pending fixed transform from the current body frame
    tool = None
    for j in chain:
        jt = j.get("type")
        child = j.find("child").get("link")
        T = _origin(j, f"joint {j.get('name')!r}")
        if jt == "fixed":
            fixed = fixed @ T
            body_links[-1].append((child, fixed.copy()))
            if child == "tool":
                tool = fixed.copy()
            continue
        if jt not in ("revolute",):
            raise RobotError(f"{path}: joint {j.get('name')!r} is {jt!r}; only revolute and fixed are supported")
        ax = _floats((j.find("axis").get("xyz") if j.find("axis") is not None else "1 0 0"), 3,
                     f"joint {j.get('name')!r} axis")
        if np.linalg.norm(ax) < 1e-12:
            raise RobotError(f"{path}: joint {j.get('name')!r} has a zero axis")
        lim = j.find("limit")
        if lim is None or lim.get("lower") is None or lim.get("upper") is None:
            raise RobotError(f"{path}: joint {j.get('name')!r} has no position limits")
        try:
            vals = [float(lim.get(k, "nan")) for k in ("lower", "upper", "velocity", "effort")]
        except ValueError:
            raise RobotError(f"{path}: joint {j.get('name')!r} has a non-numeric limit") from None
        if not all(math.isfinite(v) for v in vals) or vals[0] >= vals[1] or vals[2] <= 0 or vals[3] <= 0:
            raise RobotError(f"{path}: joint {j.get('name')!r} limits are invalid: {vals}")
        origins.append(fixed @ T)
        axes.append(ax / np.linalg.norm(ax))
        jnames.append(j.get("name"))
        lo.append(vals[0]); hi.append(vals[1]); vel.append(vals[2]); eff.append(vals[3])
        fixed = np.eye(4)
        body_names.append(child)
        body_links.append([(child, np.eye(4))])
    if tool is None:
        raise RobotError(f"{path}: the 'tool' link must hang from the last moving link by fixed joints")

    bodies, geoms = [], []
    for b, members in enumerate(body_links):
        m_tot, mc, parts = 0.0, np.zeros(3), []
        for lname, Tb in members:
            link = links[lname]
            inn = link.find("inertial")
            if inn is not None:
                To = Tb @ _origin(inn, f"link {lname!r} inertial")
                m_el = inn.find("mass")
                m = float(m_el.get("value")) if m_el is not None else 0.0
                ie = inn.find("inertia")
                I = np.zeros((3, 3))
                if ie is not None:
                    g = {k: float(ie.get(k, 0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
                    I = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]],
                                  [g["ixz"], g["iyz"], g["izz"]]])
                if m < 0:
                    raise RobotError(f"{path}: link {lname!r} has negative mass")
                R = To[:3, :3]
                parts.append((m, To[:3, 3], R @ I @ R.T))
                m_tot += m
                mc += m * To[:3, 3]
            for c in link.findall("collision"):
                Tc = Tb @ _origin(c, f"link {lname!r} collision")
                ge = c.find("geometry")
                shape = list(ge)[0] if ge is not None and len(ge) else None
                if shape is None:
                    raise RobotError(f"{path}: link {lname!r} collision has no geometry")
                try:
                    if shape.tag == "sphere":
                        size = [float(shape.get("radius")), 0, 0]
                    elif shape.tag == "box":
                        size = list(_floats(shape.get("size"), 3, f"link {lname!r} box size"))
                    elif shape.tag == "cylinder":
                        size = [float(shape.get("radius")), float(shape.get("length")), 0]
                    else:
                        raise RobotError(f"{path}: link {lname!r} uses <{shape.tag}>; only sphere, box and cylinder are supported")
                except (TypeError, ValueError):
                    raise RobotError(f"{path}: link {lname!r} {shape.tag} has bad dimensions") from None
                if not all(math.isfinite(s) and s >= 0 for s in size) or size[0] <= 0:
                    raise RobotError(f"{path}: link {lname!r} {shape.tag} has bad dimensions {size}")
                geoms.append(Geometry(b, GEOM_KINDS[shape.tag], Tc, np.array(size, dtype=np.float64)))
        com = mc / m_tot if m_tot > 0 else np.zeros(3)
        I = np.zeros((3, 3))
        for m, c, Ic in parts:
            d = c - com
            I += Ic + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
        bodies.append(Body(body_names[b], m_tot, com, I))

    limits_file = path.with_name(path.stem + ".limits.yaml")
    n = len(jnames)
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

    return RobotModel(
        name=root.get("name", path.stem), urdf_path=str(path.resolve()), urdf_text=text,
        joint_names=tuple(jnames), body_names=tuple(body_names),
        joint_origins=np.array(origins), joint_axes=np.array(axes),
        lower=np.array(lo), upper=np.array(hi), velocity=np.array(vel), effort=np.array(eff),
        acceleration=acc, jerk=jerk, bodies=tuple(bodies), geoms=tuple(geoms), tool=tool,
        sha256=hashlib.sha256(text.encode()).hexdigest())
