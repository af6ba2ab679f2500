"""Step 2: surrogate values, the F-optimal 26-connected search, straight-run merging."""

import heapq
import itertools
import math

import numpy as np
import pytest

from armdb.plan.astar import merge_straight_runs, path_cost, point_values, search_joints123

METHODS = ["dijkstra", "astar"]


def brute_dijkstra(sur, start, goal, e1, e2, allowed):
    """Independent reference: textbook Dijkstra over the 26-neighbour grid."""
    shape = sur.shape
    dist = {tuple(start): 0.0}
    heap = [(0.0, tuple(start))]
    done = set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        if u == tuple(goal):
            return d
        for off in itertools.product((-1, 0, 1), repeat=3):
            if not any(off):
                continue
            v = tuple(a + b for a, b in zip(u, off))
            if not all(0 <= v[i] < shape[i] for i in range(3)):
                continue
            if not (allowed[v] or v == tuple(goal)):
                continue
            nd = d + e1 * sur[v] + e2 * math.sqrt(sum(abs(o) for o in off))
            if nd < dist.get(v, math.inf):
                dist[v] = nd
                heapq.heappush(heap, (nd, v))
    return None


def check_path(path, sur, start, goal, allowed):
    assert tuple(path[0]) == tuple(start) and tuple(path[-1]) == tuple(goal)
    steps = np.abs(np.diff(path, axis=0))
    assert np.all(steps.max(axis=1) == 1)          # 26-neighbours, no repeats
    for p in path[1:-1]:
        assert allowed[tuple(p)]


def test_surrogate_values_count_colliding_wrist_pairs(rng):
    b = rng.random((3, 4, 2, 5, 6)) < 0.3
    s, _ = point_values(b)
    for idx in itertools.product(range(3), range(4), range(2)):
        assert s[idx] == sum(bool(b[idx + (i, j)]) for i in range(5) for j in range(6))


@pytest.mark.parametrize("wrist", [(5, 6), (15, 11), (4, 4), (3, 1)])     # 16 bytes at a time, a tail, or both
def test_surrogate_values_leave_out_the_base_and_dead_points(rng, wrist):
    b = rng.random((3, 4, 2) + wrist) < 0.4
    base = rng.random(b.shape) < 0.3
    b |= base                                   # the base is part of blocked, as in a CSpace
    b[1, 2, 1] = True                           # one point without a free wrist pair
    s, dead = point_values(b, base)
    assert np.array_equal(point_values(b)[1], dead)
    for idx in itertools.product(range(3), range(4), range(2)):
        pairs = [idx + (i, j) for i in range(wrist[0]) for j in range(wrist[1])]
        assert s[idx] == sum(bool(b[p] and not base[p]) for p in pairs)
        assert dead[idx] == all(b[p] for p in pairs)
    assert dead[1, 2, 1]
    with pytest.raises(ValueError, match="base"):
        point_values(b, base[:2])


@pytest.mark.parametrize("seed", range(12))
def test_optimal_with_positive_values_everywhere(seed):
    """Every point costs at least some floor (the look-ahead then counts it per move); the
    goal may cost less; dead points are not entered."""
    rng = np.random.default_rng(100 + seed)
    shape = tuple(rng.integers(3, 8, size=3))
    n45 = 40
    floor = int(rng.integers(1, 12))
    sur = rng.integers(floor, n45, size=shape).astype(np.int32)
    dead = rng.random(shape) < 0.15
    e1, e2 = float(rng.uniform(0.1, 2)), float(rng.uniform(0.1, 3))
    qnum = int(rng.integers(floor + 5, n45))
    allowed = (sur <= qnum) & ~dead
    free = np.argwhere(allowed)
    s, g = free[0], free[-1]
    if seed % 2:
        sur[tuple(g)] = 0
    ref = brute_dijkstra(sur, s, g, e1, e2, allowed)
    for method in METHODS:
        p = search_joints123(sur, s, g, e1, e2, qnum, n45, method=method, dead=dead)
        if ref is None:
            assert p is None
        else:
            check_path(p, sur, s, g, allowed)
            assert path_cost(p, sur, e1, e2) == pytest.approx(ref, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_empty_grid_goes_straight(method):
    sur = np.zeros((6, 6, 6), dtype=np.int32)
    p = search_joints123(sur, (0, 0, 0), (4, 4, 4), 1.0, 1.0, None, 10, method=method)
    assert np.array_equal(p, [[i, i, i] for i in range(5)])
    assert path_cost(p, sur, 1.0, 1.0) == pytest.approx(4 * math.sqrt(3))
    p = search_joints123(sur, (0, 0, 0), (5, 2, 0), 1.0, 1.0, None, 10, method=method)
    assert path_cost(p, sur, 1.0, 1.0) == pytest.approx(2 * math.sqrt(2) + 3)


@pytest.mark.parametrize("method", METHODS)
def test_wall_with_a_hole(method):
    """A wall of excluded points at x = 3 with one hole at (3, 5, 0): the path goes through it."""
    n45 = 10
    sur = np.zeros((7, 7, 1), dtype=np.int32)
    sur[3, :, 0] = n45                        # no free wrist pair: never entered
    sur[3, 5, 0] = 0
    p = search_joints123(sur, (0, 0, 0), (6, 0, 0), 1.0, 1.0, None, n45, method=method)
    assert [3, 5, 0] in p.tolist()
    # known optimum: (0,0)->(3,5): 3 diagonals + 2 straight; (3,5)->(6,0): 3 diagonals + 2 straight
    assert path_cost(p, sur, 1, 1) == pytest.approx(2 * (3 * math.sqrt(2) + 2))


@pytest.mark.parametrize("method", METHODS)
def test_cost_trades_against_steps(method):
    """Cheap detour vs expensive straight line: which wins depends on e1/e2."""
    sur = np.zeros((5, 3, 1), dtype=np.int32)
    sur[1:4, 0, 0] = 3                 # straight row costs 3 per point
    sur[1:4, 1, 0] = 3
    # straight (0,0)->(4,0): 4 steps + 3 points x 3; detour through y=2: 2 sqrt2 + 2 + 0
    p = search_joints123(sur, (0, 0, 0), (4, 0, 0), 1.0, 1.0, None, 10, method=method)
    assert p[:, 1].max() == 2
    p = search_joints123(sur, (0, 0, 0), (4, 0, 0), 0.01, 1.0, None, 10, method=method)
    assert p[:, 1].max() == 0


@pytest.mark.parametrize("method", METHODS)
def test_qnum_std_excludes_points(method):
    sur = np.zeros((5, 3, 1), dtype=np.int32)
    sur[2, :, 0] = [5, 9, 7]
    p = search_joints123(sur, (0, 1, 0), (4, 1, 0), 1.0, 1.0, 6, 20, method=method)
    assert p[2].tolist() == [2, 0, 0]           # the only point <= qnum_std
    assert search_joints123(sur, (0, 1, 0), (4, 1, 0), 1.0, 1.0, 4, 20, method=method) is None
    # default qnum_std = half of the wrist pairs (10 of 20): all three allowed, cheapest taken
    p = search_joints123(sur, (0, 1, 0), (4, 1, 0), 1.0, 1.0, None, 20, method=method)
    assert p[2].tolist() == [2, 0, 0]


@pytest.mark.parametrize("method", METHODS)
def test_excluded_cells_and_forbidden_edges(method):
    sur = np.zeros((3, 1, 1), dtype=np.int32)
    assert search_joints123(sur, (0, 0, 0), (2, 0, 0), 1, 1, None, 4, excluded={1}, method=method) is None
    sur = np.zeros((3, 2, 1), dtype=np.int32)
    a = np.ravel_multi_index((0, 0, 0), sur.shape)
    b = np.ravel_multi_index((1, 0, 0), sur.shape)
    p = search_joints123(sur, (0, 0, 0), (2, 0, 0), 1, 1, None, 4, forbidden_edges={(b, a)}, method=method)
    assert p[1].tolist() == [1, 1, 0]


@pytest.mark.parametrize("seed", range(12))
def test_optimal_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(3, 8, size=3))
    n45 = 20
    sur = rng.integers(0, n45 + 1, size=shape).astype(np.int32)
    sur[rng.random(shape) < 0.4] = 0
    e1, e2 = float(rng.uniform(0, 2)), float(rng.uniform(0.1, 3))
    qnum = int(rng.integers(5, n45))
    allowed = (sur <= qnum) & (sur < n45)
    free = np.argwhere(allowed)
    s, g = free[0], free[-1]
    ref = brute_dijkstra(sur, s, g, e1, e2, allowed)
    for method in METHODS:
        p = search_joints123(sur, s, g, e1, e2, qnum, n45, method=method)
        if ref is None:
            assert p is None
        else:
            check_path(p, sur, s, g, allowed)
            assert path_cost(p, sur, e1, e2) == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_merge_straight_runs():
    sur = np.zeros((9, 3, 3), dtype=np.int32)
    sur[5, 0, 0] = 4
    path = np.array([[i, 0, 0, 0, 0] for i in range(8)] + [[7, 1, 1, 0, 0], [7, 2, 2, 1, 0]])
    keep = merge_straight_runs(path, sur)
    # run 0..7 along q1: interior points 1-4 and 6 have cost 0 (dropped), 5 does not; then turns
    assert path[keep].tolist() == [[0, 0, 0, 0, 0], [5, 0, 0, 0, 0], [7, 0, 0, 0, 0], [7, 1, 1, 0, 0],
                                   [7, 2, 2, 1, 0]]
    # the wrist is part of the direction: a wrist change breaks the run
    path = np.array([[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [2, 0, 0, 1, 0], [3, 0, 0, 2, 0]])
    assert path[merge_straight_runs(path, sur)].tolist() == [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [3, 0, 0, 2, 0]]
