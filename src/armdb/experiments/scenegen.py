"""Seeded benchmark scenes of the families in armdb.scene.families, for any arm.

A scene is kept when its start and goal, TCP positions drawn from the layout's regions,
each have an inverse-kinematics solution that is collision-free (obstacles, itself, the
floor) with ``CLEARANCE_M`` to spare, by the exact checker; one such solution, drawn at
random, is written as ``joints_deg``, so that every planner of a benchmark starts and
ends at the same configurations. Same arm, family, count and seed: the same files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cspace.exact import Checker
from ..errors import ArmdbError
from ..files import atomic_write
from ..plan.ik import ik_solutions, yaw_planar_geometry
from ..scene import check_scene, parse_scene
from ..scene.families import FAMILIES, Scale, family_name, layout
from ..viz.plots3d import write_scene_png

CLEARANCE_M = 0.015            # start and goal keep at least this from every obstacle
MIN_TRAVEL = 0.25              # start and goal TCPs at least this x the reach apart
ENDPOINT_TRIES = 20            # TCP positions drawn per region before the layout is redrawn
LAYOUT_TRIES = 200             # layouts drawn per scene before giving up
REACH_SAMPLES = 4096


def arm_scale(robot) -> Scale:
    """The reach (largest TCP distance from the shoulder over REACH_SAMPLES random
    configurations of a fixed seed) and the shoulder (joint 2's origin at q = 0)."""
    rng = np.random.default_rng(12345)
    q = robot.lower + (robot.upper - robot.lower) * rng.random((REACH_SAMPLES, robot.dof))
    i = min(1, robot.dof - 1)
    shoulder = (robot.fk(np.zeros(robot.dof))[i] @ robot.joint_origins[i])[:3, 3]
    return Scale(float(np.linalg.norm(robot.tcp(q) - shoulder, axis=1).max()), shoulder)


def _free_ik(robot, checker, p, rng) -> np.ndarray | None:
    """A random IK solution for TCP position p that is free with CLEARANCE_M to spare."""
    q5 = (0.0,) if yaw_planar_geometry(robot) is not None else None
    cands = ik_solutions(robot, p, n_phi=36, q5_values=q5, seed=int(rng.integers(1 << 30)))
    if len(cands) == 0:
        return None
    cands = np.clip(np.round(np.degrees(cands), 4), np.degrees(robot.lower), np.degrees(robot.upper))
    q = np.radians(cands)
    free = ~np.asarray(checker.collides(q), dtype=bool)
    if free.any():
        free[free] = np.asarray(checker.clearance(q[free]), dtype=np.float64) >= CLEARANCE_M
    idx = np.flatnonzero(free)
    return None if len(idx) == 0 else q[idx[int(rng.integers(len(idx)))]]


def _endpoint(robot, checker, region, rng):
    lo, hi = region
    for _ in range(ENDPOINT_TRIES):
        q = _free_ik(robot, checker, lo + (hi - lo) * rng.random(3), rng)
        if q is not None:
            return q
    return None


def family_scene(robot, family: str, index: int, rng, scale: Scale | None = None) -> dict:
    """The mapping of one scene file of ``family`` (name ``<family>-<index:03d>``)."""
    family = family_name(family)
    scale = scale or arm_scale(robot)
    name = f"{family}-{index:03d}"
    for _ in range(LAYOUT_TRIES):
        lay = layout(family, scale, rng)
        data = {"name": name, "obstacles": lay.obstacles, "start": {"joints_deg": [0.0] * robot.dof},
                "goal": {"joints_deg": [0.0] * robot.dof}}
        scene = parse_scene(data, name)
        try:
            check_scene(robot, scene)
        except ArmdbError:
            continue                                   # furniture over the base: draw again
        checker = Checker(robot, scene.obstacles)
        qs = _endpoint(robot, checker, lay.start_region, rng)
        qg = _endpoint(robot, checker, lay.goal_region, rng) if qs is not None else None
        if qg is None or np.linalg.norm(robot.tcp(qs) - robot.tcp(qg)) < MIN_TRAVEL * scale.reach:
            continue
        data["start"] = {"joints_deg": [round(float(x), 4) for x in np.degrees(qs)]}
        data["goal"] = {"joints_deg": [round(float(x), 4) for x in np.degrees(qg)]}
        parse_scene(data, name)
        return data
    raise ArmdbError(f"{name}: no layout with a collision-free start and goal in {LAYOUT_TRIES} tries; "
                     "the family does not fit this arm")


def generate(robot, families, count: int, seed: int, progress=None) -> dict[str, list[dict]]:
    """``count`` scenes of each family; the scenes of a family depend on (seed, family)
    only, not on the other families asked for."""
    scale = arm_scale(robot)
    out = {}
    for fam in families:
        fam = family_name(fam)
        rng = np.random.default_rng([seed, FAMILIES.index(fam)])
        out[fam] = []
        for i in range(count):
            out[fam].append(family_scene(robot, fam, i, rng, scale))
            if progress:
                progress(fam, i + 1, count)
    return out


def write_scenes(scenes: dict[str, list[dict]], out_dir) -> list[Path]:
    """Write every scene as ``<out_dir>/<name>.yaml`` (atomically each)."""
    import yaml
    out = []
    for fam_scenes in scenes.values():
        for data in fam_scenes:
            p = Path(out_dir) / f"{data['name']}.yaml"
            atomic_write(p, yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
            out.append(p)
    return out


def draw_family(robot, data: dict, out_dir) -> Path:
    """``<out_dir>/<family>.png``: the scene's obstacles and the arm at its start and goal."""
    scene = parse_scene(data, data["name"])
    q = np.stack([scene.start.joints_rad, scene.goal.joints_rad])
    family = data["name"].rsplit("-", 1)[0]
    return write_scene_png(robot, q, scene.obstacles, Path(out_dir) / f"{family}.png", n_poses=2,
                           title=f"{family} ({robot.name}): start (light) and goal (dark)")
