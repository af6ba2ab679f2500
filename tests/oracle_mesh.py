"""An independent mesh oracle for the published arms: pinocchio's FK of the URDF and coal's
BVH contact tests on the original mesh files as pinocchio loads them (assimp), not armdb's
parser, meshes or checker."""

from __future__ import annotations

import numpy as np

from armdb.scene import Obstacle


class MeshOracle:
    def __init__(self, urdf, package_dirs, robot):
        import coal
        import pinocchio as pin
        self.pin, self.coal = pin, coal
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.geom = pin.buildGeomFromUrdf(self.model, str(urdf), pin.GeometryType.COLLISION,
                                          package_dirs=[str(d) for d in package_dirs])
        self.data, self.gdata = self.model.createData(), self.geom.createData()
        self.robot = robot
        # pinocchio's joint of each geometry; the fixed base (universe) has index 0
        self.moving = [i for i, g in enumerate(self.geom.geometryObjects) if g.parentJoint != 0]
        links = [g.name.rsplit("_", 1)[0] for g in self.geom.geometryObjects]
        self.links = links
        self.req = coal.CollisionRequest()
        self.vertices = [self._points(g.geometry) for g in self.geom.geometryObjects]

    def q_of(self, q_chain) -> np.ndarray:
        """pinocchio's configuration vector: the chain joints, held joints at the model's values."""
        pin = self.pin
        v = pin.neutral(self.model)
        for name, x in list(zip(self.robot.joint_names, q_chain)) + list(self.robot.held):
            jm = self.model.joints[self.model.getJointId(name)]
            if jm.nq == 2:
                v[jm.idx_q:jm.idx_q + 2] = [np.cos(x), np.sin(x)]
            else:
                v[jm.idx_q] = x
        return v

    def pose(self, q_chain):
        self.pin.forwardKinematics(self.model, self.data, self.q_of(q_chain))
        self.pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata)
        return [self.coal.Transform3s(M.rotation, M.translation) for M in self.gdata.oMg]

    def _points(self, g):
        """(points, radius): the lowest point of the geometry is the lowest point less radius."""
        if hasattr(g, "vertices"):
            return np.asarray(g.vertices()), 0.0
        if isinstance(g, self.coal.Box):
            h = np.asarray(g.halfSide)
            return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h, 0.0
        if isinstance(g, self.coal.Sphere):
            return np.zeros((1, 3)), float(g.radius)
        a = np.linspace(0, 2 * np.pi, 721)          # cylinder rims, 0.5 deg apart (a lower bound within 4e-5 r)
        rim = np.stack([g.radius * np.cos(a), g.radius * np.sin(a), np.zeros_like(a)], axis=1)
        return np.concatenate([rim + [0, 0, g.halfLength], rim - [0, 0, g.halfLength]]), 0.0

    def below_floor(self, T) -> bool:
        """Is a moving link's geometry (as coal loaded it) below z = 0?"""
        return any((P @ T[i].getRotation()[2] + T[i].getTranslation()[2]).min() - r < -1e-9
                   for i in self.moving for P, r in [self.vertices[i]])

    def obstacle(self, ob):
        """(coal geometry, transform) of a scene obstacle."""
        s = ob.shape
        coal = self.coal
        g = {"sphere": lambda: coal.Sphere(s.size[0]), "box": lambda: coal.Box(*s.size),
             "cylinder": lambda: coal.Cylinder(s.size[0], s.size[1])}[s.kind]()
        return g, coal.Transform3s(s.pose[:3, :3], s.pose[:3, 3])

    def hits(self, q_chain, obstacles) -> bool:
        """Does a moving link's mesh touch an obstacle at q?"""
        T = self.pose(q_chain)
        obs = [self.obstacle(o) for o in obstacles]
        for i in self.moving:
            for g, To in obs:
                res = self.coal.CollisionResult()
                if self.coal.collide(self.geom.geometryObjects[i].geometry, T[i], g, To, self.req, res):
                    return True
        return False

    def touching_links(self, q_chain) -> set:
        """The pairs (sorted link names) of two different moving links whose meshes touch at q."""
        T = self.pose(q_chain)
        out = set()
        for x, i in enumerate(self.moving):
            for k in self.moving[x + 1:]:
                a, b = self.links[i], self.links[k]
                if a == b or (min(a, b), max(a, b)) in out:
                    continue
                res = self.coal.CollisionResult()
                if self.coal.collide(self.geom.geometryObjects[i].geometry, T[i],
                                     self.geom.geometryObjects[k].geometry, T[k], self.req, res):
                    out.add((min(a, b), max(a, b)))
        return out

    def hits_path(self, waypoints_rad, obstacles, max_step_rad=np.radians(0.5)) -> bool:
        """Does any configuration along the polyline, sampled at most max_step apart, hit?"""
        W = np.asarray(waypoints_rad)
        for a, b in zip(W[:-1], W[1:]):
            k = max(1, int(np.ceil(np.abs(b - a).max() / max_step_rad)))
            for t in np.linspace(0, 1, k + 1):
                if self.hits(a + t * (b - a), obstacles):
                    return True
        return False


def obstacles_near_the_arm(robot, db, rng, n):
    """Spheres and boxes of 1-4 cm centred near a link at random grid configurations, with
    the grid index of that configuration."""
    out = []
    for _ in range(n):
        idx = np.array([rng.integers(k) for k in db.grid.shape])
        F = robot.fk(db.grid.config_rad(idx))
        g = robot.geoms[rng.integers(len(robot.geoms))]
        lo, hi = g.shape.posed(F[g.body]).aabb()
        c = rng.uniform(lo, hi)
        if rng.random() < 0.5:
            out.append((Obstacle("sphere", c, radius=float(rng.uniform(0.01, 0.04))), idx))
        else:
            out.append((Obstacle("box", c, size=rng.uniform(0.02, 0.08, 3)), idx))
    return out


def compare_database(db, oracle, robot, rng, n_obstacles=40, near=200, far=60) -> dict:
    """(configuration, obstacle) pairs around obstacles near the arm: the database blocks a
    configuration when its OCQD or its SCQD does (links below the floor meet obstacles under
    z = 0, where the voxel grid has none); false positives are the OCQD's own, counted
    outside the SCQD."""
    pairs = fn = fp = hits = free = 0
    for ob, idx in obstacles_near_the_arm(robot, db, rng, n_obstacles):
        ocqd = db.ocqd_blocked([ob])
        ks = np.clip(idx + rng.integers(-1, 2, size=(near, len(idx))), 0, np.array(db.grid.shape) - 1)
        ks = np.concatenate([ks, np.stack([rng.integers(0, k, far) for k in db.grid.shape], axis=1)])
        for k in map(tuple, ks):
            truth = oracle.hits(db.grid.config_rad(np.array(k)), [ob])
            pairs += 1
            hits += truth
            fn += truth and not (ocqd[k] or db.scqd[k])
            if not db.scqd[k]:
                free += not truth
                fp += ocqd[k] and not truth
    return {"pairs": int(pairs), "oracle_contacts": int(hits), "false_negatives": int(fn),
            "false_positives": int(fp), "free_outside_scqd": int(free), "fp_rate": float(fp / max(free, 1))}
