"""Obstacles of a scene file: kinds, poses, meshes and point clouds, parsed with one-line
errors naming the field (``obstacles[2].orientation``).

Every obstacle has a pose: ``center`` (m; a primitive's body centre, a point of a plane, the
origin of a mesh's or a cloud's file frame) and at most one of ``orientation`` (quaternion
w, x, y, z), ``rpy_deg`` (roll, pitch, yaw in degrees, R = Rz Ry Rx), ``axis`` (a cylinder's
axis) or ``normal`` (a plane's outward normal). Without them the obstacle is upright: a
cylinder along world z, a plane's normal +z. Kinds and their keys::

    sphere    radius
    box       size (full edges, or one number: a cube)
    cylinder  radius, height
    plane     (center, normal): the half-space behind the plane, opposite the normal; its
              voxels are those of the database's grid (the arm's reach) on that side
    mesh      file (STL, OBJ, PLY) or vertices + faces; scale (a number or 3); voxels met by
              the surface and, when the mesh is closed (watertight), the interior
    points    file (PLY, PCD, NPY) or points (a list); radius (the sensor's resolution: each
              point blocks what its ball meets); downsample (m, optional: conservative
              voxel downsampling); skip_nonfinite (drop NaN points instead of refusing them)

``motion`` (any kind) gives the obstacle poses over time (armdb.scene.motion).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ArmdbError, SceneError
from ..model.shapes import MeshData, PointsData, Shape, downsample_points, load_mesh_file
from .fields import err, number, rotation, unknown, vector
from .motion import parse_motion
from .points import MAX_POINTS, checked_points, read_points
from .poses import pose_matrix

KINDS = ("sphere", "box", "cylinder", "plane", "mesh", "points")
_COMMON = ("type", "center", "orientation", "rpy_deg", "motion")
_KEYS = {"sphere": ("radius",), "box": ("size",), "cylinder": ("radius", "height", "axis"), "plane": ("normal",),
         "mesh": ("file", "vertices", "faces", "scale"),
         "points": ("file", "points", "radius", "downsample", "skip_nonfinite")}
_REQUIRED = {"sphere": ("center", "radius"), "box": ("center", "size"), "cylinder": ("center", "radius", "height"),
             "plane": ("center",), "mesh": (), "points": ("radius",)}


@dataclass(frozen=True)
class Obstacle:
    """One obstacle, in metres. ``center`` and ``rotation`` (3x3; None: identity) pose it:
    the body centre of a sphere, box or cylinder (axis: the rotated z), a point of a plane
    (normal: the rotated z; the solid is behind it), the file frame of a mesh or cloud.
    kind: "sphere" (radius), "box" (size = full edges), "cylinder" (radius, height), "plane",
    "mesh" (mesh), "points" (cloud; radius: of each point's ball). ``margin``: the obstacle
    grown by it (``grown``). ``motion``: its poses over time, or None. Its geometry is
    ``shape``."""

    kind: str
    center: np.ndarray
    radius: float = 0.0
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))
    height: float = 0.0
    margin: float = 0.0
    rotation: np.ndarray | None = None
    mesh: MeshData | None = None
    cloud: PointsData | None = None
    motion: object = None

    @property
    def pose(self) -> np.ndarray:
        return pose_matrix(np.eye(3) if self.rotation is None else self.rotation, self.center)

    @property
    def shape(self) -> Shape:
        s = self.__dict__.get("_shape")
        if s is None:
            dims = {"sphere": (self.radius, 0.0, 0.0), "box": tuple(np.asarray(self.size, dtype=np.float64)),
                    "cylinder": (self.radius, self.height, 0.0), "points": (self.radius, 0.0, 0.0)}
            s = Shape(self.kind, self.pose, np.array(dims.get(self.kind, (0.0, 0.0, 0.0)), dtype=np.float64),
                      mesh=self.mesh, cloud=self.cloud).grown(self.margin)
            object.__setattr__(self, "_shape", s)
        return s

    def grown(self, margin: float) -> "Obstacle":
        """The obstacle grown by ``margin`` (m) more (``armdb.scene.grown``). The last one made
        is kept: a plan's extraction and exact checker, and later plans of the same scene,
        then share it and its ``shape``."""
        last = self.__dict__.get("_grown")
        if last is None or last[0] != margin:
            last = (margin, dataclasses.replace(self, margin=self.margin + margin))
            object.__setattr__(self, "_grown", last)
        return last[1]

    def arrays(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(kind code, 4x4 pose, size triple) for the C++ core's primitives and half-spaces
        (meshes and clouds: armdb.model.shapes.core_obstacles)."""
        if self.kind in ("mesh", "points"):
            raise ValueError(f"a {self.kind} obstacle has no primitive arrays (use core_obstacles)")
        s = self.shape
        return s.code, s.pose, s.size


# -- parsing ------------------------------------------------------------------------------

def _resolve(path, base: Path | None) -> Path:
    p = Path(str(path)).expanduser()
    return p if p.is_absolute() or base is None else base / p


def _mesh(d, src, f, base) -> MeshData:
    has_file, inline = "file" in d, "vertices" in d or "faces" in d
    if has_file == inline:
        raise err(src, f, "a mesh needs a file, or vertices and faces")
    s = d.get("scale", 1.0)
    scale = vector(s, 3, src, f"{f}.scale", True) if isinstance(s, (list, tuple)) else \
        np.full(3, number(s, src, f"{f}.scale", True))
    if has_file:
        if not isinstance(d["file"], str) or not d["file"]:
            raise err(src, f"{f}.file", "must be a file name")
        try:
            m = load_mesh_file(_resolve(d["file"], base), scale, f"{src or 'scene'}: {f}.file")
        except ArmdbError as e:
            raise SceneError(str(e)) from None
    else:
        m = inline_mesh(d.get("vertices"), d.get("faces"), scale, src, f)
    V, F = m.vertices, m.faces
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    if not area > 0:
        raise err(src, f, "the mesh has no triangle of nonzero area (it bounds nothing)")
    if m.closed:
        vol = abs(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum()) / 6
        if not vol > 1e-9 * float(np.ptp(V, axis=0).max()) ** 3:
            raise err(src, f, "the mesh is closed but encloses no volume (it is flat)")
    return m


def inline_mesh(vertices, faces, scale, src, f) -> MeshData:
    """A mesh from lists of vertices (m, before scaling) and triangles (vertex indices).
    Vertices on no triangle are dropped, as trimesh drops them from a file: they bound
    nothing, and the convex hull (the certifier's) and its vertices (points of the mesh, to
    the clearance report) must not hold them."""
    import trimesh
    if not isinstance(vertices, list) or not vertices:
        raise err(src, f"{f}.vertices", "must be a list of [x, y, z]")
    if not isinstance(faces, list) or not faces:
        raise err(src, f"{f}.faces", "must be a non-empty list of [i, j, k] vertex indices")
    V = np.array([vector(v, 3, src, f"{f}.vertices[{i}]") for i, v in enumerate(vertices)]) * scale
    F = []
    for i, t in enumerate(faces):
        if not isinstance(t, (list, tuple)) or len(t) != 3 or not all(
                isinstance(x, int) and not isinstance(x, bool) and 0 <= x < len(V) for x in t):
            raise err(src, f"{f}.faces[{i}]", f"must be 3 vertex indices in [0, {len(V) - 1}]")
        F.append(t)
    F = np.array(F, dtype=np.int64)
    used = np.unique(F)
    if len(used) < len(V):
        index = np.full(len(V), -1, dtype=np.int64)
        index[used] = np.arange(len(used))
        V, F = V[used], index[F]
    closed = bool(trimesh.Trimesh(V, F, process=False).is_watertight)
    return MeshData(np.ascontiguousarray(V), F, closed, "inline")


def _cloud(d, src, f, base) -> tuple[PointsData, float]:
    r = number(d["radius"], src, f"{f}.radius", True)
    if ("file" in d) == ("points" in d):
        raise err(src, f, "a point cloud needs a file or a points list")
    skip = d.get("skip_nonfinite", False)
    if not isinstance(skip, bool):
        raise err(src, f"{f}.skip_nonfinite", "must be true or false")
    if "file" in d:
        if not isinstance(d["file"], str) or not d["file"]:
            raise err(src, f"{f}.file", "must be a file name")
        what = f"{src or 'scene'}: {f}.file"
        pts = checked_points(read_points(_resolve(d["file"], base), what), what, skip)
        source = str(_resolve(d["file"], base))
    else:
        pts = _point_list(d["points"], src, f"{f}.points", skip)
        source = "inline"
    if "downsample" in d:
        pts, r = downsample_points(pts, r, number(d["downsample"], src, f"{f}.downsample", True))
    return PointsData(pts, source), r


def _point_list(v, src, f, skip) -> np.ndarray:
    if not isinstance(v, list):
        raise err(src, f, "must be a list of [x, y, z]")
    if len(v) > MAX_POINTS:
        raise err(src, f, f"{len(v)} points, more than armdb reads ({MAX_POINTS})")
    rows = []
    for i, p in enumerate(v):
        if not isinstance(p, (list, tuple)) or len(p) != 3 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in p):
            raise err(src, f"{f}[{i}]", "must be a list of 3 numbers")
        rows.append(p)
    return checked_points(np.array(rows, dtype=np.float64).reshape(-1, 3), f"{src or 'scene'}: {f}", skip)


def parse_obstacle(d, src: str, f: str, base: Path | None = None) -> Obstacle:
    """One obstacle mapping; ``base``: the directory relative file names start from."""
    if not isinstance(d, dict):
        raise err(src, f, "must be a mapping with a type")
    t = d.get("type")
    if t not in KINDS:
        raise err(src, f"{f}.type", f"must be one of {', '.join(KINDS)}")
    unknown(d, _COMMON + _KEYS[t], src, f)
    for k in _REQUIRED[t]:
        if k not in d:
            need = ", ".join(_REQUIRED[t]) or "no other key"
            raise err(src, f"{f}.{k}", f"missing (a {t} needs {need})")
    c = vector(d["center"], 3, src, f"{f}.center") if "center" in d else np.zeros(3)
    R = rotation(d, t, src, f)
    motion = parse_motion(d["motion"], src, f"{f}.motion") if "motion" in d else None
    kw = dict(rotation=R, motion=motion)
    if t == "sphere":
        return Obstacle("sphere", c, radius=number(d["radius"], src, f"{f}.radius", True), **kw)
    if t == "box":
        s = d["size"]
        size = (np.full(3, number(s, src, f"{f}.size", True)) if not isinstance(s, (list, tuple))
                else vector(s, 3, src, f"{f}.size", True))
        return Obstacle("box", c, size=size, **kw)
    if t == "cylinder":
        return Obstacle("cylinder", c, radius=number(d["radius"], src, f"{f}.radius", True),
                        height=number(d["height"], src, f"{f}.height", True), **kw)
    if t == "plane":
        return Obstacle("plane", c, **kw)
    if t == "mesh":
        return Obstacle("mesh", c, mesh=_mesh(d, src, f, base), **kw)
    cloud, r = _cloud(d, src, f, base)
    return Obstacle("points", c, radius=r, cloud=cloud, **kw)
