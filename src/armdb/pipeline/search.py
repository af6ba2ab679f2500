"""The search stage: scene -> discrete joint path with the planner chosen by name.

``plan_path`` runs extract (when the planner searches the grid), Step 1 (``ik``) and the
planner (armdb.plan.registry), all on one StageClock: ``PathResult.timings`` and
``n_checks`` are its report.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._version import __version__
from ..clock import StageClock
from ..cspace import exact
from ..errors import PlanningError
from ..plan import registry
from ..plan.ik import EndpointChoice
from ..plan.problem import PlanningProblem
from ..plan.validate import tcp_path_length
from ..scene import Scene, check_scene, grown
from ..settings import Settings
from ..traj.trajfile import plain
from .endpoints import resolve_endpoints
from .extract import is_cspace, scene_cspace

PATH_STAGES = ("extract", "ik") + registry.stage_names()     # what a path's clock can report


def scene_label(scene: Scene) -> str:
    """How error messages name a scene."""
    return scene.source or scene.name or "scene"


@dataclass
class PathResult:
    waypoints_rad: np.ndarray          # (N, dof) the discrete path, exact start and goal included
    grid_path: np.ndarray              # (L, dof) grid indices of its grid points ((0, dof) off the grid)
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

    @property
    def timings(self) -> dict:
        return self.clock.timings()

    @property
    def n_checks(self) -> int:
        return self.clock.n_checks()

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
    armdb.cspace.exact.Checker of the scene's obstacles grown by the margin,
    armdb.scene.grown); a given CSpace must come from those too. When a grid planner
    fails (PlanningError) and ``options.fallback`` names a planner, that planner plans
    instead with the same checker; the result's ``planner`` is the one that produced the
    path, and ``info.fallback_from`` / ``fallback_reason`` say what failed.
    Raises SceneError / PlanningError (ArmdbError) with a one-line reason.
    """
    where = scene_label(scene)
    entry = registry.get(planner)
    check_scene(robot, scene)
    if not isinstance(settings, Settings):
        settings = Settings.build(scene.options, settings, where=f"{where}: options")
    obstacles = grown(scene.obstacles, settings.check.margin_m)
    checker = checker if checker is not None else exact.Checker(robot, obstacles)
    try:
        return _plan_once(robot, db_or_cspace, scene, settings, entry, seed, checker, obstacles)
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
        raise PlanningError(f"{where}: the {entry.short} planner searches the joint grid; it needs a database")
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
    ee = tcp_path_length(robot, result.qs, settings.check.step_rad, getattr(checker, "chain", None))
    return PathResult(result.qs, result.grid_path, entry.name, seed, start, goal, clock.stop(), ee, result.rounds,
                      settings, scene, dict(result.info))
