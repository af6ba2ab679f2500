"""Step 3: Eq. (5) squares, Boolean sums, distances, greedy matching and its fallbacks."""

import itertools
from collections import deque

import numpy as np
import pytest

from armdb.plan.wrist import clearance_maps, match_greedy, match_wrist


def _brute_obstacles(pts):
    """Step 3's obstacles by their definition, cell by cell: a cell (2^m neighbouring wrist
    points) collides when at least half of its corners do (Eq. (5): 2 of 4 for m = 2, and
    at least 1 for m = 1); a path point's cells are OR-ed with its neighbours' except at
    the first and last point; a wrist point is an obstacle when it is a corner of a
    colliding cell of its path point, or collides itself."""
    K, shape = len(pts), pts.shape[1:]
    m = len(shape)
    cells = list(itertools.product(*(range(n - 1) for n in shape)))
    corners = list(itertools.product((0, 1), repeat=m))
    sq = [{c for c in cells if sum(bool(pts[(k,) + tuple(np.add(c, d))]) for d in corners) >= max(1, 2 ** (m - 1))}
          for k in range(K)]
    out = pts.copy()
    for k in range(K):
        hit = sq[k] | (sq[k - 1] | sq[k + 1] if 0 < k < K - 1 and K > 2 else set())
        for c in hit:
            for d in corners:
                out[(k,) + tuple(np.add(c, d))] = True
    return out


def test_wrist_obstacles_eq5_by_hand():
    """Two wrist joints: a square collides when 2 of its 4 corners do; its 4 corners become
    obstacles; a lone colliding point stays one on its own."""
    from armdb import _core
    pts = np.zeros((1, 4, 5), dtype=bool)
    pts[0, 0, 0] = pts[0, 1, 1] = True          # square (0, 0): 2 of 4
    pts[0, 3, 4] = True                         # alone: 1 of 4 in its square
    want = np.zeros_like(pts)
    want[0, 0:2, 0:2] = True
    want[0, 3, 4] = True
    assert np.array_equal(_core.wrist_obstacles(pts), want)


def test_wrist_obstacles_or_the_neighbours_cells_except_at_the_ends():
    from armdb import _core
    pts = np.zeros((4, 3, 3), dtype=bool)
    pts[0, 0, 0] = pts[0, 0, 1] = True          # a square of point 0
    pts[3, 2, 1] = pts[3, 2, 2] = True          # a square of point 3
    o = _core.wrist_obstacles(pts)
    square0 = np.zeros((3, 3), dtype=bool); square0[0:2, 0:2] = True
    square3 = np.zeros((3, 3), dtype=bool); square3[1:3, 1:3] = True
    assert np.array_equal(o[0], square0)        # start: its own squares only
    assert np.array_equal(o[1], square0)        # point 0's squares; point 2 has none
    assert np.array_equal(o[2], square3)
    assert np.array_equal(o[3], square3)        # end: its own only


@pytest.mark.parametrize("shape", [(5, 6), (15, 11), (9,), (4, 5, 4), (1, 3), (2, 2)])
@pytest.mark.parametrize("K", [1, 2, 5])
def test_wrist_obstacles_are_the_definitions(rng, shape, K):
    from armdb import _core
    for p in (0.1, 0.35, 0.7):
        pts = rng.random((K,) + shape) < p
        assert np.array_equal(_core.wrist_obstacles(pts), _brute_obstacles(pts))


@pytest.mark.parametrize("shape", [(8, 9), (12,), (5, 6, 4)])
def test_clearance_is_distance_to_nearest_obstacle_square(rng, shape):
    pts = rng.random((5,) + shape) < 0.15
    d = clearance_maps(pts)
    obst = _brute_obstacles(pts)
    for k in range(5):
        o = np.argwhere(obst[k])
        for x in itertools.product(*(range(n) for n in shape)):
            ref = np.inf if len(o) == 0 else np.sqrt(((o - np.array(x)) ** 2).sum(axis=1)).min()
            assert d[(k,) + x] == pytest.approx(ref)


def _scipy_slices(obst):
    """Independent reference: scipy's EDT of each slice, inf for a slice without obstacles
    (scipy has no answer there: with no background it measures to a point off the grid)."""
    from scipy.ndimage import distance_transform_edt
    return np.stack([distance_transform_edt(~o) if o.any() else np.full(o.shape, np.inf) for o in obst])


EDT_SHAPES = [(3, 1), (4, 17), (6, 15, 11), (2, 1, 9), (3, 7, 1), (4, 5, 6, 4), (2, 3, 4, 3, 3)]


@pytest.mark.parametrize("shape", EDT_SHAPES)
def test_slice_edt_is_scipys_edt_of_each_slice(rng, shape):
    """The core's exact EDT equals scipy's bit for bit, on maps from sparse to dense and
    with free and fully blocked slices among them."""
    from armdb import _core
    for p in (0.02, 0.1, 0.3, 0.7):
        obst = rng.random(shape) < p
        obst[0] = False                      # a free slice
        if len(obst) > 2:
            obst[-1] = True                  # a fully blocked one
        got = _core.slice_edt(obst)
        assert got.dtype == np.float64 and got.shape == shape
        assert np.array_equal(got, _scipy_slices(obst))
    one = np.zeros(shape, dtype=bool)
    one[(slice(None),) + tuple(n - 1 for n in shape[1:])] = True        # a single obstacle in a corner
    assert np.array_equal(_core.slice_edt(one), _scipy_slices(one))
    assert np.array_equal(_core.slice_edt(one[:, ::-1]), _scipy_slices(one[:, ::-1]))    # any strides
    assert np.all(_core.slice_edt(np.zeros(shape, dtype=bool)) == np.inf)
    assert np.all(_core.slice_edt(np.ones(shape, dtype=bool)) == 0)


def test_slice_edt_rejects_an_array_without_slices():
    from armdb import _core
    with pytest.raises(ValueError, match="K, wrist grid"):
        _core.slice_edt(np.array(True))


@pytest.mark.parametrize("shape", [(15, 11), (9,), (6, 5, 4)])
def test_clearance_maps_equal_the_former_scipy_formula(rng, shape):
    """clearance_maps as it was computed with scipy: one EDT over the stacked maps, the path
    points 1e6 apart, distances >= 5e5 (to another point's obstacles) made inf, and inf
    everywhere when no point has an obstacle."""
    from scipy.ndimage import distance_transform_edt
    m = len(shape)
    for p in (0.0, 0.03, 0.15, 0.4):
        pts = rng.random((8,) + shape) < p
        pts[2:4] = False                     # path points whose maps are clear
        obst = _brute_obstacles(pts)
        if obst.any():
            ref = distance_transform_edt(~obst, sampling=(1e6,) + (1.0,) * m)
            ref[ref >= 5e5] = np.inf
        else:
            ref = np.full(pts.shape, np.inf)
        assert np.array_equal(clearance_maps(pts), ref)


def layered_reachable(maps, ws, wg):
    """Independent reference: BFS over (k, w) with advance (Chebyshev <= 1) and pause moves."""
    K, dims = maps.shape[0], maps.shape[1:]
    if maps[0][tuple(ws)]:
        return False
    seen = {(0, tuple(ws))}
    q = deque(seen)
    while q:
        k, w = q.popleft()
        if k == K - 1 and w == tuple(wg):
            return True
        for d in itertools.product((-1, 0, 1), repeat=len(dims)):
            x = tuple(a + b for a, b in zip(w, d))
            if not all(0 <= a < n for a, n in zip(x, dims)):
                continue
            for kk in ((k, k + 1) if any(d) else (k + 1,)):
                if kk < K and not maps[(kk,) + x] and (kk, x) not in seen:
                    seen.add((kk, x))
                    q.append((kk, x))
    return False


def check_wrist_path(res, blocked, path3, ws, wg):
    p = res.path
    assert np.array_equal(p[0, 3:], ws) and np.array_equal(p[-1, 3:], wg)
    assert not blocked[tuple(p.T)].any()                      # never through a blocked cell
    assert np.all(np.abs(np.diff(p[:, 3:], axis=0)).max(axis=1) <= 1)
    # the (q1,q2,q3) points are the given path, in order, each possibly repeated
    cells = [tuple(c) for c in p[:, :3]]
    dedup = [c for i, c in enumerate(cells) if i == 0 or c != cells[i - 1]]
    assert dedup == [tuple(c) for c in path3]


@pytest.mark.parametrize("seed, m", [(s, 2) for s in range(25)] + [(s, 1) for s in range(8)] + [(s, 3) for s in range(8)])
def test_matching_is_complete_and_safe(seed, m):
    """m wrist joints (2 for the paper's arm; 1 and 3 for 4- and 6-joint arms)."""
    rng = np.random.default_rng(seed)
    K = int(rng.integers(2, 7))
    dims = tuple(int(x) for x in rng.integers(3, 7 if m < 3 else 5, size=m))
    path3 = np.column_stack([np.arange(K), np.zeros(K, int), np.zeros(K, int)])
    blocked = np.zeros((K, 1, 1) + dims, dtype=bool)
    blocked[:, 0, 0] = rng.random((K,) + dims) < rng.uniform(0.1, 0.6)
    ws = rng.integers(0, dims)
    wg = rng.integers(0, dims)
    blocked[0, 0, 0][tuple(ws)] = False
    blocked[K - 1, 0, 0][tuple(wg)] = False
    maps = blocked[tuple(path3.T)]
    res = match_wrist(blocked, path3, ws, wg, cap=2.0)
    if layered_reachable(maps, ws, wg):
        assert res.path is not None, res
        assert res.path.shape[1] == 3 + m
        check_wrist_path(res, blocked, path3, ws, wg)
    else:
        assert res.path is None and res.method == "failed"
        kind, what = res.blame
        ids = set(np.ravel_multi_index(tuple(path3.T), blocked.shape[:3]).tolist())
        assert (what in ids) if kind == "cell" else set(what) <= ids


@pytest.mark.parametrize("seed, m", [(s, 2) for s in range(12)] + [(s, 1) for s in range(4)] + [(s, 3) for s in range(4)])
def test_greedy_in_one_core_call_equals_the_steps(seed, m):
    """match_wrist's greedy matching runs in one core call (the maps gathered, their
    obstacles and clearance, the matching); it equals match_greedy on the maps and
    clearance_maps computed step by step, forbidden edges included."""
    rng = np.random.default_rng(100 + seed)
    dims = tuple(int(x) for x in rng.integers(3, 7 if m < 3 else 5, size=m))
    shape3 = (4, 3, 5)
    blocked = rng.random(shape3 + dims) < rng.uniform(0.05, 0.4)
    K = int(rng.integers(2, 8))
    path3 = [rng.integers(0, shape3)]
    for _ in range(K - 1):
        path3.append(np.clip(path3[-1] + rng.integers(-1, 2, 3), 0, np.array(shape3) - 1))
    path3 = np.array(path3)
    ws, wg = rng.integers(0, dims), rng.integers(0, dims)
    blocked[tuple(path3[0])][tuple(ws)] = blocked[tuple(path3[-1])][tuple(wg)] = False
    maps = blocked[tuple(path3.T)]
    cells = np.ravel_multi_index(tuple(path3.T), shape3)
    size = int(np.prod(dims))
    forbidden = {(int(cells[0]) * size + int(np.ravel_multi_index(tuple(ws), dims)),
                  int(cells[1]) * size + int(rng.integers(0, size)))}
    want = match_greedy(maps, clearance_maps(maps), ws, wg, 2.0, cells, forbidden)
    got = match_wrist(blocked, path3, ws, wg, cap=2.0, forbidden5=forbidden)
    if want is None:
        assert got.method != "greedy"
    else:
        assert got.method == "greedy"
        np.testing.assert_array_equal(got.path, np.column_stack([path3, want]))


def test_greedy_keeps_away_from_obstacles():
    """Free space everywhere except a block on one side: the wrist moves away from it
    before heading to the goal."""
    K, n4, n5 = 6, 9, 9
    maps = np.zeros((K, n4, n5), dtype=bool)
    maps[:, 0:3, 3:6] = True                  # obstacle block below (4,4) in q4
    d = clearance_maps(maps)
    w = match_greedy(maps, d, (4, 4), (4, 4), cap=2.5)
    assert w is not None
    assert w[1, 0] == 5 and w[-1].tolist() == [4, 4]          # first step: away from the block
    # with nothing around it just stays
    free = np.zeros((K, n4, n5), dtype=bool)
    w = match_greedy(free, clearance_maps(free), (4, 4), (4, 4), cap=2.0)
    assert (w == [4, 4]).all()


def test_greedy_dead_end_falls_back_to_dp():
    """Two points but the wrist must move 3 steps: only extra wrist-only waypoints do it."""
    blocked = np.zeros((2, 1, 1, 5, 5), dtype=bool)
    path3 = np.array([[0, 0, 0], [1, 0, 0]])
    d = clearance_maps(blocked[tuple(path3.T)])
    assert match_greedy(blocked[tuple(path3.T)], d, (0, 0), (3, 3), 2.0) is None
    res = match_wrist(blocked, path3, (0, 0), (3, 3))
    assert res.method == "dp"
    check_wrist_path(res, blocked, path3, [0, 0], [3, 3])
    assert len(res.path) == 4


def test_dead_end_blames_the_middle_point():
    blocked = np.ones((3, 1, 1, 5, 5), dtype=bool)
    blocked[0, 0, 0, 0, 0] = False
    blocked[1, 0, 0, 4, 4] = False
    blocked[2, 0, 0, 4, 4] = False
    path3 = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    res = match_wrist(blocked, path3, (0, 0), (4, 4))
    assert res.path is None and res.blame == ("cell", 1)


def test_forbidden_edges_are_avoided():
    blocked = np.zeros((3, 1, 1, 3, 3), dtype=bool)
    path3 = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    n45 = 9
    # forbid every transition from point 0 wrist (1,1) to point 1 wrist (1,1)
    a, b = 0 * n45 + 4, 1 * n45 + 4
    res = match_wrist(blocked, path3, (1, 1), (1, 1), forbidden5={(a, b)})
    assert res.path is not None
    assert res.path[1, 3:].tolist() != [1, 1] or res.path[1, 0] == 0
    seq = res.path
    ids = [int(np.ravel_multi_index(tuple(p[:3]), (3, 1, 1))) * n45 + int(p[3]) * 3 + int(p[4]) for p in seq]
    assert all((ids[i], ids[i + 1]) != (a, b) for i in range(len(ids) - 1))




def random_wrist_problem(rng, k_max, n_max, density, m=2):
    """Random (maps, clearance, start wrist, goal wrist, cell ids) with free ends."""
    K = int(rng.integers(2, k_max))
    dims = tuple(int(x) for x in rng.integers(3, n_max, size=m))
    maps = rng.random((K,) + dims) < rng.uniform(*density)
    w0 = tuple(int(x) for x in rng.integers(0, dims))
    wg = tuple(int(x) for x in rng.integers(0, dims))
    maps[0][w0] = maps[-1][wg] = False
    return maps, clearance_maps(maps), w0, wg, rng.choice(1000, size=K, replace=False)


def offsets(m):
    """The greedy matcher's candidate order: stay, then the other 3^m - 1 offsets in
    lexicographic order."""
    return np.array([(0,) * m] + [d for d in itertools.product((-1, 0, 1), repeat=m) if any(d)],
                    dtype=np.int64).reshape(-1, m)


def greedy_reference(maps, dist, w_start, w_goal, cap, cell_ids, forbidden5):
    """The greedy rule written out in numpy (the module docstring), as an independent check
    of the C++ matcher: candidates stay + 3^m - 1 neighbours, free, goal still reachable,
    edge not forbidden; order by capped clearance (max), distance to the goal (min), staying."""
    K, dims = maps.shape[0], maps.shape[1:]
    n45 = int(np.prod(dims))
    forb = {(int(a), int(b)) for a, b in forbidden5} | {(int(b), int(a)) for a, b in forbidden5}
    w, wg = np.asarray(w_start), np.asarray(w_goal)
    out = [w]
    for k in range(1, K):
        c = w + offsets(len(dims))
        c = c[np.all((c >= 0) & (c < np.array(dims)), axis=1)]
        c = c[~maps[(k,) + tuple(c.T)]]
        c = c[np.max(np.abs(c - wg), axis=1) <= K - 1 - k]
        a = int(cell_ids[k - 1]) * n45 + int(np.ravel_multi_index(tuple(w), dims))
        c = c[[(a, int(cell_ids[k]) * n45 + int(np.ravel_multi_index(tuple(x), dims))) not in forb for x in c]] \
            if len(c) else c
        if len(c) == 0:
            return None
        safe = np.minimum(dist[(k,) + tuple(c.T)], cap)
        togo = np.linalg.norm((c - wg).astype(np.float64), axis=1)
        w = c[np.lexsort((~np.all(c == w, axis=1), togo, -safe))[0]]
        out.append(w)
    return np.asarray(out)


@pytest.mark.parametrize("seed, m", [(s, 2) for s in range(20)] + [(s, 1) for s in range(6)] + [(s, 3) for s in range(6)])
def test_greedy_matches_the_reference_rule(seed, m):
    rng = np.random.default_rng(seed)
    maps, dist, w0, wg, cells = random_wrist_problem(rng, 12, 10 if m < 3 else 6, (0.05, 0.4), m)
    K, dims = maps.shape[0], maps.shape[1:]
    n45 = int(np.prod(dims))
    cap = float(rng.uniform(0.5, 3))
    forb = []
    free_run = greedy_reference(maps, dist, w0, wg, cap, cells, [])
    if free_run is not None:            # forbid some edges the unconstrained matching uses
        ids = cells * n45 + np.ravel_multi_index(tuple(free_run.T), dims)
        forb = [(int(ids[k]), int(ids[k + 1])) for k in range(K - 1) if rng.random() < 0.5]
    ref = greedy_reference(maps, dist, w0, wg, cap, cells, forb)
    got = match_greedy(maps, dist, w0, wg, cap, cells, forb)
    if ref is None:
        assert got is None
    else:
        assert np.array_equal(got, ref)


def dp_edges(maps, dist, cap, cell_ids, forbidden5, pause_cost=1.0):
    """The stacked-maps graph written out edge by edge: (src, dst, weight) over states
    k * n45 + (flat wrist id), with the move costs documented in cpp/search.h."""
    K, dims = maps.shape[0], maps.shape[1:]
    m = int(np.prod(dims))
    forb = {(int(a), int(b)) for a, b in forbidden5} | {(int(b), int(a)) for a, b in forbidden5}
    pen = np.maximum(0.0, cap - np.minimum(dist, cap))
    flat = lambda x: int(np.ravel_multi_index(x, dims))            # noqa: E731
    out = []
    for k in range(K):
        for w in itertools.product(*(range(n) for n in dims)):
            if maps[(k,) + w]:
                continue
            for d in offsets(len(dims)):
                x = tuple(int(a + b) for a, b in zip(w, d))
                if not all(0 <= a < n for a, n in zip(x, dims)):
                    continue
                moved = bool(np.any(d))
                moves = []
                if k + 1 < K:
                    moves.append((k + 1, pen[(k + 1,) + x] + (1e-3 if moved else 0.0) + 1e-6))
                if moved:
                    moves.append((k, pause_cost + pen[(k,) + x]))
                for kk, wt in moves:
                    if maps[(kk,) + x] or (cell_ids[k] * m + flat(w), cell_ids[kk] * m + flat(x)) in forb:
                        continue
                    out.append((k * m + flat(w), kk * m + flat(x), wt))
    return out


def dp_reference(maps, dist, w0, wg, cap, cell_ids, forbidden5):
    """(shortest cost or None, largest reachable k) by SciPy's Dijkstra on the explicit graph."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra
    K, dims = maps.shape[0], maps.shape[1:]
    m = int(np.prod(dims))
    e = np.array(dp_edges(maps, dist, cap, cell_ids, forbidden5)).reshape(-1, 3)
    G = sp.csr_matrix((e[:, 2], (e[:, 0].astype(int), e[:, 1].astype(int))), shape=(K * m, K * m))
    s = int(np.ravel_multi_index(w0, dims))
    d = dijkstra(G, indices=s) if not maps[0][w0] else np.full(K * m, np.inf)
    d[s] = 0.0
    reach = np.isfinite(d).reshape(K, m).any(axis=1)
    g = (K - 1) * m + int(np.ravel_multi_index(wg, dims))
    return (float(d[g]) if np.isfinite(d[g]) else None), int(np.flatnonzero(reach).max())


@pytest.mark.parametrize("seed, m", [(s, 2) for s in range(16)] + [(s, 1) for s in range(5)] + [(s, 3) for s in range(5)])
def test_dp_is_the_shortest_path_over_the_stacked_maps(seed, m):
    from armdb.plan.wrist import match_dp
    rng = np.random.default_rng(100 + seed)
    maps, dist, w0, wg, cells = random_wrist_problem(rng, 8, 7 if m < 3 else 5, (0.1, 0.6), m)
    K, dims = maps.shape[0], maps.shape[1:]
    edges = dp_edges(maps, dist, 2.0, cells, [])
    m = int(np.prod(dims))
    forb = [(int(cells[a // m]) * m + a % m, int(cells[b // m]) * m + b % m)
            for a, b, _ in (edges[i] for i in rng.choice(len(edges), size=len(edges) // 8, replace=False))]
    ref, kref = dp_reference(maps, dist, w0, wg, 2.0, cells, forb)
    seq, blame = match_dp(maps, dist, w0, wg, 2.0, cells, forb)
    if ref is None:
        assert seq is None and blame == kref
        return
    # a valid walk through the graph with the reference's cost
    assert seq[0] == (0,) + w0 and seq[-1] == (K - 1,) + wg
    w = {(a, b): c for a, b, c in dp_edges(maps, dist, 2.0, cells, forb)}
    ids = [s[0] * m + int(np.ravel_multi_index(s[1:], dims)) for s in seq]
    assert sum(w[(a, b)] for a, b in zip(ids[:-1], ids[1:])) == pytest.approx(ref, rel=1e-12, abs=1e-12)
