"""Independent oracles for tests: python-fcl on the real geometry."""

import fcl

REQ = dict(gjk_solver_type=fcl.GJKSolverType.GST_INDEP)


def shape(kind, s):
    if kind == 0:
        return fcl.Sphere(float(s[0]))
    if kind == 1:
        return fcl.Box(*map(float, s))
    return fcl.Cylinder(float(s[0]), float(s[1]))


def obj(kind, s, T):
    return fcl.CollisionObject(shape(kind, s), fcl.Transform(T[:3, :3], T[:3, 3]))


def link_objects(robot, q):
    """python-fcl objects of the moving bodies' geometry at configuration q: [(body, obj)]."""
    F = robot.fk(q)
    return [(g.body, obj(g.kind, g.size, F[g.body] @ g.pose)) for g in robot.geoms if g.body > 0]


def touches(a, b) -> bool:
    return fcl.collide(a, b, fcl.CollisionRequest(**REQ), fcl.CollisionResult()) > 0


def distance(a, b) -> float:
    return fcl.distance(a, b, fcl.DistanceRequest(**REQ), fcl.DistanceResult())


def obstacle_object(o):
    kind, T, s = o.arrays()
    return obj(kind, s, T)


def arm_hits(robot, q, obstacles) -> bool:
    obs = [obstacle_object(o) for o in obstacles]
    return any(touches(a, b) for _, a in link_objects(robot, q) for b in obs)
