"""Scenes: obstacles, start and goal (``format``: the YAML scene file, its parsing and the
checks that need the robot). The options a scene may set are in armdb.settings."""

from .format import (Endpoint, Obstacle, Scene, base_cylinder, check_scene, grown, load_scene,  # noqa: F401
                     overlaps_z_cylinder, parse_obstacles, parse_scene)
