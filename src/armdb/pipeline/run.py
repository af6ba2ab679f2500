"""``query``: a scene end to end - path, trajectory, files."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..clock import StageClock
from ..cspace import exact
from ..errors import PlanningError
from ..files import plain
from ..model.robot import load_robot
from ..plan import registry
from ..plan.validate import tcp_path_length
from ..scene import Scene, fit_scene, load_scene
from ..scene.motion import check_static
from ..settings import Settings
from .extract import DatabaseSource, open_database
from .outputs import Outputs, trajectory_data, write_outputs
from .search import (SETUP_STAGE, PathResult, fallback_planner, path_clearance, plan_fallback, plan_path,
                     scene_label)
from .trajectory import interior_limit_points, pull_off_limits, trajectory_stage

SUMMARY_FORMAT = "armdb.query/1"


@dataclass(frozen=True)
class QueryRequest:
    """What to plan and write. options: overrides of the scene's options (the scene file's
    keys and units, armdb.settings.OPTION_SPECS); trajectory=False stops after the path."""

    planner: str = registry.DEFAULT
    seed: int = 0
    trajectory: bool = True
    options: dict = field(default_factory=dict)
    outputs: Outputs = Outputs()
    database: DatabaseSource = DatabaseSource()


@dataclass
class QueryResult:
    """What ``query`` planned and wrote."""

    robot: object
    scene: Scene
    path: PathResult
    trajectory: object | None           # armdb.traj.TrajectoryResult, None without the trajectory stage
    data: dict | None                   # the trajectory file's content (armdb.trajectory/1)
    summary: dict                       # machine-readable summary (``armdb query --json``)
    files: dict = field(default_factory=dict)   # what was written: trajectory, csv, path, plots

    @property
    def trajectory_path(self) -> Path | None:
        return self.files.get("trajectory")


def query(scene, request: QueryRequest = QueryRequest(), robot=None) -> QueryResult:
    """Plan a scene (a file path or a Scene) end to end and write what ``request.outputs``
    asks for (plots: the trajectory figures and scene.png; without the trajectory stage
    scene.png of the path only). The database is opened only for planners that search
    the grid.

    When no trajectory fits a grid planner's path, the path with its waypoints on a joint
    limit pulled into the range, a path avoiding those grid points (``limit_points:
    auto``) and the ``options.fallback`` planner's path are tried in turn (``_paths``);
    the path file's ``planner`` names the planner that produced the path. Every output is written atomically, and only after everything was planned
    and checked; a failure raises ArmdbError (one line) and writes nothing.
    """
    if request.trajectory:        # trajectory_stage's armdb.traj, imported before the clock starts
        from .. import traj  # noqa: F401
    clock = StageClock()
    with clock.stage(SETUP_STAGE):     # the robot (its meshes into the core), the scene, the database
        robot = robot if robot is not None else load_robot()
        sc = scene if isinstance(scene, Scene) else load_scene(scene)
        where = scene_label(sc)
        settings = Settings.build(sc.options, request.options, where=f"{where}: options")
        sc = fit_scene(robot, sc, settings.check.margin_m)     # check_scene, clouds cropped to the reach
        check_static(sc)
        entry = registry.get(request.planner)
        targets = request.outputs.targets(request.trajectory)
        checker = exact.scene_checker(robot, sc.obstacles, settings.check)
        dbh, opened = open_database(robot, request.database) if entry.needs_database else (None, False)
    try:
        path, tr, metrics, rejected = _attempts(robot, sc, dbh, settings, request, checker, clock)
    finally:
        if opened:
            dbh.close()
    clock.stop()
    summary = {"format": SUMMARY_FORMAT, "scene": sc.name, "scene_file": sc.source or None,
               "planner": request.planner, "seed": int(request.seed),
               "path": {k: v for k, v in path.to_dict().items() if k != "scene"}, "metrics": None}
    data = None
    if tr is not None:
        metrics.update(path_attempts=len(rejected) + 1, limit_points=path.options["limit_points"])
        if rejected:
            metrics["rejected_paths"] = rejected
        metrics.update(timings=clock.timings(), exact_checks=clock.n_checks(exclude=("clearance", "path_clearance")),
                       margin_m=float(settings.check.margin_m), collision_check=settings.check.mode)
        # exact_checks: all attempts, the clearance reports not counted
        data = trajectory_data(tr, robot, sc, metrics)
        summary["metrics"] = data["metrics"]
    summary["timings"] = clock.timings()
    files = write_outputs(robot, sc, path, tr, data, targets)
    summary["files"] = {k: ([str(x) for x in v] if isinstance(v, list) else str(v)) for k, v in files.items()}
    return QueryResult(robot, sc, path, tr, data, plain(summary), files)


def _attempts(robot, sc, dbh, settings: Settings, request: QueryRequest, checker, clock: StageClock):
    """The path, then its trajectory; when no trajectory fits a grid path, the next path of
    ``_paths``. Returns (path, trajectory or None, metrics or None, the reasons paths were
    rejected)."""
    where = scene_label(sc)
    errors: list[str] = []
    for label, path in _paths(robot, sc, dbh, settings, request, checker, errors):
        clock.merge(path.clock)
        if not request.trajectory:
            return path, None, None, errors
        try:
            tr, metrics = trajectory_stage(robot, sc, path, checker, settings.trajectory, request.seed, where, clock)
            return path, tr, metrics, errors
        except PlanningError as e:
            errors.append(label + str(e).removeprefix(f"{where}: ") if errors else str(e))
    raise PlanningError("; ".join(errors))


AVOIDED = "planned again with the path's grid points off the joint limits: "


def _paths(robot, sc, dbh, settings: Settings, request: QueryRequest, checker, errors: list):
    """(label for messages, path) to try a trajectory on, in order: the planner's (with
    ``limit_points: auto`` or ``allow`` its grid points on a joint limit allowed); when it
    has interior waypoints on a limit, the same path with them pulled half a grid step into
    the range (``pull_off_limits``), then (``auto``) a path planned with those grid points
    blocked; then the ``options.fallback`` planner's. A planning failure after the first
    path is recorded in ``errors``."""
    where = scene_label(sc)
    mode = settings.search.limit_points
    first = "avoid" if mode == "avoid" else "allow"
    path = plan_path(robot, dbh, sc, settings.with_options(f"{where}: options", limit_points=first),
                     request.planner, request.seed, checker)
    yield "", path
    if not request.trajectory or not path.grid_path.size:
        return                   # off the grid (or a fallback's path already): nothing else to try
    if mode != "avoid" and interior_limit_points(robot, path.waypoints_rad):
        step = getattr(getattr(dbh, "grid", None), "step_deg", None)
        if step is not None:
            for p in _pulled(robot, path, checker, settings, np.radians(step)):
                yield "with its waypoints on a joint limit pulled inside: ", p
        if mode == "auto":
            try:
                path = plan_path(robot, dbh, sc, settings.with_options(f"{where}: options", limit_points="avoid"),
                                 request.planner, request.seed, checker)
                yield AVOIDED, path
            except PlanningError as e:
                errors.append(AVOIDED + str(e).removeprefix(f"{where}: "))
                return                  # plan_path already tried the fallback
    fallback = fallback_planner(registry.get(request.planner), settings)
    if fallback is not None and path.grid_path.size:
        try:
            yield f"the fallback, {registry.get(fallback).short}: ", plan_fallback(
                robot, sc, settings, fallback, request.seed, checker, request.planner, "no trajectory fits the grid paths")
        except PlanningError as e:
            errors.append(str(e).removeprefix(f"{where}: "))


def _pulled(robot, path: PathResult, checker, settings: Settings, grid_step_rad: float):
    """``path`` with its interior waypoints on a joint limit pulled into the range, if any can
    move (its clearance report and TCP length again)."""
    pulled = pull_off_limits(robot, checker, path.waypoints_rad, settings.check.step_rad, 0.5 * grid_step_rad)
    if pulled is None:
        return
    clock = StageClock(checker)
    with clock.stage("path_clearance"):
        clear = path_clearance(checker, pulled[0])
    ee = tcp_path_length(robot, pulled[0], settings.check.step_rad, robot.chain)
    yield dataclasses.replace(path, waypoints_rad=pulled[0], clock=clock.stop(), clearance=clear, ee_length=ee,
                              info={**path.info, "pulled_off_limits": pulled[1]})


def run_query(scene_path, out=None, plots=None, seed: int = 0, db=None, robot=None, options: dict | None = None):
    """``query`` for callers that want the files: returns (trajectory_path, summary dict)."""
    request = QueryRequest(seed=seed, options=dict(options or {}), outputs=Outputs(trajectory=out, plots=plots),
                           database=DatabaseSource(db=db))
    q = query(scene_path, request, robot=robot)
    return q.trajectory_path, q.summary
