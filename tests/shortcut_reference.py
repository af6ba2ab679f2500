"""The shortcut's passes 1-4 (greedy, corner cuts, relax, corner cuts) in numpy, as
armdb.plan.shortcut ran them before they moved to the core (cpp/shortcut.cpp): the
reference test_shortcut.py holds the core's passes to."""

import numpy as np

from armdb.plan.shortcut import (CUT_MIN_GAIN, CUT_STEPS, JAC_EPS, JAC_RCOND, RELAX_MIN_GAIN, RELAX_ROUNDS,
                                 RELAX_STEPS, TCP_PER_RAD, _drop_repeats, _Edges, _norms, _piece, _pieces)


class _RefEdges(_Edges):
    def __call__(self, qa, qb, pieces: bool = False):
        """pieces (with a split_rad): each edge certified as the pieces _densify splits it
        into; its certificate is theirs merged (it is their union), and theirs are kept."""
        if not pieces or self.split is None:
            return super().__call__(qa, qb)
        pa, pb, n = _pieces(qa, qb, self.split)
        self.n_edges += len(pa)
        c = self.checker.certify_edges(pa, pb)
        starts = np.cumsum(n) - n
        ok = np.logical_and.reduceat(c.ok, starts)
        cert = np.array([c.clearance, c.seen])
        for k in np.flatnonzero(ok & (n > 1)):
            sl = slice(starts[k], starts[k] + n[k])
            self.parts[qa[k].tobytes(), qb[k].tobytes()] = cert[:, sl]
        return ok, np.minimum.reduceat(cert, starts, axis=1)

    def points(self, q) -> np.ndarray:
        """TCP positions (N, 3) of configurations q (N, n)."""
        return self.robot.chain.tcp(np.ascontiguousarray(q, dtype=np.float64))


def passes(checker, P, C, L, l_goal, tcp_step_rad, split_rad):
    """(P, C, L, cuts, moves, edges.parts) after passes 1-4 of the path P with its edges'
    certificates C (2, M-1) and TCP lengths L."""
    edges = _RefEdges(checker, tcp_step_rad, split_rad)
    cuts = moves = 0
    if len(P) > 2:
        P, C, L = _greedy(edges, P, C, L, l_goal)
    if len(P) > 2:
        P, C, L, cuts = _cut(edges, P, C, L)
        P, C, L, moves = _relax(edges, P, C, L)
        P, C, L, again = _cut(edges, P, C, L)
        cuts += again
    return P, C, L, cuts, moves, edges.parts


def _greedy(edges: _RefEdges, P, C, L, l_goal: float):
    """(P, C, L) after joining each kept vertex to the farthest later one an accepted
    straight edge reaches without a longer TCP path (the goal first, then the others'
    TCP lengths at once and certified farthest first, one at a time). l_goal: the TCP
    length of the edge from the start to the goal."""
    keep, cert, tcp = [0], [], []
    cumL = np.concatenate([[0.0], np.cumsum(L)])
    i, m = 0, len(P)
    while i < m - 1:
        nxt, c_nxt, l_nxt = i + 1, C[:, i], L[i]
        cands = np.arange(m - 1, i + 1, -1)
        for first, js in ((True, cands[:1]), (False, cands[1:])):     # the goal alone first
            if not len(js):
                continue
            lj = np.array([l_goal]) if first and i == 0 else edges.tcp(np.repeat(P[i][None], len(js), axis=0), P[js])
            fit = lj <= cumL[js] - cumL[i]
            for j, l in zip(js[fit], lj[fit]):
                ok, c = edges(P[i][None], P[j][None], pieces=first)
                if ok[0]:
                    nxt, c_nxt, l_nxt = int(j), c[:, 0], l
                    break
            if nxt > i + 1:
                break
        keep.append(nxt)
        cert.append(c_nxt)
        tcp.append(l_nxt)
        i = nxt
    return P[keep], np.array(cert).T.reshape(2, -1), np.array(tcp)


def _cut(edges: _RefEdges, P, C, L):
    """Corner cuts: each interior vertex v = P[k] replaced by u = v + f (P[k - 1] - v) and
    w = v + f (P[k + 1] - v) joined by a straight edge, f the first of CUT_STEPS whose cut
    does not lengthen the TCP path, gains more than CUT_MIN_GAIN (objective) and is
    accepted by the checker (all vertices at once; f <= 1/2: the cuts of neighbours do not
    overlap, each old edge keeps its middle piece). Returns (P, C, L, cuts)."""
    m, n = P.shape
    f = np.array(CUT_STEPS)
    K, F = m - 2, len(f)
    v, dp, dn = P[1:-1], P[:-2] - P[1:-1], P[2:] - P[1:-1]
    u = v[:, None] + f[:, None] * dp[:, None]                                   # (K, F, n)
    w = v[:, None] + f[:, None] * dn[:, None]
    vv = np.broadcast_to(v[:, None], u.shape)
    # per candidate the cut u-w and the two pieces it replaces, u-v and v-w
    lt = edges.tcp(np.stack([u, u, vv], axis=2).reshape(-1, n), np.stack([w, vv, w], axis=2).reshape(-1, n))
    lt = lt.reshape(K, F, 3)
    saved_j = f * (_norms(dp) + _norms(dn))[:, None] - _norms(w - u)               # (K, F)
    good = (lt[..., 0] <= lt[..., 1] + lt[..., 2]) & \
        (lt[..., 1] + lt[..., 2] - lt[..., 0] + TCP_PER_RAD * saved_j > CUT_MIN_GAIN)
    choice = np.full(K, -1)
    cert = np.zeros((2, K))
    todo = good.copy()
    while todo.any():
        ks = np.flatnonzero(todo.any(axis=1))
        fs = todo[ks].argmax(axis=1)                      # each vertex's first candidate left
        todo[ks, fs] = False
        ok, c = edges(u[ks, fs], w[ks, fs])
        choice[ks[ok]], cert[:, ks[ok]] = fs[ok], c[:, ok]
        todo[ks[ok]] = False
    cut = choice >= 0
    if not cut.any():
        return P, C, L, 0
    fk = np.zeros(m)
    fk[1:-1][cut] = f[choice[cut]]
    rows, certs, lens = [P[0]], [], []
    for k in range(1, m):
        e = k - 1
        if fk[e] or fk[k]:                                # the middle piece of edge e
            certs.append(_piece(C, e)); lens.append(np.nan)
        else:
            certs.append(C[:, e]); lens.append(L[e])
        if fk[k]:
            rows += [u[e, choice[e]], w[e, choice[e]]]
            certs.append(cert[:, e]); lens.append(lt[e, choice[e], 0])
        else:
            rows.append(P[k])
    Q, Cn, Ln = np.array(rows), np.array(certs, dtype=np.float64).T, np.array(lens)
    todo = np.isnan(Ln)
    Ln[todo] = edges.tcp(Q[:-1][todo], Q[1:][todo])
    # the pieces are measured apart: the whole path must not have grown by their sampling
    if not (Ln.sum() <= L.sum() and Ln.sum() + TCP_PER_RAD * _norms(np.diff(Q, axis=0)).sum()
            < L.sum() + TCP_PER_RAD * _norms(np.diff(P, axis=0)).sum()):
        return P, C, L, 0
    return _drop_repeats(Q, Cn, Ln) + (int(cut.sum()),)


def _relax(edges: _RefEdges, P, C, L):
    """Interior vertices moved for up to RELAX_ROUNDS rounds, each round the odd-numbered
    vertices together, then the even ones (neighbours stay put while a vertex moves);
    returns (P, C, L, moves). A vertex whose last try failed is tried again only after it
    or a neighbour moved (its candidates would be the same)."""
    P, C, L = P.copy(), C.copy(), L.copy()
    moves, clock = 0, 0
    changed = np.zeros(len(P), dtype=np.int64)          # when each vertex last moved
    failed = np.full(len(P), -1, dtype=np.int64)        # when its last try failed
    for _ in range(RELAX_ROUNDS):
        moved = 0
        for first in (1, 2):
            clock += 1
            ks = np.arange(first, len(P) - 1, 2)
            ks = ks[failed[ks] <= np.maximum(np.maximum(changed[ks - 1], changed[ks]), changed[ks + 1])]
            if not len(ks):
                continue
            ok = _move_vertices(edges, P, C, L, ks)
            changed[ks[ok]], failed[ks[~ok]] = clock, clock
            moved += int(ok.sum())
        moves += moved
        if not moved:
            break
    return _drop_repeats(P, C, L) + (moves,)


def _move_vertices(edges: _RefEdges, P, C, L, ks) -> np.ndarray:
    """Move each P[k], k in ks (no two adjacent), in place with its two edges' C and L, to
    its candidate (``_candidates``) with the shortest TCP path among those that gain more
    than RELAX_MIN_GAIN (objective) and whose two edges the checker accepts: the
    candidates of all vertices certified together, shortest first. Returns moved (len(ks),)."""
    v, owner = _candidates(edges, P, ks)                                  # (S, n), (S,)
    a, b = P[ks - 1][owner], P[ks + 1][owner]
    S = len(v)
    lt = edges.tcp(np.concatenate([a, v]), np.concatenate([v, b])).reshape(2, S)
    new_l = lt[0] + lt[1]
    old_l = (L[ks - 1] + L[ks])[owner]
    old_j = (_norms(P[ks] - P[ks - 1]) + _norms(P[ks + 1] - P[ks]))[owner]
    good = np.flatnonzero((new_l <= old_l) & (new_l + TCP_PER_RAD * (_norms(v - a) + _norms(b - v))
                                              < old_l + TCP_PER_RAD * old_j - RELAX_MIN_GAIN))
    good = good[np.lexsort((new_l[good], owner[good]))]                 # per vertex, the shortest TCP path first
    first = np.r_[True, owner[good][1:] != owner[good][:-1]]
    rank = np.arange(len(good)) - np.maximum.accumulate(np.where(first, np.arange(len(good)), 0))
    moved = np.zeros(len(ks), dtype=bool)
    for depth in range(int(rank.max(initial=-1)) + 1):
        s = good[(rank == depth) & ~moved[owner[good]]]
        if not len(s):
            break
        # a -> v, v -> b, interleaved: each pair of edges shares its end v (the certifier keeps it)
        ok, c = edges(np.stack([a[s], v[s]], axis=1).reshape(-1, a.shape[1]),
                      np.stack([v[s], b[s]], axis=1).reshape(-1, a.shape[1]))
        ok = ok[0::2] & ok[1::2]
        for t in np.flatnonzero(ok):
            st, k = s[t], ks[owner[s[t]]]
            P[k], L[k - 1], L[k] = v[st], lt[0, st], lt[1, st]
            C[:, k - 1], C[:, k] = c[:, 2 * t], c[:, 2 * t + 1]
        moved[owner[s[ok]]] = True
    return moved


def _candidates(edges: _RefEdges, P, ks):
    """For each vertex v = P[k], k in ks, between a = P[k - 1] and b = P[k + 1]: RELAX_STEPS
    of the way toward the midpoint of a and b (never longer in joint space: the two edges'
    length is convex in v, least at the midpoint), and as far along the step that moves
    the TCP of v toward the straight line between a's and b's TCPs (least squares, by the
    position Jacobian) and, in the Jacobian's null space, v toward that midpoint. Those
    within the joint limits (the edges between them stay within); returns (candidates
    (S, n), the index into ks of each)."""
    a, v, b = P[ks - 1], P[ks], P[ks + 1]
    K, n = v.shape
    Q = np.concatenate([np.stack([a, v, b], axis=1), v[:, None] + JAC_EPS * np.eye(n)], axis=1)     # (K, 3 + n, n)
    p = edges.points(Q.reshape(-1, n)).reshape(K, 3 + n, 3)
    J = np.swapaxes(p[:, 3:] - p[:, 1:2], 1, 2) / JAC_EPS                                         # (K, 3, n)
    ab = p[:, 2] - p[:, 0]
    u = ab / np.maximum(_norms(ab), 1e-12)[:, None]
    dx = p[:, 0] + ((p[:, 1] - p[:, 0]) * u).sum(axis=1)[:, None] * u - p[:, 1]                  # v's TCP to the line
    Jp = np.linalg.pinv(J, rcond=JAC_RCOND)                                                       # (K, n, 3)
    mid = (a + b) / 2 - v
    step = mid + (Jp @ (dx - (J @ mid[:, :, None])[..., 0])[:, :, None])[..., 0]
    f = np.array(RELAX_STEPS)[:, None]
    out = np.concatenate([v[:, None] + f * mid[:, None], v[:, None] + f * step[:, None]], axis=1).reshape(-1, n)
    owner = np.repeat(np.arange(K), 2 * len(RELAX_STEPS))
    inside = edges.robot.within_limits(out, 0.0)
    return out[inside], owner[inside]
