"""One shape type for robot geometry and obstacles: kind, pose, size or data.

Kinds (codes shared with the C++ core): sphere (size = r, 0, 0), box (full edges),
cylinder (r, length, 0; axis z of its pose), mesh (``MeshData``: vertices, faces, closed;
``margin``: the points within it belong to the shape, a grown mesh), and for obstacles only
plane (the half-space z <= 0 of its pose: the pose's z axis is the outward normal, its
origin a point of the plane) and points (``PointsData`` in the pose's frame, each point the
centre of a closed ball of radius size[0]). A shape's voxels are every voxel (closed box)
its geometry meets; a closed mesh's interior counts, and a half-space meets every voxel of
the grid on its side (the grid covers the arm's reach, so it bounds the half-space). Its
bounds, growth by a margin, exact contact with another shape, and its MuJoCo, meshcat and
matplotlib forms live here, so no caller tests the kind.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .. import _core
from ..cachedir import cache_dir, write_cached
from ..errors import RobotError

KIND_CODES = {"sphere": 0, "box": 1, "cylinder": 2, "mesh": 3, "plane": 4, "points": 5}
SPHERE, BOX, CYLINDER, MESH, PLANE, POINTS = 0, 1, 2, 3, 4, 5
# matplotlib draws meshes with more triangles than this as a light convex hull (plot_faces)
PLOT_TRIANGLES = 4000
# viewers draw a half-space as a square of this half edge (m) about its pose's origin
PLANE_HALF = 0.6
# MuJoCo gets a point cloud as at most this many spheres (conservatively merged: downsampled)
MUJOCO_POINTS = 2000
# Rx(+90 deg): meshcat (three.js) cylinders run along y, ours along z
_Y_TO_Z = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)


# outer_polytope: stop when no vertex lies farther than this outside a hull facet's plane (m),
# or at this many planes
OUTER_TOL_M = 1e-3
OUTER_MAX_PLANES = 128


def _dop26() -> np.ndarray:
    d = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if (x, y, z) != (0, 0, 0)],
                 dtype=np.float64)
    return d / np.linalg.norm(d, axis=1)[:, None]


def outer_polytope(points: np.ndarray, tol: float = OUTER_TOL_M, max_planes: int = OUTER_MAX_PLANES,
                   per_round: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(vertices, triangles, their planes: qhull's equations n . x + b = 0, n unit and
    outward) of a convex polytope that holds the convex hull of ``points``
    (N, 3): the 26 planes of a discrete-orientation polytope touching the hull, cut by the
    hull's own facet planes, each round the facets farthest violated by up to ``per_round``
    vertices, until every vertex lies within ``tol`` of every facet plane's inner side or
    ``max_planes`` planes are used. Every plane supports the hull (so the polytope holds
    it). None when qhull cannot (flat points)."""
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError
    try:
        hull = ConvexHull(points)
        eq = hull.equations                                   # n . x + b <= 0 inside, n unit
        d = _dop26()
        hs = np.column_stack([d, -(points @ d.T).max(axis=0)])
        inside = points[hull.vertices].mean(axis=0)
        used: set[int] = set()
        while True:
            w = HalfspaceIntersection(hs, inside).intersections
            viol = w @ eq[:, :3].T + eq[:, 3]
            worst, excess = viol.argmax(axis=1), viol.max(axis=1)
            add = []
            for k in np.argsort(-excess):
                if excess[k] <= tol or len(add) >= per_round or len(hs) + len(add) >= max_planes:
                    break
                if int(worst[k]) not in used:
                    used.add(int(worst[k]))
                    add.append(eq[worst[k]])
            if not add:
                break
            hs = np.vstack([hs, add])
        outer = ConvexHull(w)
    except (QhullError, ValueError):
        return None
    idx = np.asarray(outer.vertices, dtype=np.int64)
    remap = np.full(len(w), -1, dtype=np.int64)
    remap[idx] = np.arange(len(idx))
    return (np.ascontiguousarray(w[idx]), remap[np.asarray(outer.simplices, dtype=np.int64)],
            np.ascontiguousarray(outer.equations, dtype=np.float64))


def cached_outer_polytope(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """outer_polytope(points) with the defaults, kept in the per-user cache by the points'
    bytes (a second process reads it; the C++ mesh checks that it holds the hull again)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    key = hashlib.sha256(pts.tobytes() + f"{OUTER_TOL_M!r},{OUTER_MAX_PLANES},2".encode()).hexdigest()[:32]
    path = cache_dir() / "outer" / f"{key}.npz"
    try:
        with np.load(path) as z:
            w, f, e = z["vertices"], z["faces"], z["planes"]
        if w.ndim == 2 and w.shape[1] == 3 and f.ndim == 2 and f.shape[1] == 3 and e.shape == (len(f), 4):
            return (np.ascontiguousarray(w, dtype=np.float64), np.ascontiguousarray(f, dtype=np.int64),
                    np.ascontiguousarray(e, dtype=np.float64))
    except (OSError, ValueError, KeyError, EOFError):
        pass
    out = outer_polytope(pts)
    if out is not None:
        buf = io.BytesIO()
        np.savez(buf, vertices=out[0], faces=out[1], planes=out[2])
        write_cached(path, buf.getvalue())
    return out


@dataclass(frozen=True, eq=False)
class MeshData:
    """A triangle mesh in its own frame (metres, scale applied). ``closed``: watertight,
    so its interior is part of the solid."""

    vertices: np.ndarray          # (N, 3) float64
    faces: np.ndarray             # (M, 3) int64
    closed: bool
    source: str = ""              # the file it was read from
    sha256: str = ""              # of the file's bytes and the scale

    @cached_property
    def core(self):
        """The C++ mesh (BVH for FCL, rasterization); built once (build_cores), not pickled."""
        build_cores([self])
        return self.__dict__["core"]

    def _core_args(self) -> tuple:
        outer = self.outer
        return (self.vertices, self.faces, self.closed, self.hull_indices.tolist(), self.hull_faces,
                *(outer if outer is not None else (None, None, None)))

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    @cached_property
    def center(self) -> np.ndarray:
        lo, hi = self.bounds
        return 0.5 * (lo + hi)

    @cached_property
    def radius(self) -> float:
        """Every vertex lies within this of ``center``."""
        return float(np.linalg.norm(self.vertices - self.center, axis=1).max())

    @cached_property
    def _hull(self) -> tuple[np.ndarray, np.ndarray | None]:
        from scipy.spatial import ConvexHull, QhullError
        try:
            h = ConvexHull(self.vertices)
        except (QhullError, ValueError):   # flat or degenerate: every vertex, no hull
            return np.arange(len(self.vertices), dtype=np.int64), None
        return np.asarray(h.vertices, dtype=np.int64), np.asarray(h.simplices, dtype=np.int64)

    @property
    def hull_indices(self) -> np.ndarray:
        """Indices of the convex hull's vertices: extremes along any direction (the lowest
        point of a posed mesh) come from these."""
        return self._hull[0]

    @property
    def hull_faces(self) -> np.ndarray | None:
        """The convex hull's triangles (vertex indices), None for a flat mesh."""
        return self._hull[1]

    @cached_property
    def outer(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(vertices, triangles, planes) of a convex polytope of few vertices that holds the convex
        hull, the certified checks' first bound; None for a flat mesh or where it would not
        have fewer vertices than the hull. See outer_polytope."""
        if self.hull_faces is None:
            return None
        out = cached_outer_polytope(self.vertices[self.hull_indices])
        return out if out is not None and len(out[0]) < len(self.hull_indices) else None

    @cached_property
    def plot_faces(self) -> np.ndarray:
        """Triangles (vertex indices) of a light convex hull for pictures: the hull of the
        vertices farthest along 200 directions and the six axis directions (the mesh's
        bounding box is kept)."""
        from scipy.spatial import ConvexHull, QhullError
        k = np.arange(200) + 0.5
        z, a = 1 - 2 * k / 200, np.pi * (1 + 5 ** 0.5) * k
        d = np.column_stack([np.sqrt(1 - z * z) * np.cos(a), np.sqrt(1 - z * z) * np.sin(a), z])
        d = np.concatenate([d, np.eye(3), -np.eye(3)])
        idx = np.unique(np.argmax(self.vertices @ d.T, axis=0))
        try:
            return idx[np.asarray(ConvexHull(self.vertices[idx]).simplices, dtype=np.int64)]
        except (QhullError, ValueError):
            return self.faces

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "core"}

    def __setstate__(self, state):
        self.__dict__.update(state)


# build_cores keeps the BVH fits of meshes of at least this many triangles (smaller ones fit
# in under a few milliseconds)
FITS_MIN_TRIANGLES = 2000


def _fits_file(m: MeshData) -> Path:
    h = hashlib.sha256(np.ascontiguousarray(m.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(m.faces, dtype=np.int64).tobytes())
    h.update(_core.BVH_FITS_FORMAT.encode())
    return cache_dir() / "bvh" / f"{h.hexdigest()[:32]}.npy"


def _cached_fits(path: Path) -> np.ndarray | None:
    try:
        f = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None
    return f if f.ndim == 2 and f.shape[1] == 21 and f.dtype == np.float64 else None


def build_cores(meshes) -> None:
    """Build the C++ mesh (``MeshData.core``) of every one of ``meshes`` not built yet, up to
    one per core at once. Their BVHs' builds (about 3 us a triangle) are most of the time a
    published arm takes to load: each BVH's fitted volumes are kept in the per-user cache,
    keyed by its vertices and faces, and a later build replays them (3-4x faster, the same
    tree bit for bit; _core.mesh_and_fits). Hulls and outer polytopes are made first, in
    this thread."""
    todo = sorted({id(m): m for m in meshes if "core" not in m.__dict__}.values(), key=lambda m: -len(m.faces))
    files = [_fits_file(m) if len(m.faces) >= FITS_MIN_TRIANGLES else None for m in todo]
    args = [(*m._core_args(), None if f is None else _cached_fits(f)) for m, f in zip(todo, files)]
    workers = min(len(todo), len(os.sched_getaffinity(0)))
    if workers <= 1:
        built = [_core.mesh_and_fits(*a) for a in args]
    else:
        with ThreadPoolExecutor(workers) as ex:
            built = list(ex.map(lambda a: _core.mesh_and_fits(*a), args))
    for m, f, (core, fits) in zip(todo, files, built):
        m.__dict__["core"] = core    # what the cached_property keeps
        if f is not None and fits is not None:
            buf = io.BytesIO()
            np.save(buf, fits, allow_pickle=False)
            write_cached(f, buf.getbuffer())


@dataclass(frozen=True, eq=False)
class PointsData:
    """Points (N, 3) in their own frame (m): the centres of a cloud's balls."""

    points: np.ndarray            # (N, 3) float64, finite
    source: str = ""              # the file it was read from
    sha256: str = ""              # of the points

    @cached_property
    def core(self):
        """The C++ cloud (points sorted into cells); built once, not pickled."""
        return _core.PointCloud(np.ascontiguousarray(self.points, dtype=np.float64))

    @cached_property
    def center(self) -> np.ndarray:
        return 0.5 * (self.points.min(axis=0) + self.points.max(axis=0))

    @cached_property
    def radius(self) -> float:
        """Every point lies within this of ``center``."""
        return float(np.linalg.norm(self.points - self.center, axis=1).max())

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "core"}

    def __setstate__(self, state):
        self.__dict__.update(state)


def downsample_points(points: np.ndarray, radius: float, cell: float) -> tuple[np.ndarray, float]:
    """Conservative voxel downsampling: the points binned in cubes of edge ``cell`` (m), each
    cube's points replaced by the centre of their bounding box, and the radius grown by the
    largest half-diagonal of those boxes (at most cell * sqrt(3) / 2). Every ball of the
    original lies inside a ball of the result, so the result blocks every voxel, and touches
    every body, the original does (and may block a little more). Returns (points, radius)."""
    key = np.floor(points / cell).astype(np.int64)
    order = np.lexsort(key.T[::-1])
    k, p = key[order], points[order]
    start = np.flatnonzero(np.r_[True, np.any(k[1:] != k[:-1], axis=1)])
    lo, hi = np.minimum.reduceat(p, start, axis=0), np.maximum.reduceat(p, start, axis=0)
    grow = float(np.linalg.norm(hi - lo, axis=1).max()) / 2
    return 0.5 * (lo + hi), float(radius) + grow


def load_mesh_file(path: Path, scale, what: str, cache: dict | None = None) -> MeshData:
    """Read a mesh file (STL, OBJ, DAE, ... through trimesh; every part of a scene file
    concatenated in the file's frame) and scale it. ``cache``: {path: (bytes hash, mesh)}
    so a file used by several links is read once."""
    key = str(Path(path).resolve())
    if cache is not None and key in cache:
        digest, m = cache[key]
    else:
        digest, m = _read_mesh(Path(path), what)
        if cache is not None:
            cache[key] = (digest, m)
    faces = np.asarray(getattr(m, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise RobotError(f"{what}: mesh {path} has no triangles")
    s = np.asarray(scale, dtype=np.float64)
    V = np.ascontiguousarray(np.asarray(m.vertices, dtype=np.float64) * s)
    if not np.all(np.isfinite(V)):
        raise RobotError(f"{what}: mesh {path} has vertices that are not finite numbers")
    sha = hashlib.sha256(f"{digest} {s.tolist()}".encode()).hexdigest()
    return MeshData(V, np.ascontiguousarray(faces), bool(m.is_watertight), str(path), sha)


def _read_mesh(path: Path, what: str):
    import trimesh
    try:
        data = path.read_bytes()
        m = trimesh.load(trimesh.util.wrap_as_stream(data), file_type=path.suffix.lstrip(".").lower(), force="mesh")
    except OSError as e:
        raise RobotError(f"{what}: cannot read mesh {path} ({e.strerror})") from None
    except Exception as e:  # noqa: BLE001 - trimesh's loaders raise many kinds
        msg = str(e).splitlines()[0] if str(e).strip() else type(e).__name__
        raise RobotError(f"{what}: cannot read mesh {path} ({msg})") from None
    return hashlib.sha256(data).hexdigest(), m


@dataclass(frozen=True, eq=False)
class Shape:
    """A posed shape. size: sphere (r, 0, 0), box (sx, sy, sz), cylinder (r, length, 0)
    about its pose's z axis, points (ball radius, 0, 0) with ``cloud`` in the pose's frame;
    mesh: ``mesh`` in its pose's frame (size unused) and ``margin`` (m) around it; plane:
    the half-space below the pose's x-y plane (size unused)."""

    kind: str
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))
    mesh: MeshData | None = None
    margin: float = 0.0
    cloud: PointsData | None = None

    def __post_init__(self):
        if self.kind not in KIND_CODES:
            raise ValueError(f"unknown shape kind {self.kind!r}")
        if (self.kind == "mesh") != (self.mesh is not None):
            raise ValueError("a mesh shape needs its MeshData, and only a mesh shape has one")
        if (self.kind == "points") != (self.cloud is not None):
            raise ValueError("a points shape needs its PointsData, and only a points shape has one")
        object.__setattr__(self, "pose", np.asarray(self.pose, dtype=np.float64))
        object.__setattr__(self, "size", np.asarray(self.size, dtype=np.float64))

    @property
    def code(self) -> int:
        return KIND_CODES[self.kind]

    def posed(self, T) -> "Shape":
        """The shape moved by T (world = T @ its frame)."""
        return dataclasses.replace(self, pose=np.asarray(T) @ self.pose)

    def grown(self, margin: float) -> "Shape":
        """The shape grown by ``margin`` (m): spheres, cylinders and point balls by margin in
        radius, boxes and cylinder lengths by 2 x margin (every point within margin of the
        shape is inside; corners are not rounded), a half-space moved out along its normal,
        meshes by a margin around them."""
        m = float(margin)
        if m == 0.0:
            return self
        s = self.size
        if self.kind in ("sphere", "points"):
            return dataclasses.replace(self, size=np.array([s[0] + m, 0.0, 0.0]))
        if self.kind == "box":
            return dataclasses.replace(self, size=s + 2 * m)
        if self.kind == "cylinder":
            return dataclasses.replace(self, size=np.array([s[0] + m, s[1] + 2 * m, 0.0]))
        if self.kind == "plane":
            T = self.pose.copy()
            T[:3, 3] += m * T[:3, 2]
            return dataclasses.replace(self, pose=T)
        return dataclasses.replace(self, margin=self.margin + m)

    @cached_property
    def bounding_radius(self) -> float:
        """Every point lies within this of the pose's origin (inf for a half-space; computed once)."""
        s = self.size
        if self.kind == "sphere":
            return float(s[0])
        if self.kind == "box":
            return float(np.linalg.norm(s) / 2)
        if self.kind == "cylinder":
            return float(math.hypot(s[0], s[1] / 2))
        if self.kind == "plane":
            return math.inf
        if self.kind == "points":
            return float(np.linalg.norm(self.cloud.center) + self.cloud.radius + s[0])
        return float(np.linalg.norm(self.mesh.center) + self.mesh.radius + self.margin)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World-axis bounds (lo, hi) of the posed shape (a half-space's are infinite, but
        along its normal when that is a world axis)."""
        R, c, s = self.pose[:3, :3], self.pose[:3, 3], self.size
        if self.kind == "sphere":
            e = np.full(3, s[0])
        elif self.kind == "box":
            e = np.abs(R) @ (s / 2)
        elif self.kind == "cylinder":
            a = R[:, 2]
            e = 0.5 * s[1] * np.abs(a) + s[0] * np.sqrt(np.maximum(0.0, 1.0 - a * a))
        elif self.kind == "plane":
            n, lo, hi = R[:, 2], np.full(3, -np.inf), np.full(3, np.inf)
            for i in np.flatnonzero(np.abs(n) == 1.0):
                (hi if n[i] > 0 else lo)[i] = c[i]
            return lo, hi
        else:
            pts = self.mesh.vertices[self.mesh.hull_indices] if self.kind == "mesh" else self.cloud.points
            w = pts @ R.T + c
            g = self.margin if self.kind == "mesh" else s[0]
            return w.min(axis=0) - g, w.max(axis=0) + g
        return c - e, c + e

    # -- the C++ core -----------------------------------------------------------------------
    def voxelize(self, grid) -> np.ndarray:
        """Sorted ids of the voxels of ``grid`` (armdb.grid.VoxelGrid) the shape meets."""
        if self.kind == "mesh":
            return self.mesh.core.voxelize(self.pose, grid.core, self.margin)
        if self.kind == "points":
            return _core.voxelize_points(self.cloud.points, self.pose, self.size[0], grid.core)
        return _core.voxelize(self.code, self.pose, self.size, grid.core)

    def touches(self, other: "Shape") -> bool:
        """Exact contact (closed sets; a closed mesh's interior counts): FCL for primitives
        and meshes, analytic for half-spaces, the cloud's cells for points; shapes whose
        bounding spheres are apart are apart without asking FCL."""
        apart = float(np.linalg.norm(self.pose[:3, 3] - other.pose[:3, 3]))
        if apart - self.bounding_radius - other.bounding_radius > 1e-9:
            return False
        return _core.obstacles_touch(core_obstacles([self]), 0, core_obstacles([other]), 0)

    # -- viewers and the simulator ------------------------------------------------------------
    def add_to_mujoco(self, spec, body, name: str, **attrs):
        """Add the shape as geom ``name`` of an MjSpec body (pose relative to the body). A
        mesh becomes a mesh asset ``name`` (MuJoCo collides it as its convex hull); a
        half-space a plane (MuJoCo collides planes as half-spaces); a point cloud spheres
        ``name#k``, at most MUJOCO_POINTS (downsample_points)."""
        import mujoco
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(self.pose[:3, :3]).ravel())
        G = mujoco.mjtGeom
        s = self.size
        kw = dict(name=name, pos=list(self.pose[:3, 3]), quat=list(quat), **attrs)
        if self.kind == "sphere":
            return body.add_geom(type=G.mjGEOM_SPHERE, size=[s[0], 0, 0], **kw)
        if self.kind == "box":
            return body.add_geom(type=G.mjGEOM_BOX, size=list(s / 2), **kw)
        if self.kind == "cylinder":
            return body.add_geom(type=G.mjGEOM_CYLINDER, size=[s[0], s[1] / 2, 0], **kw)
        if self.kind == "plane":
            return body.add_geom(type=G.mjGEOM_PLANE, size=[PLANE_HALF, PLANE_HALF, 0.05], **kw)
        if self.kind == "points":
            pts, r = self._few_points(MUJOCO_POINTS)
            W = _transform(self.pose, pts)
            return [body.add_geom(type=G.mjGEOM_SPHERE, size=[r, 0, 0], **{**kw, "name": f"{name}#{k}",
                                                                           "pos": list(p), "quat": [1, 0, 0, 0]})
                    for k, p in enumerate(W)]
        spec.add_mesh(name=name, uservert=self.mesh.vertices.ravel().tolist(),
                      userface=self.mesh.faces.ravel().tolist())
        return body.add_geom(type=G.mjGEOM_MESH, meshname=name, **kw)

    def _few_points(self, n: int) -> tuple[np.ndarray, float]:
        """At most n balls holding every ball of the cloud (downsample_points, doubling the cell)."""
        pts, r = self.cloud.points, float(self.size[0])
        cell = max(2 * r, self.cloud.radius / 64, 1e-3)
        while len(pts) > n:
            pts, r = downsample_points(self.cloud.points, float(self.size[0]), cell)
            cell *= 2
        return pts, r

    def meshcat_object(self):
        """(meshcat geometry, 4x4 transform of it relative to the shape's parent frame)."""
        import meshcat.geometry as mg
        s = self.size
        if self.kind == "sphere":
            return mg.Sphere(float(s[0])), self.pose
        if self.kind == "box":
            return mg.Box([float(x) for x in s]), self.pose
        if self.kind == "cylinder":
            return mg.Cylinder(float(s[1]), float(s[0])), self.pose @ _Y_TO_Z
        if self.kind == "plane":   # a thin slab under the surface
            T = self.pose @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.005], [0, 0, 0, 1]], dtype=float)
            return mg.Box([2 * PLANE_HALF, 2 * PLANE_HALF, 0.01]), T
        if self.kind == "points":
            P = self.cloud.points.T.astype(np.float32)
            return mg.PointCloud(P, np.tile(np.float32([[0.85], [0.2], [0.2]]), (1, P.shape[1])),
                                 size=float(2 * s[0])), self.pose
        return mg.TriangularMeshGeometry(self.mesh.vertices, self.mesh.faces), self.pose

    def polygons(self, T=None) -> list[np.ndarray]:
        """Polygons (4 vertices each, in the frame T @ pose) for matplotlib: spheres and
        cylinders as quads, meshes as their triangles (a light convex hull's, plot_faces,
        when they have more than PLOT_TRIANGLES), a half-space as a square of half edge
        PLANE_HALF, a point cloud as none (``plot_points`` gives its dots)."""
        P = self.pose if T is None else np.asarray(T) @ self.pose
        s = self.size
        if self.kind == "sphere":
            return _sphere_polys(P[:3, 3], s[0])
        if self.kind == "box":
            return _box_polys(P, s)
        if self.kind == "cylinder":
            return _cylinder_polys(P, s[0], s[1])
        if self.kind == "plane":
            h = PLANE_HALF
            return [_transform(P, np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], dtype=float))]
        if self.kind == "points":
            return []
        F = self.mesh.faces if len(self.mesh.faces) <= PLOT_TRIANGLES else self.mesh.plot_faces
        W = _transform(P, self.mesh.vertices)
        return list(W[np.concatenate([F, F[:, 2:]], axis=1)])   # the last vertex twice: quads

    def plot_points(self) -> np.ndarray:
        """World points matplotlib draws as dots (a cloud: at most MUJOCO_POINTS of its merged
        balls; (0, 3) for the other kinds, which are polygons)."""
        if self.kind != "points":
            return np.zeros((0, 3))
        return _transform(self.pose, self._few_points(MUJOCO_POINTS)[0])


def core_obstacles(shapes) -> "_core.Obstacles":
    """The C++ core's obstacle set of the shapes (any kinds), in their order within each
    group: primitives and half-spaces, meshes, point clouds."""
    prim = [s for s in shapes if s.kind not in ("mesh", "points")]
    kinds = np.array([s.code for s in prim], dtype=np.int32)
    poses = np.array([s.pose for s in prim], dtype=np.float64).reshape(-1, 4, 4)
    sizes = np.array([s.size for s in prim], dtype=np.float64).reshape(-1, 3)
    build_cores([s.mesh for s in shapes if s.kind == "mesh"])
    meshes = [(s.mesh.core, s.pose, s.margin) for s in shapes if s.kind == "mesh"]
    clouds = [(s.cloud.core, s.pose, float(s.size[0])) for s in shapes if s.kind == "points"]
    return _core.Obstacles(kinds, poses, sizes, meshes, clouds)


# -- polygon forms -------------------------------------------------------------------------

def _transform(T, pts):
    return pts @ T[:3, :3].T + T[:3, 3]


def _cylinder_polys(T, r, length, n=20):
    """Side quads and two caps of a z-axis cylinder centred at T's origin (all quads)."""
    a = np.linspace(0, 2 * np.pi, n + 1)
    ring = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)
    lo = _transform(T, ring - [0, 0, length / 2])
    hi = _transform(T, ring + [0, 0, length / 2])
    polys = [np.array([lo[i], lo[i + 1], hi[i + 1], hi[i]]) for i in range(n)]
    # caps as fans of (degenerate) quads: every polygon has 4 vertices, so matplotlib
    # need not pad the face array (its padding is uninitialised memory)
    for ring_w, c in ((lo, T[:3, 3] - T[:3, 2] * length / 2), (hi, T[:3, 3] + T[:3, 2] * length / 2)):
        polys += [np.array([c, ring_w[i], ring_w[i + 1], ring_w[i + 1]]) for i in range(n)]
    return polys


def _box_polys(T, size):
    sx, sy, sz = np.asarray(size, dtype=float) / 2
    c = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    w = _transform(T, c)
    faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [w[list(f)] for f in faces]


def _sphere_polys(center, r, n=14):
    u = np.linspace(0, np.pi, n + 1)
    v = np.linspace(0, 2 * np.pi, 2 * n + 1)
    P = np.stack([np.outer(np.sin(u), np.cos(v)), np.outer(np.sin(u), np.sin(v)),
                  np.outer(np.cos(u), np.ones_like(v))], axis=-1) * r + np.asarray(center, dtype=float)
    return [np.array([P[i, j], P[i, j + 1], P[i + 1, j + 1], P[i + 1, j]])
            for i in range(n) for j in range(2 * n)]
