"""Step 3: the wrist joints (joints 4-5 of the paper's arm; joints 4.. of any arm) along
the (q1,q2,q3) path.

At each path point k the wrist collision map M_k = blocked[c_k] (points) becomes a map of
squares by Eq. (5): the square between four neighbouring grid points collides when at
least 2 of its 4 corners collide. With m wrist joints the cells are m-cubes, colliding
when at least half of their 2^m corners do (Eq. (5) for m = 2). Except at the start and the
end, the cells of the previous, current and next points are Boolean-summed. A grid point's
Euclidean distance to the nearest obstacle cell (an exact distance transform of each
point's wrist grid, ``armdb._core.slice_edt``, where the corners of colliding cells and the
point's own colliding wrist values are the obstacles: ``armdb._core.wrist_obstacles``) rates it.

Greedy matching (the paper's rule): from the start's wrist, at each next point the wrist
keeps its value or moves to one of its 3^m - 1 neighbours (8 for the paper's arm);
candidates must be free at that point (hard), keep the goal's wrist reachable in the
points left, and not use an edge the exact validation rejected. Among them: the largest
distance to the nearest obstacle cell, capped at ``wrist_clearance`` (above it all are
equally safe); then the one nearest the goal's wrist; then staying.

When the greedy choice dead-ends, ``match_dp`` searches the stacked maps: a shortest
path over (point, wrist) whose moves advance one point (wrist moving <= 1 step per joint) or
stay at a point while the wrist moves one step (an extra waypoint, penalised). It finds a
matching whenever one exists; when none does it names the (q1,q2,q3) point (or edge) to
blame so that Step 2 can run again without it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core
from .validate import id_pairs


def clearance_maps(points: np.ndarray) -> np.ndarray:
    """(K, wrist grid) Euclidean distance (grid units) of each wrist point to the nearest
    obstacle of its path point: the corners of the Boolean-summed colliding cells and the
    point's own collisions; inf at a path point without any."""
    if points.ndim == 1:             # no wrist joints: nothing to choose
        return np.full(points.shape, np.inf)
    return _core.slice_edt(_core.wrist_obstacles(points))


@dataclass
class WristResult:
    path: np.ndarray | None        # (L, dof) grid indices, or None
    method: str                    # "greedy", "dp" or "failed"
    blame: tuple | None = None     # ("cell", flat 3-D id) or ("edge", (id_a, id_b)) when failed


def _c_args(maps, dist, w_start, w_goal, cap, cell_ids, forbidden5):
    K = len(maps)
    cells = np.zeros(K, dtype=np.int64) if cell_ids is None else np.asarray(cell_ids, dtype=np.int64)
    return (np.ascontiguousarray(maps, dtype=bool), np.ascontiguousarray(dist, dtype=np.float64),
            [int(x) for x in w_start], [int(x) for x in w_goal], float(cap), cells,
            id_pairs(forbidden5))


def match_greedy(maps, dist, w_start, w_goal, cap: float, cell_ids=None, forbidden5=()):
    """Greedy matching (the rule in the module docstring, in C++: ``armdb._core.wrist_greedy``):
    wrist indices (K, m) or None when it dead-ends. cell_ids: the path's flat (q1,q2,q3)
    ids, which with the wrist indices make the full-grid ids of ``forbidden5``."""
    return _core.wrist_greedy(*_c_args(maps, dist, w_start, w_goal, cap, cell_ids, forbidden5))


def match_dp(maps, dist, w_start, w_goal, cap: float, cell_ids=None, forbidden5=(), pause_cost: float = 1.0):
    """Shortest path over (point k, wrist) (in C++: ``armdb._core.wrist_dp``; the move
    costs are in cpp/search.h). Returns (list of (k, i4, i5, ...), None) or (None, blame_k),
    the largest k with a reachable state."""
    seq, kmax = _core.wrist_dp(*_c_args(maps, dist, w_start, w_goal, cap, cell_ids, forbidden5), float(pause_cost))
    if seq is None:
        return None, int(kmax)
    return [tuple(int(x) for x in row) for row in seq], None


def match_wrist(blocked: np.ndarray, path3: np.ndarray, w_start, w_goal, cap: float = 2.0,
                forbidden5=(), use_greedy: bool = True) -> WristResult:
    """Step 3 along a (q1,q2,q3) path (K, 3): full grid path (L >= K, dof) or the blame."""
    path3 = np.ascontiguousarray(path3, dtype=np.int64)
    K = len(path3)
    if use_greedy and blocked.ndim > 3:     # the maps, their clearance and the greedy matching in one core call
        path = _core.wrist_greedy_path(blocked, path3, [int(x) for x in w_start], [int(x) for x in w_goal],
                                       float(cap), id_pairs(forbidden5))
        if path is not None:
            return WristResult(path, "greedy")
    maps = blocked[tuple(path3.T)]                       # (K, n4, n5, ...)
    cell_ids = np.ravel_multi_index(tuple(path3.T), blocked.shape[:3])
    dist = clearance_maps(maps)
    if use_greedy and blocked.ndim == 3:
        w = match_greedy(maps, dist, w_start, w_goal, cap, cell_ids, forbidden5)
        if w is not None:
            return WristResult(np.column_stack([path3, w]), "greedy")
    seq, kmax = match_dp(maps, dist, w_start, w_goal, cap, cell_ids, forbidden5)
    if seq is not None:
        ks = np.array([s[0] for s in seq])
        ws = np.array([s[1:] for s in seq], dtype=np.int64).reshape(len(seq), -1)
        return WristResult(np.column_stack([path3[ks], ws]), "dp")
    # blame: the point that could not be entered from the wrist states reachable so far
    if kmax < K - 1:
        k = kmax + 1 if kmax + 1 <= K - 2 else kmax
    else:
        k = K - 2
    if 1 <= k <= K - 2:
        blame = ("cell", int(cell_ids[k]))
    else:
        a = min(max(kmax, 0), K - 2)
        blame = ("edge", (int(cell_ids[a]), int(cell_ids[a + 1])))
    return WristResult(None, "failed", blame)
