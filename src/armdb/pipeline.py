"""The online pipeline as one plain function: scene -> CSpace -> discrete joint path.

    result = plan_path(robot, db_or_cspace, scene, options=None, planner="split", seed=0)

Stages (each timed in ``result.timings``, seconds):
  extract   the scene's OCQD subset from the database (skipped when a CSpace is given)
  ik        Step 1: start and goal (IK, Eq. 1 choice, snapping to the grid)
  astar     Step 2: joints 1-3 (split planner)      rrt  the RRT baseline (rrt planner)
  wrist     Step 3: joints 4-5 (split planner)
  validate  exact checks of every edge (lazy validation rounds)
The trajectory stage (B-spline + NSGA-II) is not run here; see ``TRAJECTORY HOOK`` in
armdb/commands/query.py.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .errors import ArmdbError
from .plan.ik import EndpointChoice, resolve_endpoint
from .plan.rrt import plan_rrt
from .plan.split import plan_split
from .plan.validate import tcp_path_length
from .scene import Scene, check_scene, resolve_options

PLANNERS = ("split", "rrt")


@dataclass
class PathResult:
    waypoints_rad: np.ndarray          # (N, dof) the discrete path, exact start and goal included
    grid_path: np.ndarray              # (L, dof) grid indices of its grid points
    planner: str
    seed: int
    start: EndpointChoice
    goal: EndpointChoice
    timings: dict                      # seconds per stage, and "total"
    n_checks: int                      # exact collision checks (configurations) in this call
    ee_length: float                   # TCP path length (m) along the joint polyline
    rounds: int
    options: dict
    scene: Scene
    info: dict = field(default_factory=dict)

    @property
    def waypoints_deg(self) -> np.ndarray:
        return np.degrees(self.waypoints_rad)

    def to_dict(self) -> dict:
        from . import __version__
        return {
            "format": "armdb.path/1",
            "armdb_version": __version__,
            "scene": self.scene.raw,
            "scene_name": self.scene.name,
            "planner": self.planner,
            "seed": self.seed,
            "waypoints_deg": np.round(self.waypoints_deg, 6).tolist(),
            "grid_path": self.grid_path.tolist(),
            "start": {"joints_deg": np.round(np.degrees(self.start.q), 6).tolist(),
                      "grid_deg": np.round(np.degrees(self.start.q_grid), 6).tolist(), "eq1": _num(self.start.dis)},
            "goal": {"joints_deg": np.round(np.degrees(self.goal.q), 6).tolist(),
                     "grid_deg": np.round(np.degrees(self.goal.q_grid), 6).tolist(), "eq1": _num(self.goal.dis)},
            "timings_ms": {k: round(v * 1e3, 4) for k, v in self.timings.items()},
            "n_exact_checks": int(self.n_checks),
            "ee_path_length_m": round(float(self.ee_length), 6),
            "rounds": int(self.rounds),
            "options": self.options,
            "info": _jsonable(self.info),
        }


def _num(x):
    x = float(x)
    return None if not np.isfinite(x) else round(x, 6)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def plan_path(robot, db_or_cspace, scene: Scene, options: dict | None = None, planner: str = "split",
              seed: int = 0, checker=None) -> PathResult:
    """Plan the obstacle-avoiding discrete joint path of a scene.

    db_or_cspace: an open database (anything with ``extract(scene) -> CSpace``) or a CSpace.
    options: overrides of the scene's options (same keys, see armdb.scene.OPTION_SPECS).
    checker: the exact checker to use (default ``armdb.exact.Checker(robot, scene.obstacles)``).
    Raises SceneError / PlanningError (ArmdbError) with a one-line reason.
    """
    if planner not in PLANNERS:
        raise ArmdbError(f"--planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    t_all = time.perf_counter()
    where = scene.source or scene.name or "scene"
    check_scene(robot, scene)
    opts = resolve_options(scene.options, options, where=f"{where}: options")
    timings: dict[str, float] = {}

    t = time.perf_counter()
    if hasattr(db_or_cspace, "blocked"):
        cspace = db_or_cspace
    else:
        cspace = db_or_cspace.extract(scene)
    timings["extract"] = time.perf_counter() - t
    grid = cspace.grid
    if checker is None:
        from .exact import Checker
        checker = Checker(robot, scene.obstacles)
    n0 = checker.n_checks
    step = np.radians(float(opts["check_step_deg"]))

    t = time.perf_counter()
    start = resolve_endpoint(robot, grid, cspace.blocked, checker, scene.start, "start", where,
                             int(opts["ik_phi_samples"]), step)
    goal = resolve_endpoint(robot, grid, cspace.blocked, checker, scene.goal, "goal", where,
                            int(opts["ik_phi_samples"]), step)
    timings["ik"] = time.perf_counter() - t

    info: dict = {}
    if np.max(np.abs(start.q - goal.q)) < 1e-9:
        # start equals goal: nothing to plan
        wp = start.q[None].copy()
        timings["total"] = time.perf_counter() - t_all
        return PathResult(wp, start.index[None].copy(), planner, seed, start, goal, timings,
                          checker.n_checks - n0, 0.0, 0, opts, scene, {"start_equals_goal": True})
    if planner == "split":
        gp = plan_split(cspace, checker, start, goal, opts, where)
    else:
        gp = plan_rrt(cspace, checker, start, goal, opts, np.random.default_rng(seed), where)
    timings.update(gp.timings)
    info.update(gp.info)
    ee = tcp_path_length(robot, gp.qs, step)
    timings["total"] = time.perf_counter() - t_all
    return PathResult(gp.qs, gp.path5, planner, seed, start, goal, timings, checker.n_checks - n0,
                      ee, gp.rounds, opts, scene, info)
