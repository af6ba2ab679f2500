"""JSON-ready values and atomic file writes, for the files armdb writes (trajectory,
path, scene and benchmark files). Apart from armdb.traj: writing a path needs neither
the spline nor scipy."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .errors import TrajectoryError


def plain(x):
    """JSON-ready copy of x: numpy arrays and scalars to lists and numbers, non-finite to None."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "biu" or (x.dtype.kind == "f" and np.isfinite(x).all()):
            return x.tolist()                 # already plain: Python numbers, at C speed
        return plain(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


def atomic_write(path, text: str) -> Path:
    """Write text to a temporary file beside path, then rename it into place."""
    import tempfile                 # here: a query that writes nothing does without it
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as e:
        raise TrajectoryError(f"{path}: cannot write ({e.strerror})") from None
    try:
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise TrajectoryError(f"{path}: cannot write ({e.strerror})") from None
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path
