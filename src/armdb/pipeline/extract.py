"""The extract stage: which database a query reads, and the scene's CSpace from it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import db as dbmod
from ..clock import StageClock
from ..cspace.cspace import CSpace
from ..settings import SearchSettings


@dataclass(frozen=True)
class DatabaseSource:
    """The database of a query: an open database (anything with ``extract``), a database
    file, or None: the per-user cache for ``step_deg``/``voxel_mm``, built on first use
    (with progress lines when ``progress``)."""

    db: object = None
    step_deg: float = 20.0
    voxel_mm: float = 20.0
    progress: bool = False


def open_database(robot, source: DatabaseSource = DatabaseSource()):
    """(database, opened here: the caller closes it)."""
    db = source.db
    if db is not None and hasattr(db, "extract"):
        return db, False
    if db is None:
        db = dbmod.ensure_db(robot, step_deg=source.step_deg, voxel_mm=source.voxel_mm, progress=source.progress)
    return dbmod.open_db(db, robot), True


def joint_limit_mask(robot, grid) -> np.ndarray:
    """bool grid.shape: grid configurations with some joint exactly at one of its limits."""
    mask = np.zeros(grid.shape, dtype=bool)
    for i, v in enumerate(grid.values_rad):
        at = np.isclose(v, robot.lower[i], rtol=0, atol=1e-9) | np.isclose(v, robot.upper[i], rtol=0, atol=1e-9)
        shape = [1] * len(grid.shape)
        shape[i] = len(v)
        mask |= at.reshape(shape)
    return mask


def is_cspace(x) -> bool:
    return hasattr(x, "blocked")


def scene_cspace(robot, db_or_cspace, obstacles, search: SearchSettings, clock: StageClock) -> CSpace:
    """The scene's CSpace: extracted from the database for ``obstacles`` (stage
    ``extract``), or the CSpace given; with ``limit_points: avoid`` the grid points on a
    joint limit blocked too (``joint_limit_mask``)."""
    if is_cspace(db_or_cspace):
        cspace = db_or_cspace
        clock.add("extract")
    else:
        with clock.stage("extract"):
            cspace = db_or_cspace.extract(obstacles)
    if search.limit_points == "avoid":
        mask = joint_limit_mask(robot, cspace.grid)
        base = None if cspace.base is None else cspace.base | mask
        cspace = dataclasses.replace(cspace, blocked=cspace.blocked | mask, base=base)
    return cspace
