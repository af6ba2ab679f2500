"""NSGA-II over the knot intervals (paper Eq. 15–17), the whole population per call.

Decision variables
------------------
x_j, j = 0..f-2: log-factors on the chord-length interval lengths, within
[-ln FACTOR_BOUND, +ln FACTOR_BOUND]; the intervals h_j = h_chord_j * exp(x_j) are
normalised to sum 1 and give the waypoint parameters, hence the knot vector (bspline.py).
(Adding a constant to all x_j changes nothing; the returned front keeps one X per F.)
x = 0 is the chord-length allocation (the "before"); it is always in the first population.
With "time" among the objectives one more variable x_T = ln(T / T_ref) in
[ln TIME_BOUNDS[0], ln TIME_BOUNDS[1]] makes the duration a decision variable.

Objectives (any of, minimised)
------------------------------
"jerk"   f1 = sum_i RMS jerk of joint i (impact, Eq. 15)
"energy" f2 = sum_i RMS acceleration of joint i (the paper's energy proxy, Eq. 16)
"time"   T, the duration
"work"   int sum_i |tau_i omega_i| dt, mechanical energy from the dynamics

Constraints (Eq. 17), g <= 0: peak |velocity|, |acceleration|, |jerk|, |torque| below
(1 - CONSTRAINT_MARGIN) x the limits, and the joint position limits, on SAMPLES_PER_SPAN
samples per knot span (torques on every TAU_STRIDE-th). The margin absorbs the gap to
the denser final check. End conditions (zero velocity, acceleration, jerk) hold by
construction of the spline.

Evaluation is batched, one call per population: ``evaluation="cpp"`` (the default) fits,
samples and runs the RNEA of every individual in C++ (cpp/traj.cpp); ``"numpy"`` builds
and solves the B collocation systems at once (bspline.fit_batch) and evaluates all B x M
samples by one basis triangle and one RNEA call (the reference; both agree to rounding).

The search: ``nsga2="armdb"`` (the default) is armdb.traj.nsga2, ``"pymoo"`` pymoo's NSGA2
(today's reference, same operators). The first population holds the chord-length
allocation; with ``warm_start`` also the uniform one and perturbations of both
(initial_population). With ``stop_window`` > 0 the run ends early when the front's
hypervolume stagnates (nsga2.Stagnation), else after ``generations``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import _core
from ..errors import TrajectoryError
from ..model.robot import RobotModel
from ..settings import (DEFAULT_GENERATIONS, DEFAULT_POP, DEFAULT_STOP_TOL, DEFAULT_STOP_WINDOW, EVALUATIONS,
                        NSGA2_IMPLEMENTATIONS, OBJECTIVES)
from . import bspline as bs
from . import limits as L
from . import nsga2 as N2

FACTOR_BOUND = 4.0
TIME_BOUNDS = (0.1, 2.0)
CONSTRAINT_MARGIN = 0.01
TAU_STRIDE = 3


def check_objectives(objectives) -> tuple[str, ...]:
    obj = tuple(objectives)
    bad = [o for o in obj if o not in OBJECTIVES]
    if bad or len(obj) < 1 or len(set(obj)) != len(obj):
        raise TrajectoryError(f"objectives {list(obj)}: choose distinct names among {list(OBJECTIVES)}")
    return obj


def check_weights(weights, m: int) -> np.ndarray:
    """Weights (m,) for choosing from the front: finite, non-negative, not all zero."""
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError):
        w = np.zeros(0)
    if w.shape != (m,) or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        raise TrajectoryError(f"weights {weights!r}: need {m} non-negative numbers (one per objective), not all zero")
    return w


OBJECTIVE_CODES = {"jerk": 0, "energy": 1, "time": 2, "work": 3}     # cpp/traj.h's Objective


class KnotProblem:
    """The knot-interval problem: X (B, n_var) -> F (B, n_obj), G (B, 5) in one vectorised call."""

    def __init__(self, robot: RobotModel, points, T_ref: float, objectives=("jerk", "energy"),
                 S: int = L.SAMPLES_PER_SPAN, margin: float = CONSTRAINT_MARGIN, evaluation: str = "cpp"):
        if evaluation not in EVALUATIONS:
            raise TrajectoryError(f"evaluation {evaluation!r}: choose one of {', '.join(EVALUATIONS)}")
        self.robot = robot
        self.points = np.asarray(points, dtype=np.float64)
        self.objectives = check_objectives(objectives)
        self.h0 = np.diff(bs.chord_params(self.points))
        self.T_ref = float(T_ref)
        self.S = S
        self.margin = margin
        self.evaluation = evaluation
        self.timed = "time" in self.objectives
        nf = len(self.h0)
        xl = np.full(nf, -np.log(FACTOR_BOUND))
        xu = -xl
        if self.timed:
            xl = np.append(xl, np.log(TIME_BOUNDS[0]))
            xu = np.append(xu, np.log(TIME_BOUNDS[1]))
        self.xl, self.xu = xl, xu
        self.n_var, self.n_obj, self.n_constr = len(xl), len(self.objectives), len(L.LIMIT_KINDS)
        self.n_eval_calls = 0
        self.eval_seconds = 0.0
        if evaluation == "cpp":
            r = robot
            self._dyn = L.compiled_dynamics(r)
            self._limits = np.array([r.velocity, r.acceleration, r.jerk, r.effort, r.lower, r.upper], dtype=np.float64)
            self._codes = [OBJECTIVE_CODES[o] for o in self.objectives]

    def decode(self, X):
        """Waypoint parameters U (B, f) and durations T (B,) of the individuals X (B, n_var)."""
        X = np.atleast_2d(X)
        nf = len(self.h0)
        c = np.cumsum(self.h0 * np.exp(X[:, :nf]), axis=1)
        U = np.empty((len(X), nf + 1))
        U[:, 0] = 0.0
        np.divide(c, c[:, -1:], out=U[:, 1:])              # bspline.params_from_intervals, in place
        U[:, -1] = 1.0
        T = self.T_ref * np.exp(X[:, nf]) if self.timed else np.full(len(X), self.T_ref)
        return U, T

    def samples(self, X, S=None, stride=TAU_STRIDE) -> L.Samples:
        U, T = self.decode(X)
        knots, ctrl = bs.fit_batch(self.points, U)
        return L.sample_family(knots, ctrl, T, S or self.S, self.robot, stride, self.evaluation)

    def evaluate_batch(self, X):
        t0 = time.perf_counter()
        if self.evaluation == "cpp":
            U, T = self.decode(X)
            F, G = _core.evaluate_population(self._dyn, self._limits, self.points, U, T, self.S, TAU_STRIDE,
                                             self._codes, self.margin)
        else:
            F, G = self._evaluate_numpy(X)
        self.n_eval_calls += 1
        self.eval_seconds += time.perf_counter() - t0
        return F, G

    def _evaluate_numpy(self, X):
        s = self.samples(X)
        cols = []
        for o in self.objectives:
            if o == "jerk":
                cols.append(L.rms_sum(s.qddd, s.w))
            elif o == "energy":
                cols.append(L.rms_sum(s.qdd, s.w))
            elif o == "time":
                cols.append(s.T)
            else:
                cols.append(L.mech_energy(s, TAU_STRIDE))
        F = np.stack(cols, axis=1)
        r = L.limit_ratios(self.robot, s)
        lim = 1.0 - self.margin
        G = np.stack([r[k].max(axis=1) - (1.0 if k == "position" else lim) for k in L.LIMIT_KINDS], axis=1)
        return F, G


@dataclass
class OptimizationResult:
    objectives: tuple[str, ...]
    X: np.ndarray                 # (K, n_var) the final non-dominated feasible set
    F: np.ndarray                 # (K, n_obj)
    U: np.ndarray                 # (K, f) waypoint parameters
    T: np.ndarray                 # (K,) durations
    order: np.ndarray             # indices into X/F, most preferred first
    F_before: np.ndarray          # (n_obj,) the chord-length allocation at T_ref
    history: dict = field(default_factory=dict)
    n_eval: int = 0
    seconds: float = 0.0
    eval_seconds: float = 0.0     # total time inside the vectorised evaluation
    n_eval_calls: int = 0
    n_gen: int = 0                # generations run (the first population counts as one)
    stopped_at: int = 0           # generation of the early stop (hypervolume stagnation), 0 = none


def preference_order(F, weights=None, reference=None) -> np.ndarray:
    """Order the front F (K, m), most preferred first.

    weights None: knee point — for two objectives the point farthest from the line through
    the two extremes (normalised); for more, the point nearest the ideal point. weights
    (m,): smallest weighted sum of the normalised objectives. With a reference (m,) (the
    "before"), solutions that are no worse in every objective come first."""
    F = np.asarray(F, dtype=np.float64)
    K, m = F.shape
    lo, hi = F.min(axis=0), F.max(axis=0)
    Fn = (F - lo) / np.where(hi > lo, hi - lo, 1.0)
    if weights is not None:
        w = check_weights(weights, m)
        score = Fn @ (w / w.sum())
    elif m == 2 and K > 2:
        a, b = Fn[np.argmin(Fn[:, 0])], Fn[np.argmin(Fn[:, 1])]
        d = b - a
        nd = np.linalg.norm(d)
        dist = np.abs(d[0] * (Fn[:, 1] - a[1]) - d[1] * (Fn[:, 0] - a[0])) / nd if nd > 0 else np.zeros(K)
        score = -dist
    else:
        score = np.linalg.norm(Fn, axis=1)
    key = score.copy()
    if reference is not None:
        dom = np.all(F <= np.asarray(reference) + 1e-12, axis=1)
        key = np.where(dom, key - 1e6, key)
    return np.argsort(key, kind="stable")


def _anchor(problem: KnotProblem, h) -> np.ndarray:
    """Log-factors (n_var,) giving intervals proportional to h, centred in the bounds."""
    x = np.zeros(problem.n_var)
    f = np.log(np.asarray(h) / problem.h0)
    x[:len(f)] = np.clip(f - 0.5 * (f.max() + f.min()), problem.xl[:len(f)], problem.xu[:len(f)])
    return x


def initial_population(problem: KnotProblem, pop_size: int, seed: int, warm: bool = False) -> np.ndarray:
    """The chord-length allocation (row 0), half small perturbations of it, half uniform
    random. warm: the chord-length, centripetal and uniform allocations (rows 0, 1, 2), a
    quarter of the population perturbations of each, the rest uniform random."""
    rng = np.random.default_rng(seed)
    n = problem.n_var
    X = np.empty((pop_size, n))
    if not warm:
        k = pop_size // 2
        X[:k] = rng.normal(0.0, 0.25, (k, n))
        X[k:] = rng.uniform(problem.xl, problem.xu, (pop_size - k, n))
        X[0] = 0.0
        return np.clip(X, problem.xl, problem.xu)
    anchors = np.stack([np.zeros(n), _anchor(problem, np.sqrt(problem.h0)), _anchor(problem, np.ones_like(problem.h0))])
    k = pop_size // 4
    near = np.repeat(anchors, k, axis=0) + rng.normal(0.0, 0.25, (3 * k, n))
    near[::k] = anchors
    X[:3 * k] = near
    X[3 * k:] = rng.uniform(problem.xl, problem.xu, (pop_size - 3 * k, n))
    X[:3] = anchors
    return np.clip(X, problem.xl, problem.xu)


def _history(rows, m: int) -> dict:
    return {
        "n_gen": np.array([r[0] for r in rows]),
        "n_eval": np.array([r[1] for r in rows]),
        "n_feasible": np.array([r[2] for r in rows]),
        "F_min": np.array([r[3] for r in rows]).reshape(len(rows), m),
        "F_mean": np.array([r[4] for r in rows]).reshape(len(rows), m),
    }


def _run_armdb(prob: KnotProblem, X0, generations: int, seed: int, stop):
    """(front X, front F, history rows, evaluations, generations) of armdb.traj.nsga2."""
    run = N2.minimize(prob.evaluate_batch, prob.xl, prob.xu, X0, generations, seed, stop)
    i = run.front
    return run.X[i], run.F[i], run.history, run.n_eval, run.n_gen


def _run_pymoo(prob: KnotProblem, X0, generations: int, seed: int, stop):
    """The same from pymoo's NSGA2 (imported here: only this path needs it)."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.config import Config
    from pymoo.core.callback import Callback
    from pymoo.core.problem import Problem
    from pymoo.core.termination import Termination
    from pymoo.optimize import minimize
    Config.warnings["not_compiled"] = False

    class Adapter(Problem):
        def __init__(self):
            super().__init__(n_var=prob.n_var, n_obj=prob.n_obj, n_ieq_constr=prob.n_constr, xl=prob.xl,
                             xu=prob.xu, elementwise=False)

        def _evaluate(self, X, out, *args, **kwargs):
            out["F"], out["G"] = prob.evaluate_batch(X)

    rows = []

    class Rows(Callback):
        def notify(self, algorithm):
            pop = algorithm.pop
            rows.append(N2.history_row(algorithm.n_gen, algorithm.evaluator.n_eval, pop.get("F"), pop.get("CV").ravel()))

    class Stop(Termination):
        def _update(self, algorithm):
            F, CV = algorithm.pop.get("F"), algorithm.pop.get("CV").ravel()
            ok = CV <= 0
            front = F[ok][N2.nondominated_ranks(F[ok]) == 0] if ok.any() else None
            done = algorithm.n_gen >= generations or stop.update(front, CV.min())
            return 1.0 if done else algorithm.n_gen / generations

    algo = NSGA2(pop_size=len(X0), sampling=X0, eliminate_duplicates=True)
    res = minimize(Adapter(), algo, ("n_gen", generations) if stop is None else Stop(), seed=seed, callback=Rows(),
                   verbose=False)
    CV = res.pop.get("CV").ravel()
    if res.X is None or np.all(CV > 0):
        X, F = np.zeros((0, prob.n_var)), np.zeros((0, prob.n_obj))
    else:
        X, F = np.atleast_2d(res.X), np.atleast_2d(res.F)
    return X, F, rows, int(res.algorithm.evaluator.n_eval), int(res.algorithm.n_gen)


def optimize_knots(robot: RobotModel, points, T_ref: float, *, objectives=("jerk", "energy"),
                   weights=None, pop_size: int = DEFAULT_POP, generations: int = DEFAULT_GENERATIONS,
                   seed: int = 0, nsga2: str = "armdb", evaluation: str = "cpp", warm_start: bool = True,
                   stop_window: int = DEFAULT_STOP_WINDOW, stop_tol: float = DEFAULT_STOP_TOL) -> OptimizationResult:
    """Run NSGA-II on the knot intervals of the waypoints (f, J) around duration T_ref (see
    the module doc for nsga2, evaluation, warm_start and the stop)."""
    if pop_size < 4 or generations < 1:
        raise TrajectoryError("pop_size must be >= 4 and generations >= 1")
    if nsga2 not in NSGA2_IMPLEMENTATIONS:
        raise TrajectoryError(f"nsga2 {nsga2!r}: choose one of {', '.join(NSGA2_IMPLEMENTATIONS)}")
    if stop_window < 0 or not stop_tol >= 0:
        raise TrajectoryError("stop_window must be >= 0 and stop_tol >= 0")
    t0 = time.perf_counter()
    prob = KnotProblem(robot, points, T_ref, objectives, evaluation=evaluation)
    F0, G0 = prob.evaluate_batch(np.zeros((1, prob.n_var)))
    stop = N2.Stagnation(stop_window, stop_tol) if stop_window > 0 else None
    X0 = initial_population(prob, pop_size, seed, warm_start)
    X, F, rows, n_eval, n_gen = (_run_pymoo if nsga2 == "pymoo" else _run_armdb)(prob, X0, generations, seed, stop)
    if len(X):
        # adding a constant to every log-factor gives the same allocation: keep one of each
        _, keep = np.unique(np.round(F, 12), axis=0, return_index=True)
        keep = np.sort(keep)
        X, F = X[keep], F[keep]
    U, T = prob.decode(X) if len(X) else (np.zeros((0, len(prob.h0) + 1)), np.zeros(0))
    ref = F0[0] if np.all(G0 <= 0) else None
    order = preference_order(F, weights, ref) if len(F) else np.zeros(0, dtype=int)
    return OptimizationResult(prob.objectives, X, F, U, T, order, F0[0], _history(rows, prob.n_obj), n_eval,
                              time.perf_counter() - t0, prob.eval_seconds, prob.n_eval_calls, n_gen,
                              stop.stopped_at if stop is not None else 0)
