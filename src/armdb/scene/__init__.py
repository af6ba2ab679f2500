"""Scenes: obstacles, start and goal. ``format``: the YAML scene file, its parsing and the
checks that need the robot; ``obstacles``: the obstacle kinds and their poses; ``points``:
point-cloud files; ``motion``: obstacles moving over time; ``moveit``: MoveIt planning
scenes and motion-plan requests. The options a scene may set are in armdb.settings."""

from .format import (Endpoint, Scene, check_scene, fit_scene, grown, load_scene, overlaps_base,  # noqa: F401
                     parse_obstacles, parse_scene)
from .motion import motion_end, obstacle_at, obstacles_at  # noqa: F401
from .obstacles import Obstacle  # noqa: F401
