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
    obstacle_voxels: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    timings: dict = field(default_factory=dict)
