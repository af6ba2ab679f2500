"""Optional baseline: OMPL's RRTConnect in continuous joint space with exact checks.

No database and no grid: states are joint vectors within the limits, a state is valid
when the exact checker (armdb.cspace.exact.Checker: obstacles, self-collision, floor) finds no
contact, and a motion is valid when the checker certifies it (a custom OMPL
MotionValidator calling ``Checker.certify_edges``; with options.collision_check sampled,
OMPL's own validator samples every edge at most ``check_step_deg`` apart: it spaces its
samples by the Euclidean joint distance, so no joint moves more). The path from Step 1's
exact start to its exact goal is then checked again the way the grid planners' paths are
(armdb.plan.validate.path_collisions); a path that fails is an error, not repaired.
Needs the ``ompl`` package
(pip install ompl); OMPL's random seed can be set once per process only, so repeated
plans in one process draw fresh seeds from the first.
"""

from __future__ import annotations

import time

import numpy as np

from ..cspace.exact import certifies
from ..errors import ArmdbError, PlanningError
from .split import GridPlan
from .validate import path_collisions

_seeded = False


def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        raise ArmdbError("--planner ompl needs the ompl package (pip install ompl)") from None
    return ob, og, ou


def available() -> bool:
    try:
        _ompl()
    except ArmdbError:
        return False
    return True


def plan_rrtconnect(robot, checker, start, goal, options: dict, seed: int = 0, where: str = "scene") -> GridPlan:
    """start, goal: EndpointChoice (their exact q are used). Raises PlanningError."""
    global _seeded
    ob, og, ou = _ompl()
    ou.setLogLevel(ou.LOG_ERROR)
    if not _seeded:
        ou.RNG.setSeed(int(seed) + 1)      # OMPL rejects seed 0
        _seeded = True
    n = robot.dof
    step = np.radians(float(options["check_step_deg"]))
    tm = {"ompl": 0.0, "validate": 0.0}
    t = time.perf_counter()
    qs, info = _solve(ob, og, robot, checker, start.q, goal.q, step, float(options["ompl_time"]),
                      bool(options["ompl_simplify"]), n)
    tm["ompl"] = time.perf_counter() - t
    if qs is None:
        raise PlanningError(f"{where}: OMPL RRTConnect found no path within {options['ompl_time']:g} s "
                            f"(options.ompl_time)")
    t = time.perf_counter()
    edges, vert = path_collisions(checker, qs, step)
    tm["validate"] = time.perf_counter() - t
    if edges.any() or vert.any():
        raise PlanningError(f"{where}: the OMPL path is not exactly collision-free "
                            f"(edge {int(np.flatnonzero(edges | vert[:-1])[0])}); try a smaller options.check_step_deg "
                            "or options.collision_check certified")
    return GridPlan(np.zeros((0, n), dtype=np.int64), qs, 1, tm, info)


def _solve(ob, og, robot, checker, q0, q1, step, time_limit, simplify, n):
    """OMPL objects live only in here, so none is left for the interpreter's exit."""
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(robot.lower[i]))
        bounds.setHigh(i, float(robot.upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    buf = np.empty((1, n))

    def valid(s) -> bool:
        for i in range(n):
            buf[0, i] = s[i]
        return not bool(checker.collides(buf)[0])

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(step / space.getMaximumExtent())
    if certifies(checker):
        si.setMotionValidator(_certified_validator(ob, si, checker, n))
    a, b = space.allocState(), space.allocState()
    for i in range(n):
        a[i] = float(np.clip(q0[i], robot.lower[i], robot.upper[i]))
        b[i] = float(np.clip(q1[i], robot.lower[i], robot.upper[i]))
    ss.setStartAndGoalStates(a, b)
    ss.setPlanner(og.RRTConnect(si))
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


def _certified_validator(ob, si, checker, n):
    """An OMPL MotionValidator: a motion is valid when the checker certifies the straight
    edge (which covers its end state too)."""
    qa, qb = np.empty((1, n)), np.empty((1, n))

    class Certified(ob.MotionValidator):
        def checkMotion(self, s1, s2):
            for i in range(n):
                qa[0, i], qb[0, i] = s1[i], s2[i]
            return bool(checker.certify_edges(qa, qb).ok[0])

    return Certified(si)
