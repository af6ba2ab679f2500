"""Incremental extraction for an open database whose scene changes (moving obstacles).

The state holds, per voxel, how many obstacles meet it, and per grid configuration how many
occupied voxels' rows name it (layer45: the full grid id; layer23: the (q1, q2, q3) id); a
configuration is blocked when a count is positive or the SCQD holds it. A new scene
re-voxelizes only the obstacles that are not in the last one (an obstacle is the same when
its kind, pose, size, margin and mesh or cloud object are), and reads only the rows of the
voxels that became free or occupied: the counts go down or up by one per id
(``ChunkCache.count``), or, when more voxels changed than are occupied now, the counts
start afresh from the occupied voxels. The blocked grid is then the one a full extraction gives.
"""

from __future__ import annotations

import time

import numpy as np

from ..cspace.cspace import CSpace
from ..errors import DatabaseError
from .store import bad_id

# the counts take 4 bytes a configuration: grids larger than this extract in full each time
MAX_CONFIGS = 50_000_000


def _key(shape) -> tuple:
    return (shape.kind, shape.pose.tobytes(), shape.size.tobytes(), float(shape.margin),
            id(shape.mesh), id(shape.cloud))


class LiveExtraction:
    def __init__(self, db):
        self.db = db
        n45, span = db.grid.size, db._span23
        self.span = span
        self.c45 = np.zeros(n45, dtype=np.int32)
        self.c23 = np.zeros(n45 // span, dtype=np.int32)
        self.scqd = np.ascontiguousarray(db.scqd.reshape(-1))
        self.blocked = self.scqd.copy()
        self.vcount = np.zeros(db.voxels.size, dtype=np.int32)
        self.occupied = np.zeros(0, dtype=np.int64)
        self.shapes: dict[tuple, tuple] = {}     # key -> (shape, voxel ids, multiplicity)

    def extract(self, obstacles) -> CSpace:
        t0 = time.perf_counter()
        want: dict[tuple, list] = {}
        for o in obstacles:
            s = o.shape
            k = _key(s)
            if k in want:
                want[k][1] += 1
            else:
                want[k] = [s, 1]
        changes = []                              # (voxel ids, change of their counts)
        for k, (s, ids, m) in list(self.shapes.items()):
            m_new = want[k][1] if k in want else 0
            if m_new != m:
                changes.append((ids, m_new - m))
            if m_new == 0:
                del self.shapes[k]
            else:
                self.shapes[k] = (s, ids, m_new)
        for k, (s, m) in want.items():
            if k not in self.shapes:
                ids = np.asarray(s.voxelize(self.db.voxels), dtype=np.int64)
                self.shapes[k] = (s, ids, m)
                changes.append((ids, m))
        t1 = time.perf_counter()
        removed, added = self._apply(changes)
        if removed.size or added.size:
            kept = np.delete(self.occupied, np.searchsorted(self.occupied, removed))   # sorted, disjoint
            occupied = np.insert(kept, np.searchsorted(kept, added), added)
            if removed.size + added.size <= occupied.size:
                self._count(removed, -1)
                self._count(added, +1)
            else:                                 # most of it changed: count afresh
                self.c45[:] = 0
                self.c23[:] = 0
                self.blocked[:] = self.scqd
                self._count(occupied, +1)
            self.occupied = occupied
        t2 = time.perf_counter()
        blocked = self.blocked.reshape(self.db.grid.shape).copy()
        t3 = time.perf_counter()
        return CSpace(self.db.grid, blocked, self.db.scqd, self.db.voxels, self.occupied.copy(),
                      {"voxelize": t1 - t0, "read": t2 - t1, "combine": t3 - t2})

    def _apply(self, changes) -> tuple[np.ndarray, np.ndarray]:
        """Apply the voxel count changes; the voxels that became free and those that became occupied."""
        if not changes:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        touched = np.sort(np.concatenate([ids for ids, _ in changes]))
        touched = touched[np.r_[True, touched[1:] != touched[:-1]]]     # unique (np.unique imports numpy.ma)
        was = self.vcount[touched] > 0
        for ids, d in changes:
            self.vcount[ids] += d                 # ids are unique within one obstacle
        now = self.vcount[touched] > 0
        return touched[was & ~now], touched[now & ~was]

    def _count(self, voxels: np.ndarray, delta: int) -> None:
        if not voxels.size:
            return
        for layer in ("layer45", "layer23"):
            cache, a, b = self.db._ready(layer, voxels)
            if not cache.count(a, b, delta, layer == "layer23", self.c45, self.c23, self.scqd, self.blocked):
                self.db._live = None              # counts partly updated: start over next time
                raise DatabaseError(f"{self.db.path}: {bad_id(layer)}")
            self.db._trim(cache, a, b)
