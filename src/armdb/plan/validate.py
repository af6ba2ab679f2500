"""Exact validation of discrete joint paths against the real geometry.

With a checker in mode "certified" (armdb.cspace.exact.Checker, the default) every edge is
certified: covered by balls of certified clearance (the margin from the obstacles as given,
no contact with itself or the floor); an edge that cannot be certified counts as
colliding. In mode "sampled" (and for checkers without ``certify_edges``) every edge is
sampled so that no joint moves more than ``max_step_rad`` between samples, and all samples
of a path go to the checker in one batched call. ``collides`` covers obstacles,
self-collision and the floor; vertices are always checked with it.
"""

from __future__ import annotations

import numpy as np

from ..errors import PlanningError
from ..cspace.exact import Checker, certifies


def _steps(d: np.ndarray, max_step_rad: float) -> np.ndarray:
    """Sub-steps per edge (rows of d) so that no joint moves more than max_step_rad in one."""
    return np.maximum(1, np.ceil(np.max(np.abs(d), axis=1) / max_step_rad - 1e-9).astype(np.int64))


def edge_samples(qa: np.ndarray, qb: np.ndarray, max_step_rad: float):
    """Samples of the straight edges qa[i] -> qb[i] (both (E, n)), endpoints included.

    Returns (samples (S, n), edge index of each sample (S,)).
    """
    qa = np.atleast_2d(np.asarray(qa, dtype=np.float64))
    qb = np.atleast_2d(np.asarray(qb, dtype=np.float64))
    d = qb - qa
    n = _steps(d, max_step_rad)
    edge = np.repeat(np.arange(len(qa)), n + 1)
    start = np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
    k = np.arange(len(edge)) - start
    t = (k / n[edge])[:, None]
    return qa[edge] + t * d[edge], edge


def edges_collide(checker, qa, qb, max_step_rad: float) -> np.ndarray:
    """bool (E,): whether each straight edge qa[i] -> qb[i] touches anything (exact; with a
    certifying checker: is not certified)."""
    qa = np.atleast_2d(np.asarray(qa, dtype=np.float64))
    if len(qa) == 0:
        return np.zeros(0, dtype=bool)
    if certifies(checker):
        return ~checker.certify_edges(qa, qb).ok
    s, edge = edge_samples(qa, qb, max_step_rad)
    hit = np.asarray(checker.collides(s), dtype=bool)
    out = np.zeros(len(qa), dtype=bool)
    out[edge[hit]] = True
    return out


def path_is_free(checker, qs, max_step_rad: float) -> bool:
    """Whether the polyline qs (M, n), its vertices included, is exactly free."""
    edges, vert = path_collisions(checker, qs, max_step_rad)
    return not (edges.any() or vert.any())


def tcp_path_length(robot, qs, max_step_rad: float = np.radians(1.0), chain=None) -> float:
    """Length (m) of the TCP's path along the joint polyline qs, sampled <= max_step_rad.
    chain: the robot's C++ chain (``robot.chain``), for speed (its ``tcp_lengths``)."""
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    if len(qs) < 2:
        return 0.0
    if chain is not None:
        return float(chain.tcp_lengths(np.ascontiguousarray(qs[:-1]), np.ascontiguousarray(qs[1:]),
                                       max_step_rad).sum())
    s, _ = edge_samples(qs[:-1], qs[1:], max_step_rad)
    return float(np.linalg.norm(np.diff(robot.tcp(s), axis=0), axis=1).sum())


def path_collisions(checker, qs, max_step_rad: float, todo=None, certs=None):
    """(edges bool (M-1,), vertices bool (M,)) of the polyline qs, from one batched call.
    An edge is marked when it is not certified (or any of its samples collides), or an
    endpoint collides.

    todo: indices of the edges to check (default all); the others, and the vertices that
    touch none of them, are left False (the caller knows them to be free).
    certs: a (2, M-1) array that gets each checked edge's certified obstacle clearance and
    closest distance seen (EdgeCertificates ``clearance``, ``seen``; certifying checkers only).
    """
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    m = len(qs)
    edges = np.zeros(max(m - 1, 0), dtype=bool)
    vert = np.zeros(m, dtype=bool)
    todo = np.arange(m - 1) if todo is None else np.asarray(todo, dtype=np.int64)
    if m < 2:
        vert[:] = np.asarray(checker.collides(qs), dtype=bool).reshape(m)
        return edges, vert
    if len(todo) == 0:
        return edges, vert
    touched = np.zeros(m, dtype=bool)
    touched[todo] = touched[todo + 1] = True
    vs = np.flatnonzero(touched)                                # the vertices of the edges to check
    if certifies(checker):
        c = checker.certify_edges(qs[todo], qs[todo + 1])
        edges[todo] = ~c.ok
        # an end of a certified edge is certified there as ``collides`` certifies it, which
        # adds FCL's self-contact test only
        ends = np.zeros(m, dtype=bool)
        ends[todo[c.ok]] = ends[todo[c.ok] + 1] = True
        own = vs[ends[vs]]
        rest = vs[~ends[vs]]
        if len(own):
            vert[own] = np.asarray(checker.self_hits(qs[own]), dtype=bool)
        if len(rest):
            vert[rest] = np.asarray(checker.collides(qs[rest]), dtype=bool)
        if certs is not None:
            certs[0, todo], certs[1, todo] = c.clearance, c.seen
        edges |= vert[:-1] | vert[1:]
        return edges, vert
    d = qs[todo + 1] - qs[todo]
    n = _steps(d, max_step_rad)
    e = np.repeat(np.arange(len(todo)), n - 1)                  # interior samples only
    k = np.arange(len(e)) - np.repeat(np.cumsum(n - 1) - (n - 1), n - 1) + 1
    inner = qs[todo[e]] + (k / n[e])[:, None] * d[e]
    hit = np.asarray(checker.collides(np.concatenate([qs[vs], inner])), dtype=bool)
    vert[vs] = hit[:len(vs)]
    edges[todo[e[hit[len(vs):]]]] = True
    edges |= vert[:-1] | vert[1:]
    return edges, vert


def assemble(grid, path5, q_start, q_goal, tol: float = 1e-9):
    """The path's joint polyline: exact start, the grid configurations, exact goal (the exact
    ends are left out where they coincide with their grid points). Returns (qs, offset) where
    grid point i is qs[i + offset]."""
    qg = grid.config_rad(np.asarray(path5))
    parts, off = [], 0
    if np.max(np.abs(q_start - qg[0])) > tol:
        parts.append(q_start[None]); off = 1
    parts.append(qg)
    if np.max(np.abs(q_goal - qg[-1])) > tol:
        parts.append(q_goal[None])
    return np.concatenate(parts), off


def id_pairs(edges) -> np.ndarray:
    """(E, 2) int64 array of flat-id pairs from any iterable of pairs (as the C++ searches take)."""
    return np.asarray(list(edges), dtype=np.int64).reshape(-1, 2)


class LazyConstraints:
    """What exact validation has found so far: grid configurations found colliding
    (``blocked`` is copied on first change; ``log`` lists them), 5-D grid edges found
    colliding (``edges5``, pairs of flat ids) and grid edges found free (``free5``, pairs
    (smaller id, larger id), not checked again; with a certifying checker ``cert5`` keeps
    their (clearance, seen), and ``certs`` those of the edges of the last path checked)."""

    def __init__(self, blocked):
        self.blocked = blocked
        self._own = False
        self.edges5: set[tuple[int, int]] = set()
        self.free5: set[tuple[int, int]] = set()
        self.cert5: dict[tuple[int, int], np.ndarray] = {}
        self.certs: np.ndarray | None = None
        self.log: list[tuple] = []          # grid configurations blocked here, in order

    def block(self, index5):
        index5 = tuple(int(i) for i in index5)
        if self.blocked[index5]:
            return
        if not self._own:
            self.blocked = self.blocked.copy()
            self._own = True
        self.blocked[index5] = True
        self.log.append(index5)

    @property
    def n_vertices(self) -> int:
        return len(self.log)

    def forbid(self, id_a: int, id_b: int):
        self.edges5.add((int(id_a), int(id_b)))


def check_grid_path(checker, grid, path5, q_start, q_goal, max_step_rad, lazy: LazyConstraints, ends=(None, None)):
    """Validate the assembled path exactly; record what failed in ``lazy``.

    ends: the certificates (clearance, seen) of the segments from the exact start to its
    grid point and from the goal's grid point to the exact goal, where the same certifying
    checker certified them in Step 1 (EndpointChoice.edge_cert), else None: a segment with
    one is not certified again, and its exact end is not checked again (Step 1 checked it
    with FCL's self-contact test before certifying the segment).
    Returns (qs, off, bad grid edges as (i, i+1) index pairs into path5, ends_ok): qs and
    off as ``assemble`` returns them; ends_ok is False when a segment between an exact end
    and its grid point collides.
    """
    path5 = np.asarray(path5)
    L = len(path5)
    qs, off, ids, edges, vert, certs, todo = _check_path(checker, grid, path5, q_start, q_goal, max_step_rad, lazy,
                                                         ends)
    pairs = [(min(a, b), max(a, b)) for a, b in zip(ids[:-1], ids[1:])]
    ends_ok = True
    if off and edges[0] and not vert[1]:
        ends_ok = False
    if len(qs) > L + off and edges[-1] and not vert[-2]:
        ends_ok = False
    if (off and vert[0]) or (len(qs) > L + off and vert[-1]):
        ends_ok = False
    bad = []
    for i in range(L):
        if vert[i + off]:
            lazy.block(path5[i])
    for i in range(L - 1):
        if edges[i + off]:
            bad.append((i, i + 1))
            if not (vert[i + off] or vert[i + off + 1]):
                lazy.forbid(ids[i], ids[i + 1])
        elif todo[i + off]:
            lazy.free5.add(pairs[i])
            if certs is not None:
                lazy.cert5[pairs[i]] = certs[:, i + off]
        elif certs is not None and pairs[i] in lazy.cert5:
            certs[:, i + off] = lazy.cert5[pairs[i]]
    lazy.certs = certs
    return qs, off, bad, ends_ok


def _check_path(checker, grid, path5, q_start, q_goal, max_step_rad, lazy: LazyConstraints, ends):
    """check_grid_path's checks: (qs, off, grid ids (list), edges, vertices, certificates
    or None, the edges checked here). With armdb's certifying Checker all in one core call
    (``Certifier.check_grid_path``), else through path_collisions."""
    L = len(path5)
    if isinstance(checker, Checker) and certifies(checker):
        qs, off, ids, edges, vert, certs, n = checker.certifier.check_grid_path(
            checker.chain, grid.core, np.ascontiguousarray(path5, dtype=np.int64), q_start, q_goal,
            id_pairs(lazy.free5), ends[0], ends[1], checker.threads)
        checker.n_checks += n
        return qs, off, ids, edges, vert, certs, ~np.isnan(certs[0])
    qs, off = assemble(grid, path5, q_start, q_goal)
    ids = grid.ids(path5).tolist()
    todo = np.ones(len(qs) - 1, dtype=bool)
    for i, (a, b) in enumerate(zip(ids[:-1], ids[1:])):
        if (min(a, b), max(a, b)) in lazy.free5:
            todo[i + off] = False
    certs = np.full((2, len(qs) - 1), np.nan) if certifies(checker) else None
    if certs is not None:
        for e, cert in ((0, ends[0] if off else None), (len(qs) - 2, ends[1] if len(qs) > L + off else None)):
            if cert is not None:
                todo[e] = False
                certs[:, e] = cert
    edges, vert = path_collisions(checker, qs, max_step_rad, np.flatnonzero(todo), certs)
    return qs, off, ids, edges, vert, certs, todo


def merged_path(qs, certs, keep, off: int, n_points: int):
    """The polyline qs (as ``assemble`` returns it: grid point i is qs[i + off], of
    ``n_points``) through the grid points ``keep`` only, and its edges' (clearance, seen)
    from ``certs`` (2, M-1) of qs: a merged edge runs through the points it drops, so it is
    the union of the edges it replaces and their smallest bounds hold for it (None when
    some edge has none)."""
    goal_seg = len(qs) > off + n_points
    rows = np.concatenate([[0] * off, np.asarray(keep) + off, [len(qs) - 1] * goal_seg]).astype(np.int64)
    if certs is None or np.isnan(certs).any():
        return qs[rows], None
    return qs[rows], np.minimum.reduceat(certs, rows[:-1], axis=1) if len(rows) > 1 else np.zeros((2, 0))


def validate_round(problem, path5, lazy: LazyConstraints, clock):
    """One lazy-validation round of a grid planner on ``problem`` (a PlanningProblem):
    ``check_grid_path`` in the clock's ``validate`` stage. Returns (qs, off, bad grid edges);
    PlanningError when a segment between an exact end and its grid point collides."""
    with clock.stage("validate"):
        qs, off, bad, ends_ok = check_grid_path(problem.checker, problem.cspace.grid, path5, problem.start.q,
                                                problem.goal.q, problem.check_step_rad, lazy,
                                                (problem.start.edge_cert, problem.goal.edge_cert))
    if not ends_ok:
        raise PlanningError(f"{problem.where}: the segment from an exact start/goal to its grid point collides")
    return qs, off, bad
