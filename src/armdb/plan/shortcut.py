"""Shortcutting a validated joint path with straight edges the same exact checker accepts.

The grid planners' paths run through grid points (20 deg apart for arm5), so they are
polylines with corners the straight motion would not need. ``shortcut_path`` shortens
such a path in three passes, each keeping the exact start and goal:

1. greedy: from the start, the straight edge to the farthest later vertex the checker
   accepts, then on from that vertex to the goal;
2. ``tries`` seeded random shortcuts: two points drawn uniformly by joint-space arc length
   on the polyline (on its edges, not only its vertices) are joined by a straight edge
   when that shortens the path and the checker accepts the new edge and the two pieces of
   the edges the points lie on; then the greedy pass once more;
3. re-densify: an edge on which some joint moves more than ``max_step_rad`` is split into
   equal pieces (the trajectory stage fits its spline through the vertices, and close
   vertices keep it near the certified polyline).

The checker must certify motions (armdb.cspace.exact.Checker in mode "certified"): a
shortcut edge grazes the obstacles by construction, where samples of it (mode "sampled")
could pass between an obstacle's corner and miss it. Every edge of the result carries its
own certificate (certified clearance, closest distance seen): a kept edge the one
validation gave it, every new edge and piece one certified here. No pass makes the path
longer in joint space (Euclidean, rad).
"""

from __future__ import annotations

import numpy as np

from ..cspace.exact import certifies

GREEDY_CHUNK = 8            # candidate edges certified per call in the greedy pass
SAME_TOL = 1e-12            # rad: points this close are one vertex


def joint_length(qs) -> float:
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    return float(np.linalg.norm(np.diff(qs, axis=0), axis=1).sum()) if len(qs) > 1 else 0.0


class _Edges:
    """Edge certification by one checker: (certified (E,), certificates (2, E))."""

    def __init__(self, checker):
        self.checker = checker
        self.n_edges = 0

    def __call__(self, qa, qb):
        qa, qb = np.atleast_2d(qa), np.atleast_2d(qb)
        self.n_edges += len(qa)
        c = self.checker.certify_edges(qa, qb)
        return c.ok, np.stack([c.clearance, c.seen])


def _greedy(edges: _Edges, P: np.ndarray, C: np.ndarray):
    """Vertices and certificates after joining each kept vertex to the farthest later one
    an accepted straight edge reaches (the goal first, then GREEDY_CHUNK at a time)."""
    keep, cert = [0], []
    i, m = 0, len(P)
    while i < m - 1:
        nxt, c_nxt = i + 1, C[:, i]
        cands = np.arange(m - 1, i + 1, -1)
        chunks = [cands[:1]] + [cands[k:k + GREEDY_CHUNK] for k in range(1, len(cands), GREEDY_CHUNK)]
        for js in chunks:
            if not len(js):
                continue
            ok, c = edges(np.repeat(P[i][None], len(js), axis=0), P[js])
            if ok.any():
                k = int(np.argmax(ok))
                nxt, c_nxt = int(js[k]), c[:, k]
                break
        keep.append(nxt)
        cert.append(c_nxt)
        i = nxt
    return P[keep], np.array(cert).T.reshape(2, -1)


def _random(edges: _Edges, P: np.ndarray, C: np.ndarray, tries: int, rng: np.random.Generator):
    """``tries`` random shortcuts between points on the polyline; returns (P, C, accepted)."""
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
        old = (1 - ta) * seg[i] + seg[i + 1:j].sum() + tb * seg[j]
        new = float(np.linalg.norm(b - a))
        if not new < old - 1e-9:
            continue
        # the new edge a-b and the pieces P[i]-a, b-P[j+1] of the edges a and b lie on
        ok, c = edges(np.stack([a, P[i], b]), np.stack([b, a, P[j + 1]]))
        if not ok.all():
            continue
        P = np.concatenate([P[:i + 1], a[None], b[None], P[j + 1:]])
        C = np.concatenate([C[:, :i], c[:, [1, 0, 2]], C[:, j + 1:]], axis=1)
        accepted += 1
    return _drop_repeats(P, C) + (accepted,)


def _drop_repeats(P, C):
    """Drop vertices that coincide with the one kept before them, with the zero-length edge
    to them (the exact goal stays: the vertex kept before it goes instead)."""
    vert, edge = [0], []
    for k in range(1, len(P)):
        if np.linalg.norm(P[k] - P[vert[-1]]) > SAME_TOL:
            vert.append(k); edge.append(k - 1)
        elif k == len(P) - 1 and len(vert) > 1:
            vert[-1] = k                      # the edge into the dropped vertex now ends at the goal
    return P[vert], C[:, edge]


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


def shortcut_path(checker, qs, certs, tries: int, max_step_rad: float | None, seed: int = 0):
    """The path qs (M, n) shortened (module doc); returns (qs', certificates' (2, M'-1) or
    None when some edge has none, info). certs: (2, M-1) the validation's certificates of
    qs's edges, or None (nan: unknown). max_step_rad None: no re-densifying."""
    if not certifies(checker):
        raise ValueError("shortcut_path needs a checker that certifies motions (mode 'certified')")
    P = np.array(qs, dtype=np.float64)
    info = {"points_before": int(len(P)), "joint_length_before_rad": joint_length(P)}
    C = np.array(certs, dtype=np.float64) if certs is not None else np.full((2, max(len(P) - 1, 0)), np.nan)
    edges = _Edges(checker)
    accepted = 0
    if len(P) > 2:
        P, C = _greedy(edges, P, C)
        P, C, accepted = _random(edges, P, C, tries, np.random.default_rng(seed))
        P, C = _greedy(edges, P, C)
    if max_step_rad is not None and len(P) > 1:
        P, C = _densify(edges, P, C, max_step_rad)
    P[0], P[-1] = qs[0], qs[-1]                    # bit-for-bit (they are never moved)
    info.update(points_after=int(len(P)), joint_length_after_rad=joint_length(P), random_accepted=int(accepted),
                edges_checked=int(edges.n_edges))
    return P, (None if np.isnan(C).any() else C), info
