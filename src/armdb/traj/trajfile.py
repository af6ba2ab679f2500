"""Trajectory files: format ``armdb.trajectory/1`` (JSON) and a CSV export.

JSON keys (all required but model):
  format          "armdb.trajectory/1"
  armdb_version   version of armdb that wrote it
  model           (optional) the robot model: URDF, tool link, held joints, ranges, ACM
  urdf            path of the URDF the trajectory was planned for
  joint_names     [n names]
  scene           the scene as read (object) or null
  waypoints_deg   (W, n) the discrete path the spline passes through, degrees
  t               (N,) s, strictly increasing from 0, steps <= 5 ms
  q, qd, qdd, qddd  (N, n) rad, rad/s, rad/s^2, rad/s^3
  tau             (N, n) N m, inverse dynamics of (q, qd, qdd)
  metrics         object: stage timings, duration, f1/f2 before and after, peaks,
                  reductions, limit margins and whatever the caller adds

Files are written to a temporary name in the target directory and renamed into place.
``read_trajectory`` takes a path, the dict of such a file or a TrajectoryFile and checks
all of the above (``validate_trajectory`` checks a dict).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import TrajectoryError
from ..files import atomic_write, plain
from ..model.robot import describe

FORMAT = "armdb.trajectory/1"
MAX_STEP = 0.005          # s
KEYS = ("format", "armdb_version", "urdf", "joint_names", "scene", "waypoints_deg",
        "t", "q", "qd", "qdd", "qddd", "tau", "metrics")
SERIES = ("q", "qd", "qdd", "qddd", "tau")


@dataclass(frozen=True)
class TrajectoryFile:
    """A validated trajectory file (arrays in SI units, radians)."""

    format: str
    armdb_version: str
    urdf: str
    joint_names: tuple[str, ...]
    scene: dict | None
    waypoints_deg: np.ndarray
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    tau: np.ndarray
    metrics: dict
    source: str = ""
    model: dict | None = None     # the robot model's description (armdb.model.robot.describe)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def dof(self) -> int:
        return len(self.joint_names)


# -- writing ------------------------------------------------------------------------------------


def trajectory_dict(result, robot, *, scene=None, metrics=None) -> dict:
    """The file's content for a TrajectoryResult (armdb.traj) of this robot.

    scene: the scene dict as read (or None); metrics: extra entries merged into the
    result's own metrics (e.g. path lengths, minimum clearance)."""
    m = result.metrics()
    m["waypoint_times_s"] = result.waypoint_times
    if metrics:
        m.update(metrics)
    d = {
        "format": FORMAT,
        "armdb_version": __version__,
        "urdf": str(robot.urdf_path),
        "model": describe(robot),
        "joint_names": list(robot.joint_names),
        "scene": scene,
        "waypoints_deg": np.degrees(result.waypoints),
        "t": result.t,
    }
    for k in SERIES:
        a = np.asarray(getattr(result, k), dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise TrajectoryError(f"trajectory {k!r} has non-finite values; not written")
        d[k] = a
    d["metrics"] = m
    return plain(d)


def write_trajectory(path, result, robot, *, scene=None, metrics=None) -> Path:
    """Write ``result`` as an armdb.trajectory/1 JSON file (atomically). Returns the path."""
    d = trajectory_dict(result, robot, scene=scene, metrics=metrics)
    validate_trajectory(d, str(path))
    text = json.dumps(d, allow_nan=False, separators=(",", ":")) + "\n"
    return atomic_write(path, text)


def write_csv(path, result) -> Path:
    """CSV with a header row: t, q1..qn (rad), qd1.. (rad/s), qdd1.. (rad/s^2),
    qddd1.. (rad/s^3), tau1.. (N m). Written atomically."""
    n = result.q.shape[1]
    cols = ["t"] + [f"{k}{j + 1}" for k in SERIES for j in range(n)]
    data = np.column_stack([result.t] + [getattr(result, k) for k in SERIES])
    lines = [",".join(cols)]
    lines += [",".join(f"{v:.12g}" for v in row) for row in data]
    return atomic_write(path, "\n".join(lines) + "\n")


# -- reading ------------------------------------------------------------------------------------
def read_trajectory(src) -> TrajectoryFile:
    """Read and validate a trajectory: a path of an armdb.trajectory/1 file, the dict of
    such a file, or an already read TrajectoryFile (returned as is). TrajectoryError (one
    line) if it is not one."""
    if isinstance(src, TrajectoryFile):
        return src
    if isinstance(src, dict):
        return validate_trajectory(src, "trajectory", source="")
    what = str(src)
    try:
        text = Path(src).read_text()
    except OSError as e:
        raise TrajectoryError(f"{what}: cannot read trajectory file ({e.strerror})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise TrajectoryError(f"{what}: not valid JSON (line {e.lineno}: {e.msg})") from None
    return validate_trajectory(d, what)


def _array(d, key, what, ndim):
    try:
        a = np.asarray(d[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{what}: {key!r} is not a rectangular numeric array") from None
    if a.ndim != ndim:
        raise TrajectoryError(f"{what}: {key!r} has shape {a.shape}, expected {ndim} dimensions")
    if not np.all(np.isfinite(a)):
        raise TrajectoryError(f"{what}: {key!r} contains NaN or infinite values")
    return a


def validate_trajectory(d, what: str = "trajectory", source: str | None = None) -> TrajectoryFile:
    """The TrajectoryFile of the dict d of an armdb.trajectory/1 file; TrajectoryError
    naming ``what`` and the key at fault if it is not one. source: the file it came from
    (default: what)."""
    if not isinstance(d, dict):
        raise TrajectoryError(f"{what}: expected a JSON object at the top level")
    for k in KEYS:
        if k not in d:
            raise TrajectoryError(f"{what}: missing key {k!r}")
    if d["format"] != FORMAT:
        raise TrajectoryError(f"{what}: format {d['format']!r} is not supported (expected {FORMAT!r})")
    if not isinstance(d["armdb_version"], str):
        raise TrajectoryError(f"{what}: 'armdb_version' must be a string")
    if not isinstance(d["urdf"], str) or not d["urdf"]:
        raise TrajectoryError(f"{what}: 'urdf' must be a non-empty path string")
    names = d["joint_names"]
    if not isinstance(names, list) or not names or not all(isinstance(x, str) for x in names):
        raise TrajectoryError(f"{what}: 'joint_names' must be a non-empty list of strings")
    n = len(names)
    if d["scene"] is not None and not isinstance(d["scene"], dict):
        raise TrajectoryError(f"{what}: 'scene' must be an object or null")
    if not isinstance(d["metrics"], dict):
        raise TrajectoryError(f"{what}: 'metrics' must be an object")
    wp = _array(d, "waypoints_deg", what, 2)
    if wp.shape[1] != n or len(wp) < 2:
        raise TrajectoryError(f"{what}: 'waypoints_deg' has shape {wp.shape}, expected (W >= 2, {n})")
    t = _array(d, "t", what, 1)
    if len(t) < 2:
        raise TrajectoryError(f"{what}: 't' needs at least 2 samples, has {len(t)}")
    step = np.diff(t)
    if np.any(step <= 0):
        raise TrajectoryError(f"{what}: 't' is not strictly increasing (sample {int(np.argmax(step <= 0)) + 1})")
    if abs(t[0]) > 1e-12:
        raise TrajectoryError(f"{what}: 't' must start at 0, starts at {t[0]}")
    if step.max() > MAX_STEP * (1 + 1e-9):
        raise TrajectoryError(f"{what}: 't' has a step of {1e3 * step.max():.3f} ms, above {1e3 * MAX_STEP:g} ms")
    arrays = {}
    for k in SERIES:
        a = _array(d, k, what, 2)
        if a.shape != (len(t), n):
            raise TrajectoryError(f"{what}: {k!r} has shape {a.shape}, expected ({len(t)}, {n})")
        arrays[k] = a
    return TrajectoryFile(format=d["format"], armdb_version=d["armdb_version"], urdf=d["urdf"],
                          joint_names=tuple(names), scene=d["scene"], waypoints_deg=wp, t=t,
                          metrics=d["metrics"], source=what if source is None else source,
                          model=d.get("model") if isinstance(d.get("model"), dict) else None, **arrays)
