"""Step 1: the start and goal configurations of a scene (armdb.plan.ik)."""

from __future__ import annotations

from ..errors import ArmdbError
from ..plan.ik import EndpointChoice, count_checks, endpoint_checks, resolve_endpoint
from ..settings import Settings


def resolve_endpoints(robot, cspace, checker, scene, settings: Settings,
                      where: str) -> tuple[EndpointChoice, EndpointChoice]:
    """Start and goal, snapped to free grid points of ``cspace`` (None: not snapped, for
    planners off the grid); the goal's Eq. (1) ties go to the solution nearest the start.
    Raises SceneError / PlanningError naming the margin when the obstacles were grown by
    one."""
    grid, blocked = (cspace.grid, cspace.blocked) if cspace is not None else (None, None)
    ik, step = settings.ik.phi_samples, settings.check.step_rad
    checks = endpoint_checks(checker, step)     # one for both: made once, counted once
    try:
        start = resolve_endpoint(robot, grid, blocked, checker, scene.start, "start", where, ik, step, checks=checks)
        return start, resolve_endpoint(robot, grid, blocked, checker, scene.goal, "goal", where, ik, step,
                                       prefer=start.q, checks=checks)
    except ArmdbError as e:
        margin = settings.check.margin_m
        if not margin:
            raise
        raise type(e)(f"{e} (keeping options.margin = {margin:g} m from every obstacle)") from None
    finally:
        count_checks(checker, checks)
