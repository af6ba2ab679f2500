"""What a build task computes, on plain data (the C++ core does the work): every
configuration of one q1 index, or of one q2 index of the stored q1 slice (``raster_task``,
the default scheme, cut into tasks by a ``Layout``), or the collision sets of a chunk of
voxels (``voxel_sets``, the paper's voxel-centric schemes). The in-process build (build.py)
and the Dask workers (distributed.py) both call these."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _core
from ..grid import JointGrid, VoxelGrid
from ..errors import DatabaseError
from ..model.compile import build_chain
from .symmetry import scqd_q1_invariant, slice_applies

SCHEMES = {"raster": None, "1-23-45": 0, "1-234-5": 1, "brute": 2}


def raster_task(robot, grid: JointGrid, voxels: VoxelGrid, i1: int, chain=None, cancel=None, q2=(0, -1),
                self: bool = True, compact: bool = False) -> dict:
    """One independent task: every configuration with q1 index i1 and q2 index in
    q2 = [lo, hi) (hi -1: all) - local CSRs over all voxels (full-grid ids) and, when
    ``self``, the SCQD flags of those configurations. ``cancel`` (a _core.Cancel): set it
    from another thread to make the task raise _core.Cancelled. ``compact``: each CSR as its
    non-empty rows (``_rows``, ``_starts``, and ``n_rows``) instead of the dense ``_indptr``.
    ``chain``: default the robot's chain for this voxel edge (model.compile.build_chain)."""
    chain = chain or build_chain(robot, voxels.edge)
    return _core.raster_task(chain, grid.core, voxels.core, int(i1), tuple(int(x) for x in q2), self, cancel, compact)


def self_task(robot, grid: JointGrid, i1: int, chain=None, cancel=None, q2=(0, -1)) -> np.ndarray:
    """SCQD flags (uint8, C order) of the configurations with q1 index i1, q2 index in q2
    (``chain``: default the robot's)."""
    chain = chain or robot.chain
    return _core.self_task(chain, grid.core, int(i1), tuple(int(x) for x in q2), cancel)


def voxel_sets(robot, grid: JointGrid, voxels: VoxelGrid, voxel_ids, scheme: str, chain=None, cancel=None) -> dict:
    """Voxel-centric collision sets of the given voxels with one of the paper's schemes."""
    chain = chain or build_chain(robot, voxels.edge)
    return _core.voxel_task(chain, grid.core, voxels.core, np.asarray(voxel_ids, dtype=np.int64), SCHEMES[scheme],
                            cancel=cancel)


LAYOUTS = ("full", "q1-slice")


@dataclass(frozen=True)
class Layout:
    """How a raster build stores the OCQD and cuts its work into tasks.

    "full": the OCQD of every configuration; task i is q1 index i.
    "q1-slice": only the configurations with q1 index ``slice`` (symmetry.py), their ids
    local to the slice (C order over q2..qn); task t is q2 index t of that slice. The SCQD
    is stored for the slice alone when ``scqd_invariant``, else per configuration, task t
    then computing the flags of q2 index t at every q1.
    """

    kind: str = "full"
    slice: int = 0
    scqd_invariant: bool = False

    @classmethod
    def choose(cls, kind: str, robot, grid: JointGrid, slice_index: int | None = None) -> "Layout":
        if kind not in LAYOUTS:
            raise DatabaseError(f"--layout must be one of {', '.join(LAYOUTS)}, got {kind!r}")
        if kind == "full":
            return cls()
        ok, why = slice_applies(robot)
        if not ok:
            raise DatabaseError(f"--layout q1-slice does not apply to this robot: {why}; use --layout full")
        s = grid.shape[0] // 2 if slice_index is None else int(slice_index)
        if not 0 <= s < grid.shape[0]:
            raise DatabaseError(f"the q1 slice index must be in 0..{grid.shape[0] - 1}, got {s}")
        return cls(kind, s, scqd_q1_invariant(robot)[0])

    @property
    def sliced(self) -> bool:
        return self.kind == "q1-slice"

    @property
    def task_axis(self) -> str:
        """Which joint's index a task is: "q1" (full) or "q2" (of the slice)."""
        return "q2" if self.sliced else "q1"

    def n_tasks(self, grid: JointGrid) -> int:
        return grid.shape[1] if self.sliced else grid.shape[0]

    def ids_below(self, grid: JointGrid) -> tuple[int, int]:
        """Bounds of the layer23 and layer45 ids a file of this layout holds."""
        k = 1 if self.sliced else 0
        return math.prod(grid.shape[k:3]), math.prod(grid.shape[k:])

    def scqd_shape(self, grid: JointGrid) -> tuple[int, ...]:
        """Shape of the stored SCQD."""
        return grid.shape[1:] if self.sliced and self.scqd_invariant else grid.shape

    def self_size(self, grid: JointGrid) -> int:
        """SCQD flags in one task's result."""
        per = math.prod(grid.shape[1:])
        if not self.sliced:
            return per
        return per // grid.shape[1] * (1 if self.scqd_invariant else grid.shape[0])

    def run(self, robot, grid: JointGrid, voxels: VoxelGrid, t: int, chain=None, cancel=None,
            compact: bool = False) -> dict:
        """Task t's result: local CSRs over all voxels (this layout's ids) and its SCQD flags
        (``compact``: see raster_task)."""
        if not self.sliced:
            return raster_task(robot, grid, voxels, t, chain, cancel, compact=compact)
        chain = chain or build_chain(robot, voxels.edge)
        part = raster_task(robot, grid, voxels, self.slice, chain, cancel, q2=(t, t + 1), compact=compact)
        n23, n45 = self.ids_below(grid)
        part["layer23_ids"] -= np.uint32(self.slice * n23)
        part["layer45_ids"] -= np.uint32(self.slice * n45)
        if not self.scqd_invariant:
            part["self"] = np.concatenate([part["self"] if k == self.slice else
                                           self_task(robot, grid, k, chain, cancel, (t, t + 1))
                                           for k in range(grid.shape[0])])
        return part

    def assemble_scqd(self, grid: JointGrid, selfs: list) -> np.ndarray:
        """The stored SCQD (bool, C order, flat) from the tasks' flags, in task order."""
        if self.sliced and not self.scqd_invariant:
            n1 = grid.shape[0]
            return np.stack([np.asarray(x, dtype=bool).reshape(n1, -1) for x in selfs], axis=1).ravel()
        return np.concatenate([np.asarray(x, dtype=bool).ravel() for x in selfs])

    def attrs(self, grid: JointGrid) -> dict:
        """Root attributes of a database file of this layout (store.py)."""
        if not self.sliced:
            return {"layout": self.kind}
        return {"layout": self.kind, "q1_slice": int(self.slice), "q1_slice_deg": float(grid.values_deg[0][self.slice]),
                "scqd_layout": "slice" if self.scqd_invariant else "full"}

    @classmethod
    def from_attrs(cls, attrs) -> "Layout":
        kind = attrs.get("layout", "full")
        kind = kind.decode() if isinstance(kind, bytes) else str(kind)
        if kind != "q1-slice":
            return cls(kind)
        sc = attrs.get("scqd_layout", "full")
        sc = sc.decode() if isinstance(sc, bytes) else str(sc)
        return cls(kind, int(attrs.get("q1_slice", -1)), sc == "slice")
