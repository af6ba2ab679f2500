"""Independent oracles for tests.

- python-fcl objects (``obj``, ``link_objects``, ``touches``, ``distance``, ``arm_hits``):
  contact when coal or either of python-fcl's GJK solvers finds one (each FCL solver
  alone misses some shallow contacts, tests/test_geometry.py), distances from coal
  (FCL 0.7's GJK distances overestimate by up to millimetres, tests/test_certify.py).
- ``PinOracle``: pinocchio's kinematics from the URDF and coal's geometry, for dense
  checks of paths and trajectories (obstacles, self-collision between non-adjacent
  bodies, the floor z = 0), sharing no code with armdb.
"""

from pathlib import Path

import coal
import fcl
import numpy as np

SOLVERS = (fcl.GJKSolverType.GST_INDEP, fcl.GJKSolverType.GST_LIBCCD)


def shape(kind, s):
    if kind == 0:
        return fcl.Sphere(float(s[0]))
    if kind == 1:
        return fcl.Box(*map(float, s))
    return fcl.Cylinder(float(s[0]), float(s[1]))


def coal_shape(kind, s):
    if kind == 0:
        return coal.Sphere(float(s[0]))
    if kind == 1:
        return coal.Box(*map(float, s))
    return coal.Cylinder(float(s[0]), float(s[1]))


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
    sphere first, so that thousands of them stay cheap; the minimum is still exact."""

    def __init__(self, urdf_path, obstacles=()):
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
        self.obstacles = []
        for o in obstacles:
            kind, T, size = o.arrays()
            sh = coal_shape(kind, size)
            self.obstacles.append((sh, coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy())))
        self.centers = np.array([t.getTranslation() for _, t in self.obstacles]).reshape(-1, 3)
        self.obstacle_radius = np.array([_bounding_radius(sh) for sh, _ in self.obstacles])
        self.floor = (coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0), coal.Transform3s())

    def evaluate(self, Q):
        """(contact bool (N,), obstacle clearance (N,) m, inf without obstacles) at the
        configurations Q (N, dof) rad; contact covers obstacles, self and floor."""
        Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
        contact = np.zeros(len(Q), dtype=bool)
        clear = np.full(len(Q), np.inf)
        for n, q in enumerate(Q):
            self.pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, q)
            tf = [coal.Transform3s(M.rotation.copy(), M.translation.copy()) for M in self.gdata.oMg]
            at = [M.translation for M in self.gdata.oMg]
            r = self.radius
            hit = any(_touch(self.shapes[a], tf[a], self.shapes[b], tf[b]) for a, b in self.pairs
                      if np.linalg.norm(at[a] - at[b]) <= r[a] + r[b])           # bounding spheres meet
            moving = [i for i in range(len(tf)) if self.joint[i] > 0]
            hit = hit or any(_touch(self.shapes[i], tf[i], *self.floor) for i in moving if at[i][2] <= r[i])
            best = np.inf
            for i in moving:
                c = tf[i].getTranslation()
                lower = np.linalg.norm(self.centers - c, axis=1) - self.obstacle_radius - self.radius[i]
                for k in np.argsort(lower):
                    if lower[k] >= best:
                        break
                    sh, t = self.obstacles[k]
                    d = coal.distance(self.shapes[i], tf[i], sh, t, coal.DistanceRequest(), coal.DistanceResult())
                    if d <= 0 or (d < 1e-3 and _touch(self.shapes[i], tf[i], sh, t)):
                        hit, d = True, min(d, 0.0)
                    best = min(best, d)
            contact[n], clear[n] = hit, best
        return contact, clear

    def polyline(self, qs, max_step_deg=0.25):
        """evaluate() on samples of the straight edges through qs, every joint at most
        max_step_deg apart, ends included."""
        return self.evaluate(polyline_samples(qs, max_step_deg))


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
