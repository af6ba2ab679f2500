"""The paper's Figure 7 experiment: per-voxel time of the voxel-centric discrimination
schemes on the same random voxels, and the check that every scheme finds the same sets."""

from __future__ import annotations

import time

import numpy as np

from ..exact import make_chain
from ..grid import JointGrid, VoxelGrid
from .build import voxel_sets

VOXEL_SCHEMES = ("1-23-45", "1-234-5", "brute")


def reachable_voxels(robot, voxels: VoxelGrid) -> np.ndarray:
    """Voxels whose centre lies within the arm's reach of joint 1 (where sets are non-trivial)."""
    ids = np.arange(voxels.size)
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
    chain = make_chain(robot)
    times = {s: np.zeros(pick.size) for s in schemes}
    sets = {s: [] for s in schemes}
    for k, v in enumerate(pick):
        for s in schemes:
            t0 = time.perf_counter()
            d = voxel_sets(robot, grid, voxels, [v], s, chain)
            times[s][k] = time.perf_counter() - t0
            sets[s].append((d["layer23_ids"], d["layer45_ids"]))
        if progress:
            progress.advance()
    ref = schemes[-1]
    agree = {s: all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(sets[s], sets[ref]))
             for s in schemes}
    entries = np.array([len(x[1]) for x in sets[ref]])
    return {"voxels": pick.tolist(), "step_deg": step_deg, "voxel_mm": voxel_mm, "seed": seed,
            "seconds": {s: times[s].tolist() for s in schemes},
            "mean_ms": {s: 1e3 * float(times[s].mean()) for s in schemes},
            "median_ms": {s: 1e3 * float(np.median(times[s])) for s in schemes},
            "agree_with": ref, "agree": agree, "mean_layer45_entries": float(entries.mean()),
            "empty_voxels": int((entries == 0).sum())}
