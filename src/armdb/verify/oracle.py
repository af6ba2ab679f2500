"""An independent path check: pinocchio's kinematics of the URDF and coal's contact tests
on the collision geometry as pinocchio loads it (its own URDF parser and mesh loader), none
of armdb's model, meshes or checker. Needs the ``pin`` package (pinocchio with coal).

``PathOracle(robot, obstacles).first_contact(waypoints)`` samples the joint polyline at
most ``max_step_rad`` apart in every joint and returns the first configuration at which a
moving link touches an obstacle or the floor (z < 0), or None.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ArmdbError

FLOOR_TOL_M = 1e-4          # a link may rest this far below z = 0 (the base sits on the floor)
_GEOMETRY: dict = {}        # (URDF file, its stat, armdb's model key, mesh folders) -> the arm's geometry alone
_GEOMETRY_KEEP = 4


def _pin():
    try:
        import coal
        import pinocchio as pin
    except ImportError:
        raise ArmdbError("the independent path check needs the pin package (pip install pin)") from None
    return pin, coal


def _coal_shape(coal, shape):
    s = shape.size
    if shape.kind == "sphere":
        return coal.Sphere(float(s[0]))
    if shape.kind == "box":
        return coal.Box(*map(float, s))
    if shape.kind == "cylinder":
        return coal.Cylinder(float(s[0]), float(s[1]))
    raise ArmdbError(f"the independent path check does not know obstacles of kind {shape.kind}")


def _arm_geometry(pin, model, robot, dirs):
    """A copy of the arm's collision geometry as pinocchio loads it (its meshes' BVHs shared):
    loaded once per URDF file, model key and mesh folders (a published arm's meshes take
    about a second), so that oracles of the same arm among other obstacles cost little."""
    path = Path(robot.urdf_path).resolve()
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size, robot.sha256, tuple(dirs))
    geom = _GEOMETRY.get(key)
    if geom is None:
        try:
            geom = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=list(dirs))
        except ValueError as e:
            raise ArmdbError(f"{robot.urdf_path}: the independent path check cannot load the geometry ({e})") from None
        if len(_GEOMETRY) >= _GEOMETRY_KEEP:
            _GEOMETRY.pop(next(iter(_GEOMETRY)))
        _GEOMETRY[key] = geom
    return geom.copy()


class PathOracle:
    def __init__(self, robot, obstacles, package_dirs=()):
        pin, coal = _pin()
        self.pin, self.robot = pin, robot
        self.model = pin.buildModelFromUrdf(str(robot.urdf_path))
        # package://NAME/... resolves in the folders given, then in every folder above the URDF
        dirs = [str(d) for d in package_dirs] + [str(d) for d in Path(robot.urdf_path).resolve().parents]
        self.geom = _arm_geometry(pin, self.model, robot, dirs)
        moving = [i for i, g in enumerate(self.geom.geometryObjects) if g.parentJoint != 0]
        others = []
        for k, ob in enumerate(obstacles):
            s = ob.shape
            others.append(self._add(f"armdb_obstacle_{k}", _coal_shape(coal, s), s.pose[:3, :3], s.pose[:3, 3]))
        floor = coal.Halfspace(np.array([0.0, 0.0, 1.0]), -FLOOR_TOL_M)        # z <= -tol is solid
        others.append(self._add("armdb_floor", floor, np.eye(3), np.zeros(3)))
        for i in moving:
            for j in others:
                self.geom.addCollisionPair(pin.CollisionPair(i, j))
        self.data, self.gdata = self.model.createData(), self.geom.createData()
        self.n_checks = 0
        # bounding spheres of each pair's geometry (coal's local AABB): a pair whose spheres
        # are apart, or a link whose sphere is above the floor, is not asked of coal
        self.pairs = [(cp.first, cp.second) for cp in self.geom.collisionPairs]
        self.floor = others[-1]
        self.sphere = {}
        for k, g in enumerate(self.geom.geometryObjects):
            if k != self.floor:
                g.geometry.computeLocalAABB()
                self.sphere[k] = (np.array(g.geometry.aabb_center, dtype=np.float64), float(g.geometry.aabb_radius))

    def _add(self, name, shape, R, t) -> int:
        pin = self.pin
        obj = pin.GeometryObject(name, 0, 0, pin.SE3(np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64)),
                                 shape)
        return self.geom.addGeometryObject(obj)

    def q_of(self, q_chain) -> np.ndarray:
        """pinocchio's configuration: the chain's joints, held joints at their values."""
        pin = self.pin
        v = pin.neutral(self.model)
        for name, x in list(zip(self.robot.joint_names, q_chain)) + list(self.robot.held):
            jm = self.model.joints[self.model.getJointId(name)]
            if jm.nq == 2:                             # continuous joint: (cos, sin)
                v[jm.idx_q:jm.idx_q + 2] = [np.cos(x), np.sin(x)]
            else:
                v[jm.idx_q] = x
        return v

    def hits(self, q_chain) -> bool:
        self.n_checks += 1
        pin = self.pin
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, self.q_of(q_chain))
        centre = {}
        for k, (i, j) in enumerate(self.pairs):
            if i not in centre:
                c, r = self.sphere[i]
                centre[i] = (self.gdata.oMg[i].act(c), r)
            ci, ri = centre[i]
            if j == self.floor:
                if ci[2] - ri > -FLOOR_TOL_M:
                    continue
            else:
                cj, rj = self.sphere[j]
                cj = self.gdata.oMg[j].act(cj)
                if np.linalg.norm(ci - cj) > ri + rj:
                    continue
            if pin.computeCollision(self.geom, self.gdata, k):
                return True
        return False

    def first_contact(self, waypoints_rad, max_step_rad: float = np.radians(0.5)) -> np.ndarray | None:
        W = np.atleast_2d(np.asarray(waypoints_rad, dtype=np.float64))
        if len(W) == 1:
            return W[0] if self.hits(W[0]) else None
        for a, b in zip(W[:-1], W[1:]):
            k = max(1, int(np.ceil(np.abs(b - a).max() / max_step_rad)))
            for t in np.linspace(0.0, 1.0, k + 1):
                q = a + t * (b - a)
                if self.hits(q):
                    return q
        return None
