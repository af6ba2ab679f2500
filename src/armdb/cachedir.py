"""The per-user cache: databases, ACMs, meshes' outer polytopes and BVH fits, and built arms
($ARMDB_CACHE, else $XDG_CACHE_HOME/armdb or ~/.cache/armdb)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    env = os.environ.get("ARMDB_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armdb"


def write_cached(path: Path, data: bytes) -> None:
    """Write a cache file whole (a temporary file renamed into place); an unwritable cache
    is skipped (the value is computed again next time)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_bytes(data)
        tmp.replace(path)
    except OSError:
        pass
