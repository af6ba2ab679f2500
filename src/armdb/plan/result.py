"""What every planner returns (``solve(problem, settings) -> PlanResult``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..clock import StageClock


@dataclass
class PlanResult:
    qs: np.ndarray                     # (N, n) the validated polyline (rad), exact start and goal included
    grid_path: np.ndarray              # (L, n) grid indices of its grid points ((0, n) off the grid)
    rounds: int                        # search + validation rounds used
    clock: StageClock                  # seconds and exact checks per stage of the planner
    info: dict = field(default_factory=dict)
