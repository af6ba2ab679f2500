"""The trajectory stage's reading of resolved scene options (declared with the planner's
in armdb.settings): ``trajectory_kwargs(opts)`` turns them into the keyword arguments of
``armdb.traj.plan_trajectory``."""

from __future__ import annotations

from ..errors import SceneError


def trajectory_kwargs(opts: dict, where: str = "options") -> dict:
    """Keyword arguments of plan_trajectory from resolved options (checks that the
    weights match the objectives)."""
    objectives = tuple(opts["objectives"])
    weights = opts["weights"]
    if weights is not None:
        if len(weights) != len(objectives):
            raise SceneError(f"{where}.weights: needs {len(objectives)} numbers, one per objective "
                             f"({', '.join(objectives)})")
        if not any(w > 0 for w in weights):
            raise SceneError(f"{where}.weights: at least one weight must be positive")
    return {"optimize": bool(opts["optimize"]), "objectives": objectives, "weights": weights,
            "duration": opts["duration"], "slack": float(opts["slack"]), "pop_size": int(opts["pop_size"]),
            "generations": int(opts["generations"]), "dt": float(opts["dt"]),
            "max_rounds": int(opts["repair_rounds"]), "stop_window": int(opts["stop_window"]),
            "stop_tol": float(opts["stop_tol"]), "warm_start": bool(opts["warm_start"]), "nsga2": opts["nsga2"],
            "evaluation": opts["evaluation"], "repair_first": bool(opts["repair_first"])}
