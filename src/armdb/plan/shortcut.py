"""Shortcutting a validated joint path with straight edges the same exact checker accepts.

The grid planners' paths run through grid points (20 deg apart for arm5), so they are
polylines with corners the straight motion would not need. ``shortcut_path`` shortens
such a path in passes, each keeping the exact start and goal:

1. greedy: from the start, the straight edge to the farthest later vertex the checker
   accepts with no longer a TCP path (the goal first), then on from that vertex;
2. corner cuts: each interior vertex replaced by the points 1/2 (else 1/4) of the way
   along its two edges, joined by a straight edge (CUT_STEPS; all vertices at once);
3. relax: each interior vertex moved 3/4, 3/8 or 1/8 of the way toward the midpoint of
   its neighbours, or of the step that moves its TCP toward the straight line between its
   neighbours' TCPs (by the position Jacobian; in its null space toward the midpoint): of
   the moves that gain and whose two new edges the checker accepts, the one with the
   shortest TCP path; the odd-numbered vertices together, then the even ones, RELAX_ROUNDS
   times;
4. corner cuts once more;
5. ``tries`` seeded random shortcuts (none by default): two points drawn uniformly by
   joint-space arc length on the polyline (on its edges, not only its vertices), all draws
   at once, joined by straight edges, the largest gains first, the ones that do not
   overlap certified together until none is left;
6. re-densify: an edge on which some joint moves more than ``max_step_rad`` is split into
   equal pieces (the trajectory stage fits its spline through the vertices, and close
   vertices keep it near the certified polyline).

Passes 1-4 run in the core in one call (``Certifier.shortcut``, cpp/shortcut.cpp; the numpy
passes they replaced are tests/shortcut_reference.py, which a test holds them to); pass 5
runs here, and pass 6 in the same core call when there is no pass 5 (``_densify`` here
otherwise; a test holds the two equal). Each pass certifies its candidates in batches (one
certification batch per round of candidates, at most one candidate per vertex or stretch of
the path, so no certification is spent on a candidate a better one makes moot); the greedy
pass certifies its candidates one at a time, farthest first, since the first accepted one
ends its search.
Measured on arm5's step-20 database (the paper's five scenes and 100 Table 6 scenes, the
validated paths of the 3-2 split) against the passes of commit 71cc75e (greedy, 50 random
tries one at a time, greedy, relax in up to four rounds, greedy): a quarter of the time per
path (median 3.6 against 14.3 ms; on the 49 paths the greedy pass makes straight 0.8 against
1.3 ms, on the others 5.5 against 24 ms) for TCP paths 0.4 % shorter on average (median
ratio 1.000; 20 paths more than 1 % longer, at worst 10 %, 20 more than 1 % shorter). 50
random shortcuts after passes 1-4 gain another 0.3 % at 1.6 times the time. In the core,
passes 1-4 take 2.2 times less time than the numpy ones over those 105 paths
(BENCHMARKS.md).

The objective: the TCP path length (m; the tool centre point's path, each edge sampled at
most ``tcp_step_rad`` apart per joint, as ``plan.validate.tcp_path_length`` measures it)
plus TCP_PER_RAD times the joint-space length (Euclidean, rad). A change of passes 2-5 is
made only when it does not lengthen the TCP path and shortens the objective, and a greedy
edge is no longer in TCP path than the stretch it replaces (nor in joint space), so the
result is never longer than the input in TCP path and objective (re-densifying splits
straight edges: their TCP length changes by sampling alone, well below a micrometre). A
corner cut or random shortcut leaves pieces of edges, measured on their own: a round of
cuts is kept only when the whole path's TCP length and objective did not grow. The joint
length never grows in passes 1, 2, 4 and 5 (a straight edge is never longer than the
polyline it replaces) nor by a move toward the midpoint (the two edges' length is convex
in the vertex, least at the midpoint); a move toward the TCP line can lengthen it, by less
than the TCP length it saves / TCP_PER_RAD.

The checker must certify motions (armdb.cspace.exact.Checker in mode "certified"): a
shortcut edge grazes the obstacles by construction, where samples of it (mode "sampled")
could pass between an obstacle's corner and miss it. Every edge of the result carries its
own certificate (certified clearance, closest distance seen): a kept edge the one
validation gave it, every new edge one certified here (a greedy edge to the goal is
certified as the pieces re-densifying splits it into, each with its own), and a piece a
corner cut or random shortcut leaves of a certified edge that edge's clearance (the balls
that cover the edge cover the piece) with no closest distance seen (inf: the edge's may
lie off the piece).
"""

from __future__ import annotations

import numpy as np

from ..cspace.exact import certifies

SAME_TOL = 1e-12            # rad: points this close are one vertex
GAIN_TOL = 1e-9             # m: an objective this little shorter is no gain
TCP_PER_RAD = 0.3           # m/rad: the objective is TCP length + TCP_PER_RAD * joint length
CUT_STEPS = (0.5, 0.25)     # cut: fractions of a vertex's edges cut off its corner (<= 1/2)
CUT_MIN_GAIN = 1e-4         # m: a corner cut gains at least this much objective
RELAX_STEPS = (0.75, 0.375, 0.125)  # relax: fractions of each candidate move (_candidates)
RELAX_MIN_GAIN = 1e-3       # m: a relax move gains at least this much objective
RELAX_ROUNDS = 1            # relax: rounds, each the odd-numbered vertices, then the even ones
JAC_EPS = 1e-6              # rad: the finite differences of the TCP's position Jacobian
JAC_RCOND = 1e-3            # its pseudo-inverse ignores directions this much weaker than the strongest
SCREEN_STEP_RAD = np.radians(4.0)   # random: candidates ranked by TCP lengths sampled this coarsely


def joint_length(qs) -> float:
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    return float(np.linalg.norm(np.diff(qs, axis=0), axis=1).sum()) if len(qs) > 1 else 0.0


def _norms(x) -> np.ndarray:
    return np.sqrt((x * x).sum(axis=-1))


class _Edges:
    """Edge certification by one checker, (certified (E,), certificates (2, E)), and the
    TCP lengths (m) of straight edges."""

    def __init__(self, checker, tcp_step_rad: float, split_rad: float | None):
        self.checker = checker
        self.robot = checker.robot
        self.step = float(tcp_step_rad)
        self.split = split_rad
        self.parts = {}             # (qa bytes, qb bytes) -> its pieces' certificates (2, k) (_passes)
        self.n_edges = 0

    def __call__(self, qa, qb):
        self.n_edges += len(qa)
        c = self.checker.certify_edges(qa, qb)
        return c.ok, np.array([c.clearance, c.seen])

    def tcp(self, qa, qb, step: float | None = None) -> np.ndarray:
        """TCP lengths (E,) of the edges qa[i] -> qb[i] (both (E, n)), sampled as
        plan.validate.edge_samples samples them: at most tcp_step_rad (or ``step``) apart
        per joint (the chain's ``tcp_lengths``)."""
        if not len(qa):
            return np.zeros(0)
        return self.robot.chain.tcp_lengths(np.ascontiguousarray(qa, dtype=np.float64),
                                            np.ascontiguousarray(qb, dtype=np.float64), step or self.step)


def _piece(C, e):
    """The certificate of a piece of edge e: its clearance bound holds (the balls that
    cover the edge cover the piece); the closest distance seen on the edge may lie off
    the piece: none seen (inf)."""
    return [C[0, e], np.inf]


def _passes(edges: _Edges, P, C, L, l_goal: float, densify: bool = False):
    """Passes 1-4 in the core (``Certifier.shortcut``, cpp/shortcut.cpp): greedy, corner cuts,
    relax, corner cuts; returns (P, C, L, cuts, moves). The greedy edges to the goal it
    certified as pieces are kept for re-densifying (``edges.parts``); ``densify``: the core
    re-densifies as ``_densify`` does (with no random shortcuts after the passes)."""
    ch = edges.checker
    r = ch.certifier.shortcut(np.ascontiguousarray(P), np.ascontiguousarray(C), np.ascontiguousarray(L), float(l_goal),
                              edges.robot.lower, edges.robot.upper, edges.step, edges.split or 0.0, TCP_PER_RAD,
                              SAME_TOL, list(CUT_STEPS), CUT_MIN_GAIN, list(RELAX_STEPS), RELAX_MIN_GAIN,
                              RELAX_ROUNDS, JAC_EPS, JAC_RCOND, ch.threads, densify)
    edges.n_edges += int(r["n_edges"])
    ch.n_checks += int(r["evals"])
    for qa, qb, c in r["pieces"]:
        edges.parts[qa.tobytes(), qb.tobytes()] = c
    return r["P"], r["certs"], r["L"], int(r["cuts"]), int(r["moves"])


def _random(edges: _Edges, P, C, L, tries: int, rng: np.random.Generator):
    """``tries`` random shortcuts between points on the polyline, drawn at once: two
    points drawn uniformly by joint-space arc length (on its edges, not only its vertices)
    joined by a straight edge, the largest estimated gains first (TCP lengths sampled
    SCREEN_STEP_RAD apart, then measured), non-overlapping ones certified together;
    returns (P, C, L, accepted)."""
    n = P.shape[1]
    seg = _norms(np.diff(P, axis=0))
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    cumL = np.concatenate([[0.0], np.cumsum(L)])
    s = np.sort(rng.uniform(0.0, cum[-1], (tries, 2)), axis=1)
    i, j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1).T
    two = i < j                                        # on one edge: already straight
    s, i, j = s[two], i[two], j[two]
    if not len(i):
        return P, C, L, 0
    ta, tb = (s[:, 0] - cum[i]) / seg[i], (s[:, 1] - cum[j]) / seg[j]
    a = P[i] + ta[:, None] * (P[i + 1] - P[i])
    b = P[j] + tb[:, None] * (P[j + 1] - P[j])
    # the new edge a-b, and the pieces P[i]-a, b-P[j+1] of the edges a and b lie on
    qa, qb = np.stack([a, P[i], b], axis=1), np.stack([b, a, P[j + 1]], axis=1)     # (K, 3, n)
    old_l = cumL[j + 1] - cumL[i]
    old = old_l + TCP_PER_RAD * (cum[j + 1] - cum[i])
    new_j = TCP_PER_RAD * (_norms(b - a) + ta * seg[i] + (1 - tb) * seg[j])
    lab = edges.tcp(qa.reshape(-1, n), qb.reshape(-1, n), max(edges.step, SCREEN_STEP_RAD)).reshape(-1, 3)
    gain = old - new_j - lab.sum(axis=1)
    left = np.argsort(-gain, kind="stable")
    left = left[gain[left] > GAIN_TOL]
    taken = np.zeros(len(seg), dtype=bool)
    done = []
    while len(left):
        layer, used = [], taken.copy()                 # overlapping no accepted one nor a better one here
        for g in left:
            if not used[i[g]:j[g] + 1].any():
                layer.append(g)
                used[i[g]:j[g] + 1] = True
        left = np.array([g for g in left if g not in layer], dtype=np.int64)
        layer = np.array(layer)
        lab[layer] = edges.tcp(qa[layer].reshape(-1, n), qb[layer].reshape(-1, n)).reshape(-1, 3)
        new_l = lab[layer].sum(axis=1)
        layer = layer[(new_l <= old_l[layer]) & (old[layer] - new_j[layer] - new_l > GAIN_TOL)]
        if len(layer):
            ok, c = edges(a[layer], b[layer])
            for g, cg in zip(layer[ok], c[:, ok].T):
                taken[i[g]:j[g] + 1] = True
                done.append((g, cg))
            left = np.array([g for g in left if not taken[i[g]:j[g] + 1].any()], dtype=np.int64)
    for g, c in sorted(done, key=lambda x: -i[x[0]]):  # spliced from the back
        ig, jg = i[g], j[g]
        P = np.concatenate([P[:ig + 1], a[g][None], b[g][None], P[jg + 1:]])
        C = np.concatenate([C[:, :ig], np.array([_piece(C, ig), c, _piece(C, jg)]).T, C[:, jg + 1:]], axis=1)
        L = np.concatenate([L[:ig], lab[g, [1, 0, 2]], L[jg + 1:]])
    return _drop_repeats(P, C, L) + (len(done),)


def _drop_repeats(P, C, L):
    """Drop vertices that coincide with the one before them, with the zero-length edge to
    them (the exact goal stays: the vertex before it goes instead)."""
    edge = np.flatnonzero(_norms(np.diff(P, axis=0)) > SAME_TOL)
    if len(edge) == len(P) - 1:
        return P, C, L
    vert = np.concatenate([[0], edge + 1])
    if vert[-1] != len(P) - 1 and len(vert) > 1:
        vert[-1] = len(P) - 1                   # the edge into the dropped vertex now ends at the goal
    return P[vert], C[:, edge], L[edge]


def _pieces(qa, qb, max_step_rad: float):
    """The edges qa[i] -> qb[i] split into equal pieces on which no joint moves more than
    max_step_rad: (their starts, ends (sum n, dof), pieces per edge n (E,)); an edge's last
    piece ends at qb[i] exactly."""
    d = qb - qa
    n = np.maximum(1, np.ceil(np.abs(d).max(axis=1) / max_step_rad - 1e-9)).astype(np.int64)
    last = np.cumsum(n + 1) - 1                          # each edge's last sample
    t = (np.arange(last[-1] + 1) - (last - n).repeat(n + 1)) / n.repeat(n + 1)
    q = qa.repeat(n + 1, axis=0)
    q += t[:, None] * d.repeat(n + 1, axis=0)
    q[last] = qb
    start = np.ones(len(q), dtype=bool)
    start[last] = False                                  # a piece starts at every sample but an edge's last
    return q[start], q[1:][start[:-1]], n


def _densify(edges: _Edges, P, C, L):
    """Split every edge on which a joint moves more than split_rad into equal pieces, each
    with a certificate (the one kept when the edge was certified as these pieces, else one
    certified now) and TCP length of its own (an edge whose pieces are not all accepted
    stays whole)."""
    pa, pb, n = _pieces(P[:-1], P[1:], edges.split)
    if (n == 1).all():
        return P, C, L
    starts = np.cumsum(n) - n
    cert = np.full((2, len(pa)), np.nan)
    todo = np.zeros(len(pa), dtype=bool)
    for e in np.flatnonzero(n > 1):
        sl = slice(starts[e], starts[e] + n[e])
        kept = edges.parts.get((P[e].tobytes(), P[e + 1].tobytes()))
        if kept is not None:
            cert[:, sl] = kept
        else:
            todo[sl] = True
    ok = np.ones(len(pa), dtype=bool)
    if todo.any():
        ok[todo], cert[:, todo] = edges(pa[todo], pb[todo])
    lp = np.full(len(pa), np.nan)
    split = np.repeat(n > 1, n)
    lp[split] = edges.tcp(pa[split], pb[split])
    outP, outC, outL = [P[:1]], [], []
    for e in range(len(P) - 1):
        sl = slice(starts[e], starts[e] + n[e])
        if n[e] > 1 and ok[sl].all():
            outP.append(pb[sl]); outC.append(cert[:, sl]); outL.append(lp[sl])
        else:
            outP.append(P[e + 1][None]); outC.append(C[:, [e]]); outL.append(L[[e]])
    return np.concatenate(outP), np.concatenate(outC, axis=1), np.concatenate(outL)


def shortcut_path(checker, qs, certs, tries: int, max_step_rad: float | None, seed: int = 0,
                  tcp_step_rad: float = np.radians(1.0)):
    """The path qs (M, n) shortened (module doc); returns (qs', certificates' (2, M'-1) or
    None when some edge has none, info). certs: (2, M-1) the validation's certificates of
    qs's edges, or None (nan: unknown). max_step_rad None: no re-densifying. tcp_step_rad:
    the TCP lengths' sampling (the path's reported TCP length should use the same)."""
    if not certifies(checker) or getattr(checker, "certifier", None) is None:
        raise ValueError("shortcut_path needs armdb's Checker in mode 'certified': its core certifies motions")
    P = np.array(qs, dtype=np.float64)
    C = np.array(certs, dtype=np.float64) if certs is not None else np.full((2, max(len(P) - 1, 0)), np.nan)
    edges = _Edges(checker, tcp_step_rad, max_step_rad)
    L = edges.tcp(np.concatenate([P[:-1], P[:1]]), np.concatenate([P[1:], P[-1:]])) if len(P) > 1 else np.zeros(1)
    L, l_goal = L[:-1], L[-1]                      # the edges', and the straight edge's from start to goal
    info = {"points_before": int(len(P)), "joint_length_before_rad": joint_length(P),
            "tcp_length_before_m": float(L.sum())}
    accepted = cuts = moves = 0
    in_core = max_step_rad is not None and tries <= 0 and len(P) > 1   # the core re-densifies too
    if len(P) > 2 or in_core:
        P, C, L, cuts, moves = _passes(edges, P, C, L, l_goal, in_core)
    if len(P) > 2 and tries > 0:
        P, C, L, accepted = _random(edges, P, C, L, tries, np.random.default_rng(seed))
    if max_step_rad is not None and len(P) > 1 and not in_core:
        P, C, L = _densify(edges, P, C, L)
    P[0], P[-1] = qs[0], qs[-1]                    # bit-for-bit (they are never moved)
    info.update(points_after=int(len(P)), joint_length_after_rad=joint_length(P), tcp_length_after_m=float(L.sum()),
                corner_cuts=int(cuts), relax_moves=int(moves), random_accepted=int(accepted),
                edges_checked=int(edges.n_edges))
    return P, (None if np.isnan(C).any() else C), info
