"""Scenes: obstacles, start and goal (``format``: the YAML scene file, its parsing and the
checks that need the robot). The options a scene may set are in armdb.settings."""

from .format import (Endpoint, Obstacle, Scene, check_scene, grown, load_scene, overlaps_base,  # noqa: F401
                     parse_obstacles, parse_scene)
