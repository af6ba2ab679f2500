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

import numpy as np

from ..clock import StageClock
from ..errors import PlannerUnsuitable, PlanningError
from ..settings import SplitSettings
from .astar import merge_straight_runs, point_values, search_joints123
from .problem import PlanningProblem
from .result import PlanResult
from .validate import LazyConstraints, merged_path, validate_round
from .wrist import match_wrist

STAGES = ("astar", "wrist", "validate")      # what its clock reports


class _Step2:
    """Step 2 across rounds: the surrogate values, the points removed from it and the
    (q1,q2,q3) edges forbidden to it."""

    def __init__(self, cspace, lazy: LazyConstraints, start, goal, settings: SplitSettings, n45: int):
        self.lazy, self.n45 = lazy, n45
        self.s3, self.g3 = tuple(start.index[:3]), tuple(goal.index[:3])
        self.e1, self.e2, self.qnum = settings.e1, settings.e2, settings.qnum_std
        self.excluded: set[int] = set()
        self.forb3: set[tuple[int, int]] = set()
        self.quick3: set[tuple[int, int]] = set()      # forbidden after a single failure
        self.fails3: dict[tuple[int, int], int] = {}
        self.need = 1                                  # failures that forbid a (q1,q2,q3) edge
        self.relaxed = False                           # qnum_std given up
        self.sur, self.dead = point_values(lazy.blocked, cspace.base)
        self.n_vert = 0

    def _search(self):
        return search_joints123(self.sur, self.s3, self.g3, self.e1, self.e2, self.qnum, self.n45, self.excluded,
                                self.forb3, dead=self.dead)

    def path(self):
        """The next (q1,q2,q3) path, or None."""
        lazy = self.lazy
        for idx in lazy.log[self.n_vert:]:          # newly blocked wrist pairs raise their point's value
            self.sur[idx[:3]] += 1
            self.dead[idx[:3]] = lazy.blocked[idx[:3]].all()
        self.n_vert = lazy.n_vertices
        path3 = self._search()
        if path3 is None and self.quick3:
            self.forb3 -= {k for k in self.quick3 if self.fails3[k] < 3}
            self.quick3.clear()
            self.need = 3
            path3 = self._search()
        if path3 is None and not self.relaxed:
            self.relaxed = True
            self.qnum = self.n45 - 1
            path3 = self._search()
        return path3

    def blame(self, blame) -> None:
        """A wrist dead end: remove the blamed point, or forbid the blamed edge."""
        kind, what = blame
        if kind == "cell":
            self.excluded.add(what)
        else:
            self.forb3.add(what)

    def failed_edges(self, grid, path5, bad) -> None:
        """Count exact failures on the (q1,q2,q3) edges under the bad 5-D edges."""
        c3 = np.ravel_multi_index(tuple(path5[:, :3].T), grid.shape[:3])
        for i, j in bad:
            a, b = int(c3[i]), int(c3[j])
            if a == b:
                continue
            key = (min(a, b), max(a, b))
            self.fails3[key] = self.fails3.get(key, 0) + 1
            if self.fails3[key] >= self.need and key not in self.forb3:
                self.forb3.add(key)
                if self.need == 1:
                    self.quick3.add(key)


def solve(problem: PlanningProblem, settings: SplitSettings) -> PlanResult:
    """Raises PlanningError with a one-line reason."""
    where, cspace = problem.where, problem.grid_cspace("3-2 split")
    grid = cspace.grid
    if len(grid.shape) < 4:
        raise PlannerUnsuitable(f"{where}: the 3-2 split needs at least 4 joints (3, then the wrist); this arm has "
                            f"{len(grid.shape)}: choose another --planner")
    lazy = LazyConstraints(cspace.blocked)
    n45 = int(np.prod(grid.shape[3:], dtype=np.int64))      # wrist values per (q1,q2,q3) point
    clock = StageClock(problem.checker, stages=STAGES)
    with clock.stage("astar"):
        step2 = _Step2(cspace, lazy, problem.start, problem.goal, settings, n45)
    info = {"wrist_methods": [], "relaxed_qnum_std": False}
    ws, wg = problem.start.index[3:], problem.goal.index[3:]
    for rnd in range(1, settings.validation_rounds + 1):
        with clock.stage("astar"):
            path3 = step2.path()
        info["relaxed_qnum_std"] = step2.relaxed
        if path3 is None:
            msg = ("start and goal are not connected through free grid points of joints 1-3"
                   if rnd == 1 else f"no path left after {rnd - 1} rounds of exact validation")
            raise PlanningError(f"{where}: {msg} (step {grid.step_deg:g} deg)")
        with clock.stage("wrist"):
            wr = match_wrist(lazy.blocked, path3, ws, wg, settings.wrist_clearance, lazy.edges5)
        info["wrist_methods"].append(wr.method)
        if wr.path is None:
            step2.blame(wr.blame)
            continue
        path5 = wr.path
        qs, off, bad = validate_round(problem, path5, lazy, clock)
        if not bad:
            keep = merge_straight_runs(path5, step2.sur) if settings.merge_runs else np.arange(len(path5))
            qs, certs = merged_path(qs, lazy.certs, keep, off, len(path5))
            info.update(unmerged_points=int(len(path5)), excluded_cells=len(step2.excluded),
                        forbidden_edges3=len(step2.forb3))
            return PlanResult(qs, path5[keep], rnd, clock.stop(), info, certs)
        step2.failed_edges(grid, path5, bad)
    raise PlanningError(f"{where}: no exactly collision-free path within {settings.validation_rounds} rounds "
                        f"(options.max_rounds)")
