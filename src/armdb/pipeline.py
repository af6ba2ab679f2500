"""The online pipeline as plain functions.

    result = plan_path(robot, db_or_cspace, scene, options=None, planner="split", seed=0)
    q = query(scene_path, out="traj.json", plots="plots/")       # path + trajectory + files
    trajectory_path, summary = run_query(scene_path, out, plots=None, seed=0)

``plan_path``: scene -> CSpace -> discrete joint path. Stages (each timed in
``result.timings``, seconds):
  extract   the scene's OCQD subset from the database (skipped when a CSpace is given)
  ik        Step 1: start and goal (IK, Eq. 1 choice, snapping to the grid)
  astar     Step 2: joints 1-3 (split planner)      rrt   the RRT baseline (rrt planner)
  wrist     Step 3: joints 4-5 (split planner)      ompl  OMPL's RRTConnect (ompl planner)
  validate  exact checks of every edge (lazy validation rounds)

``query`` adds the trajectory stage (``armdb.traj.plan_trajectory``: quintic B-spline,
NSGA-II, exact check with the scene's Checker) and its stages
  fit, duration, optimize, check, metrics   (see armdb.traj)
  clearance  the smallest obstacle distance along the trajectory
  optimize_rejected  trajectory attempts that found nothing (see below)
then writes what was asked for: the trajectory file (armdb.trajectory/1), a CSV, the
figures and the discrete path. ``armdb query`` and ``armdb experiments`` both run it.

A smooth interpolating trajectory cannot stay within a joint's range through a waypoint
that sits on the limit while the joint turns there (or runs along it). With the default
scene option ``limit_points: auto``, when no trajectory fits the path and the path has
such waypoints, ``query`` plans once more with the grid points on the joint limits
blocked and fits that path.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import db as dbmod
from ._version import __version__
from .cspace import exact
from .cspace.exact import Checker
from .errors import ArmdbError, PlanningError
from .model.robot import load_robot
from .plan.ik import EndpointChoice, resolve_endpoint
from .plan.ompl import plan_rrtconnect
from .plan.rrt import plan_rrt
from .plan.split import plan_split
from .plan.validate import edge_samples, tcp_path_length
from .scene import Scene, check_scene, grown, load_scene
from .settings import resolve_options
from .traj import plan_trajectory
from .traj.settings import trajectory_kwargs
from .traj.trajfile import atomic_write, plain, trajectory_dict, validate_trajectory, write_csv
from .viz.plots import write_plots
from .viz.plots3d import write_scene_png

PLANNERS = ("split", "rrt", "ompl")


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
            "options": plain(self.options),
            "info": plain(self.info),
        }


def _num(x):
    x = float(x)
    return None if not np.isfinite(x) else round(x, 6)


def joint_limit_mask(robot, grid) -> np.ndarray:
    """bool grid.shape: grid configurations with some joint exactly at one of its limits."""
    mask = np.zeros(grid.shape, dtype=bool)
    for i, v in enumerate(grid.values_rad):
        at = np.isclose(v, robot.lower[i], rtol=0, atol=1e-9) | np.isclose(v, robot.upper[i], rtol=0, atol=1e-9)
        shape = [1] * len(grid.shape)
        shape[i] = len(v)
        mask |= at.reshape(shape)
    return mask


def plan_path(robot, db_or_cspace, scene: Scene, options: dict | None = None, planner: str = "split",
              seed: int = 0, checker=None) -> PathResult:
    """Plan the obstacle-avoiding discrete joint path of a scene.

    db_or_cspace: an open database (anything with ``extract(scene) -> CSpace``) or a CSpace.
    options: overrides of the scene's options (same keys, see armdb.scene.OPTION_SPECS);
    limit_points "avoid" blocks the grid configurations with a joint at a limit
    (``joint_limit_mask``), "auto" and "allow" do not (``query`` retries "auto" avoiding them).
    checker: the exact checker to use (default ``armdb.exact.Checker`` of the scene's obstacles grown
    by the ``margin`` option, ``armdb.scene.grown``); a given CSpace must come from those too.
    Raises SceneError / PlanningError (ArmdbError) with a one-line reason.
    """
    if planner not in PLANNERS:
        raise ArmdbError(f"--planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    t_all = time.perf_counter()
    where = scene.source or scene.name or "scene"
    check_scene(robot, scene)
    opts = resolve_options(scene.options, options, where=f"{where}: options")
    timings: dict[str, float] = {}

    obstacles = grown(scene.obstacles, opts["margin"])
    t = time.perf_counter()
    if hasattr(db_or_cspace, "blocked"):
        cspace = db_or_cspace
    else:
        cspace = db_or_cspace.extract(obstacles)
    timings["extract"] = time.perf_counter() - t
    grid = cspace.grid
    if opts["limit_points"] == "avoid":
        mask = joint_limit_mask(robot, grid)
        base = None if cspace.base is None else cspace.base | mask
        cspace = dataclasses.replace(cspace, blocked=cspace.blocked | mask, base=base)
    if checker is None:
        checker = Checker(robot, obstacles)
    n0 = checker.n_checks
    step = np.radians(float(opts["check_step_deg"]))

    t = time.perf_counter()
    try:
        start = resolve_endpoint(robot, grid, cspace.blocked, checker, scene.start, "start", where,
                                 int(opts["ik_phi_samples"]), step)
        goal = resolve_endpoint(robot, grid, cspace.blocked, checker, scene.goal, "goal", where,
                                int(opts["ik_phi_samples"]), step)
    except ArmdbError as e:
        if not opts["margin"]:
            raise
        raise type(e)(f"{e} (with the obstacles grown by options.margin = {opts['margin']:g} m)") from None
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
    elif planner == "rrt":
        gp = plan_rrt(cspace, checker, start, goal, opts, np.random.default_rng(seed), where)
    else:
        gp = plan_rrtconnect(robot, checker, start, goal, opts, seed, where)
    timings.update(gp.timings)
    info.update(gp.info)
    ee = tcp_path_length(robot, gp.qs, step, robot.chain)
    timings["total"] = time.perf_counter() - t_all
    return PathResult(gp.qs, gp.path5, planner, seed, start, goal, timings, checker.n_checks - n0,
                      ee, gp.rounds, opts, scene, info)


# ----------------------------------------------------------------------------------------
# the whole online pipeline: path, trajectory, files
# ----------------------------------------------------------------------------------------

CLEARANCE_STEP_DEG = 1.0       # clearance is evaluated on samples at most this far apart (every joint)
SUMMARY_FORMAT = "armdb.query/1"


@dataclass
class QueryResult:
    """What ``query`` planned and wrote."""

    robot: object
    scene: Scene
    path: PathResult
    trajectory: object | None           # armdb.traj.TrajectoryResult, None with trajectory=False
    data: dict | None                   # the trajectory file's content (armdb.trajectory/1)
    summary: dict                       # machine-readable summary (``armdb query --json``)
    files: dict = field(default_factory=dict)   # what was written: trajectory, csv, path, plots

    @property
    def trajectory_path(self) -> Path | None:
        return self.files.get("trajectory")


def open_database(robot, db=None, step: float = 20.0, voxel: float = 20.0, progress: bool = False):
    """(database, opened here): ``db`` as given if it can extract, else the file at ``db``,
    else the per-user cache for step/voxel (built on first use)."""
    if db is not None and hasattr(db, "extract"):
        return db, False
    if db is None:
        db = dbmod.ensure_db(robot, step_deg=step, voxel_mm=voxel, progress=progress)
    return dbmod.open_db(db, robot), True


def joint_length(qs) -> float:
    """Length (rad) of the joint-space polyline through qs (M, n)."""
    qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
    return float(np.linalg.norm(np.diff(qs, axis=0), axis=1).sum()) if len(qs) > 1 else 0.0


def spaced_indices(q, max_step_rad: float) -> np.ndarray:
    """Indices into the samples q (N, n), first and last included, such that no joint moves
    much more than max_step_rad between consecutive chosen samples (a sample is kept where
    the cumulative largest-joint travel enters a new multiple of max_step_rad)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    if len(q) < 3:
        return np.arange(len(q))
    travel = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(q, axis=0)).max(axis=1))])
    bucket = np.floor(travel / max_step_rad).astype(np.int64)
    keep = np.flatnonzero(np.diff(bucket) > 0) + 1
    return np.unique(np.concatenate([[0], keep, [len(q) - 1]]))


def clearance_along(checker, t, q, max_step_deg: float = CLEARANCE_STEP_DEG) -> dict:
    """Smallest obstacle distance (m) on samples of the trajectory at most about
    max_step_deg apart in every joint (an upper bound of the true minimum)."""
    idx = spaced_indices(q, np.radians(max_step_deg))
    c = np.asarray(checker.clearance(np.ascontiguousarray(q[idx])), dtype=np.float64).reshape(-1)
    k = int(np.argmin(c))
    step = float(np.degrees(np.abs(np.diff(q[idx], axis=0)).max())) if len(idx) > 1 else 0.0
    return {"min_clearance_m": float(c[k]), "min_clearance_t_s": float(t[idx[k]]),
            "clearance_samples": int(len(idx)), "clearance_max_step_deg": step}


def interior_limit_points(robot, waypoints_rad) -> bool:
    """Whether a waypoint other than the first and last has a joint exactly at a limit."""
    w = np.asarray(waypoints_rad)[1:-1]
    return bool((np.isclose(w, robot.lower, rtol=0, atol=1e-9) | np.isclose(w, robot.upper, rtol=0, atol=1e-9)).any())


def _prepare_file(path, what: str) -> Path:
    """Checked before planning (written, directories included, only at the end)."""
    p = Path(path)
    if p.is_dir():
        raise ArmdbError(f"{p}: is a directory; {what} needs a file name")
    return p


def _prepare_dir(path) -> Path:
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ArmdbError(f"{p}: exists and is not a directory (--plots needs a directory)")
    return p


def query(scene, out=None, plots=None, seed: int = 0, db=None, robot=None, options: dict | None = None, *,
          planner: str = "split", csv=None, path_out=None, trajectory: bool = True,
          step: float = 20.0, voxel: float = 20.0, progress: bool = False) -> QueryResult:
    """Plan a scene end to end and write what is asked for.

    scene: a scene file path or a Scene. out: the trajectory file (armdb.trajectory/1) to
    write; csv: its samples as CSV; plots: a directory for the trajectory figures
    (armdb.plots.write_plots) and scene.png (arm, obstacles, end-effector path); path_out:
    the discrete path as JSON (armdb.path/1). db: an open database, a database file or
    None (the per-user cache for step/voxel). options: overrides of the scene's options,
    planner and trajectory alike (armdb.scene.OPTION_SPECS). trajectory=False stops after
    the path (then out/csv are errors; plots holds scene.png of the path only).

    Every output is written atomically, and only after everything was planned and
    checked; a failure raises ArmdbError (one line) and writes nothing.
    """
    t_all = time.perf_counter()
    robot = robot if robot is not None else load_robot()
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    where = sc.source or sc.name or "scene"
    check_scene(robot, sc)
    opts = resolve_options(sc.options, options, where=f"{where}: options")
    if trajectory:
        tkw = trajectory_kwargs(opts, where=f"{where}: options")
    elif out is not None or csv is not None:
        raise ArmdbError("a trajectory file or CSV needs the trajectory stage (it was turned off)")
    targets = {k: _prepare_file(v, w) for k, v, w in (("trajectory", out, "--out"), ("csv", csv, "--csv"),
                                                      ("path", path_out, "--path-out")) if v is not None}
    plot_dir = _prepare_dir(plots) if plots is not None else None

    checker = exact.Checker(robot, grown(sc.obstacles, opts["margin"]))
    truth = exact.Checker(robot, sc.obstacles) if opts["margin"] > 0 else checker   # for the clearance report
    if not trajectory or opts["limit_points"] != "auto":
        attempts = ["avoid" if opts["limit_points"] == "avoid" else "allow"]
    else:
        attempts = ["allow", "avoid"]     # the second only when no trajectory fits the first path
    timings: dict[str, float] = {}
    tr = metrics = None
    errors = []
    dbh, opened = open_database(robot, db, step, voxel, progress)
    try:
        for mode in attempts:
            try:
                path = plan_path(robot, dbh, sc, options={**(options or {}), "limit_points": mode}, planner=planner,
                                 seed=seed, checker=checker)
            except PlanningError as e:
                if not errors:
                    raise
                errors.append(str(e))
                break
            _add(timings, {k: v for k, v in path.timings.items() if k != "total"})
            if not trajectory:
                break
            try:
                tr, metrics = _plan_trajectory(robot, sc, path, checker, truth, tkw, seed, where, timings)
                break
            except PlanningError as e:
                errors.append(str(e))
                if not interior_limit_points(robot, path.waypoints_rad):
                    break            # nothing to avoid: planning again would find the same path
    finally:
        if opened:
            dbh.close()
    if trajectory and tr is None:
        msg = errors[0]
        if len(errors) > 1:
            again = errors[1].removeprefix(f"{where}: ")
            msg += f"; planned again with the path's grid points off the joint limits: {again}"
        raise PlanningError(msg)
    summary = {"format": SUMMARY_FORMAT, "scene": sc.name, "scene_file": sc.source or None,
               "planner": planner, "seed": int(seed), "path": {k: v for k, v in path.to_dict().items() if k != "scene"}}
    data = None
    if trajectory:
        metrics["path_attempts"] = len(errors) + 1
        metrics["limit_points"] = path.options["limit_points"]
        if errors:
            metrics["rejected_paths"] = errors
        timings["total"] = time.perf_counter() - t_all
        metrics["timings"] = dict(timings)
        shared = metrics["clearance_evaluations"] if truth is checker else 0
        metrics["exact_checks"] = int(checker.n_checks - shared)   # all attempts, clearance not counted
        metrics["margin_m"] = float(opts["margin"])
        data = _trajectory_data(tr, robot, sc, metrics)
        summary["metrics"] = data["metrics"]
    else:
        timings["total"] = time.perf_counter() - t_all
        summary["metrics"] = None
    summary["timings"] = dict(timings)

    files = _write_outputs(robot, sc, path, tr, data, targets, plot_dir)
    summary["files"] = {k: ([str(x) for x in v] if isinstance(v, list) else str(v)) for k, v in files.items()}
    return QueryResult(robot, sc, path, tr, data, plain(summary), files)


def run_query(scene_path, out=None, plots=None, seed: int = 0, db=None, robot=None, options: dict | None = None,
              **kwargs):
    """``query`` for callers that want the files: returns (trajectory_path, summary dict)."""
    q = query(scene_path, out=out, plots=plots, seed=seed, db=db, robot=robot, options=options, **kwargs)
    return q.trajectory_path, q.summary


def _add(total: dict, part: dict) -> None:
    for k, v in part.items():
        total[k] = total.get(k, 0.0) + float(v)


def _plan_trajectory(robot, sc, path, checker, truth, tkw, seed, where, timings):
    if len(path.waypoints_rad) < 2:
        raise PlanningError(f"{where}: start and goal are the same configuration; there is no motion to plan")
    n0 = checker.n_checks
    t = time.perf_counter()
    try:
        tr = plan_trajectory(robot, path.waypoints_rad, checker=checker, seed=seed, **tkw)
    except PlanningError as e:
        _add(timings, {"optimize_rejected": time.perf_counter() - t})   # the attempt's work, mostly NSGA-II
        raise PlanningError(f"{where}: trajectory: {e}") from None
    n_traj = checker.n_checks - n0
    _add(timings, {k: float(tr.timings.get(k, 0.0)) for k in ("fit", "duration", "optimize", "check", "metrics")})
    t = time.perf_counter()
    n0 = truth.n_checks
    clear = clearance_along(truth, tr.t, tr.q) if len(sc.obstacles) else {
        "min_clearance_m": None, "min_clearance_t_s": None, "clearance_samples": 0, "clearance_max_step_deg": None}
    _add(timings, {"clearance": time.perf_counter() - t})
    n_clear = truth.n_checks - n0
    if clear["min_clearance_m"] is not None and not clear["min_clearance_m"] > 0:
        # the trajectory stage checked every sample exactly; touching here is a bug, never a result
        raise PlanningError(f"{where}: the trajectory touches an obstacle at t = {clear['min_clearance_t_s']:.3f} s "
                            "although it passed the exact check (not written)")
    metrics = {
        "planner": path.planner, "seed": int(seed),
        "path_points": int(len(path.waypoints_rad)),
        "path_joint_length_rad": joint_length(path.waypoints_rad),
        "path_ee_length_m": float(path.ee_length),
        "trajectory_joint_length_rad": joint_length(tr.q),
        "trajectory_ee_length_m": float(np.linalg.norm(np.diff(robot.tcp(tr.q), axis=0), axis=1).sum()),
        "exact_checks_path": int(path.n_checks),
        "exact_checks_trajectory": int(n_traj),
        "clearance_evaluations": int(n_clear),
        **clear,
        "optimize_eval_s": float(tr.timings.get("nsga2_eval", 0.0)),
        "path": {k: v for k, v in path.to_dict().items()
                 if k in ("grid_path", "start", "goal", "rounds", "options", "info")},
    }
    return tr, metrics


def _trajectory_data(tr, robot, sc, metrics) -> dict:
    d = trajectory_dict(tr, robot, scene=plain(sc.raw) if sc.raw else None, metrics=metrics)
    validate_trajectory(d, "trajectory")
    return d


def _write_outputs(robot, sc, path, tr, data, targets, plot_dir) -> dict:
    """Figures first and the trajectory file last: when anything fails there is no
    trajectory file (and every file that is written is complete)."""
    files: dict = {}
    if plot_dir is not None:
        files["plots"] = write_figures(robot, sc, path, tr, plot_dir)
    if "path" in targets:
        d = path.to_dict()
        d["urdf"] = str(robot.urdf_path)
        d["joint_names"] = list(robot.joint_names)
        files["path"] = atomic_write(targets["path"], json.dumps(d, indent=1) + "\n")
    if "csv" in targets:
        files["csv"] = write_csv(targets["csv"], tr)
    if "trajectory" in targets:
        text = json.dumps(data, allow_nan=False, separators=(",", ":")) + "\n"
        files["trajectory"] = atomic_write(targets["trajectory"], text)
    return files


def write_figures(robot, sc, path, tr, directory) -> list[Path]:
    """The trajectory figures (armdb.plots.write_plots; none without a trajectory) and
    scene.png: the arm at a few poses along the motion, the obstacles, the TCP path."""
    d = Path(directory)
    written = []
    try:
        d.mkdir(parents=True, exist_ok=True)
        if tr is not None:
            written += write_plots(tr, d)
            q = tr.q
        else:
            w = path.waypoints_rad
            q = edge_samples(w[:-1], w[1:], np.radians(1.0))[0] if len(w) > 1 else w
        title = sc.name or (Path(sc.source).stem if sc.source else None)
        written.append(write_scene_png(robot, q, sc.obstacles, d / "scene.png", title=title))
    except OSError as e:
        raise ArmdbError(f"{d}: cannot write the figures ({e.strerror or e})") from None
    return written
