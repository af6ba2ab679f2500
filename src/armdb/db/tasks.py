"""What a build task computes, on plain data (the C++ core does the work): every
configuration of one q1 index (``raster_task``, the default scheme) or the collision sets
of a chunk of voxels (``voxel_sets``, the paper's voxel-centric schemes). The in-process
build (build.py) and the Dask workers (distributed.py) both call these."""

from __future__ import annotations

import numpy as np

from .. import _core
from ..cspace.exact import make_chain
from ..grid import JointGrid, VoxelGrid

SCHEMES = {"raster": None, "1-23-45": 0, "1-234-5": 1, "brute": 2}


def raster_task(robot, grid: JointGrid, voxels: VoxelGrid, i1: int, chain=None, cancel=None, q2=(0, -1),
                self: bool = True) -> dict:
    """One independent task: every configuration with q1 index i1 and q2 index in
    q2 = [lo, hi) (hi -1: all) - local CSRs over all voxels (full-grid ids) and, when
    ``self``, the SCQD flags of those configurations. ``cancel`` (a _core.Cancel): set it
    from another thread to make the task raise _core.Cancelled."""
    chain = chain or make_chain(robot)
    return _core.raster_task(chain, list(grid.values_rad), voxels.origin, voxels.edge, voxels.shape, int(i1),
                             voxels.morton, tuple(int(x) for x in q2), self, cancel)


def self_task(robot, grid: JointGrid, i1: int, chain=None, cancel=None, q2=(0, -1)) -> np.ndarray:
    """SCQD flags (uint8, C order) of the configurations with q1 index i1, q2 index in q2."""
    chain = chain or make_chain(robot)
    return _core.self_task(chain, list(grid.values_rad), int(i1), tuple(int(x) for x in q2), cancel)


def voxel_sets(robot, grid: JointGrid, voxels: VoxelGrid, voxel_ids, scheme: str, chain=None, cancel=None) -> dict:
    """Voxel-centric collision sets of the given voxels with one of the paper's schemes."""
    chain = chain or make_chain(robot)
    return _core.voxel_task(chain, list(grid.values_rad), voxels.origin, voxels.edge, voxels.shape,
                            np.asarray(voxel_ids, dtype=np.int64), SCHEMES[scheme], morton=voxels.morton,
                            cancel=cancel)
