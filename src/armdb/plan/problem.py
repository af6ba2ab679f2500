"""What every planner is given: the joint space, start and goal, validity.

Like OMPL's problem definition plus space information: the joint space is the box
``lower``..``upper`` (rad); ``checker.collides(q (N, n)) -> bool (N,)`` says which
configurations are invalid, and a straight motion is checked at samples at most
``check_step_rad`` apart in every joint (armdb.plan.validate). Grid planners also get the
scene's ``cspace`` (the blocked joint grid); planners without one get None.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cspace.cspace import CSpace
from ..errors import PlannerUnsuitable, PlanningError
from .ik import EndpointChoice


@dataclass(frozen=True)
class PlanningProblem:
    lower: np.ndarray                  # (n,) joint limits (rad)
    upper: np.ndarray
    start: EndpointChoice              # Step 1's choices: exact q (and grid index with a grid)
    goal: EndpointChoice
    checker: object                    # validity: collides(q) -> bool, counts n_checks
    check_step_rad: float              # motion checks sample every joint at most this far apart
    cspace: CSpace | None = None       # the blocked joint grid, for grid planners
    seed: int = 0                      # the planner's randomness
    where: str = "scene"               # names the scene in error messages

    @property
    def dof(self) -> int:
        return len(self.lower)

    def grid_cspace(self, planner: str) -> CSpace:
        """The CSpace, for planners that search the grid."""
        if self.cspace is None:
            raise PlannerUnsuitable(f"{self.where}: the {planner} searches the joint grid; it needs a database")
        return self.cspace
