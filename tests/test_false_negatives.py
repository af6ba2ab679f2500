"""The database never misses a contact FCL finds on the real geometry (issue 2, part 4)."""

import numpy as np

from armdb.scene import Obstacle

from oracle import link_objects, obstacle_object, touches, obj

N_OBSTACLES, PER_OBSTACLE = 250, 40   # 10,000 (configuration, obstacle) pairs


def _obstacle_near_arm(robot, rng, q0):
    F = robot.fk(q0)
    b = rng.integers(1, 6)
    a = F[b][:3, 3]
    nxt = (F[b] @ (robot.joint_origins[b] if b < 5 else robot.tool))[:3, 3]
    c = a + rng.uniform() * (nxt - a) + rng.uniform(-0.08, 0.08, 3)
    k = rng.integers(3)
    if k == 0:
        return Obstacle("sphere", c, radius=rng.uniform(0.01, 0.06))
    if k == 1:
        return Obstacle("box", c, size=rng.uniform(0.01, 0.12, 3))
    return Obstacle("cylinder", c, radius=rng.uniform(0.01, 0.06), height=rng.uniform(0.02, 0.15))


def test_zero_false_negatives_on_10000_pairs(robot, db20):
    rng = np.random.default_rng(2024)
    g = db20.grid
    base = [obj(x.kind, x.size, x.pose) for x in robot.geoms if x.body == 0]
    fcl_yes = db_yes = fp = fcl_no = pairs = 0
    kinds = set()
    while pairs < N_OBSTACLES * PER_OBSTACLE:
        i0 = np.array([rng.integers(n) for n in g.shape])
        o = _obstacle_near_arm(robot, rng, g.config_rad(i0))
        oo = obstacle_object(o)
        if o.center[2] < 0.02 or any(touches(oo, b) for b in base):
            continue
        kinds.add(o.kind)
        blocked = db20.ocqd_blocked([o])
        idx = np.clip(i0 + rng.integers(-2, 3, size=(PER_OBSTACLE, 5)), 0, np.array(g.shape) - 1)
        for ix in idx:
            q = g.config_rad(ix)
            exact = any(touches(a, oo) for _, a in link_objects(robot, q))
            pred = bool(blocked[tuple(ix)])
            assert pred or not exact, f"false negative: {o} at grid index {ix.tolist()}"
            fcl_yes += exact
            db_yes += pred
            fcl_no += not exact
            fp += pred and not exact
            pairs += 1
    assert kinds == {"sphere", "box", "cylinder"}
    assert fcl_yes > 1000  # contacts are well represented
    rate = fp / fcl_no
    print(f"\n{pairs} pairs: {fcl_yes} FCL contacts, all predicted; "
          f"false-positive rate {100 * rate:.1f} % of {fcl_no} FCL non-contacts")
    assert rate < 0.5  # voxel conservatism, not a broken database
