"""The two-stage 3-2 split planner: Step 2 (joints 1-3) + Step 3 (joints 4-5; for other
arms every joint after the third) + lazy exact validation, in bounded rounds.

Each round: A* over joints 1-3 on the surrogate values, wrist matching along its path,
then every edge of the resulting path is checked against the real geometry. A colliding
edge is forbidden (a colliding grid configuration blocked) and the round repeats; the
wrist matching avoids forbidden edges, and the (q1,q2,q3) edge under a colliding edge is
forbidden to Step 2 itself: at once while Step 2 still finds a route without such edges
(a collision of links 1-3 fails every wrist variant, and trying them one by one cost up
to 25 rounds), and after three failing wrist variants once it does not. A wrist dead
end removes the blamed (q1,q2,q3) point from Step 2. If Step 2 finds nothing under
``qnum_std`` it tries once more with every point that has a free wrist pair allowed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import PlanningError
from .astar import merge_straight_runs, point_values, search_joints123
from .validate import LazyConstraints, assemble, validate_round
from .wrist import match_wrist


@dataclass
class GridPlan:
    path5: np.ndarray                  # (L, dof) grid indices, merged
    qs: np.ndarray                     # the validated polyline (rad), exact ends included
    rounds: int
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)


def plan_split(cspace, checker, start, goal, options: dict, where: str = "scene") -> GridPlan:
    """start, goal: EndpointChoice (exact q and grid index). Raises PlanningError."""
    grid = cspace.grid
    lazy = LazyConstraints(cspace.blocked)
    if len(grid.shape) < 4:
        raise PlanningError(f"{where}: the 3-2 split needs at least 4 joints (3, then the wrist); this arm has "
                            f"{len(grid.shape)}: use the rrt planner")
    n45 = int(np.prod(grid.shape[3:], dtype=np.int64))      # wrist values per (q1,q2,q3) point
    e1, e2 = float(options["e1"]), float(options["e2"])
    qnum = options["qnum_std"]
    cap = float(options["wrist_clearance"])
    step = np.radians(float(options["check_step_deg"]))
    tm = {"astar": 0.0, "wrist": 0.0, "validate": 0.0}
    info = {"wrist_methods": [], "relaxed_qnum_std": False}
    s3, g3 = tuple(start.index[:3]), tuple(goal.index[:3])
    ws, wg = start.index[3:], goal.index[3:]
    excluded: set[int] = set()
    forb3: set[tuple[int, int]] = set()
    quick3: set[tuple[int, int]] = set()      # forbidden after a single failure
    fails3: dict[tuple[int, int], int] = {}
    need = 1                                  # failures that forbid a (q1,q2,q3) edge
    t = time.perf_counter()
    sur, dead = point_values(lazy.blocked, cspace.base)
    tm["astar"] += time.perf_counter() - t
    n_vert = 0
    for rnd in range(1, int(options["max_rounds"]) + 1):
        t = time.perf_counter()
        for idx in lazy.log[n_vert:]:          # newly blocked wrist pairs raise their point's value
            sur[idx[:3]] += 1
            dead[idx[:3]] = lazy.blocked[idx[:3]].all()
        n_vert = lazy.n_vertices
        path3 = search_joints123(sur, s3, g3, e1, e2, qnum, n45, excluded, forb3, dead=dead)
        if path3 is None and quick3:
            forb3 -= {k for k in quick3 if fails3[k] < 3}
            quick3.clear()
            need = 3
            path3 = search_joints123(sur, s3, g3, e1, e2, qnum, n45, excluded, forb3, dead=dead)
        if path3 is None and not info["relaxed_qnum_std"]:
            info["relaxed_qnum_std"] = True
            qnum = n45 - 1
            path3 = search_joints123(sur, s3, g3, e1, e2, qnum, n45, excluded, forb3, dead=dead)
        tm["astar"] += time.perf_counter() - t
        if path3 is None:
            msg = ("start and goal are not connected through free grid points of joints 1-3"
                   if rnd == 1 else f"no path left after {rnd - 1} rounds of exact validation")
            raise PlanningError(f"{where}: {msg} (step {grid.step_deg:g} deg)")
        t = time.perf_counter()
        wr = match_wrist(lazy.blocked, path3, ws, wg, cap, lazy.edges5)
        tm["wrist"] += time.perf_counter() - t
        info["wrist_methods"].append(wr.method)
        if wr.path is None:
            kind, what = wr.blame
            if kind == "cell":
                excluded.add(what)
            else:
                forb3.add(what)
            continue
        path5 = wr.path
        qs, bad = validate_round(checker, grid, path5, start, goal, step, lazy, tm, where)
        if not bad:
            keep = merge_straight_runs(path5, sur) if options["merge_runs"] else np.arange(len(path5))
            qs, _ = assemble(grid, path5[keep], start.q, goal.q)
            info["unmerged_points"] = int(len(path5))
            info.update(excluded_cells=len(excluded), forbidden_edges3=len(forb3))
            return GridPlan(path5[keep], qs, rnd, tm, info)
        c3 = np.ravel_multi_index(tuple(path5[:, :3].T), grid.shape[:3])
        for i, j in bad:
            a, b = int(c3[i]), int(c3[j])
            if a != b:
                key = (min(a, b), max(a, b))
                fails3[key] = fails3.get(key, 0) + 1
                if fails3[key] >= need and key not in forb3:
                    forb3.add(key)
                    if need == 1:
                        quick3.add(key)
    raise PlanningError(f"{where}: no exactly collision-free path within {options['max_rounds']} rounds "
                        f"(options.max_rounds)")
