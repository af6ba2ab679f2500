"""Shortcutting a validated joint path with straight edges the same exact checker accepts.

The grid planners' paths run through grid points (20 deg apart for arm5), so they are
polylines with corners the straight motion would not need. ``shortcut_path`` shortens
such a path in four passes, each keeping the exact start and goal:

1. greedy: from the start, the straight edge to the farthest later vertex the checker
   accepts with no longer a TCP path, then on from that vertex to the goal;
2. ``tries`` seeded random shortcuts: two points drawn uniformly by joint-space arc length
   on the polyline (on its edges, not only its vertices) are joined by a straight edge
   when the checker accepts the new edge and the two pieces of the edges the points lie
   on; then the greedy pass once more;
3. relax: each interior vertex is moved 1/2, 1/4 or 1/8 of the way toward the midpoint
   of its neighbours, or of the step that moves its TCP toward the straight line between
   its neighbours' TCPs (by the position Jacobian; in its null space toward the
   midpoint): of the moves that gain and whose two new edges the checker accepts, the one
   with the shortest TCP path; rounds until none moves (at most RELAX_ROUNDS), then the
   greedy pass once more;
4. re-densify: an edge on which some joint moves more than ``max_step_rad`` is split into
   equal pieces (the trajectory stage fits its spline through the vertices, and close
   vertices keep it near the certified polyline).

The objective: the TCP path length (m; the tool centre point's path, each edge sampled at
most ``tcp_step_rad`` apart per joint, as ``plan.validate.tcp_path_length`` measures it)
plus TCP_PER_RAD times the joint-space length (Euclidean, rad). A change of passes 1-3 is
made only when it does not lengthen the TCP path and shortens the objective, so the result
is never longer than the input in TCP path and objective (re-densifying splits straight
edges: their TCP length changes by sampling alone, well below a micrometre). The joint
length never grows in passes 1 and 2 (a straight edge is never longer than the polyline
it replaces) nor by a move toward the midpoint (the two edges' length is convex in the
vertex, least at the midpoint); a move toward the TCP line can lengthen it, by less than
the TCP length it saves / TCP_PER_RAD.

The checker must certify motions (armdb.cspace.exact.Checker in mode "certified"): a
shortcut edge grazes the obstacles by construction, where samples of it (mode "sampled")
could pass between an obstacle's corner and miss it. Every edge of the result carries its
own certificate (certified clearance, closest distance seen): a kept edge the one
validation gave it, every new edge and piece one certified here.
"""

from __future__ import annotations

import numpy as np

from ..cspace.exact import certifies
from .validate import edge_samples

GREEDY_CHUNK = 8            # candidate edges certified per call in the greedy pass
SAME_TOL = 1e-12            # rad: points this close are one vertex
GAIN_TOL = 1e-9             # m: an objective this little shorter is no gain
TCP_PER_RAD = 0.3           # m/rad: the objective is TCP length + TCP_PER_RAD * joint length
RELAX_STEPS = (0.5, 0.25, 0.125)  # relax: fractions of each candidate move (_candidates)
RELAX_MIN_GAIN = 1e-3       # m: a relax move gains at least this much objective
JAC_EPS = 1e-6              # rad: the finite differences of the TCP's position Jacobian
JAC_RCOND = 1e-3            # its pseudo-inverse ignores directions this much weaker than the strongest
RELAX_ROUNDS = 4


def joint_length(qs) -> float:
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    return float(np.linalg.norm(np.diff(qs, axis=0), axis=1).sum()) if len(qs) > 1 else 0.0


class _Edges:
    """Edge certification by one checker, (certified (E,), certificates (2, E)), and the
    TCP lengths (m) of straight edges, sampled at most tcp_step_rad apart per joint."""

    def __init__(self, checker, tcp_step_rad: float):
        self.checker = checker
        self.robot = checker.robot
        self.step = float(tcp_step_rad)
        self.n_edges = 0

    def __call__(self, qa, qb):
        qa, qb = np.atleast_2d(qa), np.atleast_2d(qb)
        self.n_edges += len(qa)
        c = self.checker.certify_edges(qa, qb)
        return c.ok, np.stack([c.clearance, c.seen])

    def tcp(self, qa, qb) -> np.ndarray:
        qa, qb = np.atleast_2d(qa), np.atleast_2d(qb)
        s, e = edge_samples(qa, qb, self.step)
        r = self.robot
        p = (r.chain.fk(s)[:, r.dof] @ r.tool)[:, :3, 3]
        same = e[1:] == e[:-1]
        d = np.linalg.norm(np.diff(p, axis=0), axis=1)
        return np.bincount(e[1:][same], weights=d[same], minlength=len(qa))


def _greedy(edges: _Edges, P: np.ndarray, C: np.ndarray, L: np.ndarray):
    """(P, C, L) after joining each kept vertex to the farthest later one an accepted
    straight edge reaches without a longer TCP path (the goal first, then GREEDY_CHUNK at
    a time)."""
    keep, cert, tcp = [0], [], []
    cumL = np.concatenate([[0.0], np.cumsum(L)])
    i, m = 0, len(P)
    while i < m - 1:
        nxt, c_nxt, l_nxt = i + 1, C[:, i], L[i]
        cands = np.arange(m - 1, i + 1, -1)
        chunks = [cands[:1]] + [cands[k:k + GREEDY_CHUNK] for k in range(1, len(cands), GREEDY_CHUNK)]
        for js in chunks:
            if not len(js):
                continue
            lj = edges.tcp(np.repeat(P[i][None], len(js), axis=0), P[js])
            fit = lj <= cumL[js] - cumL[i]
            js, lj = js[fit], lj[fit]
            if not len(js):
                continue
            ok, c = edges(np.repeat(P[i][None], len(js), axis=0), P[js])
            if ok.any():
                k = int(np.argmax(ok))
                nxt, c_nxt, l_nxt = int(js[k]), c[:, k], lj[k]
                break
        keep.append(nxt)
        cert.append(c_nxt)
        tcp.append(l_nxt)
        i = nxt
    return P[keep], np.array(cert).T.reshape(2, -1), np.array(tcp)


def _gain(old_j, new_j, old_l, new_l, by: float = GAIN_TOL) -> bool:
    """The TCP length (m) does not grow and the objective (module doc) shrinks by more
    than ``by`` (joint lengths rad)."""
    return new_l <= old_l and new_l + TCP_PER_RAD * new_j < old_l + TCP_PER_RAD * old_j - by


def _random(edges: _Edges, P, C, L, tries: int, rng: np.random.Generator):
    """``tries`` random shortcuts between points on the polyline; returns (P, C, L, accepted)."""
    accepted = 0
    for _ in range(tries):
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        if len(P) < 3 or cum[-1] <= 0:
            break
        s = np.sort(rng.uniform(0.0, cum[-1], 2))
        i, j = (np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
        if i == j:
            continue                             # one edge: already straight
        ta, tb = (s[0] - cum[i]) / seg[i], (s[1] - cum[j]) / seg[j]
        a = P[i] + ta * (P[i + 1] - P[i])
        b = P[j] + tb * (P[j + 1] - P[j])
        # the new edge a-b and the pieces P[i]-a, b-P[j+1] of the edges a and b lie on
        qa, qb = np.stack([a, P[i], b]), np.stack([b, a, P[j + 1]])
        lab = edges.tcp(qa, qb)
        new_j = float(np.linalg.norm(b - a)) + ta * seg[i] + (1 - tb) * seg[j]
        if not _gain(seg[i:j + 1].sum(), new_j, L[i:j + 1].sum(), lab.sum()):
            continue
        ok, c = edges(qa[:1], qb[:1])                      # the new edge first: the pieces lie on free edges
        if not ok[0]:
            continue
        ok, c2 = edges(qa[1:], qb[1:])
        if not ok.all():
            continue
        c = np.concatenate([c, c2], axis=1)
        P = np.concatenate([P[:i + 1], a[None], b[None], P[j + 1:]])
        C = np.concatenate([C[:, :i], c[:, [1, 0, 2]], C[:, j + 1:]], axis=1)
        L = np.concatenate([L[:i], lab[[1, 0, 2]], L[j + 1:]])
        accepted += 1
    return _drop_repeats(P, C, L) + (accepted,)


def _relax(edges: _Edges, P, C, L):
    """Interior vertices moved, in order, for up to RELAX_ROUNDS rounds; returns
    (P, C, L, moves). A vertex whose last try failed is tried again only after it or a
    neighbour moved (its candidates would be the same)."""
    P, C, L = P.copy(), C.copy(), L.copy()
    moves, clock = 0, 0
    changed = np.zeros(len(P), dtype=np.int64)          # when each vertex last moved
    failed = np.full(len(P), -1, dtype=np.int64)        # when its last try failed
    for _ in range(RELAX_ROUNDS):
        moved = 0
        for k in range(1, len(P) - 1):
            clock += 1
            if failed[k] > changed[k - 1:k + 2].max():
                continue
            if _move_vertex(edges, P, C, L, k):
                changed[k], moved = clock, moved + 1
            else:
                failed[k] = clock
        moves += moved
        if not moved:
            break
    return _drop_repeats(P, C, L) + (moves,)


def _move_vertex(edges: _Edges, P, C, L, k: int) -> bool:
    """Move P[k] (in place, with its two edges' C and L) to the candidate (``_candidates``)
    with the shortest TCP path among those that gain more than RELAX_MIN_GAIN (objective)
    and whose two edges the checker accepts (certified one at a time, shortest first)."""
    a, b = P[k - 1], P[k + 1]
    v = _candidates(edges, a, P[k], b)                                    # (S, n)
    S = len(v)
    lt = edges.tcp(np.concatenate([np.repeat(a[None], S, axis=0), v]),
                   np.concatenate([v, np.repeat(b[None], S, axis=0)]))     # (2S,): the edges in, then out
    j2 = np.linalg.norm(v - a, axis=1) + np.linalg.norm(b - v, axis=1)
    old_j = float(np.linalg.norm(P[k] - a) + np.linalg.norm(b - P[k]))
    good = np.array([s for s in range(S) if _gain(old_j, j2[s], L[k - 1] + L[k], lt[s] + lt[S + s], RELAX_MIN_GAIN)],
                    dtype=np.int64)
    for s in good[np.argsort(lt[good] + lt[S + good], kind="stable")]:    # the shortest TCP path first
        ok, c = edges(np.stack([a, v[s]]), np.stack([v[s], b]))
        if ok.all():
            P[k], C[:, k - 1], C[:, k], L[k - 1], L[k] = v[s], c[:, 0], c[:, 1], lt[s], lt[S + s]
            return True
    return False


def _candidates(edges: _Edges, a, v, b) -> np.ndarray:
    """RELAX_STEPS of the way toward the midpoint of a and b (never longer in joint space:
    the two edges' length is convex in v, least at the midpoint), and as far along the
    step that moves the TCP of v toward the straight line between a's and b's TCPs (least
    squares, by the position Jacobian) and, in the Jacobian's null space, v toward that
    midpoint. Those within the joint limits (the edges between them stay within)."""
    r, n = edges.robot, len(v)
    Q = np.concatenate([np.stack([a, v, b]), v + JAC_EPS * np.eye(n)])
    p = (r.chain.fk(Q)[:, r.dof] @ r.tool)[:, :3, 3]
    J = (p[3:] - p[1]).T / JAC_EPS                                           # (3, n)
    u = (p[2] - p[0]) / max(float(np.linalg.norm(p[2] - p[0])), 1e-12)
    dx = p[0] + np.dot(p[1] - p[0], u) * u - p[1]                            # v's TCP to the line
    Jp = np.linalg.pinv(J, rcond=JAC_RCOND)
    mid = (a + b) / 2 - v
    f = np.array(RELAX_STEPS)[:, None]
    out = np.concatenate([v + f * mid, v + f * (Jp @ dx + (np.eye(n) - Jp @ J) @ mid)])
    return out[r.within_limits(out, 0.0)]


def _drop_repeats(P, C, L):
    """Drop vertices that coincide with the one kept before them, with the zero-length edge
    to them (the exact goal stays: the vertex kept before it goes instead)."""
    vert, edge = [0], []
    for k in range(1, len(P)):
        if np.linalg.norm(P[k] - P[vert[-1]]) > SAME_TOL:
            vert.append(k); edge.append(k - 1)
        elif k == len(P) - 1 and len(vert) > 1:
            vert[-1] = k                      # the edge into the dropped vertex now ends at the goal
    return P[vert], C[:, edge], L[edge]


def _densify(edges: _Edges, P: np.ndarray, C: np.ndarray, max_step_rad: float):
    """Split every edge on which a joint moves more than max_step_rad into equal pieces,
    each with a certificate of its own (an edge whose pieces are not all accepted stays
    whole)."""
    n = np.maximum(1, np.ceil(np.abs(np.diff(P, axis=0)).max(axis=1) / max_step_rad - 1e-9).astype(np.int64))
    if (n == 1).all():
        return P, C
    long_ = np.flatnonzero(n > 1)
    qa, qb, owner = [], [], []
    for e in long_:
        t = np.linspace(0.0, 1.0, n[e] + 1)[:, None]
        q = P[e] + t * (P[e + 1] - P[e])
        q[-1] = P[e + 1]
        qa.append(q[:-1]); qb.append(q[1:]); owner += [e] * int(n[e])
    qa, qb, owner = np.concatenate(qa), np.concatenate(qb), np.array(owner)
    ok, c = edges(qa, qb)
    outP, outC = [P[:1]], []
    for e in range(len(P) - 1):
        mine = np.flatnonzero(owner == e)
        if len(mine) and ok[mine].all():
            outP.append(qb[mine])
            outC.append(c[:, mine])
        else:
            outP.append(P[e + 1][None])
            outC.append(C[:, [e]])
    return np.concatenate(outP), np.concatenate(outC, axis=1)


def shortcut_path(checker, qs, certs, tries: int, max_step_rad: float | None, seed: int = 0,
                  tcp_step_rad: float = np.radians(1.0)):
    """The path qs (M, n) shortened (module doc); returns (qs', certificates' (2, M'-1) or
    None when some edge has none, info). certs: (2, M-1) the validation's certificates of
    qs's edges, or None (nan: unknown). max_step_rad None: no re-densifying. tcp_step_rad:
    the TCP lengths' sampling (the path's reported TCP length should use the same)."""
    if not certifies(checker):
        raise ValueError("shortcut_path needs a checker that certifies motions (mode 'certified')")
    P = np.array(qs, dtype=np.float64)
    C = np.array(certs, dtype=np.float64) if certs is not None else np.full((2, max(len(P) - 1, 0)), np.nan)
    edges = _Edges(checker, tcp_step_rad)
    L = edges.tcp(P[:-1], P[1:]) if len(P) > 1 else np.zeros(0)
    info = {"points_before": int(len(P)), "joint_length_before_rad": joint_length(P),
            "tcp_length_before_m": float(L.sum())}
    accepted = moves = 0
    if len(P) > 2:
        P, C, L = _greedy(edges, P, C, L)
        P, C, L, accepted = _random(edges, P, C, L, tries, np.random.default_rng(seed))
        P, C, L = _greedy(edges, P, C, L)
        P, C, L, moves = _relax(edges, P, C, L)
        P, C, L = _greedy(edges, P, C, L)
    if max_step_rad is not None and len(P) > 1:
        P, C = _densify(edges, P, C, max_step_rad)
        L = edges.tcp(P[:-1], P[1:])
    P[0], P[-1] = qs[0], qs[-1]                    # bit-for-bit (they are never moved)
    info.update(points_after=int(len(P)), joint_length_after_rad=joint_length(P), tcp_length_after_m=float(L.sum()),
                random_accepted=int(accepted), relax_moves=int(moves), edges_checked=int(edges.n_edges))
    return P, (None if np.isnan(C).any() else C), info
