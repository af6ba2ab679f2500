"""Certified motion (conservative advancement, cpp/certify.cpp): motion bounds by hand,
distance bounds against coal, edges and trajectories against an independent oracle
(pinocchio + coal, tests/oracle.py), thin obstacles a sampled check steps over, and the
narrow-shelf scenes of issue 16 end to end."""

import numpy as np
import pytest

from armdb.errors import ArmdbError, PlanningError
from armdb.cspace.exact import Checker
from armdb.plan.validate import edge_samples, edges_collide
from armdb.model.robot import load_robot
from armdb.scene import Obstacle, parse_scene
from armdb.settings import TrajectorySettings

from oracle import PinOracle, coal_shape, distance, obj, obstacle_object, polyline_samples, spline_samples
from test_exact import random_obstacles

TWO_LINK = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"><collision><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.04" length="0.05"/></geometry></collision></link>
  <link name="l1"><collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.05" length="0.2"/></geometry></collision></link>
  <link name="l2">
    <collision><origin xyz="0 0 0.3"/><geometry><sphere radius="0.02"/></geometry></collision>
    <collision><origin xyz="0.05 0 0.1"/><geometry><box size="0.02 0.04 0.1"/></geometry></collision>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.03 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="t" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0 0 0.35"/></joint>
</robot>
"""      # the link-2 sphere swings down to the base beyond |q2| = 2.6: the ACM keeps that pair


TREE = """<?xml version="1.0"?>
<robot name="tree">
  <link name="base"/>
  <link name="l1"><collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.04" length="0.2"/></geometry></collision></link>
  <link name="l2"><collision><origin xyz="0.02 0 0.25" rpy="0.3 0.2 0.1"/><geometry><mesh filename="part.stl"/></geometry></collision></link>
  <link name="finger"><collision><origin xyz="0 0 0.02"/><geometry><box size="0.01 0.02 0.04"/></geometry></collision></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.03 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="l2"/><child link="finger"/><origin xyz="0.05 0 0.4"/>
    <axis xyz="1 0 0"/><limit lower="-0.1" upper="0.1" velocity="1" effort="1"/><mimic joint="j2" multiplier="0.05"/></joint>
  <joint name="t" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0 0 0.45"/></joint>
</robot>
"""      # a mesh link and a finger that a prismatic mimic joint slides with joint 2


@pytest.fixture(scope="module")
def tree_arm(tmp_path_factory):
    import trimesh
    d = tmp_path_factory.mktemp("tree")
    trimesh.creation.icosphere(subdivisions=1, radius=1.0).apply_scale([0.03, 0.02, 0.12]).export(d / "part.stl")
    (d / "tree.urdf").write_text(TREE)
    return load_robot(d / "tree.urdf")


@pytest.fixture(scope="module")
def two_link(tmp_path_factory):
    p = tmp_path_factory.mktemp("two") / "two.urdf"
    p.write_text(TWO_LINK)
    return load_robot(p)


def test_motion_rates_of_a_two_link_arm_by_hand(two_link):
    """rate(g, j): the largest distance of geometry g's points from joint j's axis, over all
    configurations (geometry order: base cylinder, link-1 cylinder, link-2 sphere, box)."""
    box_j2 = np.hypot(0.06, 0.15)                     # farthest box corner from joint 2's y axis
    box_j1 = 0.03 + np.sqrt(0.06 ** 2 + 0.02 ** 2 + 0.15 ** 2)   # joint 2's offset from z, + corner radius
    want = np.array([[0, 0],                           # the base does not move
                     [0.05, 0],                        # coaxial cylinder: its radius
                     [0.03 + 0.32, 0.32],              # sphere at 0.3 of joint 2, radius 0.02
                     [box_j1, box_j2]])
    ch = Checker(two_link, [Obstacle("sphere", np.array([0.5, 0.0, 0.3]), radius=0.05)])
    np.testing.assert_allclose(ch.certifier.geom_rates, want, atol=1e-12)
    pairs, rates = ch.certifier.pairs, ch.certifier.pair_rates
    kinds = {tuple(p): r for p, r in zip(pairs.tolist(), rates)}
    np.testing.assert_allclose(kinds[(0, 3, 0)], want[3])          # box vs the obstacle: both joints
    np.testing.assert_allclose(kinds[(2, 2, -1)], [0.0, 0.32])     # sphere vs floor: joint 1 is vertical
    np.testing.assert_allclose(kinds[(1, 2, 0)], want[2])          # sphere vs the base: both joints
    assert sorted(k for k in kinds if k[0] == 1) == [(1, 2, 0), (1, 3, 0)]   # link 1 is adjacent to both


def _surface_points(robot, q):
    """Per geometry, points on its surface in the world frame: box corners, cylinder rims,
    sphere great circles (48 each)."""
    F = robot.fk(q)
    u = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    out = []
    for g in robot.geoms:
        T = F[g.body] @ g.pose
        if g.kind == 3:
            e = g.mesh.vertices
        elif g.kind == 1:
            e = np.array([[(c & 1) - 0.5, ((c >> 1) & 1) - 0.5, ((c >> 2) & 1) - 0.5] for c in range(8)] * 6) * g.size
        elif g.kind == 2:
            rim = np.stack([g.size[0] * np.cos(u), g.size[0] * np.sin(u), np.zeros(16)], 1)
            e = np.concatenate([rim + [0, 0, s * g.size[1] / 2] for s in (-1, 0, 1)])
        else:
            v = np.stack([np.cos(u), np.sin(u), np.zeros(16)], 1)
            e = g.size[0] * np.concatenate([v, v[:, [2, 0, 1]], v[:, [1, 2, 0]]])
        out.append(e @ T[:3, :3].T + T[:3, 3])
    return out


@pytest.mark.parametrize("arm", ["two", "tree", "arm5"])
def test_no_point_moves_farther_than_its_motion_bound(arm, two_link, tree_arm, robot, rng):
    """Over random joint moves, no point of any geometry (box corners, cylinder rims, sphere
    circles, mesh vertices; a mimic body's too) moves farther than sum_j |dq_j| rate(g, j)."""
    r = {"two": two_link, "tree": tree_arm, "arm5": robot}[arm]
    if arm == "tree":
        assert r.dof == 2 and [g.kind for g in r.geoms] == [2, 3, 1] and r.geoms[2].body == 3   # finger: mimic body
    R = Checker(r).certifier.geom_rates
    worst = 0.0
    for _ in range(300):
        q0 = rng.uniform(r.lower, r.upper)
        q1 = np.clip(q0 + rng.normal(0, 0.3, r.dof), r.lower, r.upper)
        moved = np.array([np.linalg.norm(b - a, axis=1).max()
                          for a, b in zip(_surface_points(r, q0), _surface_points(r, q1))])
        bound = R @ np.abs(q1 - q0)
        assert np.all(moved <= bound + 1e-12)
        worst = max(worst, float((moved / np.maximum(bound, 1e-12)).max()))
    assert worst > 0.5      # the bounds are not vacuous


def test_a_pair_s_motion_bound_by_hand_from_the_edge_s_ends(two_link):
    """Joint 1 alone turning 1 rad with joint 2 at 0: link 2's sphere (r 0.02, its centre
    0.03 off joint 1's axis) moves 0.05 by its distances to the axis at the edge's ends,
    against the 0.35 of its rate over all configurations; with joint 2 at pi/2 the centre is
    0.33 off the axis."""
    ch = Checker(two_link, [Obstacle("sphere", np.array([0.5, 0.0, 0.3]), radius=0.05)])
    pairs = ch.certifier.pairs.tolist()
    sphere = pairs.index([0, 2, 0])               # the sphere (geometry 2) vs the obstacle
    box = pairs.index([0, 3, 0])
    for q2, want in ((0.0, 0.05), (np.pi / 2, 0.33 + 0.02)):
        b = ch.certifier.motion_bounds(np.array([0.0, q2]), np.array([1.0, q2]))
        assert b[sphere, 0] == pytest.approx(0.35, abs=1e-12)
        assert b[sphere, 1] == pytest.approx(want, abs=1e-12)
        assert b[box, 1] <= b[box, 0]
    # joint 2 moving too: the distance to joint 1's axis grows on the way (the drift term):
    # from q2 = 0 to 0.5 the sphere's centre goes 0.03 -> 0.03 + 0.32 sin(0.5) off the axis
    b = ch.certifier.motion_bounds(np.array([0.0, 0.0]), np.array([1.0, 0.5]))
    end = 0.03 + 0.32 * np.sin(0.5) + 0.02
    assert b[sphere, 1] == pytest.approx(min(0.05, end) + 0.5 * 0.32 * 0.5 + 0.32 * 0.5, abs=1e-12)


def _path_lengths(r, qa, qb, steps=160):
    """Per geometry, the longest path of one of its surface points along the edge qa -> qb:
    in the world, in height, and (per body A) in A's frame."""
    qs = [qa + t * (qb - qa) for t in np.linspace(0, 1, steps + 1)]
    pts = [_surface_points(r, q) for q in qs]
    frames = [r.fk(q) for q in qs]
    G = len(r.geoms)

    def longest(x):                  # x (steps + 1, points, d): the longest point's path
        return np.linalg.norm(np.diff(x, axis=0), axis=2).sum(axis=0).max()
    world = np.array([longest(np.stack([p[g] for p in pts])) for g in range(G)])
    height = np.array([longest(np.stack([p[g][:, 2:] for p in pts])) for g in range(G)])
    rel = np.zeros((len(frames[0]), G))
    for A in range(len(frames[0])):
        inv = [np.linalg.inv(f[A]) for f in frames]
        for g in range(G):
            rel[A, g] = longest(np.stack([p[g] @ T[:3, :3].T + T[:3, 3] for p, T in zip(pts, inv)]))
    return world, height, rel


@pytest.mark.parametrize("arm", ["two", "tree", "arm5"])
def test_no_pair_s_distance_changes_more_than_its_motion_bound(arm, two_link, tree_arm, robot, rng):
    """Along random edges, every pair's motion bound (the one certification uses) holds the
    path length of its geometry's points (sampled at 160 steps): in the world for an
    obstacle pair, in height for the floor, relative to the nearer body for a self pair (a
    mesh link and a mimic finger included); and it is no larger than the global rates'
    and clearly smaller on average."""
    r = {"two": two_link, "tree": tree_arm, "arm5": robot}[arm]
    ch = Checker(r, [Obstacle("sphere", np.array([0.4, 0.1, 0.3]), radius=0.05)])
    pairs = ch.certifier.pairs
    ratio = []
    for _ in range(12):
        qa = rng.uniform(r.lower, r.upper)
        qb = np.clip(qa + rng.normal(0, 0.6, r.dof), r.lower, r.upper)
        b = ch.certifier.motion_bounds(qa, qb)
        world, height, rel = _path_lengths(r, qa, qb)
        for (kind, g, other), (glob, used) in zip(pairs.tolist(), b):
            assert used <= glob + 1e-15
            if kind == 0:
                moved = world[g]
            elif kind == 2:
                moved = height[g]
            else:
                moved = rel[r.geoms[other].body, g]
            assert moved <= used + 1e-9, (kind, g, other, moved, used)
        ratio.append(np.sum(b[:, 1]) / np.sum(b[:, 0]))
    assert np.mean(ratio) < (0.99 if arm == "tree" else 0.9)   # tree: a mimic body keeps the global rates


def _geom_solid(g):
    """coal's geometry of an arm geometry: the primitive, or a BVH of the mesh's triangles."""
    import coal
    if g.kind != 3:
        return coal_shape(g.kind, g.size)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(g.mesh.faces), len(g.mesh.vertices))
    bvh.addVertices(np.ascontiguousarray(g.mesh.vertices, dtype=np.float64))
    bvh.addTriangles(np.ascontiguousarray(g.mesh.faces, dtype=np.int64))
    bvh.endModel()
    return bvh


def _lowest(g, T):
    """The lowest height of geometry g posed at T, analytically (a mesh: its lowest vertex)."""
    R, c = T[:3, :3], T[:3, 3]
    if g.kind == 0:
        return c[2] - g.size[0]
    if g.kind == 1:
        return c[2] - 0.5 * np.abs(R[2]) @ g.size
    if g.kind == 2:
        az = R[2, 2]
        return c[2] - 0.5 * g.size[1] * abs(az) - g.size[0] * np.sqrt(max(0.0, 1 - az * az))
    return float((g.mesh.vertices @ R.T + c)[:, 2].min())


def _pair_distances(r, obstacles, pairs, q, solids):
    """Per certifier pair, coal's distance at q (the floor: the lowest point's height)."""
    import coal
    F = r.fk(q)
    T = [F[g.body] @ g.pose for g in r.geoms]
    tf = [coal.Transform3s(t[:3, :3].copy(), t[:3, 3].copy()) for t in T]
    out = []
    for kind, g, other in pairs:
        if kind == 2:
            out.append(_lowest(r.geoms[g], T[g]))
            continue
        if kind == 0:
            o = obstacle_object(obstacles[other])
            b, tb = o.coal, o.tf
        else:
            b, tb = solids[other], tf[other]
        out.append(coal.distance(solids[g], tf[g], b, tb, coal.DistanceRequest(), coal.DistanceResult()))
    return np.array(out)


@pytest.mark.parametrize("arm", ["two", "tree", "arm5"])
def test_second_order_bounds_never_exceed_the_distance_along_the_edge(arm, two_link, tree_arm, robot, rng):
    """Along random edges, each pair's second-order bound (the separating planes at the
    edge's ends carried to its midpoint by the geometry's velocity, less the acceleration
    term) is at most coal's distance at 161 samples of the edge (the floor: the lowest
    point's height): for obstacles, the floor and self pairs, a mesh link included; on edges
    of about 1 and 10 deg a joint, and on short edges about a pair's minimum along a line
    (where certification needs it). Pairs on a mimic body have none. On the random edges it
    beats the first-order bound (the ends' bounds less the motion bound) for most pairs."""
    r = {"two": two_link, "tree": tree_arm, "arm5": robot}[arm]
    obstacles = [Obstacle("sphere", np.array([0.3, 0.1, 0.3]), radius=0.05),
                 Obstacle("box", np.array([0.1, -0.3, 0.2]), size=np.array([0.1, 0.2, 0.3]))]
    ch = Checker(r, obstacles)
    C = ch.certifier
    pairs = C.pairs.tolist()
    solids = [_geom_solid(g) for g in r.geoms]
    mimic = np.array([r.geoms[g].body > r.dof or (k == 1 and r.geoms[o].body > r.dof) for k, g, o in pairs])
    finite = better = total = 0
    for i in range(16):
        qa = rng.uniform(r.lower, r.upper)
        qb = np.clip(qa + rng.normal(0, (0.02, 0.2)[i % 2], r.dof), r.lower, r.upper)   # short: first order dominates
        bound = C.second_order_bounds(qa, qb)
        assert np.all(np.isneginf(bound[mimic]))
        d = np.array([_pair_distances(r, obstacles, pairs, qa + t * (qb - qa), solids)
                      for t in np.linspace(0, 1, 161)])
        ok = np.isfinite(bound)
        assert np.all(bound[ok] <= d.min(axis=0)[ok] + 1e-9), np.max(bound[ok] - d.min(axis=0)[ok])
        first = 0.5 * (C.bounds(qa) + C.bounds(qb) - C.motion_bounds(qa, qb)[:, 1])
        finite += ok.sum()
        better += (bound[ok] > first[ok]).sum()
        total += (~mimic).sum()
    assert finite >= 0.95 * total and better >= 0.6 * finite, (finite, better, total)
    # where the test matters: short edges about a pair's minimum along a line
    ts, grazing = np.linspace(0, 1, 81), 0
    for _ in range(8):
        qm, dq = rng.uniform(r.lower, r.upper), rng.normal(0, 1.0, r.dof)
        d = np.array([_pair_distances(r, obstacles, pairs, qm + (t - 0.5) * dq, solids) for t in ts])
        for p in np.flatnonzero(~mimic):
            k = int(np.argmin(d[:, p]))
            if not 5 <= k <= 75:
                continue
            for half in (2, 5):
                qa, qb = qm + (ts[k - half] - 0.5) * dq, qm + (ts[k + half] - 0.5) * dq
                bound = C.second_order_bounds(qa, qb)[p]
                on = [_pair_distances(r, obstacles, [pairs[p]], qa + t * (qb - qa), solids)[0]
                      for t in np.linspace(0, 1, 41)]
                assert bound <= min(on) + 1e-9, (pairs[p], bound, min(on))
                grazing += 1
    assert grazing >= 10


def test_a_second_order_bound_by_hand(two_link):
    """Joint 1 alone turning 1 rad with joint 2 at 0. The floor pair of link 2's sphere
    (centre 0.6 high, radius 0.02): the planes carry no motion along z, so the bound is the
    height 0.58 less M h^2 / 2, h = 0.5, M = w1 min(D_1, rate_1) = 0.35 (the sphere's rate
    about joint 1). The sphere against an obstacle sphere: from each end, the gap along the
    centre line with the sphere turned about z by h at its linearised velocity. Both joints
    moving: the floor pair by the same formulas, joint 2's frame turned by joint 1."""
    ob, rob = np.array([0.5, 0.0, 0.3]), 0.05
    ch = Checker(two_link, [Obstacle("sphere", ob, radius=rob)])
    pairs = ch.certifier.pairs.tolist()
    b = ch.certifier.second_order_bounds(np.array([0.0, 0.0]), np.array([1.0, 0.0]))
    h, M = 0.5, 0.35
    assert b[pairs.index([2, 2, -1])] == pytest.approx(0.58 - 0.5 * M * h * h, abs=1e-12)
    want = np.inf
    for q1, w in ((0.0, 1.0), (1.0, -1.0)):            # from each end toward the midpoint
        x = np.array([0.03 * np.cos(q1), 0.03 * np.sin(q1), 0.6])
        v = (ob - x) / np.linalg.norm(ob - x)
        u = v + h * np.cross(v, [0.0, 0.0, w])        # the plane turned by the velocity w z x x
        gap0 = np.linalg.norm(ob - x) - rob - 0.02
        phi = v @ ob - rob - (u @ x + 0.02 * np.linalg.norm(u))
        want = min(want, gap0, phi - 0.5 * M * h * h)
    assert b[pairs.index([0, 2, 0])] == pytest.approx(want, abs=1e-12)
    # both joints moving, (0, 0) -> (0.4, 0.6): the floor pair again, M with the cross term
    # 2 w1 w2 D_2, D_j = |x - o_j| + 0.02 + h sum_{k >= j} w_k rate_k
    qb, rate = np.array([0.4, 0.6]), np.array([0.35, 0.32])
    want = np.inf
    for q, sign in ((np.zeros(2), 1.0), (qb, -1.0)):
        Rz = np.array([[np.cos(q[0]), -np.sin(q[0]), 0], [np.sin(q[0]), np.cos(q[0]), 0], [0, 0, 1]])
        o = [np.array([0, 0, 0.1]), Rz @ [0.03, 0, 0.2] + [0, 0, 0.1]]
        ax = [np.array([0.0, 0, 1]), Rz @ [0, 1.0, 0]]
        x = o[1] + Rz @ np.array([np.sin(q[1]), 0, np.cos(q[1])]) * 0.3
        w = np.abs(qb)
        moved = np.array([w @ rate, w[1] * rate[1]])
        D = np.array([np.linalg.norm(x - o[j]) for j in range(2)]) + 0.02 + h * moved
        M = w[1] * (2 * w[0] * D[1] + w[1] * min(D[1], rate[1])) + w[0] * (w[0] * min(D[0], rate[0]) + w[1] * min(D[1], rate[1]))
        om = sign * (qb[0] * ax[0] + qb[1] * ax[1])
        c = sign * (qb[0] * np.cross(o[0], ax[0]) + qb[1] * np.cross(o[1], ax[1]))
        v = np.array([0, 0, -1.0])
        u = v + h * np.cross(v, om)
        phi = -(u @ x + 0.02 * np.linalg.norm(u)) - h * v @ c
        want = min(want, x[2] - 0.02, phi - 0.5 * M * h * h)
    b = ch.certifier.second_order_bounds(np.zeros(2), qb)
    assert b[pairs.index([2, 2, -1])] == pytest.approx(want, abs=1e-12)


def test_the_second_order_test_certifies_a_grazing_edge_in_fewer_configurations(two_link, robot):
    """Link 2's sphere swept by joint 1 past an obstacle sphere 0.3 mm beyond its reach:
    both tests certify the edge, coal's distance at 2001 samples stays above the certified
    clearance, and the second-order test needs a quarter of the configurations or fewer. On
    random edges among random obstacles it keeps every verdict and saves configurations."""
    import coal
    eps, rob = 3e-4, 0.05
    reach = 0.33 + 0.02 + rob + eps                  # q2 = pi/2: the centre circles 0.33 off z at 0.3 high
    ob = reach * np.array([np.cos(0.5), np.sin(0.5), 0.0]) + [0, 0, 0.3]
    ch = Checker(two_link, [Obstacle("sphere", ob, radius=rob)])
    qa, qb = np.array([[0.0, np.pi / 2]]), np.array([[1.0, np.pi / 2]])
    first = ch.certifier.edges(qa, qb, second_order=False)
    second = ch.certifier.edges(qa, qb)
    assert first["status"][0] == 0 and second["status"][0] == 0
    assert second["evals"][0] * 4 <= first["evals"][0], (first["evals"], second["evals"])
    sphere, obs = coal.Sphere(0.02), coal.Sphere(rob)
    d = []
    for t in np.linspace(0, 1, 2001):
        T = two_link.fk(qa[0] + t * (qb[0] - qa[0]))[2] @ two_link.geoms[2].pose
        d.append(coal.distance(sphere, coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy()), obs,
                               coal.Transform3s(np.eye(3), ob), coal.DistanceRequest(), coal.DistanceResult()))
    assert 0 <= second["clearance"][0] <= min(d) <= eps + 1e-9
    rng = np.random.default_rng(3)
    evals = [0, 0]
    for _ in range(4):
        ch = Checker(robot, random_obstacles(rng, 5), margin=0.01)
        qa = rng.uniform(robot.lower, robot.upper, (60, 5))
        qb = np.clip(qa + rng.normal(0, np.radians(25), qa.shape), robot.lower, robot.upper)
        keep = ~(ch.collides(qa) | ch.collides(qb))
        a = ch.certifier.edges(qa[keep], qb[keep], second_order=False)
        b = ch.certifier.edges(qa[keep], qb[keep])
        np.testing.assert_array_equal(a["status"] == 0, b["status"] == 0)
        assert np.all(b["clearance"][b["status"] == 0] >= 0.01 - 1e-9)
        evals[0] += a["evals"].sum()
        evals[1] += b["evals"].sum()
    assert evals[1] < 0.8 * evals[0], evals


def test_distance_lower_bounds_against_coal(rng):
    """The certified bound never exceeds coal's distance and stays within 0.1 mm of it; so
    does the gap along armdb's GJK, and where that gap is within 10 um of a distance the
    pair's points reach (the certifier then takes it as final, FCL not asked: nearly every
    pair), it is within 10 um of coal's. FCL 0.7's own GJK distance (GST_INDEP) is
    reported for the record (it overestimates)."""
    import coal
    from scipy.spatial.transform import Rotation

    from armdb import _core
    worst_fcl, worst_gap = 0.0, 0.0
    separated = final = 0
    for _ in range(3000):
        k = rng.integers(0, 3, 2)
        s = [np.array([rng.uniform(0.005, 0.1), 0, 0]) if x == 0 else rng.uniform(0.002, 0.3, 3) if x == 1 else
             np.array([rng.uniform(0.002, 0.06), rng.uniform(0.002, 0.4), 0]) for x in k]
        T = []
        for _ in range(2):
            M = np.eye(4)
            M[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            M[:3, 3] = rng.uniform(-0.2, 0.2, 3)
            T.append(M)
        want = coal.distance(coal_shape(k[0], s[0]), coal.Transform3s(T[0][:3, :3], T[0][:3, 3]),
                             coal_shape(k[1], s[1]), coal.Transform3s(T[1][:3, :3], T[1][:3, 3]),
                             coal.DistanceRequest(), coal.DistanceResult())
        if want <= 0:
            continue
        d = _core.pair_distance(int(k[0]), T[0], s[0], int(k[1]), T[1], s[1])
        assert want - 1e-4 <= d["lower"] <= want + 1e-7
        assert d["gap_gjk"] <= want + 1e-7 and d["upper"] >= want - 2e-6     # coal: within ~1 um
        separated += 1
        if d["upper"] - d["gap_gjk"] <= 1e-5:
            assert d["gap_gjk"] >= want - 1e-5
            final += 1
        worst_gap = max(worst_gap, want - d["lower"])
        worst_fcl = max(worst_fcl, d["fcl_indep"] - want)
    print(f"FCL GST_INDEP overestimates by up to {worst_fcl * 1e3:.3f} mm; certified bound within "
          f"{worst_gap * 1e6:.1f} um below coal")
    assert separated >= 2000 and final >= 0.99 * separated


def _random_edges(robot, rng, margin, n):
    """Five random obstacles, their checker (with the margin) and oracle, and n random edges
    of about 25 deg a joint: (checker, oracle, qa, qb)."""
    obs = random_obstacles(rng, 5)
    qa = rng.uniform(robot.lower, robot.upper, (n, 5))
    qb = np.clip(qa + rng.normal(0, np.radians(25), qa.shape), robot.lower, robot.upper)
    return Checker(robot, obs, margin=margin), PinOracle(robot.urdf_path, obs), qa, qb


@pytest.mark.parametrize("margin", [0.0, 0.01])
def test_certified_edge_clearance_never_exceeds_the_oracle_minimum(robot, margin):
    """Random edges among random obstacles: a certified edge's clearance bound is at least
    the margin, at most the oracle's minimum over samples 0.05 deg apart, and with tightening
    within 1 mm of it; the oracle finds contact on some of the edges that are not certified."""
    rng = np.random.default_rng(7)
    certified = contact = tight_near = 0
    for _ in range(8):
        ch, oracle, qa, qb = _random_edges(robot, rng, margin, 60)
        keep = ~(ch.collides(qa) | ch.collides(qb))
        qa, qb = qa[keep], qb[keep]
        loose = ch.certify_edges(qa, qb)
        tight = ch.certify_edges(qa, qb, tight=2e-4)
        np.testing.assert_array_equal(loose.ok, tight.ok)
        for i in np.flatnonzero(loose.ok)[:5]:
            hit, clear = oracle.polyline([qa[i], qb[i]], 0.05)
            assert not hit.any()
            certified += 1
            assert margin - 1e-9 <= loose.clearance[i] <= tight.clearance[i] + 1e-12
            assert tight.clearance[i] <= clear.min() + 1e-9
            tight_near += tight.clearance[i] >= clear.min() - 1e-3
        for i in np.flatnonzero(~loose.ok)[:3]:
            contact += oracle.polyline([qa[i], qb[i]], 0.05)[0].any()
    assert certified >= 30 and contact >= 3
    assert tight_near >= 0.9 * certified


def test_an_edge_rejected_as_too_close_is_too_close_where_it_fails(robot):
    """A configuration where certification fails with "too close" on an obstacle pair is
    within the margin (0.1 mm of bound slack) by the oracle: the certifier rejects a motion
    for a real approach, not for a loose bound (a pair is final once two of its points
    come closer than the margin, or armdb's GJK's gap meets its distance)."""
    rng = np.random.default_rng(11)
    margin, checked = 0.01, 0
    for _ in range(6):
        ch, oracle, qa, qb = _random_edges(robot, rng, margin, 80)
        c = ch.certify_edges(qa, qb)
        bad = np.flatnonzero((c.status == 1) & (c.fail_kind == 0))
        q = qa[bad] + c.fail_s[bad, None] * (qb[bad] - qa[bad])
        _, clear = oracle.evaluate(q)
        assert (clear <= margin + 1e-4).all(), clear.max()
        checked += len(bad)
    assert checked >= 30


def test_a_path_certified_in_one_call_keeps_the_verdicts_of_its_edges_alone(robot):
    """One call's consecutive edges share their ends (the core keeps an edge's ends for the
    next, in runs of 8 edges in a batch of more than 16): random polylines among random
    obstacles, certified in one call and edge by edge, give the same verdicts in fewer
    evaluations, the same certificates and counts on one thread and on two, and a kept end's
    clearance is still at most the oracle's minimum; an end too close fails both edges that
    meet there, at that end; a call's results do not depend on the calls before it."""
    rng = np.random.default_rng(5)
    certified = shared_fail = 0
    for _ in range(6):
        ch, oracle, qa, _ = _random_edges(robot, rng, 0.01, 1)
        steps = rng.normal(0, np.radians(12), (40, 5))
        qs = np.clip(qa[0] + np.cumsum(steps, axis=0), robot.lower, robot.upper)
        a, b = qs[:-1], qs[1:]
        alone = [ch.certify_edges(a[i:i + 1], b[i:i + 1]) for i in range(len(a))]
        ch.threads = 1
        one = ch.certify_edges(a, b)
        ch.threads = 2
        two = ch.certify_edges(a, b)
        again = ch.certify_edges(a[:1], b[:1])
        np.testing.assert_array_equal(one.ok, [c.ok[0] for c in alone])
        for f in ("ok", "status", "fail_s", "clearance", "seen", "evals"):
            np.testing.assert_array_equal(getattr(one, f), getattr(two, f))
        np.testing.assert_array_equal(again.evals, alone[0].evals)
        shared = len(a) - 1 - (len(a) - 1) // 8            # the ends two edges of a run share
        assert one.evals.sum() <= sum(int(c.evals[0]) for c in alone) - shared // 2
        for i in np.flatnonzero(one.ok)[:6]:
            _, clear = oracle.polyline([a[i], b[i]], 0.05)
            assert 0.01 - 1e-9 <= one.clearance[i] <= clear.min() + 1e-9 and one.clearance[i] <= one.seen[i]
            certified += 1
        for i in np.flatnonzero((one.status[:-1] == 1) & (one.fail_s[:-1] == 1.0)):
            assert one.status[i + 1] == 1 and one.fail_s[i + 1] == 0.0
            shared_fail += 1
    assert certified >= 10 and shared_fail >= 1


def test_collision_check_option_is_checked_like_the_others():
    from armdb.errors import SceneError
    from armdb.settings import check_option, resolve_options
    assert resolve_options()["collision_check"] == "certified" and resolve_options()["margin"] == 0.01
    assert check_option("collision_check", "sampled") == "sampled"
    with pytest.raises(SceneError, match=r"options.collision_check: must be one of certified, sampled"):
        check_option("collision_check", "exact")


def test_certified_edges_of_a_mesh_link_and_a_mimic_finger_against_the_oracle(tree_arm):
    """A mesh link (bounded by its convex hull) and a finger on a prismatic mimic joint, near a
    board: certified edges are free by the oracle (coal's BVH meshes, pinocchio's mimic
    joints) and their clearance bound is at most, and within 1 mm of, the oracle's minimum."""
    obs = [Obstacle("box", np.array([0.25, 0.0, 0.45]), size=np.array([0.05, 0.3, 0.05]))]
    ch, oracle = Checker(tree_arm, obs), PinOracle(tree_arm.urdf_path, obs)
    rng = np.random.default_rng(0)
    qa = rng.uniform(tree_arm.lower, tree_arm.upper, (40, 2))
    qb = np.clip(qa + rng.normal(0, 0.4, qa.shape), tree_arm.lower, tree_arm.upper)
    c = ch.certify_edges(qa, qb, tight=2e-4)
    assert 20 <= c.ok.sum() < 40
    for i in np.flatnonzero(c.ok):
        hit, clear = oracle.polyline([qa[i], qb[i]], 0.05)
        assert not hit.any() and clear.min() - 1e-3 <= c.clearance[i] <= clear.min() + 1e-9



RING = TREE.replace('<mesh filename="part.stl"/>', '<mesh filename="ring.stl"/>').replace('name="tree"', 'name="ring"')


def _coal_bvh(vertices, faces):
    import coal
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(faces), len(vertices))
    m.addVertices(np.asarray(vertices, dtype=np.float64))
    m.addTriangles(np.asarray(faces, dtype=np.int64))
    m.endModel()
    return m


def test_hull_levels_bound_a_concave_mesh_by_its_convex_hull(tmp_path):
    """A ring-shaped (concave) mesh link beside small spheres, posed boxes and posed
    cylinders, some in the ring's hole. The outer level's bound (level 2: armdb's GJK on the
    outer polytopes) is at most the distance to the ring's convex hull and within 0.1 mm of
    coal's distance to the outer polytope where that is over 1 mm; the hull level's (level
    3: the same GJK on the hulls, FCL's libccd GJK where it is not tight) is at most the
    distance to the convex hull (scipy's hull, coal on its triangles for an obstacle outside
    it) and within 0.1 mm of it where that is over 1 mm; the full bound (level 4, the BVH
    too) is at least that and at most coal's distance to the ring's own triangles. An
    obstacle the hull meets is never certified clear, even in the hole where the ring is
    clear of it: every certificate of a mesh and an obstacle is a separating plane of their
    hulls."""
    import coal
    import trimesh
    from scipy.spatial import ConvexHull
    from scipy.spatial.transform import Rotation
    trimesh.creation.torus(0.06, 0.015, major_sections=48, minor_sections=24).export(tmp_path / "ring.stl")
    (tmp_path / "ring.urdf").write_text(RING)
    arm = load_robot(tmp_path / "ring.urdf")
    g = next(g for g in arm.geoms if g.mesh is not None)
    assert g.mesh.core.has_hull and g.mesh.core.n_outer > 0
    V, F = g.mesh.vertices, g.mesh.faces
    H = ConvexHull(V)
    W, WF, _ = g.mesh.outer
    ring, hull, outer = _coal_bvh(V, F), _coal_bvh(V, H.simplices), _coal_bvh(W, WF)
    rng = np.random.default_rng(3)
    n_clear = n_hole = 0
    for _ in range(120):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)[g.body] @ g.pose
        tf = coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy())
        hole = rng.random() < 0.3
        c = T[:3, 3] + (rng.normal(0, 0.004, 3) if hole else rng.normal(0, 0.08, 3))
        pick = rng.random()
        R = Rotation.random(random_state=rng).as_matrix()
        ob = Obstacle("sphere", c, radius=0.01) if hole or pick < 0.4 else \
            Obstacle("box", c, size=rng.uniform(0.01, 0.04, 3), rotation=R) if pick < 0.7 else \
            Obstacle("cylinder", c, radius=rng.uniform(0.005, 0.02), height=rng.uniform(0.01, 0.05), rotation=R)
        ch = Checker(arm, [ob], margin=0.0)
        pairs = ch.certifier.pairs
        p = int(np.flatnonzero((pairs[:, 0] == 0) & (pairs[:, 1] == arm.geoms.index(g)))[0])
        b2, b3, b4 = (ch.certifier.bounds(q, lv)[p] for lv in (2, 3, 4))
        kind, dims = {"sphere": (0, [0.01]), "box": (1, ob.size), "cylinder": (2, [ob.radius, ob.height])}[ob.kind]
        shape = coal_shape(kind, dims)
        otf = coal.Transform3s(np.eye(3) if ob.rotation is None else ob.rotation, np.asarray(c, dtype=np.float64))
        d_outer, d_hull, d_ring = (coal.distance(m, tf, shape, otf, coal.DistanceRequest(), coal.DistanceResult())
                                   for m in (outer, hull, ring))
        local = np.linalg.solve(T, np.append(c, 1.0))[:3]
        if np.all(H.equations[:, :3] @ local + H.equations[:, 3] <= 0):     # centre inside the hull
            d_hull = d_outer = min(d_hull, 0.0)
        assert b2 <= d_hull + 1e-9 and b2 <= b4 + 1e-12 and b3 <= b4 + 1e-12 and b4 <= d_ring + 1e-9
        assert b3 <= d_hull + 1e-9
        if d_outer > 1e-3:
            assert b2 >= d_outer - 1e-4
        if d_hull > 1e-3:
            assert b3 >= d_hull - 1e-4
            n_clear += 1
        if d_hull <= 0:
            assert ch.obstacle_hits(q[None])[0]
            n_hole += hole and d_ring > 1e-3
    assert n_clear >= 30 and n_hole >= 10, (n_clear, n_hole)

def _ring_arm(tmp_path):
    import trimesh
    trimesh.creation.torus(0.06, 0.015, major_sections=48, minor_sections=24).export(tmp_path / "ring.stl")
    (tmp_path / "ring.urdf").write_text(RING)
    arm = load_robot(tmp_path / "ring.urdf")
    g = next(g for g in arm.geoms if g.mesh is not None)
    return arm, g, _coal_bvh(g.mesh.vertices, g.mesh.faces)


def _random_primitive(rng, c, hole):
    from scipy.spatial.transform import Rotation
    R = Rotation.random(random_state=rng).as_matrix()
    pick = rng.random()
    if hole or pick < 0.4:
        return Obstacle("sphere", c, radius=0.01)
    if pick < 0.7:
        return Obstacle("box", c, size=rng.uniform(0.01, 0.04, 3), rotation=R)
    return Obstacle("cylinder", c, radius=rng.uniform(0.005, 0.02), height=rng.uniform(0.01, 0.05), rotation=R)


def _coal_to_ring(ring, T, ob):
    import coal
    kind, dims = {"sphere": (0, [ob.radius]), "box": (1, ob.size), "cylinder": (2, [ob.radius, ob.height])}[ob.kind]
    tf = coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy())
    otf = coal.Transform3s(np.eye(3) if ob.rotation is None else ob.rotation, np.asarray(ob.center, dtype=np.float64))
    return coal.distance(ring, tf, coal_shape(kind, dims), otf, coal.DistanceRequest(), coal.DistanceResult())


def test_report_uppers_of_a_mesh_bound_its_distance_from_above(tmp_path):
    """A clearance report's closest distance of a mesh and an obstacle comes from the mesh's
    hull vertices where that is within the report's tightness of the certified clearance,
    else from FCL's BVH seeded with it (closest_where_hulls_were). The ring-shaped (concave)
    link beside spheres, posed boxes and posed cylinders, some in its hole, against coal's
    distance to the ring's triangles: the hull-vertex bound is never below it (a vertex is a
    point of the mesh) and within 0.5 mm of it in some poses; the BVH's bound seeded with it
    is never above the seed nor below coal's, is the unseeded BVH's wherever that lies below
    the seed (the unseeded within 0.1 mm of coal's), and is the seed itself when seeded below
    coal's (FCL finds nothing closer); pairs without a mesh get inf."""
    arm, g, ring = _ring_arm(tmp_path)
    gi = arm.geoms.index(g)
    rng = np.random.default_rng(11)
    n_tight = n_lower = 0
    for _ in range(80):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)[g.body] @ g.pose
        hole = rng.random() < 0.3
        c = T[:3, 3] + (rng.normal(0, 0.004, 3) if hole else rng.normal(0, 0.08, 3))
        ob = _random_primitive(rng, c, hole)
        cert = Checker(arm, [ob], margin=0.0).certifier
        pairs = cert.pairs
        p = int(np.flatnonzero((pairs[:, 0] == 0) & (pairs[:, 1] == gi))[0])
        d = _coal_to_ring(ring, T, ob)
        vu = cert.vertex_uppers(q)
        assert np.isinf(np.delete(vu, p)).all()
        if d <= 0:
            continue
        assert vu[p] >= d - 2e-6               # coal's GJK (curved solids) stops within about 1e-6 m
        n_tight += vu[p] <= d + 5e-4
        seed = vu.copy()
        bu = cert.bvh_uppers(q, seed)[p]
        full = cert.bvh_uppers(q, np.full_like(seed, np.inf))[p]     # FCL's search unpruned
        assert d - 2e-6 <= bu <= seed[p] and abs(full - d) <= 1e-4   # FCL's GJK: within tens of um
        if full < seed[p]:
            assert bu == pytest.approx(full, rel=1e-12, abs=1e-15)     # the seed prunes nothing closer
            n_lower += 1
        low = np.full_like(seed, np.inf)
        low[p] = max(d - 1e-3, 0.0)
        assert cert.bvh_uppers(q, low)[p] == low[p]
    assert n_tight >= 15 and n_lower >= 10, (n_tight, n_lower)


def _coal_arm_distance(arm, ring, q, ob):
    """coal's distance of the ring arm's geometry (the ring's triangles, the primitives) at q
    to the obstacle."""
    F = arm.fk(q)
    ob_shape = obstacle_object(ob)
    out = np.inf
    for g in arm.geoms:
        if g.body == 0:
            continue
        T = F[g.body] @ g.pose
        out = min(out, _coal_to_ring(ring, T, ob) if g.mesh is not None else distance(obj(g.kind, g.size, T), ob_shape))
    return out


def test_report_of_a_mesh_link_brackets_the_sampled_distance(tmp_path):
    """path_clearance of short edges of the ring arm (a ring-shaped mesh link, a cylinder and
    a box) beside primitives: the certified clearance is at most coal's distance (the ring's
    triangles, the primitives) at samples 0.05 deg apart, and the closest distance reported
    (hull vertices, or FCL's BVH) is an upper bound of the true minimum: not below the
    sampled one by more than the samples' spacing allows, and at least the certified
    clearance."""
    from armdb.pipeline.search import path_clearance
    arm, g, ring = _ring_arm(tmp_path)
    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(40):
        q0 = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q0)[g.body] @ g.pose
        ob = _random_primitive(rng, T[:3, 3] + rng.normal(0, 0.08, 3), False)
        ch = Checker(arm, [ob], margin=0.0)
        qa, qb = q0, np.clip(q0 + rng.normal(0, np.radians(4), q0.shape), arm.lower, arm.upper)
        n = int(np.ceil(np.degrees(np.abs(qb - qa).max()) / 0.05)) + 1
        dists = [_coal_arm_distance(arm, ring, qa + t * (qb - qa), ob) for t in np.linspace(0, 1, n)]
        if min(dists) <= 1e-3:
            continue
        rep = path_clearance(ch, np.array([qa, qb]))
        if not rep["certified"]:
            continue
        assert rep["certified_m"] <= min(dists) + 1e-9
        assert rep["certified_m"] <= rep["closest_m"]
        assert min(dists) - 5e-4 <= rep["closest_m"]
        checked += 1
    assert checked >= 15, checked


# -- thin obstacles a sampled check steps over -----------------------------------------------

def _finger_corners(robot, q):
    F = robot.fk(q)
    pts = []
    for g in robot.geoms:
        if g.body == robot.dof and g.kind == 1:
            T = F[g.body] @ g.pose
            for c in range(8):
                e = np.array([(c & 1) - 0.5, ((c >> 1) & 1) - 0.5, ((c >> 2) & 1) - 0.5]) * g.size
                pts.append(T[:3, :3] @ e + T[:3, 3])
    return np.array(pts)


def place_thin_obstacle(robot, samples, dense, kind, thickness, points=_finger_corners, side=0.012):
    """An obstacle `thickness` thin along the motion (a box plate, or a vertical wire across a
    horizontal motion) around one of the arm's `points` midway between two consecutive sampled
    configurations, touching none of the samples (armdb's sampled check, then the oracle);
    None if there is none. samples: the configurations a sampled check looks at, along the
    dense ones."""
    idx = [int(np.argmin(np.abs(dense - q).max(axis=1))) for q in samples]
    oracle = None
    for a, b in zip(idx[:-1], idx[1:]):
        m = (a + b) // 2
        motion = points(robot, dense[m + 1]) - points(robot, dense[m - 1])
        for p, t in zip(points(robot, dense[m]), motion):
            axis = int(np.argmax(np.abs(t)))
            if kind == "plate":
                size = np.full(3, side)
                size[axis] = thickness
                ob = Obstacle("box", p, size=size)
            elif axis != 2:
                ob = Obstacle("cylinder", p, radius=thickness / 2, height=side)
            else:
                continue
            if Checker(robot, [ob], margin=0.0, mode="sampled").collides(samples).any():
                continue
            oracle = PinOracle(robot.urdf_path, [ob])
            if not oracle.evaluate(samples)[0].any():
                return ob
    return None


THIN = [("plate", 0.002, [0, 40, 40, 20, 0], [0, 50, 50, 30, 0]),       # the fingers sweep down and out
        ("wire", 0.001, [0, -10, 20, 20, 0], [0, 0, 30, 30, 0])]         # ... and across, near the top


@pytest.mark.parametrize("kind,thickness,a,b", THIN)
def test_thin_obstacle_on_an_edge(robot, kind, thickness, a, b):
    """A 2 mm plate or a 1 mm wire between two 1-degree samples of an edge: the sampled check
    calls the edge free, the certified one does not, and the oracle at 0.01 deg finds contact."""
    qa, qb = np.radians(a), np.radians(b)
    samples, _ = edge_samples(qa[None], qb[None], np.radians(1.0))
    dense = polyline_samples([qa, qb], 0.01)
    ob = place_thin_obstacle(robot, samples, dense, kind, thickness)
    assert ob is not None
    sampled = Checker(robot, [ob], margin=0.0, mode="sampled")
    assert not edges_collide(sampled, qa[None], qb[None], np.radians(1.0))[0]
    cert = Checker(robot, [ob], margin=0.0)
    assert edges_collide(cert, qa[None], qb[None], np.radians(1.0))[0]
    r = cert.certify_edges(qa[None], qb[None])
    assert r.fail_kind[0] == 0 and 0 < r.fail_s[0] < 1
    assert PinOracle(robot.urdf_path, [ob]).evaluate(dense)[0].any()


class Recording:
    """A sampled-mode Checker that records the configurations it is asked about."""

    mode = "sampled"

    def __init__(self, checker):
        self.checker, self.asked = checker, []

    def collides(self, q):
        self.asked.append(np.array(q))
        return self.checker.collides(q)


TIP_ARM = """<?xml version="1.0"?>
<robot name="tip">
  <link name="base"/>
  <link name="l1"><collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <link name="l2"><collision><origin xyz="0 0 0.9"/><geometry><sphere radius="0.0015"/></geometry></collision></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="3" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" velocity="3" effort="1"/></joint>
  <joint name="t" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0 0 0.9"/></joint>
</robot>
"""


ONCE = TrajectorySettings(optimize=False, repair_rounds=0)      # the chord-length spline, no repair


@pytest.mark.parametrize("kind,thickness", [("plate", 0.002), ("wire", 0.001)])
def test_thin_obstacle_on_a_trajectory(tmp_path, kind, thickness):
    """The same for a trajectory, on an arm whose tool is a 3 mm ball 0.9 m out (arm5's jerk
    limit makes its trajectories slow enough that the 5 ms samples are about 0.2 deg apart):
    the sampled final check (samples <= 0.5 deg apart) accepts the spline through the plate or
    wire, certification rejects it, the oracle (scipy's spline at 0.01 deg) finds contact there."""
    from armdb.traj import plan_trajectory
    (tmp_path / "tip.urdf").write_text(TIP_ARM)
    arm = load_robot(tmp_path / "tip.urdf")
    W = np.radians([[-30, 90], [30, 90]])
    free = Recording(Checker(arm, [], mode="sampled"))
    tr = plan_trajectory(arm, W, ONCE, checker=free)
    u, dense = spline_samples(tr.knots, tr.ctrl, 0.01)
    ob = place_thin_obstacle(arm, free.asked[-1], dense, kind, thickness, points=lambda r, q: r.tcp(q)[None])
    assert ob is not None
    again = plan_trajectory(arm, W, ONCE, checker=Recording(Checker(arm, [ob], margin=0.0, mode="sampled")))
    np.testing.assert_allclose(again.ctrl, tr.ctrl)              # accepted: the same spline
    cert = Checker(arm, [ob], margin=0.0)
    c = cert.certify_spline(tr.knots, tr.ctrl)
    assert not c.ok and c.fail_kind == 0
    with pytest.raises(PlanningError, match="not certified collision-free"):
        plan_trajectory(arm, W, ONCE, checker=cert)
    hit, _ = PinOracle(arm.urdf_path, [ob]).evaluate(dense)
    assert hit.any() and np.abs(u[hit][:, None] - c.fails[None]).min() < 0.02


def test_certified_trajectory_clearance_never_exceeds_the_oracle_minimum(robot):
    from armdb.traj import plan_trajectory
    W = np.radians([[-40, 30, 60, 20, 0], [0, 50, 40, 10, 30], [40, 20, 70, 30, 0]])
    mid = robot.tcp(W[1])
    obs = [Obstacle("sphere", mid + [0.0, 0.0, 0.12], radius=0.06),         # 19 mm from the polyline
           Obstacle("box", mid + [0.12, 0.0, -0.05], size=np.array([0.05, 0.2, 0.05]))]
    ch = Checker(robot, obs, margin=0.005)
    tr = plan_trajectory(robot, W, TrajectorySettings(optimize=False), checker=ch)
    c = ch.certify_spline(tr.knots, tr.ctrl, tight=2e-4)
    _, q = spline_samples(tr.knots, tr.ctrl, 0.05)
    hit, clear = PinOracle(robot.urdf_path, obs).evaluate(q)
    assert c.ok and not hit.any()
    assert 0.005 <= c.clearance <= clear.min() + 1e-9 and c.clearance >= clear.min() - 1e-3


# -- the narrow-shelf scenes of issue 16 ---------------------------------------------------------

def shelf_scene(seed: int, board=0.003) -> dict:
    """Two upright boards of a shelf, `board` thick and 0.15-0.2 m apart, in front of the arm;
    start between them and goal beside one (or the other way round)."""
    rng = np.random.default_rng(seed)
    gap = rng.uniform(0.15, 0.20)
    front, depth, height = rng.uniform(0.35, 0.5), 0.3, 0.5
    y0, zc = rng.uniform(-0.25, 0.25), rng.uniform(0.25, 0.4)
    boards = [{"type": "box", "center": [front + depth / 2, y0 + s * (gap + board) / 2, zc], "size": [depth, board, height]}
              for s in (-1, 1)]

    def spot(between):
        x, z = front + rng.uniform(0.0, 0.15), zc + rng.uniform(-0.15, 0.15)
        if between:
            return [front + rng.uniform(0.02, 0.12), y0 + gap * rng.uniform(-0.2, 0.2), z]
        return [x, y0 + rng.choice([-1, 1]) * (gap / 2 + board + rng.uniform(0.08, 0.15)), z]

    a = rng.random() < 0.5
    return {"name": f"shelf-{seed}", "obstacles": boards,
            "start": {"position": [round(float(v), 4) for v in spot(a)]},
            "goal": {"position": [round(float(v), 4) for v in spot(not a)]}, "options": {"generations": 15}}


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["split", "rrt", "ompl"])
def test_narrow_shelf_scenes_are_collision_free_by_the_oracle(request, robot, planner):
    """Issue 16: on 20 seeded narrow-shelf scenes every path and trajectory `armdb query`
    returns is free by the oracle at <= 0.25 deg, keeps the default margin, and its reported
    certified clearance is at most the oracle's sampled minimum."""
    if planner == "ompl":
        pytest.importorskip("ompl.geometric")
    from armdb.pipeline import DatabaseSource, QueryRequest, query
    db = request.getfixturevalue("db20")
    solved = 0
    for seed in range(20):
        scene = parse_scene(shelf_scene(seed), f"shelf-{seed}")
        try:
            q = query(scene, QueryRequest(planner=planner, seed=seed, database=DatabaseSource(db=db)), robot=robot)
        except ArmdbError as e:
            assert "\n" not in str(e)
            continue
        solved += 1
        oracle = PinOracle(robot.urdf_path, scene.obstacles)
        hit, clear = oracle.polyline(q.path.waypoints_rad, 0.25)
        assert not hit.any(), f"seed {seed}: the path collides"
        path_bound = q.path.clearance["certified_m"]
        assert 0.01 - 1e-9 <= path_bound <= clear.min() + 1e-9, seed
        _, tq = spline_samples(q.trajectory.knots, q.trajectory.ctrl, 0.25)
        hit, clear = oracle.evaluate(tq)
        assert not hit.any(), f"seed {seed}: the trajectory collides"
        m = q.summary["metrics"]
        assert 0.01 - 1e-9 <= m["certified_clearance_m"] <= clear.min() + 1e-9, seed
    assert solved >= 10


def test_mesh_obstacle_bounds_bracket_the_oracle_distance(robot):
    """Posed mesh obstacles (a turned box and an icosphere as triangles) beside the shipped
    arm: per edge the certified clearance is at most the oracle's (coal on the same
    triangles) minimum over samples 0.05 deg apart and, refined, within 1 mm of it; the
    closest distance the certifier reports (FCL's witness points, read in the world) is an
    upper bound of the true minimum: not below the oracle's sampled one by more than the
    samples' spacing allows, and within 1 mm above it."""
    import trimesh.creation
    from armdb.pipeline.search import path_clearance
    ico = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    box = trimesh.creation.box(extents=(0.06, 0.2, 0.04))
    rng = np.random.default_rng(5)
    checked = 0
    for k in range(6):
        m = (ico, box)[k % 2]
        q0 = rng.uniform(robot.lower, robot.upper) * 0.6
        tcp = robot.tcp(q0)
        d = {"type": "mesh", "vertices": m.vertices.tolist(), "faces": m.faces.tolist(),
             "center": (tcp + rng.normal(0, 0.05, 3) + np.array([0, 0, 0.12])).tolist(),
             "rpy_deg": rng.uniform(-180, 180, 3).tolist()}
        scene = parse_scene({"obstacles": [d], "start": {"joints_deg": [0] * 5}, "goal": {"joints_deg": [0] * 5}})
        ch, oracle = Checker(robot, scene.obstacles, margin=0.0), PinOracle(robot.urdf_path, [d])
        qa = q0 + rng.normal(0, np.radians(3), (6, 5))
        qb = qa + rng.normal(0, np.radians(6), qa.shape)
        qa, qb = np.clip(qa, robot.lower, robot.upper), np.clip(qb, robot.lower, robot.upper)
        for a, b in zip(qa, qb):
            hit, clear = oracle.polyline([a, b], 0.05)
            if hit.any():
                continue
            rep = path_clearance(ch, np.array([a, b]))
            assert rep["certified"], rep
            assert rep["certified_m"] <= clear.min() + 1e-9
            assert clear.min() - 1e-3 <= rep["certified_m"]
            # between two oracle samples 0.05 deg apart the distance changes by < 0.5 mm
            assert clear.min() - 5e-4 <= rep["closest_m"] <= clear.min() + 1e-3
            checked += 1
    assert checked >= 20
