"""Optional baselines from OMPL in continuous joint space with exact checks:
RRTConnect (stops at its first path) and AORRTC, OMPL's asymptotically optimal
RRT-Connect, which spends a fixed time budget shortening the path (joint-space length,
OMPL's PathLengthOptimizationObjective, never satisfied early).

No database and no grid: states are joint vectors within the limits, a state is valid
when the exact checker (armdb.cspace.exact.Checker: obstacles, self-collision, floor) finds
no contact, and a motion is valid when the checker certifies it (a custom OMPL
MotionValidator calling ``Checker.certify_edges``; with options.collision_check sampled,
one sampling the edge at the very samples armdb.plan.validate takes, no joint moving more
than ``check_step_rad`` between two, in one batched call). The path from Step 1's exact
start to its exact goal is then checked again the way the grid planners' paths are
(armdb.plan.validate.path_collisions); a path that fails is an error, not repaired.
OMPL's own DiscreteMotionValidator is not used: it spaces its samples by the Euclidean
joint distance, so an edge grazing the corner of an obstacle could pass its samples and
fail the re-check's. Needs the ``ompl`` package (pip install ompl); OMPL's random seed
can be set once per process only, so repeated plans in one process draw fresh seeds from
the first.
"""

from __future__ import annotations

import numpy as np

from ..clock import StageClock
from ..errors import ArmdbError, PlanningError
from ..settings import AORRTCSettings, OMPLSettings
from .problem import PlanningProblem
from .result import PlanResult
from .validate import edges_collide, path_collisions

STAGES = ("ompl", "validate")                # what its clock reports
_seeded = False


def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        raise ArmdbError("this planner needs the ompl package (pip install ompl)") from None
    return ob, og, ou


def available() -> bool:
    try:
        _ompl()
    except ArmdbError:
        return False
    return True


def solve_rrtconnect(problem: PlanningProblem, settings: OMPLSettings) -> PlanResult:
    """Raises PlanningError with a one-line reason."""
    return _plan(problem, "RRTConnect", settings.time_limit_s, "options.ompl_time", simplify=settings.simplify)


def solve_aorrtc(problem: PlanningProblem, settings: AORRTCSettings) -> PlanResult:
    """Raises PlanningError with a one-line reason."""
    return _plan(problem, "AORRTC", settings.time_budget_s, "options.aorrtc_time", optimal=True)


def _plan(problem: PlanningProblem, planner: str, time_s: float, time_option: str, simplify: bool = False,
          optimal: bool = False) -> PlanResult:
    global _seeded
    ob, og, ou = _ompl()
    ou.setLogLevel(ou.LOG_ERROR)
    if not _seeded:
        ou.RNG.setSeed(int(problem.seed) + 1)      # OMPL rejects seed 0
        _seeded = True
    where, n = problem.where, problem.dof
    clock = StageClock(problem.checker, stages=STAGES)
    with clock.stage("ompl"):
        qs, info = _solve(ob, og, problem, getattr(og, planner), time_s, simplify, optimal)
    if qs is None:
        raise PlanningError(f"{where}: OMPL {planner} found no path within {time_s:g} s ({time_option})")
    with clock.stage("validate"):
        edges, vert = path_collisions(problem.checker, qs, problem.check_step_rad)
    if edges.any() or vert.any():
        raise PlanningError(f"{where}: the OMPL path is not exactly collision-free "
                            f"(edge {int(np.flatnonzero(edges | vert[:-1])[0])}); try a smaller options.check_step_deg "
                            "or options.collision_check certified")
    return PlanResult(qs, np.zeros((0, n), dtype=np.int64), 1, clock.stop(), info)


def _solve(ob, og, problem, planner_class, time_limit, simplify, optimal):
    """OMPL objects live only in here, so none is left for the interpreter's exit."""
    n, checker = problem.dof, problem.checker
    lo, hi = np.asarray(problem.lower, dtype=np.float64), np.asarray(problem.upper, dtype=np.float64)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    buf = np.empty((1, n))

    def valid(s) -> bool:
        for i in range(n):
            buf[0, i] = s[i]
        return not bool(checker.collides(buf)[0])

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(problem.check_step_rad / space.getMaximumExtent())
    si.setMotionValidator(_motion_validator(ob, si, checker, n, problem.check_step_rad))
    q0, q1 = problem.start.q, problem.goal.q
    a, b = space.allocState(), space.allocState()
    for i in range(n):
        a[i] = float(np.clip(q0[i], lo[i], hi[i]))
        b[i] = float(np.clip(q1[i], lo[i], hi[i]))
    ss.setStartAndGoalStates(a, b)
    if optimal:
        objective = ob.PathLengthOptimizationObjective(si)
        objective.setCostThreshold(ob.Cost(0.0))        # never satisfied: use the whole budget
        ss.setOptimizationObjective(objective)
    ss.setPlanner(planner_class(si))
    solved = ss.solve(time_limit)
    if not (solved and ss.haveExactSolutionPath()):
        return None, {}
    raw = ss.getSolutionPath().getStateCount()
    if simplify:
        ss.simplifySolution()
    p = ss.getSolutionPath()
    qs = np.array([[p.getState(k)[i] for i in range(n)] for k in range(p.getStateCount())], dtype=np.float64)
    qs[0], qs[-1] = q0, q1
    return qs, {"ompl_states": int(raw), "ompl_simplified": bool(simplify)}


def _motion_validator(ob, si, checker, n, step_rad):
    """An OMPL MotionValidator that judges a straight edge as armdb.plan.validate does: a
    certifying checker certifies it (its end state too), another samples it no joint moving
    more than step_rad between samples, end states included."""
    qa, qb = np.empty((1, n)), np.empty((1, n))

    class Validator(ob.MotionValidator):
        def checkMotion(self, s1, s2):
            for i in range(n):
                qa[0, i], qb[0, i] = s1[i], s2[i]
            return not bool(edges_collide(checker, qa, qb, step_rad)[0])

    return Validator(si)
