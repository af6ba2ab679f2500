"""The paper's Figure 7 experiment: per-voxel time of the voxel-centric discrimination
schemes on the same random voxels, and the check that every scheme finds the same sets."""

from __future__ import annotations

import time

import numpy as np

from .. import _core
from ..db.tasks import voxel_sets
from ..grid import JointGrid, VoxelGrid

VOXEL_SCHEMES = ("1-23-45", "1-234-5", "brute")


# FCL's GJK answers within about a micrometre of touching either way; contacts that
# differ between the analytic schemes and FCL brute force must all lie in that band.
TOUCH_TOL = 1e-5


def _touch_distance(robot, grid, voxels, chain, voxel: int, layer: int, cid: int) -> float:
    """FCL distance between the voxel's box and the bodies of the (q1,q2,q3) id (layer 0,
    bodies 1-3) or full id (layer 1, bodies 4..n); 0 in contact."""
    k = 3 if layer == 0 else robot.dof
    q = np.zeros(robot.dof)
    q[:k] = grid.config_rad(np.array(np.unravel_index(cid, grid.shape[:k])))
    P = chain.geom_poses(q[None])[0]
    lo, hi = voxels.box(voxel)
    T = np.eye(4)
    T[:3, 3] = (lo + hi) / 2
    d = np.inf
    for gi, g in enumerate(robot.geoms):
        if (layer == 0 and 1 <= g.body <= 3) or (layer == 1 and g.body >= 4):
            d = min(d, max(0.0, _core.fcl_distance(g.kind, P[gi], g.size, 1, T, hi - lo)))
    return d


def reachable_voxels(robot, voxels: VoxelGrid) -> np.ndarray:
    """Voxels whose centre lies within the arm's reach of joint 1 (where sets are non-trivial)."""
    ids = voxels.all_ids()
    c = voxels.centers(ids)
    o = robot.joint_origins[0][:3, 3]
    return ids[np.linalg.norm(c - o, axis=1) <= robot.reach_radius()]


def compare_schemes(robot, step_deg: float = 20, voxel_mm: float = 20, n_voxels: int = 100, seed: int = 0,
                    schemes=VOXEL_SCHEMES, progress=None) -> dict:
    grid = JointGrid.for_robot(robot, step_deg)
    voxels = VoxelGrid.for_robot(robot, voxel_mm)
    rng = np.random.default_rng(seed)
    pool = reachable_voxels(robot, voxels)
    pick = np.sort(rng.choice(pool, size=min(n_voxels, pool.size), replace=False))
    chain = robot.chain
    times = {s: np.zeros(pick.size) for s in schemes}
    sets = {s: [] for s in schemes}
    for k, v in enumerate(pick):
        for s in schemes:
            t0 = time.perf_counter()
            d = voxel_sets(robot, grid, voxels, [v], s)
            times[s][k] = time.perf_counter() - t0
            sets[s].append((d["layer23_ids"], d["layer45_ids"]))
        if progress:
            progress.advance()
    ref = schemes[-1]
    agree, near, ndiff = {}, {}, {}
    for s in schemes:
        diffs = []
        for v, a, b in zip(pick, sets[s], sets[ref]):
            for layer in (0, 1):
                diffs += [(int(v), layer, int(c)) for c in np.setxor1d(a[layer], b[layer])]
        agree[s] = not diffs
        ndiff[s] = len(diffs)
        near[s] = all(_touch_distance(robot, grid, voxels, chain, *d) < TOUCH_TOL for d in diffs)
    entries = np.array([len(x[1]) for x in sets[ref]])
    return {"voxels": pick.tolist(), "step_deg": step_deg, "voxel_mm": voxel_mm, "seed": seed,
            "seconds": {s: times[s].tolist() for s in schemes},
            "mean_ms": {s: 1e3 * float(times[s].mean()) for s in schemes},
            "median_ms": {s: 1e3 * float(np.median(times[s])) for s in schemes},
            "agree_with": ref, "agree": agree, "agree_within_tolerance": near,
            "differing_contacts": ndiff,
            "mean_layer45_entries": float(entries.mean()),
            "empty_voxels": int((entries == 0).sum())}
