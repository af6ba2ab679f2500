"""Every planner by name: its ``solve(problem, settings) -> PlanResult``, the settings
class it reads, whether it needs a database, and how tables and help name it. The CLI
(``--planner``, ``armdb compare --planners``), the pipeline and the experiments read
planner names from here only; adding a planner is one entry in ``PLANNERS``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..errors import ArmdbError
from ..settings import AORRTCSettings, OMPLSettings, RRTSettings, SplitSettings
from . import ompl, rrt, split


def _always() -> bool:
    return True


@dataclass(frozen=True)
class Planner:
    name: str                          # --planner NAME
    solve: Callable                    # (PlanningProblem, settings) -> PlanResult
    settings: type                     # the armdb.settings class it reads
    needs_database: bool               # it searches the grid: the pipeline gives it the scene's CSpace
    title: str                         # table rows ("3-2 splitting algorithm")
    short: str                         # in sentences ("3-2 split")
    help: str                          # one sentence for --planner's help
    stages: tuple                      # the stage names its clock reports
    available: Callable[[], bool] = _always     # False when an optional package is missing
    requires: str = ""                 # that package, for the error message


PLANNERS: dict[str, Planner] = {p.name: p for p in (
    Planner("split", split.solve, SplitSettings, True, "3-2 splitting algorithm", "3-2 split",
            "the two-stage 3-2 planner (paper Steps 2-3)", split.STAGES),
    Planner("rrt", rrt.solve, RRTSettings, True, "RRT algorithm", "RRT",
            "the grid RRT baseline (paper Algorithm 2)", rrt.STAGES),
    Planner("ompl", ompl.solve_rrtconnect, OMPLSettings, False, "OMPL RRTConnect", "RRTConnect",
            "OMPL's RRTConnect in continuous joint space with exact checks", ompl.STAGES,
            ompl.available, "ompl"),
    Planner("aorrtc", ompl.solve_aorrtc, AORRTCSettings, False, "OMPL AORRTC", "AORRTC",
            "OMPL's asymptotically optimal RRT-Connect, run for options.aorrtc_time seconds",
            ompl.STAGES, ompl.available, "ompl"),
)}
DEFAULT = "split"                      # the paper's planner: the reference of every comparison
PAPER_BASELINE = "rrt"                 # the paper's Table 6 compares DEFAULT with it


def names() -> tuple[str, ...]:
    return tuple(PLANNERS)


def get(name: str, flag: str = "--planner") -> Planner:
    """The planner called ``name``; ArmdbError naming the choices, or the missing package."""
    p = PLANNERS.get(name)
    if p is None:
        raise ArmdbError(f"{flag} must be one of {', '.join(PLANNERS)}, got {name!r}")
    if not p.available():
        raise ArmdbError(f"{flag} {name} needs the {p.requires} package (pip install {p.requires})")
    return p


def help_text() -> str:
    """``name: help`` for every planner, for --planner's help."""
    return "; ".join(f"{p.name}: {p.help}" + (f" (needs the {p.requires} package)" if p.requires else "")
                     for p in PLANNERS.values()) + "."


def stage_names() -> tuple[str, ...]:
    """Every stage a planner reports, in registry order."""
    return tuple(dict.fromkeys(s for p in PLANNERS.values() for s in p.stages))
