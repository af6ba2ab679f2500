"""Per-scene OCQD extraction -> CSpace (the scene's blocked 5-D grid)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..grid import JointGrid, VoxelGrid


@dataclass(frozen=True)
class CSpace:
    """The scene's configuration space on the joint grid.

    blocked[i1, ..., i5] is True when grid configuration (i1..i5) collides with a scene
    obstacle (by the database's voxel occupancy) or with itself / the floor (SCQD).
    base (same shape, or None when unknown): the part of ``blocked`` that holds whatever
    the obstacles - the SCQD, and joint-limit points when they are avoided. Step 2's
    surrogate values count only what the obstacles add. Planners only ask this object;
    they never see voxels or HDF5.
    """

    grid: JointGrid
    blocked: np.ndarray
    base: np.ndarray | None = None
    voxels: VoxelGrid | None = None
    occupied: object = None     # the obstacles' voxel ids, or a function that gives them
    timings: dict = field(default_factory=dict)

    @property
    def obstacle_voxels(self) -> np.ndarray:
        """Sorted ids of the voxels the scene's obstacles meet (computed on first use when
        the extraction did not need them)."""
        v = self.occupied
        if v is None:
            return np.zeros(0, dtype=np.int64)
        if callable(v):
            v = v()
            object.__setattr__(self, "occupied", v)
        return v
