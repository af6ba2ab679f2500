"""armdb: obstacle-avoiding smooth trajectories for serial arms by the two-stage grid method."""

from ._version import __version__  # noqa: F401
from .errors import ArmdbError
from .model.robot import RobotModel, load_robot


def open_db(path, robot=None):
    """Open a collision database (see armdb.db.Database)."""
    from .db import open_db as _open        # lazy, like the commands: keeps `armdb --help` fast
    return _open(path, robot)

__all__ = ["ArmdbError", "RobotModel", "load_robot", "open_db", "__version__"]
