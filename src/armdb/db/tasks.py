"""What a build task computes, on plain data (the C++ core does the work): every
configuration of one q1 index (``raster_task``, the default scheme) or the collision sets
of a chunk of voxels (``voxel_sets``, the paper's voxel-centric schemes). The in-process
build (build.py) and the Dask workers (distributed.py) both call these."""

from __future__ import annotations

import numpy as np

from .. import _core
from ..grid import JointGrid, VoxelGrid
from ..model.compile import build_chain

SCHEMES = {"raster": None, "1-23-45": 0, "1-234-5": 1, "brute": 2}


def raster_task(robot, grid: JointGrid, voxels: VoxelGrid, i1: int) -> dict:
    """One independent task: every configuration with q1 index i1 (local CSRs + SCQD slice),
    with the robot's chain for this voxel edge (model.compile.build_chain, made once)."""
    return _core.raster_task(build_chain(robot, voxels.edge), grid.core, voxels.core, int(i1))


def voxel_sets(robot, grid: JointGrid, voxels: VoxelGrid, voxel_ids, scheme: str) -> dict:
    """Voxel-centric collision sets of the given voxels with one of the paper's schemes."""
    return _core.voxel_task(build_chain(robot, voxels.edge), grid.core, voxels.core,
                            np.asarray(voxel_ids, dtype=np.int64), SCHEMES[scheme])
