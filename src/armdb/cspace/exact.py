"""Exact collision checks on the real geometry (FCL in the C++ core).

``Checker(robot, obstacles)`` answers, for a batch of configurations (N, n) in rad:
  collides(q)      -> bool (N,): contact with an obstacle, between non-adjacent links, or
                      any link below the floor z = 0
  obstacle_hits(q) -> bool (N,): contact with an obstacle only
  self_hits(q)     -> bool (N,): self-collision or floor only
  clearance(q)     -> float (N,): smallest distance between a link and an obstacle (m)
  axis_distance(q) -> float (N,): Eq. (1), sum over links and obstacles of the distance
                      between the link's axis segment and the obstacle (exact, analytic:
                      FCL's capsule-box distance is off by millimetres in some poses)
Polylines are checked by armdb.plan.validate.path_collisions (one batched call).
"""

from __future__ import annotations

import numpy as np

from .. import _core
from ..model.robot import RobotModel


def make_chain(robot: RobotModel):
    """The robot's compiled chain (made once per model)."""
    return robot.chain


class Checker:
    def __init__(self, robot: RobotModel, obstacles=(), threads: int = 0):
        self.robot = robot
        self.chain = robot.chain
        arr = [o.arrays() for o in obstacles]
        kinds = np.array([a[0] for a in arr], dtype=np.int32)
        poses = np.array([a[1] for a in arr], dtype=np.float64).reshape(-1, 4, 4)
        sizes = np.array([a[2] for a in arr], dtype=np.float64).reshape(-1, 3)
        self.obstacles = _core.Obstacles(kinds, poses, sizes)
        self.threads = threads
        self.n_checks = 0

    def _q(self, q):
        q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=np.float64)))
        if q.shape[-1] != self.robot.dof:
            raise ValueError(f"configurations need {self.robot.dof} joints, got shape {q.shape}")
        self.n_checks += len(q)
        return q

    def collides(self, q) -> np.ndarray:
        return _core.check_all(self.chain, self.obstacles, self._q(q), self.threads)

    def obstacle_hits(self, q) -> np.ndarray:
        return _core.check_obstacles(self.chain, self.obstacles, self._q(q), self.threads)

    def self_hits(self, q) -> np.ndarray:
        return _core.check_self(self.chain, self._q(q), self.threads)

    def clearance(self, q) -> np.ndarray:
        return _core.clearance(self.chain, self.obstacles, self._q(q), self.threads)

    def axis_distance(self, q) -> np.ndarray:
        return _core.axis_distance(self.chain, self.obstacles, self._q(q), self.threads)
