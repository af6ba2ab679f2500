"""The per-user cache of databases: the file for a step and voxel size (default_db_path)
and ``ensure_db``, which builds it when it is missing or stale. A query that finds its
file imports none of the build machinery (armdb.db.build)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..cachedir import cache_dir
from .store import file_storage, resolve_storage
from .symmetry import slice_applies


def _fmt(x: float) -> str:
    return f"{x:g}"


SLICE_BELOW = 20        # deg and mm: finer grids get the q1-slice layout by default


def default_layout(robot, step_deg: float = 20, voxel_mm: float = 20) -> str:
    """The layout a build gets unless told: "q1-slice" where it wins - grids finer than step
    20 / voxel 20 (at step 10 / voxel 10 the full layout takes over 8 GB and 30 times as
    long; BENCHMARKS.md, issue 17 part 3) - when joint 1 turns every moving body; else
    "full" (at step 20 / voxel 20 its extraction is as fast cold and faster warm)."""
    if (step_deg < SLICE_BELOW or voxel_mm < SLICE_BELOW) and slice_applies(robot)[0]:
        return "q1-slice"
    return "full"


def default_db_path(robot, step_deg: float = 20, voxel_mm: float = 20, layout: str | None = None) -> Path:
    """The cache's file for these parameters (layout: default ``default_layout``)."""
    layout = layout or default_layout(robot, step_deg, voxel_mm)
    tag = "" if layout == "full" else f"-{layout}"
    return cache_dir() / f"{robot.sha256[:12]}-s{_fmt(step_deg)}-v{_fmt(voxel_mm)}{tag}.h5"


def ensure_db(robot, step_deg: float = 20, voxel_mm: float = 20, progress: bool = True, threads: int = 0,
              storage: str = "auto") -> Path:
    """The cached database for these parameters (the default layout), built on first use,
    and built again when the cached file has x-major voxel ids (format armdb.db/1) or ids
    stored otherwise than ``storage`` asks (store.resolve_storage: e.g. a step-20 file of
    deflate ids, written before plain ids were the default there), or plain ids beside
    compressed indptrs (store.file_storage). All stay readable, but read slower."""
    path = default_db_path(robot, step_deg, voxel_mm)
    why = None
    if path.exists():
        held = file_storage(path)
        want = None if held is None else resolve_storage(storage, held[2])
        if held is not None and held[0] == "armdb.db/1":
            why = "cached in an older format"
        elif held is not None and held[1] != want:
            why = f"cached with {held[1]} ids, where storage {storage} stores them {want}"
        elif held is not None and held[3]:
            why = "cached with compressed indptrs, which every opening inflates (about 35 ms)"
    if why and progress:
        print(f"{path.name}: {why}; building it again", file=sys.stderr, flush=True)
    if why or not path.exists():
        from .build import build_database       # here: the build machinery only when there is a build
        build_database(robot, step_deg, voxel_mm, path, threads=threads, progress=progress, storage=storage)
    return path
