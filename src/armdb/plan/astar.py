"""Step 2: search over joints 1-3 with the improved A* of the paper (Eq. 2-4, Algorithm 1).

Every (q1,q2,q3) grid point carries a surrogate value: the number of its (q4,q5) pairs
that the scene's obstacles block (the OCQD subset, and what exact validation found since);
0 for points the extraction does not list, as in the paper. Pairs blocked whatever the
obstacles (self-collision and floor, the SCQD; every point has at least 10 at step 20)
are not counted: counted, no point would have value 0. Points whose value exceeds
``qnum_std`` are excluded (Algorithm 1, lines 2-4), and so are points with no free (q4,q5)
pair at all. The search runs on the 26-connected 3-D grid and minimises, over paths from
start to goal,

    F = e1 * (G + H) + e2 * Steps                                              (Eq. 4)

with G the surrogate values summed over the points entered, Steps the path length in grid
steps (1, sqrt 2 or sqrt 3 per move), and the A* look-ahead H: a lower bound of what is
still to come, e2 times the 3-D octile distance to the goal plus e1 times the smallest
value among the points that may be entered times the Chebyshev distance (consistent, so
the path found is the F-optimum). ``method="astar"`` (default) is that search in C++,
the points it may enter picked there too (``armdb._core.astar_points``);
``method="dijkstra"`` hands the same weighted 26-neighbour graph, its points picked by
``allowed_cells``, to SciPy's Dijkstra (no heuristic) and gives the same optimum - the
tests hold one against the other and against a brute-force search.

Straight runs: consecutive moves in the same direction whose intermediate points have
surrogate value 0 are merged into one segment (``merge_straight_runs``).
"""

from __future__ import annotations

import itertools
import math
from functools import lru_cache

import numpy as np

from .. import _core
from .validate import id_pairs

OFFSETS3 = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)], dtype=np.int64)


def point_values(blocked: np.ndarray, base: np.ndarray | None = None):
    """(surrogate values int32, dead bool), both over (q1,q2,q3), in one pass (C++): the
    colliding (q4,q5) pairs of each point (with ``base``, the pairs blocked whatever the
    obstacles, only those of blocked & ~base), and the points with no free pair."""
    return _core.point_counts(blocked, base)


@lru_cache(maxsize=8)
def neighbour_graph(shape3: tuple[int, int, int]):
    """CSR structure of the 26-connected grid: (indptr, dst, src, step length), by source id."""
    n = int(np.prod(shape3))
    idx = np.stack(np.unravel_index(np.arange(n), shape3), axis=-1)          # (n, 3)
    nb = idx[:, None, :] + OFFSETS3[None]                                    # (n, 26, 3)
    ok = np.all((nb >= 0) & (nb < np.array(shape3)), axis=-1)
    src = np.repeat(np.arange(n), 26).reshape(n, 26)[ok]
    dst = np.ravel_multi_index(tuple(nb[ok].T), shape3)
    length = np.sqrt(np.abs(OFFSETS3).sum(axis=1))[np.nonzero(ok)[1]]
    indptr = np.concatenate([[0], np.cumsum(ok.sum(axis=1))])
    for a in (indptr, dst, src, length):
        a.setflags(write=False)
    return indptr, dst, src, length


def default_qnum_std(n45: int) -> int:
    return n45 // 2


def allowed_cells(surrogate: np.ndarray, n45: int, qnum_std, excluded=(), dead=None) -> np.ndarray:
    """bool over (q1,q2,q3): may the search enter this point? dead: points with no free
    (q4,q5) pair (default: those whose surrogate value counts all n45 pairs)."""
    q = default_qnum_std(n45) if qnum_std is None else qnum_std
    ok = (surrogate <= q) & ((surrogate < n45) if dead is None else ~dead)
    if len(excluded):
        ok.reshape(-1)[np.asarray(list(excluded), dtype=np.int64)] = False
    return ok


def path_cost(path3, surrogate, e1: float, e2: float) -> float:
    """F of a path (K, 3) of grid indices: e1 * G + e2 * Steps (start point not counted)."""
    p = np.asarray(path3)
    if len(p) < 2:
        return 0.0
    G = float(surrogate[tuple(p[1:].T)].sum())
    steps = float(np.sqrt(np.abs(np.diff(p, axis=0)).sum(axis=1)).sum())
    return e1 * G + e2 * steps


def search_joints123(surrogate: np.ndarray, start, goal, e1: float = 1.0, e2: float = 1.0, qnum_std=None,
                     n45: int | None = None, excluded=(), forbidden_edges=(), method: str = "astar", dead=None):
    """F-optimal 26-connected path (K, 3) of grid indices from start to goal, or None.

    start, goal: (q1,q2,q3) grid indices; they are always allowed. excluded: flat ids of
    points not to enter; forbidden_edges: pairs of flat ids (either direction) not to use;
    dead: as ``allowed_cells``.
    """
    shape3 = surrogate.shape
    n45 = int(n45) if n45 is not None else int(surrogate.max()) + 1
    if method == "astar":               # all of it in one core call
        q = default_qnum_std(n45) if qnum_std is None else qnum_std
        return _core.astar_points(np.ascontiguousarray(surrogate, dtype=np.int32), dead, tuple(int(i) for i in start),
                                  tuple(int(i) for i in goal), float(e1), float(e2), math.floor(q), n45,
                                  np.asarray(list(excluded), dtype=np.int64), id_pairs(forbidden_edges))
    if method != "dijkstra":
        raise ValueError(f"method must be 'astar' or 'dijkstra', got {method!r}")
    s = int(np.ravel_multi_index(tuple(start), shape3))
    g = int(np.ravel_multi_index(tuple(goal), shape3))
    ok = allowed_cells(surrogate, n45, qnum_std, excluded, dead)
    flat_ok = ok.reshape(-1)
    flat_ok[s] = flat_ok[g] = True
    if s == g:
        return np.asarray([start], dtype=np.int64)
    ids = _dijkstra(surrogate.reshape(-1), flat_ok, shape3, s, g, e1, e2, forbidden_edges)
    if ids is None:
        return None
    return np.stack(np.unravel_index(np.asarray(ids), shape3), axis=-1)


def _dijkstra(sur, ok, shape3, s, g, e1, e2, forbidden_edges):
    import scipy.sparse as sp                   # here: only method="dijkstra" needs scipy.sparse
    from scipy.sparse.csgraph import dijkstra
    indptr, dst, src, length = neighbour_graph(tuple(shape3))
    w = e1 * sur[dst].astype(np.float64) + e2 * length
    w[~(ok[src] & ok[dst])] = np.inf
    if len(forbidden_edges):
        fe = id_pairs(forbidden_edges)
        n = len(sur)
        key = src * n + dst
        bad = np.isin(key, np.concatenate([fe[:, 0] * n + fe[:, 1], fe[:, 1] * n + fe[:, 0]]))
        w[bad] = np.inf
    m = sp.csr_matrix((w, dst, indptr), shape=(len(sur), len(sur)))
    dist, pred = dijkstra(m, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return None
    out = [g]
    while out[-1] != s:
        out.append(int(pred[out[-1]]))
    return out[::-1]


def merge_straight_runs(path: np.ndarray, surrogate: np.ndarray) -> np.ndarray:
    """Indices of the points of ``path`` (K, d>=3 grid indices) to keep: a point is dropped
    when it continues its predecessor's move in the same direction (in all d joints) and
    its (q1,q2,q3) surrogate value is 0 - the merged segment passes exactly through it."""
    p = np.asarray(path)
    k = len(p)
    if k <= 2:
        return np.arange(k)
    d = np.diff(p, axis=0)
    same = np.all(d[1:] == d[:-1], axis=1)                        # at points 1..k-2
    zero = surrogate[tuple(p[1:-1, :3].T)] == 0
    drop = same & zero
    keep = np.concatenate([[True], ~drop, [True]])
    return np.flatnonzero(keep)
