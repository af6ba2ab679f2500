"""Baseline: the paper's Algorithm 2, an RRT over the same 5-D joint grid and CSpace.

The tree holds grid configurations. Each iteration samples a grid configuration (the goal
with probability ``goal_bias``), takes the tree node nearest to it (Euclidean in grid
steps) and expands one grid step toward it: along the joint with the largest difference
(``move="axis"``, the moves of the paper's Table 5) or along every joint that differs
(``move="diagonal"``). A free configuration not yet in the tree is added; reaching the goal
returns the tree path. Randomness only through the numpy Generator passed in (it seeds the
C++ loop). The result goes through the same lazy exact validation as the 3-2 split planner.
"""

from __future__ import annotations

import numpy as np

from .. import _core
from ..clock import StageClock
from ..errors import PlanningError
from ..settings import RRTSettings
from .problem import PlanningProblem
from .result import PlanResult
from .validate import LazyConstraints, id_pairs, validate_round

STAGES = ("rrt", "validate")                 # what its clock reports


def rrt_grid(blocked: np.ndarray, start, goal, rng: np.random.Generator, iterations: int = 20000,
             goal_bias: float = 0.1, step: str = "axis", forbidden5=()):
    """Grid path (L, d) from start to goal (grid indices), or None. Returns (path, iterations used).

    The loop runs in C++ (``armdb._core.rrt_grid``, exact nearest neighbour by KD-trees,
    ties to the oldest node), seeded by one draw from ``rng``; forbidden5: pairs of flat ids
    not to join.
    """
    if step not in ("axis", "diagonal"):
        raise ValueError(f"step must be 'axis' or 'diagonal', got {step!r}")
    seed = int(rng.integers(0, 2**63 - 1))
    ids, used, _ = _core.rrt_grid(np.ascontiguousarray(blocked, dtype=bool), [int(x) for x in start],
                                  [int(x) for x in goal], seed, int(iterations), float(goal_bias),
                                  step == "axis", id_pairs(forbidden5))
    if ids is None:
        return None, int(used)
    return np.stack(np.unravel_index(ids, blocked.shape), axis=-1).astype(np.int64), int(used)


def default_iterations(n_configurations: int) -> int:
    """The default cap per round: one expansion attempt per 25 grid configurations, at least
    20,000 (the goal-biased RRT needs about 100 at step 20; finer grids need more)."""
    return max(20000, int(n_configurations) // 25)


def solve(problem: PlanningProblem, settings: RRTSettings) -> PlanResult:
    """Raises PlanningError with a one-line reason."""
    where, cspace = problem.where, problem.grid_cspace("grid RRT")
    rng = np.random.default_rng(problem.seed)
    lazy = LazyConstraints(cspace.blocked)
    cap = default_iterations(cspace.grid.size) if settings.iterations is None else settings.iterations
    clock = StageClock(problem.checker, stages=STAGES)
    info = {"iterations": []}
    for rnd in range(1, settings.validation_rounds + 1):
        with clock.stage("rrt"):
            path, used = rrt_grid(lazy.blocked, problem.start.index, problem.goal.index, rng, cap,
                                  settings.goal_bias, settings.move, lazy.edges5)
        info["iterations"].append(used)
        if path is None:
            raise PlanningError(f"{where}: RRT found no path within {cap} iterations (options.rrt_iterations)")
        qs, _, bad = validate_round(problem, path, lazy, clock)
        if not bad:
            return PlanResult(qs, path, rnd, clock.stop(), info, lazy.certs)
    raise PlanningError(f"{where}: no exactly collision-free RRT path within {settings.validation_rounds} rounds "
                        f"(options.max_rounds)")
