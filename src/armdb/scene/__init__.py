"""Scenes: obstacles, start and goal. ``format``: the YAML scene file, its parsing and the
checks that need the robot; ``obstacles``: the obstacle kinds and their poses; ``points``:
point-cloud files. The options a scene may set are in armdb.settings."""

from .format import (Endpoint, Scene, check_scene, fit_scene, grown, load_scene, overlaps_base,  # noqa: F401
                     parse_obstacles, parse_scene)
from .obstacles import Obstacle  # noqa: F401
