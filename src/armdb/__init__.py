"""armdb: obstacle-avoiding smooth trajectories for serial arms by the two-stage grid method."""

__version__ = "0.1.0"

from .errors import ArmdbError  # noqa: E402
from .robot import RobotModel, load_robot  # noqa: E402


def open_db(path, robot=None):
    """Open a collision database (see armdb.db.Database)."""
    from .db import open_db as _open
    return _open(path, robot)

__all__ = ["ArmdbError", "RobotModel", "load_robot", "open_db", "__version__"]
