"""NSGA-II (Deb, Pratap, Agarwal, Meyarivan 2002) over a box, and a stop on hypervolume
stagnation. The loop and the stop are here; variation and survival are in C++
(cpp/nsga2.cpp, randomness from a seeded xoshiro256** state).

Each generation: binary tournaments by the crowded comparison (constraint violation
first, then non-domination rank, then crowding distance), simulated binary crossover
(probability 0.9 per mating, index 15, each variable with probability 1/2) and
polynomial mutation (index 20, each variable with probability 1/n) make as many
offspring as the population holds, exact duplicates dropped; parents and offspring
together are cut back to the population size: feasible ones by rank and crowding,
infeasible ones after them by constraint violation (the sum of the positive parts of
G). The operator parameters are pymoo's NSGA2 defaults (armdb.traj.optimize can run
pymoo's NSGA2 itself for comparison); evaluation is one call per generation on the
whole offspring array.

The stop (``Stagnation``): after every generation the feasible non-dominated set is
normalised by its own ideal and nadir points; when its hypervolume to the reference
point HV_REFERENCE (in those units) exceeds that of the set ``window`` generations
earlier, normalised the same way, by no more than ``tol`` x its own, the run ends. While
nothing is feasible the smallest constraint violation takes its place (relative gain).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _core

HV_REFERENCE = 1.1            # per objective, in units of the current front's range from its ideal point


# -- ranking and variation (C++: cpp/nsga2.cpp) ---------------------------------------------------
def nondominated_ranks(F) -> np.ndarray:
    """Non-domination rank (N,) of each row of F (N, m), minimised: 0 for the first front."""
    return _core.nondominated_ranks(np.asarray(F, dtype=np.float64).reshape(len(F), -1))


def crowding(F) -> np.ndarray:
    """Crowding distance (N,) of the rows of one front F (N, m): inf at each objective's
    extremes (and for fronts of at most two), else the sum of the normalised neighbour gaps."""
    return _core.crowding_distance(np.asarray(F, dtype=np.float64).reshape(len(F), -1))


def violation(G) -> np.ndarray:
    """Constraint violation (N,): the sum of the positive parts of G (N, k)."""
    return np.maximum(np.asarray(G, dtype=np.float64), 0.0).sum(axis=1)


def survive(F, CV, n: int):
    """Indices of the n survivors of F (N, m) with violations CV (N,), their rank (inf for
    the infeasible) and crowding: feasible rows by fronts, the last front cut by crowding
    distance, then infeasible rows by violation."""
    return _core.nsga2_survive(F, CV, n)


# -- hypervolume and the stop -------------------------------------------------------------------------
def hypervolume(F, ref) -> float:
    """Hypervolume of the region the points F (N, m) (minimised) dominate, bounded by ref
    (m,). Exact: a sweep for two objectives (C++), pymoo's indicator (moocore) for more."""
    F = np.asarray(F, dtype=np.float64).reshape(-1, len(ref))
    ref = np.asarray(ref, dtype=np.float64)
    F = F[np.all(F < ref, axis=1)]
    if not len(F):
        return 0.0
    if F.shape[1] == 1:
        return float(ref[0] - F[:, 0].min())
    if F.shape[1] > 2:
        from pymoo.indicators.hv import HV
        return float(HV(ref_point=ref)(F))
    return _core.hypervolume_2d(F, ref)


def normalised_hv(F, ideal, nadir) -> float:
    """Hypervolume of F in units of (nadir - ideal) from ideal, reference HV_REFERENCE each.
    An objective whose range is at rounding level (one point, or equal points that differ in
    the last digits) keeps unit span: its differences do not count."""
    ideal, nadir = np.asarray(ideal, dtype=np.float64), np.asarray(nadir, dtype=np.float64)
    rounding = 1e-9 * np.maximum(np.abs(ideal), np.abs(nadir))
    span = np.where(nadir - ideal > rounding, nadir - ideal, 1.0)
    Fn = (np.asarray(F) - ideal) / span
    ref = np.full(len(ideal), HV_REFERENCE)
    return _core.hypervolume_2d(Fn, ref) if len(ideal) == 2 else hypervolume(Fn, ref)   # C++ drops F >= ref


@dataclass
class Stagnation:
    """Stop when the front's hypervolume (or, while nothing is feasible, the least
    violation) gained at most tol (relative) over the last ``window`` generations."""

    window: int
    tol: float
    fronts: list = field(default_factory=list)      # per generation: feasible non-dominated F, or None
    least_cv: list = field(default_factory=list)
    stopped_at: int = 0                              # generation of the stop, 0 = never

    def update(self, front, least_cv: float) -> bool:
        self.fronts.append(None if front is None or not len(front) else np.asarray(front))
        self.least_cv.append(float(least_cv))
        g = len(self.fronts)
        if self.window <= 0 or g <= self.window:
            return False
        now, then = self.fronts[-1], self.fronts[-1 - self.window]
        if now is None:
            old, new = self.least_cv[-1 - self.window], self.least_cv[-1]
            done = old - new <= self.tol * old
        elif then is None:
            done = False
        else:
            ideal, nadir = now.min(axis=0), now.max(axis=0)
            hv_now = normalised_hv(now, ideal, nadir)
            done = hv_now - normalised_hv(then, ideal, nadir) <= self.tol * hv_now
        if done:
            self.stopped_at = g
        return done


# -- the loop -----------------------------------------------------------------------------------------
@dataclass
class Run:
    X: np.ndarray                 # final population (N, n)
    F: np.ndarray                 # (N, m)
    G: np.ndarray                 # (N, k)
    CV: np.ndarray                # (N,)
    rank: np.ndarray              # (N,), inf for the infeasible
    n_gen: int
    n_eval: int
    populations: list             # per generation: (evaluations so far, F (N, m), CV (N,))
    stopped_at: int = 0           # generation of the early stop, 0 = ran them all

    @property
    def front(self) -> np.ndarray:
        """Indices of the feasible non-dominated rows."""
        return np.flatnonzero(self.rank == 0)

    @property
    def history(self) -> list:
        """Per generation: (n_gen, n_eval, n_feasible, F_min, F_mean) of the feasible."""
        F = np.stack([p[1] for p in self.populations])            # (gens, N, m)
        ok = np.stack([p[2] for p in self.populations]) <= 0
        n_ok = ok.sum(axis=1)
        with np.errstate(invalid="ignore"):
            lo = np.where(n_ok[:, None] > 0, np.where(ok[..., None], F, np.inf).min(axis=1), np.nan)
            mean = np.where(ok[..., None], F, 0.0).sum(axis=1) / n_ok[:, None]
        return [(g + 1, p[0], int(n_ok[g]), lo[g], mean[g]) for g, p in enumerate(self.populations)]


def history_row(gen: int, n_eval: int, F, CV) -> tuple:
    """(generation, evaluations, feasible count, least and mean F of the feasible)."""
    ok = CV <= 0
    m = F.shape[1]
    return (gen, n_eval, int(ok.sum()), F[ok].min(axis=0) if ok.any() else np.full(m, np.nan),
            F[ok].mean(axis=0) if ok.any() else np.full(m, np.nan))


def minimize(evaluate, xl, xu, X0, generations: int, seed: int, stop: Stagnation | None = None) -> Run:
    """Run NSGA-II from the population X0 (N, n) within [xl, xu] for at most ``generations``
    generations (the first is X0 itself). evaluate(X (K, n)) -> F (K, m), G (K, k)."""
    state = _core.nsga2_seed(seed)
    xl, xu = np.asarray(xl, dtype=np.float64), np.asarray(xu, dtype=np.float64)
    X = np.clip(np.asarray(X0, dtype=np.float64), xl, xu)
    N = len(X)
    F, G = evaluate(X)
    CV = violation(G)
    idx, rank, crowd = survive(F, CV, N)
    X, F, G, CV = X[idx], F[idx], G[idx], CV[idx]
    n_eval = N
    populations = [(n_eval, F, CV)]
    gen = 1
    while gen < generations:
        if stop is not None and stop.update(F[rank == 0], CV.min()):
            break
        C = _core.nsga2_offspring(X, rank, crowd, CV, xl, xu, N, state)
        if len(C):
            Fc, Gc = evaluate(C)
            n_eval += len(C)
            X, F, G = np.concatenate([X, C]), np.concatenate([F, Fc]), np.concatenate([G, Gc])
            CV = violation(G)
            idx, rank, crowd = survive(F, CV, N)
            X, F, G, CV = X[idx], F[idx], G[idx], CV[idx]
        gen += 1
        populations.append((n_eval, F, CV))
    return Run(X, F, G, CV, rank, gen, n_eval, populations, stop.stopped_at if stop is not None else 0)
