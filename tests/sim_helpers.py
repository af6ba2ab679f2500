"""Test trajectories for the simulator, viewer and pictures: rest-to-rest quintic blends
through joint configurations, torques from pinocchio's RNEA (an independent truth)."""

from __future__ import annotations

import json

import numpy as np

# the paper's Table 4 discrete path, degrees
TABLE4_DEG = np.array([
    (-5, 0, 0, 0, 0), (-10, 0, 0, 0, 0), (-30, 0, 0, -20, -20), (-30, 20, 0, -20, -20), (-30, 40, 0, -20, -20),
    (-30, 60, 0, -20, -20), (-10, 60, 0, -20, -20), (10, 60, 0, -20, -20), (10, 60, -20, -20, -20),
    (50, 60, -20, -20, -20), (50, 40, -20, -20, -20), (90, 40, -20, -20, -20), (90, -20, -20, -20, -20),
    (50, -20, -20, -20, -20), (90, -40, -20, -20, -20), (50, -40, 0, -20, -20), (30, -40, 0, -20, -20),
    (30, -40, 20, -20, -20), (30, -30, 10, -15, -20)], dtype=float)


def rnea_torques(robot, q, qd, qdd):
    import pinocchio as pin
    model = pin.buildModelFromUrdf(robot.urdf_path)
    data = model.createData()
    return np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])


def quintic_trajectory(robot, waypoints_deg, dt=0.005, jerk_frac=0.8, min_T=0.3, scene=None):
    """Rest-to-rest min-jerk segments s(u) = 10u³ − 15u⁴ + 6u⁵ between waypoints. Each
    segment lasts long enough for the velocity, acceleration and jerk limits (peaks of the
    profile: 1.875 Δ/T, 5.774 Δ/T², 60 Δ/T³) at ``jerk_frac`` of the robot's limits."""
    W = np.radians(np.asarray(waypoints_deg, dtype=float))
    ts, qs, qds, qdds, qddds = [], [], [], [], []
    t0 = 0.0
    for i in range(len(W) - 1):
        D = W[i + 1] - W[i]
        a = np.abs(D)
        T = max(min_T,
                np.max(1.875 * a / (jerk_frac * robot.velocity)),
                np.max(np.sqrt(5.7735 * a / (jerk_frac * robot.acceleration))),
                np.max(np.cbrt(60.0 * a / (jerk_frac * robot.jerk))))
        n = max(2, int(np.ceil(T / dt)))
        u = np.linspace(0.0, 1.0, n + 1)[:-1] if i < len(W) - 2 else np.linspace(0.0, 1.0, n + 1)
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        sd = (30 * u**2 - 60 * u**3 + 30 * u**4) / T
        sdd = (60 * u - 180 * u**2 + 120 * u**3) / T**2
        sddd = (60 - 360 * u + 360 * u**2) / T**3
        ts.append(t0 + u * T)
        qs.append(W[i] + s[:, None] * D)
        qds.append(sd[:, None] * D)
        qdds.append(sdd[:, None] * D)
        qddds.append(sddd[:, None] * D)
        t0 += T
    t = np.concatenate(ts)
    q, qd, qdd, qddd = (np.concatenate(x) for x in (qs, qds, qdds, qddds))
    tau = rnea_torques(robot, q, qd, qdd)
    return {
        "format": "armdb.trajectory/1", "armdb_version": "test", "urdf": robot.urdf_path,
        "joint_names": list(robot.joint_names), "scene": scene,
        "waypoints_deg": np.asarray(waypoints_deg, dtype=float).tolist(),
        "t": t.tolist(), "q": q.tolist(), "qd": qd.tolist(), "qdd": qdd.tolist(), "qddd": qddd.tolist(),
        "tau": tau.tolist(), "metrics": {"test": True},
    }


def write(traj: dict, path):
    path.write_text(json.dumps(traj))
    return path


# -- independent contact truth: python-fcl on the URDF primitives -------------------------

def _fcl_geom(kind, size):
    import fcl
    from armdb.model.robot import BOX, CYLINDER, SPHERE
    if kind == SPHERE:
        return fcl.Sphere(float(size[0]))
    if kind == BOX:
        return fcl.Box(*map(float, size))
    if kind == CYLINDER:
        return fcl.Cylinder(float(size[0]), float(size[1]))
    raise ValueError(kind)


def fcl_contacts(robot, q, obstacles=(), floor=True):
    """Set of (body name, other) pairs in contact at q: links with obstacles ('obstacle{i}'),
    moving links with the floor, non-adjacent links with each other."""
    import fcl
    F = robot.fk(np.asarray(q, dtype=float))
    arm = []
    for g in robot.geoms:
        T = F[g.body] @ g.pose
        arm.append((g.body, fcl.CollisionObject(_fcl_geom(g.kind, g.size), fcl.Transform(T[:3, :3], T[:3, 3]))))
    env = []
    for i, ob in enumerate(obstacles):
        kind, T, size = ob.arrays()
        env.append((f"obstacle{i}:{ob.kind}", fcl.CollisionObject(_fcl_geom(kind, size), fcl.Transform(T[:3, :3], T[:3, 3]))))
    if floor:
        env.append(("floor", fcl.CollisionObject(fcl.Box(10.0, 10.0, 1.0), fcl.Transform(np.eye(3), [0, 0, -0.5]))))
    out = set()
    names = robot.body_names

    def hit(a, b):
        return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
    for i, (ba, oa) in enumerate(arm):
        for bb, ob in arm[i + 1:]:
            if abs(ba - bb) > 1 and hit(oa, ob):
                out.add(tuple(sorted((names[ba], names[bb]))))
        if ba == 0:
            continue
        for label, oe in env:
            if hit(oa, oe):
                out.add((names[ba], label))
    return out


def fcl_clearance(robot, q, obstacles):
    """Smallest distance between any arm primitive and any obstacle at q."""
    import fcl
    F = robot.fk(np.asarray(q, dtype=float))
    best = np.inf
    for g in robot.geoms:
        T = F[g.body] @ g.pose
        oa = fcl.CollisionObject(_fcl_geom(g.kind, g.size), fcl.Transform(T[:3, :3], T[:3, 3]))
        for ob in obstacles:
            kind, To, size = ob.arrays()
            oe = fcl.CollisionObject(_fcl_geom(kind, size), fcl.Transform(To[:3, :3], To[:3, 3]))
            best = min(best, fcl.distance(oa, oe, fcl.DistanceRequest(), fcl.DistanceResult()))
    return best
