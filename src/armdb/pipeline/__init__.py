"""The online pipeline, one module per stage:

    extract     the scene's CSpace from the database (extract.py)
    endpoints   Step 1: start and goal (endpoints.py, armdb.plan.ik)
    search      the discrete joint path with a planner from armdb.plan.registry, and its
                certified clearance report (search.py)
    trajectory  quintic B-spline + NSGA-II + exact check, and the clearance report (trajectory.py)
    outputs     the trajectory file, CSV, path file and figures (outputs.py)

    path = plan_path(robot, db_or_cspace, scene, settings=None, planner=registry.DEFAULT, seed=0)
    q = query("scene.yaml", QueryRequest(outputs=Outputs(trajectory="traj.json", plots="plots/")))
    trajectory_path, summary = run_query("scene.yaml", out="traj.json")

Every stage reports on a StageClock (armdb.clock): seconds and exact checks per stage,
``PathResult.timings`` / ``n_checks`` and the trajectory file's ``metrics.timings``.
Settings come from armdb.settings.Settings, built once from the scene's options and the
request's overrides. ``armdb query`` and ``armdb experiments`` both run ``query``.
The trajectory code (armdb.traj) is imported only where a trajectory
is planned or written: a path-only query does without it.
"""

from .extract import DatabaseSource, joint_limit_mask, open_database
from .outputs import Outputs, write_figures
from .run import QueryRequest, QueryResult, query, run_query
from .search import PATH_STAGES, SETUP_STAGE, PathResult, path_clearance, plan_path, scene_label
from .trajectory import (clearance_along, interior_limit_points, joint_length, spaced_indices,
                         trajectory_clearance)

__all__ = ["DatabaseSource", "Outputs", "PATH_STAGES", "PathResult", "SETUP_STAGE", "QueryRequest", "QueryResult",
           "clearance_along", "interior_limit_points", "joint_length", "joint_limit_mask", "open_database",
           "path_clearance", "plan_path", "query", "run_query", "scene_label", "spaced_indices",
           "trajectory_clearance", "write_figures"]
