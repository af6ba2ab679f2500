"""Errors a user can cause. The CLI prints ``error: <message>`` and exits 2."""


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


class TrajectoryError(ArmdbError):
    """A trajectory file is malformed or a trajectory breaks a limit."""
