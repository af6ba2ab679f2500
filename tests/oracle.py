"""Independent oracles for tests.

- python-fcl objects (``obj``, ``link_objects``, ``touches``, ``distance``, ``arm_hits``):
  contact when coal or either of python-fcl's GJK solvers finds one (each FCL solver
  alone misses some shallow contacts, tests/test_geometry.py), distances from coal
  (FCL 0.7's GJK distances overestimate by up to millimetres, tests/test_certify.py).
- ``PinOracle``: pinocchio's kinematics from the URDF and coal's geometry, for dense
  checks of paths and trajectories (obstacles, self-collision between non-adjacent
  bodies, the floor z = 0), sharing no code with armdb. Obstacles of every scene kind
  (``solids``): posed primitives, planes as coal half-spaces, meshes as coal BVHs of the
  file's triangles read by trimesh (closed ones solid: a winding-number inside test),
  point clouds as coal spheres; from scene-file mappings, or from armdb's Obstacles.
"""

from pathlib import Path

import coal
import fcl
import numpy as np

SOLVERS = (fcl.GJKSolverType.GST_INDEP, fcl.GJKSolverType.GST_LIBCCD)


def shape(kind, s):
    """The python-fcl primitive of a kind code (0 sphere, 1 box, 2 cylinder)."""
    if kind == 0:
        return fcl.Sphere(float(s[0]))
    if kind == 1:
        return fcl.Box(*map(float, s))
    if kind == 2:
        return fcl.Cylinder(float(s[0]), float(s[1]))
    raise ValueError(f"no python-fcl primitive for kind code {kind}")


def coal_shape(kind, s):
    """The coal primitive of a kind code (0 sphere, 1 box, 2 cylinder)."""
    if kind == 0:
        return coal.Sphere(float(s[0]))
    if kind == 1:
        return coal.Box(*map(float, s))
    if kind == 2:
        return coal.Cylinder(float(s[0]), float(s[1]))
    raise ValueError(f"no coal primitive for kind code {kind}")


class Posed:
    """A posed primitive as python-fcl and coal objects."""

    def __init__(self, kind, s, T):
        T = np.asarray(T, dtype=np.float64)
        self.fcl = fcl.CollisionObject(shape(kind, s), fcl.Transform(T[:3, :3], T[:3, 3]))
        self.coal = coal_shape(kind, s)
        self.tf = coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy())


def obj(kind, s, T):
    return Posed(kind, s, T)


def link_objects(robot, q):
    """Objects of the moving bodies' geometry at configuration q: [(body, obj)]."""
    F = robot.fk(q)
    return [(g.body, obj(g.kind, g.size, F[g.body] @ g.pose)) for g in robot.geoms if g.body > 0]


def touches(a, b) -> bool:
    for solver in SOLVERS:
        if fcl.collide(a.fcl, b.fcl, fcl.CollisionRequest(gjk_solver_type=solver), fcl.CollisionResult()) > 0:
            return True
    return coal.collide(a.coal, a.tf, b.coal, b.tf, coal.CollisionRequest(), coal.CollisionResult()) > 0


def distance(a, b) -> float:
    return coal.distance(a.coal, a.tf, b.coal, b.tf, coal.DistanceRequest(), coal.DistanceResult())


def obstacle_object(o):
    kind, T, s = o.arrays()
    return obj(kind, s, T)


def arm_hits(robot, q, obstacles) -> bool:
    obs = [obstacle_object(o) for o in obstacles]
    return any(touches(a, b) for _, a in link_objects(robot, q) for b in obs)


# ----------------------------------------------------------------------------------------
# pinocchio + coal
# ----------------------------------------------------------------------------------------

class PinOracle:
    """Contact and obstacle clearance of configurations, from pinocchio's forward kinematics
    of the URDF and coal's collision and distance queries. Pairs: every moving geometry vs
    every obstacle and the floor (a coal half-space z <= 0), and geometries of bodies two or
    more joints apart (armdb's self-collision pairs). Obstacles are visited nearest bounding
    sphere first, so that thousands of them stay cheap; the minimum is still exact.

    ``obstacles``: scene-file mappings (built here from the file's keys and files alone,
    ``solids``) or armdb's parsed Obstacles (their poses, meshes and clouds as armdb read
    them); ``base``: the directory relative file names start from."""

    def __init__(self, urdf_path, obstacles=(), base=None):
        import pinocchio as pin
        self.pin = pin
        self.model = pin.buildModelFromUrdf(str(urdf_path), mimic=True)
        self.geom = pin.buildGeomFromUrdf(self.model, str(urdf_path), pin.GeometryType.COLLISION,
                                          package_dirs=[str(Path(urdf_path).parent)])
        self.data = self.model.createData()
        self.gdata = pin.GeometryData(self.geom)
        objs = self.geom.geometryObjects
        self.joint = [o.parentJoint for o in objs]
        self.shapes = [o.geometry for o in objs]
        self.radius = [_bounding_radius(o.geometry) for o in objs]
        self.pairs = [(a, b) for a in range(len(objs)) for b in range(a + 1, len(objs))
                      if abs(self.joint[a] - self.joint[b]) >= 2]
        self.moving = [i for i in range(len(objs)) if self.joint[i] > 0]
        self.floor = (coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0), coal.Transform3s())
        self.set_obstacles(obstacles, base)

    def set_obstacles(self, obstacles, base=None):
        """Check against these obstacles from now on (the arm's model is kept)."""
        self.solids = solids(obstacles, base)
        self.bounded = [s for s in self.solids if np.isfinite(s.radius)]
        self.halfspaces = [s for s in self.solids if not np.isfinite(s.radius)]
        self.centers = np.array([s.center for s in self.bounded]).reshape(-1, 3)
        self.obstacle_radius = np.array([s.radius for s in self.bounded])

    def _placements(self, q):
        self.pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, np.asarray(q, dtype=np.float64))
        return [coal.Transform3s(M.rotation.copy(), M.translation.copy()) for M in self.gdata.oMg]

    def evaluate(self, Q):
        """(contact bool (N,), obstacle clearance (N,) m, inf without obstacles) at the
        configurations Q (N, dof) rad; contact covers obstacles, self and floor."""
        Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
        contact = np.zeros(len(Q), dtype=bool)
        clear = np.full(len(Q), np.inf)
        for n, q in enumerate(Q):
            tf = self._placements(q)
            at = [t.getTranslation() for t in tf]
            r = self.radius
            hit = any(_touch(self.shapes[a], tf[a], self.shapes[b], tf[b]) for a, b in self.pairs
                      if np.linalg.norm(at[a] - at[b]) <= r[a] + r[b])           # bounding spheres meet
            hit = hit or any(_touch(self.shapes[i], tf[i], *self.floor) for i in self.moving if at[i][2] <= r[i])
            best = np.inf
            for i in self.moving:
                for s in self.halfspaces:
                    d = self._clearance(i, tf[i], s)
                    hit, best = hit or d <= 0, min(best, d)
                lower = np.linalg.norm(self.centers - at[i], axis=1) - self.obstacle_radius - r[i]
                for k in np.argsort(lower):
                    if lower[k] >= best:
                        break
                    d = self._clearance(i, tf[i], self.bounded[k])
                    hit, best = hit or d <= 0, min(best, d)
            contact[n], clear[n] = hit, best
        return contact, clear

    def _clearance(self, i, tf, s) -> float:
        """The distance between moving geometry i (placed at tf) and the solid s; <= 0 in
        contact (a body inside a closed mesh is in contact)."""
        d = s.distance(self.shapes[i], tf)
        if d <= 0:
            return d
        c = tf.getTranslation()
        if s.triangles is not None and np.linalg.norm(c - s.center) <= s.radius and \
                abs(winding_numbers(c[None], s.triangles)[0]) > 0.5:
            return 0.0
        return d

    def support(self, q, direction) -> float:
        """The least direction . x over the arm's geometry at q, its fixed base included
        (direction: a unit vector), by coal's distance to a half-space 100 m behind."""
        n = np.asarray(direction, dtype=np.float64)
        far = (coal.Halfspace(n, -100.0), coal.Transform3s())
        tf = self._placements(q)
        return min(coal.distance(g, t, *far, coal.DistanceRequest(), coal.DistanceResult())
                   for g, t in zip(self.shapes, tf)) - 100.0

    def polyline(self, qs, max_step_deg=0.25):
        """evaluate() on samples of the straight edges through qs, every joint at most
        max_step_deg apart, ends included."""
        return self.evaluate(polyline_samples(qs, max_step_deg))


# ----------------------------------------------------------------------------------------
# obstacles as coal solids
# ----------------------------------------------------------------------------------------

class Solid:
    """A coal geometry placed in the world, the centre and radius of a sphere bounding it
    (radius inf: a half-space) and, for a closed mesh, its world triangles (m, 3, 3) for
    inside tests."""

    def __init__(self, geometry, R=np.eye(3), t=np.zeros(3), triangles=None):
        self.geometry = geometry
        self.tf = coal.Transform3s(np.array(R, dtype=np.float64), np.array(t, dtype=np.float64))
        self.center = np.array(t, dtype=np.float64)
        self.radius = np.inf if isinstance(geometry, coal.Halfspace) else _bounding_radius(geometry)
        self.triangles = triangles

    def distance(self, g, tf) -> float:
        """coal's distance from g placed at tf (<= 0: contact; coal's contact test settles
        distances under 1 mm)."""
        d = coal.distance(g, tf, self.geometry, self.tf, coal.DistanceRequest(), coal.DistanceResult())
        return min(d, 0.0) if d <= 0 or (d < 1e-3 and _touch(g, tf, self.geometry, self.tf)) else d


def solids(obstacles, base=None) -> list[Solid]:
    """Coal solids of obstacles: scene-file mappings (``_mapping_solids``) or armdb's
    parsed Obstacles (``_obstacle_solids``). ValueError for a kind it does not know."""
    out = []
    for o in obstacles:
        out += _mapping_solids(o, base) if isinstance(o, dict) else _obstacle_solids(o)
    return out


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def frame_with_z(a) -> np.ndarray:
    """A rotation whose z column is the unit vector a (its x and y: any right-handed pair)."""
    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(a, u), a])


def mapping_rotation(d) -> np.ndarray:
    """An obstacle's rotation from its scene-file keys, by scipy: orientation [w, x, y, z],
    rpy_deg (fixed axes x, y, z: R = Rz Ry Rx), a cylinder's axis or a plane's normal (the
    rotated z; a cylinder is symmetric about it)."""
    from scipy.spatial.transform import Rotation
    if "orientation" in d:
        w, x, y, z = d["orientation"]
        return Rotation.from_quat([x, y, z, w]).as_matrix()
    if "rpy_deg" in d:
        return Rotation.from_euler("xyz", d["rpy_deg"], degrees=True).as_matrix()
    for k in ("axis", "normal"):
        if k in d:
            return frame_with_z(_unit(d[k]))
    return np.eye(3)


def _mapping_solids(d, base) -> list[Solid]:
    """Solids of a scene-file obstacle mapping, from its keys and its files alone: meshes
    read by trimesh, clouds by numpy and the ASCII readers here; a cloud's ``downsample``
    is not applied (the truth is the cloud as given)."""
    if "motion" in d:
        raise ValueError("the oracle checks still obstacles (this one has a motion)")
    kind = d.get("type")
    t = np.asarray(d.get("center", (0.0, 0.0, 0.0)), dtype=np.float64)
    R = mapping_rotation(d)
    if kind == "sphere":
        return [Solid(coal.Sphere(float(d["radius"])), R, t)]
    if kind == "box":
        return [Solid(coal.Box(*np.broadcast_to(np.asarray(d["size"], dtype=np.float64), (3,))), R, t)]
    if kind == "cylinder":
        return [Solid(coal.Cylinder(float(d["radius"]), float(d["height"])), R, t)]
    if kind == "plane":
        n = R[:, 2]
        return [Solid(coal.Halfspace(n, float(n @ t)))]
    if kind == "mesh":
        V, F = mapping_mesh(d, base)
        return [mesh_solid(V, F, R, t, closed_mesh(V, F))]
    if kind == "points":
        P = mapping_points(d, base)
        return points_solids(P @ R.T + t, float(d["radius"]))
    raise ValueError(f"the oracle knows no obstacle kind {kind!r}")


def _obstacle_solids(o) -> list[Solid]:
    """Solids of an armdb Obstacle (its pose and its data as armdb parsed them)."""
    T = o.pose
    if o.kind == "mesh":
        if o.margin:
            raise ValueError("the oracle has no grown meshes")
        return [mesh_solid(o.mesh.vertices, o.mesh.faces, T[:3, :3], T[:3, 3], o.mesh.closed)]
    if o.kind == "points":
        return points_solids(o.cloud.points @ T[:3, :3].T + T[:3, 3], float(o.shape.size[0]))
    kind, T, size = o.arrays()
    if kind == 4:                                  # a half-space: z <= 0 of its pose
        n = T[:3, 2]
        return [Solid(coal.Halfspace(n, float(n @ T[:3, 3])))]
    return [Solid(coal_shape(kind, size), T[:3, :3], T[:3, 3])]


def _resolve(name, base) -> Path:
    p = Path(name).expanduser()
    return p if p.is_absolute() or base is None else Path(base) / p


def mapping_mesh(d, base) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (m, scaled), faces) of a mesh mapping: its file read by trimesh, or its
    inline lists."""
    scale = np.broadcast_to(np.asarray(d.get("scale", 1.0), dtype=np.float64), (3,))
    if "file" in d:
        import trimesh
        m = trimesh.load(str(_resolve(d["file"], base)), force="mesh")
        V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    else:
        V, F = np.asarray(d["vertices"], dtype=np.float64), np.asarray(d["faces"], dtype=np.int64)
    return V * scale, F


def closed_mesh(V, F) -> bool:
    """Watertight: once exactly equal vertices are merged, every edge bounds two triangles."""
    _, idx = np.unique(V, axis=0, return_inverse=True)
    T = idx.reshape(-1)[F]
    E = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    _, counts = np.unique(E, axis=0, return_counts=True)
    return bool(len(counts)) and bool((counts == 2).all())


def mesh_solid(V, F, R, t, closed) -> Solid:
    """A coal BVH of the triangles, placed by (R, t); a closed one keeps its world triangles."""
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(F), len(V))
    bvh.addVertices(V)
    bvh.addTriangles(F)
    bvh.endModel()
    world = (V @ np.asarray(R).T + t)[F] if closed else None
    return Solid(bvh, R, t, world)


class Balls:
    """A point cloud: one coal sphere of the radius about each world point. A query visits
    the balls nearest first by numpy's exact distances from the points to the query's
    primitive (a bounding sphere for other geometry), and coal decides each one (coal
    3.0.3's broad-phase distance returned minima too large for turned queries)."""

    triangles = None

    def __init__(self, P, radius):
        self.points = np.ascontiguousarray(P, dtype=np.float64)
        self.ball_radius = float(radius)
        self.ball = coal.Sphere(self.ball_radius)
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        self.center = 0.5 * (lo + hi)
        self.radius = float(np.linalg.norm(self.points - self.center, axis=1).max()) + self.ball_radius

    def distance(self, g, tf) -> float:
        """The least distance from g placed at tf to the balls (<= 0: contact)."""
        L = (self.points - tf.getTranslation()) @ tf.getRotation()       # the points in g's frame
        lower = _point_distances(g, L) - self.ball_radius
        best = np.inf
        for k in np.argsort(lower):
            if lower[k] >= best or best <= 0:
                break
            ball = Solid(self.ball, np.eye(3), self.points[k])
            best = min(best, ball.distance(g, tf))
        return best


def _point_distances(g, L) -> np.ndarray:
    """Distances from points L (in g's frame) to the solid primitive g, 0 inside; for other
    geometry a lower bound (its bounding sphere about its frame origin)."""
    if isinstance(g, coal.Sphere):
        return np.maximum(np.linalg.norm(L, axis=1) - g.radius, 0.0)
    if isinstance(g, coal.Box):
        return np.linalg.norm(np.maximum(np.abs(L) - g.halfSide, 0.0), axis=1)
    if isinstance(g, coal.Cylinder):
        dr = np.maximum(np.hypot(L[:, 0], L[:, 1]) - g.radius, 0.0)
        return np.hypot(dr, np.maximum(np.abs(L[:, 2]) - g.halfLength, 0.0))
    return np.maximum(np.linalg.norm(L, axis=1) - _bounding_radius(g), 0.0)


def points_solids(P, radius) -> list[Balls]:
    return [Balls(P, radius)]


def mapping_points(d, base) -> np.ndarray:
    """(N, 3) points of a cloud mapping: inline, NPY (numpy), ASCII PLY or ASCII PCD
    (read here); non-finite points dropped when the mapping says skip_nonfinite."""
    if "points" in d:
        P = np.asarray(d["points"], dtype=np.float64).reshape(-1, 3)
    else:
        path = _resolve(d["file"], base)
        suffix = path.suffix.lower()
        if suffix == ".npy":
            P = np.asarray(np.load(path), dtype=np.float64)
        elif suffix in (".ply", ".pcd"):
            P = (_ascii_ply if suffix == ".ply" else _ascii_pcd)(path.read_text().splitlines())
        else:
            raise ValueError(f"the oracle reads no point cloud {path.name}")
    if d.get("skip_nonfinite"):
        P = P[np.isfinite(P).all(axis=1)]
    return P


def _ascii_ply(lines) -> np.ndarray:
    if lines[:2] != ["ply", "format ascii 1.0"]:
        raise ValueError("the oracle reads ASCII PLY only")
    end = lines.index("end_header")
    n, names, in_vertex = 0, [], False
    for ln in lines[2:end]:
        w = ln.split()
        if w[0] == "element":
            in_vertex = w[1] == "vertex"
            n = int(w[2]) if in_vertex else n
        elif w[0] == "property" and in_vertex:
            names.append(w[-1])
    rows = np.array([ln.split() for ln in lines[end + 1:end + 1 + n]], dtype=np.float64)
    return rows[:, [names.index(c) for c in "xyz"]]


def _ascii_pcd(lines) -> np.ndarray:
    head = {}
    for k, ln in enumerate(lines):
        w = ln.split()
        if w and not w[0].startswith("#"):
            head[w[0]] = w[1:]
        if w and w[0] == "DATA":
            break
    if head.get("DATA") != ["ascii"] or any(c != "1" for c in head.get("COUNT", ["1"])):
        raise ValueError("the oracle reads ASCII PCD of single-count fields only")
    n = int(head["POINTS"][0])
    rows = np.array([ln.split() for ln in lines[k + 1:k + 1 + n]], dtype=np.float64)
    return rows[:, [head["FIELDS"].index(c) for c in "xyz"]]


def winding_numbers(points, triangles) -> np.ndarray:
    """Generalised winding numbers (solid angles / 4 pi, Van Oosterom and Strackee) of the
    points (k, 3) about the closed triangle surface (m, 3, 3): +-1 inside, 0 outside."""
    a, b, c = (triangles[None, :, j] - points[:, None] for j in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
    num = np.einsum("kmi,kmi->km", a, np.cross(b, c))
    dot = lambda x, y: np.einsum("kmi,kmi->km", x, y)
    den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la
    return 2 * np.arctan2(num, den).sum(axis=1) / (4 * np.pi)


def _bounding_radius(shape) -> float:
    if isinstance(shape, coal.Sphere):
        return float(shape.radius)
    if isinstance(shape, coal.Box):
        return float(np.linalg.norm(shape.halfSide))
    if isinstance(shape, coal.Cylinder):
        return float(np.hypot(shape.radius, shape.halfLength))
    shape.computeLocalAABB()               # a mesh: its bounding sphere about the frame origin
    return float(np.linalg.norm(shape.aabb_center) + shape.aabb_radius)


def _touch(a, ta, b, tb) -> bool:
    return coal.collide(a, ta, b, tb, coal.CollisionRequest(), coal.CollisionResult()) > 0


def polyline_samples(qs, max_step_deg):
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    out = [qs[:1]]
    for a, b in zip(qs[:-1], qs[1:]):
        k = max(1, int(np.ceil(np.degrees(np.abs(b - a).max()) / max_step_deg)))
        out.append(a + np.linspace(0, 1, k + 1)[1:, None] * (b - a))
    return np.concatenate(out)


def spline_samples(knots, ctrl, max_step_deg=0.25):
    """Samples of a B-spline (scipy's evaluation, independent of armdb's) over u in [0, 1],
    every joint at most max_step_deg apart (by a bound on the speed), ends included."""
    from scipy.interpolate import BSpline
    s = BSpline(np.asarray(knots), np.asarray(ctrl), 5)
    u = np.linspace(0, 1, 20001)
    speed = np.abs(s.derivative()(u)).max()
    n = max(2, int(np.ceil(1.5 * speed / np.radians(max_step_deg))) + 1)
    u = np.linspace(0, 1, n)
    q = s(u)
    assert np.degrees(np.abs(np.diff(q, axis=0)).max()) <= max_step_deg + 1e-9
    return u, q
