"""The exact checker (C++ FCL) against python-fcl and hand computations."""

import numpy as np

from armdb.cspace.exact import Checker
from armdb.scene import Obstacle

from oracle import arm_hits, distance, link_objects, obj, obstacle_object, touches


def random_obstacles(rng, n):
    out = []
    for _ in range(n):
        c = rng.uniform([-0.6, -0.6, 0.15], [0.6, 0.6, 0.8])
        k = rng.integers(3)
        if k == 0:
            out.append(Obstacle("sphere", c, radius=rng.uniform(0.03, 0.12)))
        elif k == 1:
            out.append(Obstacle("box", c, size=rng.uniform(0.04, 0.2, 3)))
        else:
            out.append(Obstacle("cylinder", c, radius=rng.uniform(0.03, 0.1), height=rng.uniform(0.05, 0.3)))
    return out


def test_obstacle_hits_match_python_fcl(robot, rng):
    hits = 0
    for _ in range(40):
        obs = random_obstacles(rng, 2)
        ch = Checker(robot, obs)
        q = rng.uniform(robot.lower, robot.upper, (20, 5))
        got = ch.obstacle_hits(q)
        want = np.array([arm_hits(robot, x, obs) for x in q])
        np.testing.assert_array_equal(got, want)
        hits += want.sum()
    assert 30 < hits < 770


def test_self_hits_match_python_fcl(robot, rng):
    ch = Checker(robot)
    q = rng.uniform(robot.lower, robot.upper, (1500, 5))
    got = ch.self_hits(q)
    want = []
    for x in q:
        objs = link_objects(robot, x)
        F = robot.fk(x)
        floor = any((F[g.body] @ g.pose)[2, 3] - g.bounding_radius < 0 and
                    _lowest(g, F[g.body] @ g.pose) < 0 for g in robot.geoms if g.body > 0)
        base = [obj(g.kind, g.size, g.pose) for g in robot.geoms if g.body == 0]
        allo = [(0, b) for b in base] + objs
        pair = any(touches(a, b) for i, (ba, a) in enumerate(allo) for bb, b in allo[i + 1:] if abs(ba - bb) >= 2)
        want.append(floor or pair)
    want = np.array(want)
    np.testing.assert_array_equal(got, want)
    assert want.sum() > 50


def _lowest(g, T):
    if g.kind == 0:
        return T[2, 3] - g.size[0]
    if g.kind == 1:
        return T[2, 3] - np.abs(T[2, :3]) @ (g.size / 2)
    az = abs(T[2, 2])
    return T[2, 3] - g.size[1] / 2 * az - g.size[0] * np.sqrt(max(0.0, 1 - az * az))


def test_clearance_is_a_tight_lower_bound_of_coal_distance(robot, rng):
    obs = random_obstacles(rng, 3)
    ch = Checker(robot, obs)
    q = rng.uniform(robot.lower, robot.upper, (60, 5))
    got = ch.clearance(q)
    for x, d in zip(q, got):
        objs = [a for _, a in link_objects(robot, x)]
        want = min(0.0 if touches(a, b) else distance(a, b) for a in objs for b in map(obstacle_object, obs))
        assert want - 5e-5 <= d <= want + 1e-9     # certified: never above coal's distance, within 50 um


def test_axis_distance_is_eq1_by_sampling(robot, rng):
    """Eq. (1): sum over links and obstacles of segment-to-obstacle distance, by dense sampling."""
    obs = [Obstacle("sphere", np.array([0.3, 0.1, 0.4]), radius=0.05),
           Obstacle("box", np.array([-0.2, 0.3, 0.2]), size=np.array([0.1, 0.2, 0.1])),
           Obstacle("cylinder", np.array([0.1, -0.4, 0.3]), radius=0.06, height=0.2)]
    ch = Checker(robot, obs)

    def point_dist(p, o):
        if o.kind == "sphere":
            return max(0.0, np.linalg.norm(p - o.center) - o.radius)
        if o.kind == "box":
            d = np.abs(p - o.center) - o.size / 2
            return np.linalg.norm(np.maximum(d, 0))
        dr = max(0.0, np.hypot(*(p - o.center)[:2]) - o.radius)
        dz = max(0.0, abs(p[2] - o.center[2]) - o.height / 2)
        return np.hypot(dr, dz)

    for x in rng.uniform(robot.lower, robot.upper, (10, 5)):
        F = robot.fk(x)
        ends = [F[i][:3, 3] for i in range(1, 6)] + [(F[5] @ robot.tool)[:3, 3]]
        pts = [(F[i - 1] @ robot.joint_origins[i - 1])[:3, 3] for i in range(1, 6)]
        total = 0.0
        for i in range(5):
            a = pts[i]
            b = pts[i + 1] if i < 4 else ends[5]
            s = a + np.linspace(0, 1, 2001)[:, None] * (b - a)
            for o in obs:
                total += min(point_dist(p, o) for p in s)
        assert abs(ch.axis_distance(x[None])[0] - total) < 1e-4


def test_axis_distance_to_rotated_boxes_matches_scipy(robot, rng):
    """Eq. (1) against boxes at random poses, some crossing the links: each segment's
    distance by scipy's bounded minimisation of the (convex) point-box distance."""
    from scipy.optimize import minimize_scalar
    from scipy.spatial.transform import Rotation

    def seg_box(a, b, T, size):
        la, lb = (T[:3, :3].T @ (p - T[:3, 3]) for p in (a, b))
        f = lambda t: np.linalg.norm(np.maximum(np.abs(la + t * (lb - la)) - size / 2, 0))   # noqa: E731
        r = minimize_scalar(f, bounds=(0, 1), method="bounded", options={"xatol": 1e-12})
        return min(r.fun, f(0.0), f(1.0))

    for x in rng.uniform(robot.lower, robot.upper, (12, 5)):
        F = robot.fk(x)
        pts = [(F[i - 1] @ robot.joint_origins[i - 1])[:3, 3] for i in range(1, 6)] + [(F[5] @ robot.tool)[:3, 3]]
        boxes = []
        for _ in range(3):
            T = np.eye(4)
            T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            T[:3, 3] = pts[int(rng.integers(1, 6))] + rng.uniform(-0.15, 0.15, 3)
            boxes.append(Obstacle("box", T[:3, 3].copy(), size=rng.uniform(0.02, 0.2, 3), rotation=T[:3, :3].copy()))
        want = sum(seg_box(pts[i], pts[i + 1], o.pose, o.size) for i in range(5) for o in boxes)
        assert abs(Checker(robot, boxes).axis_distance(x[None])[0] - want) < 1e-8


def test_axis_distance_to_rotated_cylinders_matches_scipy(robot, rng):
    """Eq. (1) against cylinders at random poses, some crossing the links, some lying over
    their rims: each segment's distance by scipy's bounded minimisation of the (convex)
    point-cylinder distance."""
    from scipy.optimize import minimize_scalar
    from scipy.spatial.transform import Rotation

    def seg_cyl(a, b, T, r, h):
        la, lb = (T[:3, :3].T @ (p - T[:3, 3]) for p in (a, b))

        def f(t):
            p = la + t * (lb - la)
            return np.hypot(max(0.0, np.hypot(p[0], p[1]) - r), max(0.0, abs(p[2]) - h / 2))
        res = minimize_scalar(f, bounds=(0, 1), method="bounded", options={"xatol": 1e-12})
        return min(res.fun, f(0.0), f(1.0))

    zeros = 0
    for k, x in enumerate(rng.uniform(robot.lower, robot.upper, (24, 5))):
        F = robot.fk(x)
        pts = [(F[i - 1] @ robot.joint_origins[i - 1])[:3, 3] for i in range(1, 6)] + [(F[5] @ robot.tool)[:3, 3]]
        cyls = []
        for _ in range(3):
            T = np.eye(4)
            if k % 3:
                T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            T[:3, 3] = pts[int(rng.integers(1, 6))] + rng.uniform(-0.15, 0.15, 3)
            cyls.append(Obstacle("cylinder", T[:3, 3].copy(), radius=float(rng.uniform(0.01, 0.12)),
                                 height=float(rng.uniform(0.01, 0.3)), rotation=T[:3, :3].copy()))
        each = [seg_cyl(pts[i], pts[i + 1], o.pose, o.radius, o.height) for i in range(5) for o in cyls]
        zeros += sum(d < 1e-9 for d in each)
        assert abs(Checker(robot, cyls).axis_distance(x[None])[0] - sum(each)) < 1e-8
    assert zeros > 0        # some segments cross a cylinder: distance 0


def test_axis_distance_to_a_cylinder_by_hand():
    """The link of joint 2 at q = 0 against cylinders whose axis is perpendicular to it:
    beyond either face, beside it, past the rim, through it, beyond the link's end (the
    other links' distances by dense sampling)."""
    from armdb.model.robot import load_robot
    robot = load_robot()
    F = robot.fk(np.zeros(5))
    pts = [(F[i - 1] @ robot.joint_origins[i - 1])[:3, 3] for i in range(1, 6)] + [(F[5] @ robot.tool)[:3, 3]]
    a, b = pts[1], pts[2]           # the link of joint 2 at q = 0
    u = (b - a) / np.linalg.norm(b - a)
    w = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    w /= np.linalg.norm(w)
    v = np.cross(u, w)
    mid = (a + b) / 2
    L = np.linalg.norm(b - a)
    # the cylinder's frame: axis along w; its centre off the segment's middle
    R = np.column_stack([u, v, w])
    cases = [
        (mid + 0.35 * w, 0.1, 0.2, 0.25),             # beyond a face (the axis through the segment): 0.35 - 0.1
        (mid - 0.35 * w, 0.1, 0.2, 0.25),             # beyond the other face
        (mid + 0.3 * v, 0.1, 0.2, 0.2),               # beside, the segment parallel to the face: 0.3 - 0.1
        (mid + 0.3 * v + 0.25 * w, 0.1, 0.2, np.hypot(0.2, 0.15)),   # past the rim: to the rim circle
        (mid + 0.05 * v, 0.1, 0.2, 0.0),              # through it
        (b + 0.2 * u, 0.05, 0.2, 0.15),               # beyond the segment's end, axis across it
    ]
    for c, r, h, want in cases:
        o = Obstacle("cylinder", c, radius=r, height=h, rotation=R)
        got = Checker(robot, [o]).axis_distance(np.zeros((1, 5)))[0]
        others = sum(seg for seg in (_seg_cyl_sampled(pts[i], pts[i + 1], o) for i in range(5) if i != 1))
        assert abs(got - others - want) < 1e-6, (c, got - others, want)
    assert L > 0.2


def _seg_cyl_sampled(a, b, o):
    s = a + np.linspace(0, 1, 20001)[:, None] * (b - a)
    lo = (s - o.center) @ o.pose[:3, :3]
    dr = np.maximum(0.0, np.hypot(lo[:, 0], lo[:, 1]) - o.radius)
    dz = np.maximum(0.0, np.abs(lo[:, 2]) - o.height / 2)
    return float(np.hypot(dr, dz).min())

def test_path_collisions_finds_the_edge(robot):
    from armdb.plan.validate import path_collisions
    q0 = np.zeros(5)
    q1 = np.radians([0, 90, 0, 0, 0])
    # a sphere in the arc the arm sweeps between the two poses, but clear of both ends
    mid = robot.tcp(np.radians([0, 45, 0, 0, 0]))
    ch = Checker(robot, [Obstacle("sphere", mid, radius=0.03)])
    assert not ch.collides(np.stack([q0, q1])).any()
    edges, vertices = path_collisions(ch, np.stack([q0, q0, q1]), np.radians(1.0))
    assert edges.tolist() == [False, True] and not vertices.any()
