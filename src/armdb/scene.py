"""Scene files: obstacles (sphere, box, cylinder), start, goal, options."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Obstacle:
    """One obstacle in metres. Cylinder axis along world z; ``center`` is the body centre.

    kind: "sphere" (radius), "box" (size = full edges), "cylinder" (radius, height).
    """

    kind: str
    center: np.ndarray
    radius: float = 0.0
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))
    height: float = 0.0

    def arrays(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(kind code, 4x4 pose, size triple) in the geometry convention of robot.Geometry."""
        from .robot import BOX, CYLINDER, SPHERE
        T = np.eye(4)
        T[:3, 3] = self.center
        if self.kind == "sphere":
            return SPHERE, T, np.array([self.radius, 0.0, 0.0])
        if self.kind == "box":
            return BOX, T, np.asarray(self.size, dtype=np.float64)
        return CYLINDER, T, np.array([self.radius, self.height, 0.0])
