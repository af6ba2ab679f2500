"""``query``: a scene end to end - path, trajectory, files."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..clock import StageClock
from ..cspace import exact
from ..errors import PlanningError
from ..model.robot import load_robot
from ..plan import registry
from ..scene import Scene, check_scene, load_scene
from ..settings import Settings
from ..traj.trajfile import plain
from .extract import DatabaseSource, open_database
from .outputs import Outputs, trajectory_data, write_outputs
from .search import PathResult, plan_path, scene_label
from .trajectory import interior_limit_points, trajectory_stage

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

    With ``limit_points: auto``, when no trajectory fits the path and the path has
    waypoints on a joint limit, the path is planned once more with those grid points
    blocked. Every output is written atomically, and only after everything was planned
    and checked; a failure raises ArmdbError (one line) and writes nothing.
    """
    clock = StageClock()
    robot = robot if robot is not None else load_robot()
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    where = scene_label(sc)
    check_scene(robot, sc)
    settings = Settings.build(sc.options, request.options, where=f"{where}: options")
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
    """The path, then its trajectory; with ``limit_points: auto`` a second path off the
    joint limits when no trajectory fits the first. Returns (path, trajectory or None,
    metrics or None, the reasons paths were rejected)."""
    where = scene_label(sc)
    modes = ["allow", "avoid"] if request.trajectory and settings.search.limit_points == "auto" else \
        ["avoid" if settings.search.limit_points == "avoid" else "allow"]
    errors: list[str] = []
    for mode in modes:
        try:
            path = plan_path(robot, dbh, sc, settings.with_options(f"{where}: options", limit_points=mode),
                             request.planner, request.seed, checker)
        except PlanningError as e:
            if not errors:
                raise
            errors.append(str(e))
            break
        clock.merge(path.clock)
        if not request.trajectory:
            return path, None, None, errors
        try:
            tr, metrics = trajectory_stage(robot, sc, path, checker, settings.trajectory, request.seed, where, clock)
            return path, tr, metrics, errors
        except PlanningError as e:
            errors.append(str(e))
            if not interior_limit_points(robot, path.waypoints_rad):
                break            # nothing to avoid: planning again would find the same path
    msg = errors[0]
    if len(errors) > 1:
        msg += f"; planned again with the path's grid points off the joint limits: {errors[1].removeprefix(f'{where}: ')}"
    raise PlanningError(msg)


def run_query(scene_path, out=None, plots=None, seed: int = 0, db=None, robot=None, options: dict | None = None):
    """``query`` for callers that want the files: returns (trajectory_path, summary dict)."""
    request = QueryRequest(seed=seed, options=dict(options or {}), outputs=Outputs(trajectory=out, plots=plots),
                           database=DatabaseSource(db=db))
    q = query(scene_path, request, robot=robot)
    return q.trajectory_path, q.summary
