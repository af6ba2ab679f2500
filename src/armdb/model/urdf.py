"""URDF -> the description of an arm: parse, resolve, build, each on its own.

``parse_urdf`` reads the XML (yourdfpy; no file I/O). ``PackageResolver`` turns mesh URIs
into files (``package://NAME/...`` through --package-path, ROS_PACKAGE_PATH, installed
description packages and the folders above the URDF; ``file://``; relative paths).
``load_meshes`` reads them (trimesh; STL, OBJ, DAE through pycollada), the only I/O here.
``build_arm`` makes the planned chain, pure:

* the chain runs from the root to the tool link (``--tool``, default a link named
  ``tool``); fixed joints on it are merged into the body they hang from, so body i
  (0 = base) is the body joint i moves;
* every joint off the chain is held (``--hold NAME=VALUE``, default 0 clamped into its
  limits) and its links ride on their parent's body;
* a mimic joint follows its leader: a held leader gives it a fixed value; a leader on the
  chain makes its links a body of their own (``MimicBody``), moved with the leader;
* continuous joints on the chain get a range (``--range NAME=LO:HI``, default +-180 deg).
"""

from __future__ import annotations

import io
import math
import os
import site
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RobotError
from .shapes import MeshData, Shape, load_mesh_file

MOVING = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class ModelChoices:
    """What a user chose about a URDF beyond its text. Stored with a database and part of
    its key. Values in SI units and radians (metres for prismatic holds)."""

    tool: str | None = None                                  # None: the link named 'tool'
    hold: tuple[tuple[str, float], ...] = ()                 # (joint, value), sorted by name
    ranges: tuple[tuple[str, float, float], ...] = ()        # (joint, lo, hi), sorted by name
    srdf: str | None = None                                  # SRDF text (its <disable_collisions>)
    acm_samples: int = 10000                                 # random samples of the ACM's "never" rule
    occupancy: str = "auto"                                  # mesh rasterization: auto, exact, cover

    def __post_init__(self):
        object.__setattr__(self, "hold", tuple(sorted((str(k), float(v)) for k, v in self.hold)))
        object.__setattr__(self, "ranges", tuple(sorted((str(k), float(a), float(b)) for k, a, b in self.ranges)))


@dataclass(frozen=True)
class MimicBody:
    """Links moved by a mimic joint whose leader is on the chain: frame =
    frame(parent) @ origin @ motion(axis, multiplier * q[leader] + offset)."""

    name: str                 # the mimic joint
    parent: int               # body index (chain bodies 0..n, then mimic bodies)
    origin: np.ndarray        # 4x4, parent body frame -> joint frame at zero motion
    axis: np.ndarray          # unit, joint frame
    prismatic: bool
    leader: int               # chain joint index
    multiplier: float
    offset: float

    def reach(self, lower, upper) -> float:
        """|origin translation| plus the largest slide (prismatic), given the chain limits."""
        r = float(np.linalg.norm(self.origin[:3, 3]))
        if self.prismatic:
            lo, hi = lower[self.leader], upper[self.leader]
            r += max(abs(self.multiplier * lo + self.offset), abs(self.multiplier * hi + self.offset))
        return r


@dataclass(frozen=True)
class LinkGeometry:
    body: int
    link: str
    shape: Shape              # posed in the body frame


@dataclass(frozen=True)
class Arm:
    """The planned chain of a URDF, ready for RobotModel."""

    name: str
    tool_link: str
    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]           # chain bodies, then mimic bodies
    joint_origins: np.ndarray
    joint_axes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    tool: np.ndarray
    mimic: tuple[MimicBody, ...]
    held: tuple[tuple[str, float], ...]   # every joint off the chain and the value it is held at
    body_links: tuple[tuple[tuple[str, np.ndarray], ...], ...]   # per body: (link, pose in body)
    inertia: tuple[tuple[float, np.ndarray, np.ndarray], ...]    # chain bodies: (mass, com, 3x3 about com)
    geoms: tuple[LinkGeometry, ...]
    joints: tuple[tuple[str, str], ...] = ()   # (parent, child) links of every joint


# ---------------------------------------------------------------------------- parse

def parse_urdf(text: str, where: str):
    """The yourdfpy Robot of a URDF text (no file I/O: meshes are only named)."""
    import yourdfpy
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise RobotError(f"{where}: not valid XML ({e})") from None
    if root.tag != "robot":
        raise RobotError(f"{where}: root element is <{root.tag}>, expected <robot>")
    for el in root.iter():
        if el.tag in ("link", "joint") and not el.get("name"):
            raise RobotError(f"{where}: a <{el.tag}> has no name")
    try:
        urdf = yourdfpy.URDF.load(io.BytesIO(text.encode()), build_scene_graph=False, load_meshes=False,
                                  load_collision_meshes=False)
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        msg = str(e).splitlines()[0] if str(e).strip() else type(e).__name__
        if msg.startswith("Unknown tag"):
            msg = f"unsupported geometry <{msg.split(':', 1)[1].strip()}> (sphere, box, cylinder and mesh are)"
        raise RobotError(f"{where}: {msg}") from None
    return urdf.robot


# ---------------------------------------------------------------------------- resolve

def installed_share_dirs() -> list[Path]:
    """share/ folders of installed packages (pip/cmeel description packages such as
    example-robot-data install there)."""
    sites = list(site.getsitepackages()) + [site.getusersitepackages()]
    cands = [Path(sys.prefix) / "share"] + [Path(s) / "cmeel.prefix" / "share" for s in sites]
    return [d for d in cands if d.is_dir()]


@dataclass(frozen=True)
class PackageResolver:
    """Where ``package://NAME/...`` URIs point: the first of --package-path dirs,
    ROS_PACKAGE_PATH, installed share/ folders that holds NAME (a folder named NAME, or
    NAME inside it), then the folders above the URDF (``package://meshes/x.stl`` may mean
    the meshes/ folder beside the file)."""

    package_paths: tuple[str, ...] = ()
    ros_package_path: str | None = None     # None: the environment's

    def dirs(self) -> list[Path]:
        ros = self.ros_package_path if self.ros_package_path is not None else os.environ.get("ROS_PACKAGE_PATH", "")
        out = [Path(p) for p in self.package_paths] + [Path(p) for p in ros.split(os.pathsep) if p]
        return out + installed_share_dirs()

    def package(self, name: str, urdf_dir: Path) -> Path | None:
        for d in self.dirs():
            if d.name == name and d.is_dir():
                return d
            if (d / name).is_dir():
                return d / name
        for a in [urdf_dir, *urdf_dir.parents]:
            if a.name == name:
                return a
            if (a / name).is_dir():
                return a / name
        return None

    def resolve(self, uri: str, urdf_dir: Path, what: str) -> Path:
        if uri.startswith("package://"):
            rest = uri[len("package://"):]
            name, _, rel = rest.partition("/")
            base = self.package(name, urdf_dir)
            if base is None:
                given = " (--package-path " + ", ".join(self.package_paths) + ")" if self.package_paths else ""
                raise RobotError(f"{what}: unknown package {name!r} in {uri}: not found in --package-path{given}, "
                                 f"ROS_PACKAGE_PATH, installed packages or the folders above the URDF")
            path = base / rel
        elif uri.startswith("file://"):
            path = Path(uri[len("file://"):])
        else:
            path = Path(uri) if Path(uri).is_absolute() else urdf_dir / uri
        if not path.is_file():
            raise RobotError(f"{what}: mesh file {path} ({uri}) does not exist")
        return path


def mesh_refs(robot) -> list[tuple[str, str, tuple[float, float, float]]]:
    """(link, URI, scale) of every collision mesh, in file order."""
    out = []
    for link in robot.links:
        for c in link.collisions:
            m = c.geometry.mesh if c.geometry is not None else None
            if m is not None:
                s = m.scale if m.scale is not None else (1.0, 1.0, 1.0)
                s = np.broadcast_to(np.asarray(s, dtype=np.float64), 3)
                out.append((link.name, m.filename or "", (float(s[0]), float(s[1]), float(s[2]))))
    return out


def load_meshes(robot, urdf_path: Path, resolver: PackageResolver) -> dict:
    """{(URI, scale): MeshData} of every collision mesh of a parsed URDF (each file read once)."""
    out: dict = {}
    files: dict = {}
    for link, uri, scale in mesh_refs(robot):
        if (uri, scale) in out:
            continue
        what = f"{urdf_path}: link {link!r}"
        if not uri:
            raise RobotError(f"{what}: a <mesh> has no filename")
        path = resolver.resolve(uri, urdf_path.parent, what)
        if not all(math.isfinite(s) and s != 0 for s in scale):
            raise RobotError(f"{what}: mesh {uri} has a bad scale {scale}")
        out[(uri, scale)] = load_mesh_file(path, scale, what, files)
    return out


# ---------------------------------------------------------------------------- build

def _motion(axis, value: float, prismatic: bool) -> np.ndarray:
    M = np.eye(4)
    if prismatic:
        M[:3, 3] = np.asarray(axis) * value
    else:
        a = np.asarray(axis, dtype=np.float64)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        M[:3, :3] = np.eye(3) + math.sin(value) * K + (1 - math.cos(value)) * (K @ K)
    return M


def _axis(j, where) -> np.ndarray:
    ax = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
    if ax.shape != (3,) or not np.all(np.isfinite(ax)) or np.linalg.norm(ax) < 1e-12:
        raise RobotError(f"{where}: joint {j.name!r} has a bad axis {ax.tolist()}")
    return ax / np.linalg.norm(ax)


def _limits(j, where) -> tuple[float, float]:
    lim = j.limit
    if j.type == "continuous":
        return -math.pi, math.pi
    if lim is None or lim.lower is None or lim.upper is None:
        raise RobotError(f"{where}: joint {j.name!r} has no position limits")
    lo, hi = float(lim.lower), float(lim.upper)
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise RobotError(f"{where}: joint {j.name!r} limits are invalid: [{lo}, {hi}]")
    return lo, hi


def _origin(j) -> np.ndarray:
    return np.asarray(j.origin, dtype=np.float64) if j.origin is not None else np.eye(4)


@dataclass
class _Tree:
    links: dict
    joint: dict        # name -> joint
    parent: dict       # child link -> joint
    children: dict     # link -> [joints], file order
    root: str


def _tree(robot, where) -> _Tree:
    links = {l.name: l for l in robot.links}
    joint, parent, children = {}, {}, {n: [] for n in links}
    for j in robot.joints:
        if j.name in joint:
            raise RobotError(f"{where}: two joints are named {j.name!r}")
        for end in (j.parent, j.child):
            if end not in links:
                raise RobotError(f"{where}: joint {j.name!r} names link {end!r}, which does not exist")
        if j.child in parent:
            raise RobotError(f"{where}: link {j.child!r} is the child of two joints ({parent[j.child].name!r}, {j.name!r})")
        joint[j.name], parent[j.child] = j, j
        children[j.parent].append(j)
    roots = [n for n in links if n not in parent]
    if len(roots) != 1:
        raise RobotError(f"{where}: expected one root link, found {roots}")
    return _Tree(links, joint, parent, children, roots[0])


def _leaves(t: _Tree) -> list[str]:
    return [n for n, ch in t.children.items() if not ch]


def _chain(t: _Tree, tool: str | None, where) -> tuple[str, list]:
    if tool is None:
        if "tool" not in t.links:
            raise RobotError(f"{where}: no link named 'tool'; choose the tool link with --tool LINK, e.g. one of "
                             f"the leaf links: {', '.join(_leaves(t))}")
        tool = "tool"
    elif tool not in t.links:
        raise RobotError(f"{where}: --tool {tool!r}: no such link in the tree (leaf links: {', '.join(_leaves(t))})")
    path, link = [], tool
    while link in t.parent:
        path.append(t.parent[link])
        link = t.parent[link].parent
    path.reverse()
    for j in path:
        if j.type == "prismatic":
            raise RobotError(f"{where}: joint {j.name!r} on the chain to {tool!r} is prismatic; only revolute and "
                             f"continuous joints can be planned")
        if j.type not in ("revolute", "continuous", "fixed"):
            raise RobotError(f"{where}: joint {j.name!r} on the chain to {tool!r} is {j.type!r}; only revolute, "
                             f"continuous and fixed joints are supported on it")
        if j.mimic is not None:
            raise RobotError(f"{where}: joint {j.name!r} on the chain to {tool!r} mimics {j.mimic.joint!r}; a planned "
                             f"joint must move on its own")
    if not any(j.type != "fixed" for j in path):
        raise RobotError(f"{where}: no moving joint between the root {t.root!r} and the tool {tool!r}")
    return tool, path


def _held_values(t: _Tree, on_chain: set, choices: ModelChoices, where) -> dict:
    """Value of every moving joint off the chain that does not follow a chain joint."""
    hold = dict(choices.hold)
    for name in hold:
        j = t.joint.get(name)
        if j is None:
            raise RobotError(f"{where}: --hold {name}: no joint named {name!r}")
        if name in on_chain:
            raise RobotError(f"{where}: --hold {name}: joint {name!r} is on the planned chain; only joints off it are held")
        if j.type not in MOVING:
            raise RobotError(f"{where}: --hold {name}: joint {name!r} is {j.type!r}, it does not move")
        if j.mimic is not None:
            raise RobotError(f"{where}: --hold {name}: joint {name!r} mimics {j.mimic.joint!r}; hold that one instead")
    out = {}
    for name, j in t.joint.items():
        if name in on_chain or j.type not in MOVING or j.mimic is not None:
            continue
        lo, hi = (-math.inf, math.inf) if j.type == "continuous" else _limits(j, where)
        if name in hold:
            v = hold[name]
            if not (lo - 1e-9 <= v <= hi + 1e-9):
                unit = "m" if j.type == "prismatic" else "deg"
                f = (lambda x: x) if j.type == "prismatic" else math.degrees
                raise RobotError(f"{where}: --hold {name}={f(v):g}: outside the joint's limits "
                                 f"[{f(lo):g}, {f(hi):g}] {unit}")
        else:
            v = min(max(0.0, lo), hi)
        out[name] = float(v)
    for name, j in t.joint.items():
        if j.mimic is not None and name not in on_chain:
            if j.mimic.joint not in t.joint:
                raise RobotError(f"{where}: joint {name!r} mimics {j.mimic.joint!r}, which does not exist")
            if t.joint[j.mimic.joint].mimic is not None:
                raise RobotError(f"{where}: joint {name!r} mimics {j.mimic.joint!r}, itself a mimic joint")
    return out


def _chain_limits(path, choices: ModelChoices, where):
    moving = [j for j in path if j.type != "fixed"]
    ranges = {k: (a, b) for k, a, b in choices.ranges}
    names = {j.name for j in moving}
    for k in ranges:
        if k not in names:
            raise RobotError(f"{where}: --range {k}: not a moving joint of the planned chain ({', '.join(sorted(names))})")
    lo, hi, vel, eff = [], [], [], []
    for j in moving:
        a, b = _limits(j, where)
        if j.name in ranges:
            ra, rb = ranges[j.name]
            if not (math.isfinite(ra) and math.isfinite(rb) and ra < rb):
                raise RobotError(f"{where}: --range {j.name}: LO must be below HI")
            if j.type == "revolute" and (ra < a - 1e-9 or rb > b + 1e-9):
                raise RobotError(f"{where}: --range {j.name}={math.degrees(ra):g}:{math.degrees(rb):g}: outside the "
                                 f"joint's limits [{math.degrees(a):g}, {math.degrees(b):g}] deg")
            a, b = ra, rb
        if not a < b:
            raise RobotError(f"{where}: joint {j.name!r} limits are invalid: [{a}, {b}]")
        lim = j.limit
        v = float(lim.velocity) if lim is not None and lim.velocity is not None else math.nan
        e = float(lim.effort) if lim is not None and lim.effort is not None else math.nan
        if not (math.isfinite(v) and v > 0 and math.isfinite(e) and e > 0):
            raise RobotError(f"{where}: joint {j.name!r} needs a positive velocity and effort limit, got {v} and {e}")
        lo.append(a), hi.append(b), vel.append(v), eff.append(e)
    return moving, lo, hi, vel, eff


def build_arm(robot, meshes: dict, choices: ModelChoices, where: str) -> Arm:
    """The planned chain of a parsed URDF (see the module doc). ``meshes``: load_meshes'."""
    t = _tree(robot, where)
    tool, path = _chain(t, choices.tool, where)
    held = _held_values(t, {j.name for j in path}, choices, where)
    moving, lo, hi, vel, eff = _chain_limits(path, choices, where)
    n = len(moving)
    origins, axes, body_of, names, mimic, order = _place_links(t, moving, held, where)
    tool_b, tool_T = body_of[tool]
    assert tool_b == n, "the tool hangs from the last chain body by fixed joints"
    per_body = [[] for _ in range(n + 1 + len(mimic))]
    for link in order:
        b, T = body_of[link]
        per_body[b].append((link, T))
    geoms = tuple(g for link in order for g in _link_geometry(t.links[link], *body_of[link], meshes, where))
    return Arm(name=robot.name or Path(where).stem, tool_link=tool, joint_names=tuple(j.name for j in moving),
               body_names=tuple(names), joint_origins=np.array(origins), joint_axes=np.array(axes),
               lower=np.array(lo), upper=np.array(hi), velocity=np.array(vel), effort=np.array(eff), tool=tool_T,
               mimic=tuple(mimic), held=tuple(sorted(held.items())),
               body_links=tuple(tuple(x) for x in per_body), inertia=_body_inertia(t, per_body, mimic, n, where),
               geoms=geoms, joints=tuple((j.parent, j.child) for j in t.joint.values()))


def _place_links(t: _Tree, moving: list, held: dict, where):
    """Every link's (body, pose in the body frame), breadth first from the root in file
    order; the chain joints' origins and axes; the mimic bodies."""
    index = {j.name: k for k, j in enumerate(moving)}
    n = len(moving)
    origins, axes = [None] * n, [None] * n
    body_of = {t.root: (0, np.eye(4))}
    names = [t.root] + [j.child for j in moving]
    mimic: list[MimicBody] = []
    order = [t.root]
    for link in order:
        b, T = body_of[link]
        for j in t.children[link]:
            order.append(j.child)
            O = T @ _origin(j)
            if j.name in index:
                k = index[j.name]
                origins[k], axes[k] = O, _axis(j, where)
                body_of[j.child] = (k + 1, np.eye(4))
            elif j.type not in MOVING:
                body_of[j.child] = (b, O)
            elif j.mimic is not None and j.mimic.joint in index:
                m = j.mimic
                mimic.append(MimicBody(j.name, b, O, _axis(j, where), j.type == "prismatic", index[m.joint],
                                       float(m.multiplier if m.multiplier is not None else 1.0),
                                       float(m.offset if m.offset is not None else 0.0)))
                names.append(j.child)
                body_of[j.child] = (n + len(mimic), np.eye(4))
            else:
                body_of[j.child] = (b, O @ _motion(_axis(j, where), _held_value(j, held, where), j.type == "prismatic"))
    return origins, axes, body_of, names, mimic, order


def _held_value(j, held: dict, where) -> float:
    m = j.mimic
    if m is None:
        return held[j.name]
    if m.joint not in held:
        raise RobotError(f"{where}: joint {j.name!r} mimics {m.joint!r}, which does not move")
    return (m.multiplier if m.multiplier is not None else 1.0) * held[m.joint] + (m.offset or 0.0)


def _body_inertia(t: _Tree, per_body, mimic, n: int, where):
    """(mass, com, inertia) of the chain bodies; a mimic body's mass rides on its parent at
    the leader's zero (the dynamics are serial)."""
    lumped = [list(x) for x in per_body[: n + 1]]
    for k, m in enumerate(mimic):
        b, T = m.parent, m.origin
        while b > n:
            T = mimic[b - n - 1].origin @ T
            b = mimic[b - n - 1].parent
        lumped[b] += [(link, T @ P) for link, P in per_body[n + 1 + k]]
    return tuple(_merge_inertia([(t.links[link], P) for link, P in members], where) for members in lumped)


def _link_geometry(link, body: int, T: np.ndarray, meshes: dict, where) -> list[LinkGeometry]:
    out = []
    for c in link.collisions:
        what = f"{where}: link {link.name!r}"
        g = c.geometry
        Tc = T @ (np.asarray(c.origin, dtype=np.float64) if c.origin is not None else np.eye(4))
        if g is None:
            raise RobotError(f"{what}: a <collision> has no geometry")
        if g.mesh is not None:
            s = g.mesh.scale if g.mesh.scale is not None else (1.0, 1.0, 1.0)
            s = np.broadcast_to(np.asarray(s, dtype=np.float64), 3)
            mesh: MeshData = meshes[(g.mesh.filename or "", (float(s[0]), float(s[1]), float(s[2])))]
            shape = Shape("mesh", Tc, np.zeros(3), mesh)
        elif g.sphere is not None:
            shape = Shape("sphere", Tc, _dims([g.sphere.radius, 0, 0], what, "sphere radius"))
        elif g.box is not None:
            size = np.asarray(g.box.size, dtype=np.float64).ravel() if g.box.size is not None else np.zeros(0)
            if size.shape != (3,):
                raise RobotError(f"{what}: box size must have 3 numbers, got {size.tolist()}")
            shape = Shape("box", Tc, _dims(size, what, "box size"))
        elif g.cylinder is not None:
            shape = Shape("cylinder", Tc, _dims([g.cylinder.radius, g.cylinder.length, 0], what, "cylinder"))
        else:
            raise RobotError(f"{what}: a <collision> has no supported geometry (sphere, box, cylinder, mesh)")
        out.append(LinkGeometry(body, link.name, shape))
    return out


def _dims(vals, what, name) -> np.ndarray:
    try:
        a = np.array([float(v) for v in vals], dtype=np.float64)
    except (TypeError, ValueError):
        raise RobotError(f"{what}: {name} has bad dimensions {list(vals)}") from None
    if not np.all(np.isfinite(a)) or np.any(a < 0) or a[0] <= 0:
        raise RobotError(f"{what}: {name} has bad dimensions {a.tolist()}")
    return a


def _merge_inertia(members, where) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, com, inertia about the com) of links rigidly posed in one body frame."""
    m_tot, mc, parts = 0.0, np.zeros(3), []
    for link, Tb in members:
        inn = link.inertial
        if inn is None:
            continue
        To = Tb @ (np.asarray(inn.origin, dtype=np.float64) if inn.origin is not None else np.eye(4))
        m = float(inn.mass) if inn.mass is not None else 0.0
        if not math.isfinite(m) or m < 0:
            raise RobotError(f"{where}: link {link.name!r} has a bad mass {m}")
        I = np.asarray(inn.inertia, dtype=np.float64) if inn.inertia is not None else np.zeros((3, 3))
        R = To[:3, :3]
        parts.append((m, To[:3, 3], R @ I @ R.T))
        m_tot += m
        mc += m * To[:3, 3]
    com = mc / m_tot if m_tot > 0 else np.zeros(3)
    I = np.zeros((3, 3))
    for m, c, Ic in parts:
        d = c - com
        I += Ic + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return m_tot, com, I
