"""The search stage: scene -> discrete joint path with the planner chosen by name.

``plan_path`` runs extract (when the planner searches the grid), Step 1 (``ik``), the
planner (armdb.plan.registry), for the grid planners the shortcut stage (``shortcut``,
armdb.plan.shortcut; options.shortcut, with certified checks only: with
collision_check sampled the path stays as validated) and the path's clearance report
(``path_clearance``, on the path returned), all on one StageClock:
``PathResult.timings`` and ``n_checks`` are its report (the clearance report's
evaluations not counted in ``n_checks``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._version import __version__
from ..clock import StageClock
from ..cspace import exact
from ..errors import PlannerUnsuitable, PlanningError
from ..files import plain
from ..plan import registry
from ..plan.ik import EndpointChoice
from ..plan.problem import PlanningProblem
from ..plan.shortcut import shortcut_path
from ..plan.validate import tcp_path_length
from ..scene import Scene, check_scene, grown
from ..settings import Settings
from .endpoints import resolve_endpoints
from .extract import is_cspace, scene_cspace

# what a path's clock can report
PATH_STAGES = ("extract", "ik") + registry.stage_names() + ("shortcut", "path_clearance")
SETUP_STAGE = "setup"      # query's: the robot's meshes into the core, the scene, the database opened


def scene_label(scene: Scene) -> str:
    """How error messages name a scene."""
    return scene.source or scene.name or "scene"


@dataclass
class PathResult:
    waypoints_rad: np.ndarray          # (N, dof) the discrete path, exact start and goal included
    grid_path: np.ndarray              # (L, dof) the grid planner's grid path ((0, dof) off the grid)
    planner: str
    seed: int
    start: EndpointChoice
    goal: EndpointChoice
    clock: StageClock                  # seconds and exact checks per stage of this call
    ee_length: float                   # TCP path length (m) along the joint polyline
    rounds: int
    settings: Settings
    scene: Scene
    info: dict = field(default_factory=dict)
    clearance: dict = field(default_factory=dict)   # path_clearance: the certified bound, the closest found

    @property
    def timings(self) -> dict:
        return self.clock.timings()

    @property
    def n_checks(self) -> int:
        return self.clock.n_checks(exclude=("path_clearance",))

    @property
    def options(self) -> dict:
        return self.settings.options

    @property
    def waypoints_deg(self) -> np.ndarray:
        return np.degrees(self.waypoints_rad)

    def to_dict(self) -> dict:
        """The path file's content (format armdb.path/1, degrees)."""
        return {
            "format": "armdb.path/1",
            "armdb_version": __version__,
            "scene": self.scene.raw,
            "scene_name": self.scene.name,
            "planner": self.planner,
            "seed": self.seed,
            "waypoints_deg": np.round(self.waypoints_deg, 6).tolist(),
            "grid_path": self.grid_path.tolist(),
            "start": _endpoint_dict(self.start),
            "goal": _endpoint_dict(self.goal),
            "timings_ms": {k: round(v * 1e3, 4) for k, v in self.timings.items()},
            "n_exact_checks": int(self.n_checks),
            "ee_path_length_m": round(float(self.ee_length), 6),
            "rounds": int(self.rounds),
            "options": plain(self.options),
            "clearance": plain(self.clearance),
            "info": plain(self.info),
        }


def _deg(q):
    return None if q is None else np.round(np.degrees(q), 6).tolist()


def _endpoint_dict(e: EndpointChoice) -> dict:
    eq1 = float(e.dis)
    return {"joints_deg": _deg(e.q), "grid_deg": _deg(e.q_grid), "eq1": round(eq1, 6) if np.isfinite(eq1) else None}


def plan_path(robot, db_or_cspace, scene: Scene, settings: Settings | dict | None = None,
              planner: str = registry.DEFAULT, seed: int = 0, checker=None) -> PathResult:
    """Plan the obstacle-avoiding discrete joint path of a scene.

    db_or_cspace: an open database (anything with ``extract(obstacles) -> CSpace``), a
    CSpace, or None (planners that do not search the grid only). settings: armdb.settings
    Settings, or a dict of overrides of the scene's options (same keys,
    armdb.settings.OPTION_SPECS). checker: the exact checker (default
    armdb.cspace.exact.scene_checker: the scene's obstacles with the margin and the
    collision check of settings.check); a given CSpace must come from the obstacles grown
    by the margin (armdb.scene.grown). A path a certifying checker validated but cannot
    certify again is an error, not a result. When a grid planner fails (PlanningError) and
    ``options.fallback`` names a planner, that planner plans instead with the same checker;
    the result's ``planner`` is the one that produced the path, and ``info.fallback_from`` /
    ``fallback_reason`` say what failed.
    Raises SceneError / PlanningError (ArmdbError) with a one-line reason.
    """
    where = scene_label(scene)
    entry = registry.get(planner)
    check_scene(robot, scene)
    if not isinstance(settings, Settings):
        settings = Settings.build(scene.options, settings, where=f"{where}: options")
    obstacles = grown(scene.obstacles, settings.check.margin_m)
    checker = checker if checker is not None else exact.scene_checker(robot, scene.obstacles, settings.check)
    try:
        return _plan_once(robot, db_or_cspace, scene, settings, entry, seed, checker, obstacles)
    except PlannerUnsuitable:
        raise
    except PlanningError as e:
        fallback = fallback_planner(entry, settings)
        if fallback is None:
            raise
        reason = str(e)
    return plan_fallback(robot, scene, settings, fallback, seed, checker, planner, reason)


def fallback_planner(entry, settings: Settings) -> str | None:
    """The planner to try when the grid planner ``entry`` fails (options.fallback), or None."""
    fb = settings.search.fallback
    if not entry.needs_database or fb == "none" or not registry.PLANNERS[fb].available():
        return None
    return fb


def plan_fallback(robot, scene: Scene, settings: Settings, fallback: str, seed: int, checker, failed: str,
                  reason: str) -> PathResult:
    """The path of the continuous-space ``fallback`` planner (RRTConnect simplified) with the
    same checker; ``info`` names the planner that failed and why."""
    where = scene_label(scene)
    settings = settings.with_options(f"{where}: options", ompl_simplify=True)
    entry = registry.get(fallback)
    try:
        path = _plan_once(robot, None, scene, settings, entry, seed, checker, ())
    except PlanningError as e:
        raise PlanningError(f"{reason}; the fallback, {entry.short}, failed too: {str(e).removeprefix(where + ': ')}") \
            from None
    path.info.update(fallback_from=failed, fallback_reason=reason)
    return path


def _plan_once(robot, db_or_cspace, scene: Scene, settings: Settings, entry, seed: int, checker,
               obstacles) -> PathResult:
    where = scene_label(scene)
    clock = StageClock(checker)
    cspace = None
    if db_or_cspace is not None and (entry.needs_database or is_cspace(db_or_cspace)):
        cspace = scene_cspace(robot, db_or_cspace, obstacles, settings.search, clock)
    elif entry.needs_database:
        raise PlannerUnsuitable(f"{where}: the {entry.short} planner searches the joint grid; it needs a database")
    with clock.stage("ik"):
        start, goal = resolve_endpoints(robot, cspace, checker, scene, settings, where)
    if np.max(np.abs(start.q - goal.q)) < 1e-9:          # start equals goal: nothing to plan
        grid_path = start.index[None].copy() if start.index is not None else np.zeros((0, robot.dof), np.int64)
        return PathResult(start.q[None].copy(), grid_path, entry.name, seed, start, goal, clock.stop(), 0.0, 0,
                          settings, scene, {"start_equals_goal": True})
    problem = PlanningProblem(robot.lower, robot.upper, start, goal, checker, settings.check.step_rad,
                              cspace if entry.needs_database else None, seed, where)
    result = entry.solve(problem, settings.get(entry.settings))
    clock.merge(result.clock)
    qs, certs, info = result.qs, result.certificates, dict(result.info)
    sc = settings.shortcut
    if entry.needs_database and sc.enabled:
        if exact.certifies(checker):
            with clock.stage("shortcut"):
                qs, certs, info["shortcut"] = shortcut_path(checker, qs, certs, sc.tries, sc.max_step_rad, seed,
                                                            settings.check.step_rad)
        else:
            info["shortcut"] = {"skipped": "the shortcut needs certified edge checks (collision_check: certified)"}
    ee = tcp_path_length(robot, qs, settings.check.step_rad, robot.chain)
    with clock.stage("path_clearance"):
        clear = path_clearance(checker, qs, certs)
    if exact.certifies(checker) and not clear["certified"]:
        raise PlanningError(f"{where}: the validated path could not be certified again (edge "
                            f"{clear['uncertified_edge']}); not returned")
    return PathResult(qs, result.grid_path, entry.name, seed, start, goal, clock.stop(), ee, result.rounds,
                      settings, scene, info, clear)


def path_clearance(checker, qs, known=None) -> dict:
    """The obstacle clearance along the polyline qs (M, n): ``certified_m`` a certified
    lower bound (each edge refined to within REPORT_TIGHT_M of the closest distance found,
    as far as REPORT_MAX_EVALS configurations an edge allow;
    None without obstacles or when an edge is not certified: ``certified`` False and
    ``uncertified_edge`` its index then) and ``closest_m`` the smallest distance between the
    arm and an obstacle the certification found (an upper bound of the true minimum: the
    two are within REPORT_TIGHT_M of it unless an edge's budget ran out). All None for a checker that cannot certify.
    known: (2, M-1) the certified clearance and closest distance seen of every edge, from
    the validation by the same checker (PlanResult.certificates): the edges are not
    certified a second time then, only the ones that may hold the minimum refined."""
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    out = {"certified": None, "certified_m": None, "closest_m": None, "uncertified_edge": None,
           "margin_m": float(getattr(checker, "margin", 0.0))}
    if len(qs) < 2 or not hasattr(checker, "certify_edges"):
        return out
    if known is not None and np.shape(known) == (2, len(qs) - 1) and not np.isnan(known).any():
        clearance, seen = known[0], known[1]
    else:
        c = checker.certify_edges(qs[:-1], qs[1:])
        clearance, seen = c.clearance, c.seen
        if not c.ok.all():
            out["certified"], out["uncertified_edge"] = False, int(np.argmin(c.ok))
            return out
    out["certified"] = True
    if checker.n_obstacles:
        # only the edges that may hold the path's minimum are refined, to the closest distance found
        cap = float(seen.min())
        out["certified_m"], out["closest_m"] = _refined_minimum(checker, qs, clearance, cap)
    return out


def _refined_minimum(checker, qs, clearance, cap, batch: int = 4) -> tuple[float, float]:
    """(certified lower bound, closest distance found) of the path's clearance, the edges
    whose validated bound ``clearance`` lies below ``cap`` - REPORT_TIGHT_M refined in
    ascending order of that bound, ``batch`` at a time, until the next bound is no lower
    than the refined minimum (refining it could not lower the minimum: the same result
    as refining them all)."""
    below = clearance < cap - exact.REPORT_TIGHT_M
    low = np.flatnonzero(below)
    low = low[np.argsort(clearance[low], kind="stable")]
    best = float(clearance[~below].min(initial=np.inf))
    closest = cap
    for k in range(0, len(low), batch):
        idx = low[k:k + batch]
        if clearance[idx[0]] >= best:
            break
        t = checker.certify_edges(qs[idx], qs[idx + 1], tight=exact.REPORT_TIGHT_M, cap=cap,
                                  max_evals=exact.REPORT_MAX_EVALS)
        refined = np.where(t.ok, np.maximum(t.clearance, clearance[idx]), clearance[idx])   # out of budget: as validated
        best = min(best, float(refined.min()))
        closest = min(closest, float(t.seen.min()))
    return best, float(closest)
