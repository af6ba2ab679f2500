"""Errors a user can cause. The CLI prints ``error: <message>`` and exits 2."""


def first_line(e: BaseException) -> str:
    """The first line of an exception's message (its type name when it has none), for
    one-line errors built from library exceptions."""
    lines = str(e).strip().splitlines()
    return lines[0] if lines else type(e).__name__


class ArmdbError(Exception):
    """Base class: a one-line message naming the file, field or option at fault."""


class RobotError(ArmdbError):
    """The URDF or its limits file is missing, malformed or unsupported."""


class GridError(ArmdbError):
    """A joint or voxel grid parameter is invalid."""


class DatabaseError(ArmdbError):
    """A database file is missing, damaged, of another format or of another robot."""


class SceneError(ArmdbError):
    """A scene file is malformed or describes an impossible task."""


class PlanningError(ArmdbError):
    """No path or trajectory meets the requirements."""


class PlannerUnsuitable(PlanningError):
    """The chosen planner cannot plan this problem at all (no database for a grid
    planner, too few joints for the split): a choice to change, not a search that failed,
    so no fallback planner replaces it."""


class TrajectoryError(ArmdbError):
    """A trajectory file is malformed or a trajectory breaks a limit."""


class Interrupted(KeyboardInterrupt):
    """Long work stopped on SIGINT or SIGTERM; the message says what was kept. A
    KeyboardInterrupt, so that callers who catch Ctrl-C catch it too."""
