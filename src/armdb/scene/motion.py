"""Obstacles that move: poses over time.

An obstacle's ``motion`` is a list of keyframes, each a time ``t`` (s, increasing) with any
of ``center``, ``orientation`` or ``rpy_deg`` (the obstacle's own hold where a keyframe
gives none)::

    - type: sphere
      center: [0.3, -0.2, 0.3]
      radius: 0.05
      motion:
        - {t: 0.0, center: [0.3, -0.2, 0.3]}
        - {t: 2.0, center: [0.3, 0.2, 0.3]}

Between keyframes the centre moves linearly and the orientation by spherical linear
interpolation; before the first keyframe and after the last the obstacle rests there.
``obstacles_at(scene, t)`` gives the obstacles at time t (those without motion are the
same objects at every t, so an open database's extraction reuses their voxels).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from .fields import number, rotation, unknown, vector


@dataclass(frozen=True)
class Motion:
    t: np.ndarray              # (K,) s, increasing
    centers: tuple             # per keyframe: (3,) m, or None (the obstacle's own)
    rotations: tuple           # per keyframe: 3x3, or None (the obstacle's own)

    @property
    def end(self) -> float:
        return float(self.t[-1])


def parse_motion(v, src: str, f: str) -> Motion:
    if not isinstance(v, list) or len(v) < 2:
        raise SceneError(f"{src or 'scene'}: {f}: must be a list of at least 2 keyframes {{t, center, ...}}")
    ts, cs, rs = [], [], []
    for i, k in enumerate(v):
        fi = f"{f}[{i}]"
        if not isinstance(k, dict) or "t" not in k:
            raise SceneError(f"{src or 'scene'}: {fi}: must be a mapping with t (s)")
        unknown(k, ("t", "center", "orientation", "rpy_deg"), src, fi)
        ts.append(number(k["t"], src, f"{fi}.t"))
        if i and ts[-1] <= ts[-2]:
            raise SceneError(f"{src or 'scene'}: {fi}.t: keyframe times must increase ({ts[-1]:g} after {ts[-2]:g})")
        cs.append(vector(k["center"], 3, src, f"{fi}.center") if "center" in k else None)
        rs.append(rotation(k, "motion", src, fi))
    return Motion(np.array(ts), tuple(cs), tuple(rs))


def _interp_center(m: Motion, own: np.ndarray, t: float) -> np.ndarray:
    C = np.array([own if c is None else c for c in m.centers])
    return np.array([np.interp(t, m.t, C[:, a]) for a in range(3)])


def _interp_rotation(m: Motion, own, t: float):
    if all(r is None for r in m.rotations):
        return own
    from scipy.spatial.transform import Rotation, Slerp
    R0 = np.eye(3) if own is None else own
    rots = Rotation.from_matrix(np.array([R0 if r is None else r for r in m.rotations]))
    return Slerp(m.t, rots)(np.clip(t, m.t[0], m.t[-1])).as_matrix()


def obstacle_at(ob, t: float):
    """The obstacle at time t (itself when it has no motion)."""
    m = ob.motion
    if m is None:
        return ob
    return dataclasses.replace(ob, center=_interp_center(m, ob.center, t), rotation=_interp_rotation(m, ob.rotation, t))


def obstacles_at(scene_or_obstacles, t: float) -> tuple:
    obstacles = getattr(scene_or_obstacles, "obstacles", scene_or_obstacles)
    return tuple(obstacle_at(o, t) for o in obstacles)


def motion_end(scene_or_obstacles) -> float:
    """The last keyframe time of any obstacle (0 when nothing moves)."""
    obstacles = getattr(scene_or_obstacles, "obstacles", scene_or_obstacles)
    return max([o.motion.end for o in obstacles if o.motion is not None], default=0.0)


def check_static(scene) -> None:
    """SceneError naming the first obstacle with a motion: planning a path takes a still
    scene (a moving one is extracted per time, ``obstacles_at``, through the Python API)."""
    for i, o in enumerate(scene.obstacles):
        if o.motion is not None:
            raise SceneError(f"{scene.source or scene.name or 'scene'}: obstacles[{i}].motion: a path is planned "
                             "in a still scene; extract obstacles_at(scene, t) per time through the Python API")
