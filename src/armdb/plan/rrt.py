"""Baseline: the paper's Algorithm 2, an RRT over the same 5-D joint grid and CSpace.

The tree holds grid configurations. Each iteration samples a grid configuration (the goal
with probability ``goal_bias``), takes the tree node nearest to it (Euclidean in grid
steps) and expands one grid step toward it: along the joint with the largest difference
(``step="axis"``, the moves of the paper's Table 5) or along every joint that differs
(``step="diagonal"``). A free configuration not yet in the tree is added; reaching the goal
returns the tree path. Randomness only through the numpy Generator passed in. The result
goes through the same lazy exact validation as the 3-2 split planner.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import PlanningError
from .split import GridPlan
from .validate import LazyConstraints, validate_round


def rrt_grid(blocked: np.ndarray, start, goal, rng: np.random.Generator, iterations: int = 20000,
             goal_bias: float = 0.1, step: str = "axis", forbidden5=()):
    """Grid path (L, d) from start to goal (grid indices), or None. Returns (path, iterations used)."""
    shape = np.array(blocked.shape, dtype=np.int64)
    d = len(shape)
    start = np.asarray(start, dtype=np.int64)
    goal = np.asarray(goal, dtype=np.int64)
    strides = np.array([int(np.prod(shape[i + 1:])) for i in range(d)], dtype=np.int64)
    flat_blocked = blocked.reshape(-1)
    sid, gid = int(start @ strides), int(goal @ strides)
    if sid == gid:
        return start[None].copy(), 0
    forb = set()
    for a, b in forbidden5:
        forb.add((int(a), int(b)))
        forb.add((int(b), int(a)))
    cap = min(iterations + 1, int(np.prod(shape)))
    nodes = np.empty((cap, d), dtype=np.int64)
    nodesf = np.empty((cap, d), dtype=np.float64)
    ids = np.empty(cap, dtype=np.int64)
    parent = np.empty(cap, dtype=np.int64)
    in_tree = {sid: 0}
    nodes[0] = start; nodesf[0] = start; ids[0] = sid; parent[0] = -1
    n = 1
    block = 4096
    for it0 in range(0, iterations, block):
        m = min(block, iterations - it0)
        use_goal = rng.random(m) < goal_bias
        samples = rng.integers(0, shape, size=(m, d))
        ties = rng.random((m, d)) * 1e-3
        for j in range(m):
            tgt = goal if use_goal[j] else samples[j]
            diff2 = nodesf[:n] - tgt
            near = int(np.argmin(np.einsum("ij,ij->i", diff2, diff2)))
            delta = tgt - nodes[near]
            if not delta.any():
                continue
            if step == "axis":
                k = int(np.argmax(np.abs(delta) + ties[j]))
                new = nodes[near].copy()
                new[k] += 1 if delta[k] > 0 else -1
            else:
                new = nodes[near] + np.sign(delta)
            fid = int(new @ strides)
            if fid in in_tree or flat_blocked[fid]:
                continue
            if forb and (int(ids[near]), fid) in forb:
                continue
            nodes[n] = new; nodesf[n] = new; ids[n] = fid; parent[n] = near
            in_tree[fid] = n
            n += 1
            if fid == gid:
                out = [n - 1]
                while parent[out[-1]] >= 0:
                    out.append(int(parent[out[-1]]))
                return nodes[out[::-1]].copy(), it0 + j + 1
            if n >= cap:
                return None, it0 + j + 1
    return None, iterations


def plan_rrt(cspace, checker, start, goal, options: dict, rng: np.random.Generator, where: str = "scene") -> GridPlan:
    grid = cspace.grid
    lazy = LazyConstraints(cspace.blocked)
    step = np.radians(float(options["check_step_deg"]))
    tm = {"rrt": 0.0, "validate": 0.0}
    info = {"iterations": []}
    for rnd in range(1, int(options["max_rounds"]) + 1):
        t = time.perf_counter()
        path, used = rrt_grid(lazy.blocked, start.index, goal.index, rng, int(options["rrt_iterations"]),
                              float(options["rrt_goal_bias"]), options["rrt_step"], lazy.edges5)
        tm["rrt"] += time.perf_counter() - t
        info["iterations"].append(used)
        if path is None:
            raise PlanningError(f"{where}: RRT found no path within {options['rrt_iterations']} iterations "
                                f"(options.rrt_iterations)")
        qs, bad = validate_round(checker, grid, path, start, goal, step, lazy, tm, where)
        if not bad:
            return GridPlan(path, qs, rnd, tm, info)
    raise PlanningError(f"{where}: no exactly collision-free RRT path within {options['max_rounds']} rounds "
                        f"(options.max_rounds)")
