"""The fields of scene files: numbers, vectors, keys and orientations, checked with
one-line errors naming the field (``obstacles[2].orientation``)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from .poses import quat_matrix, rpy_matrix, z_to

# the key naming a direction that orients a kind: a cylinder's axis, a plane's normal
DIRECTION_KEY = {"cylinder": "axis", "plane": "normal"}


def err(src: str, field_: str, msg: str) -> SceneError:
    return SceneError(f"{src or 'scene'}: {field_}: {msg}")


def number(v, src, f, positive=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise err(src, f, "must be a positive finite number" if positive else "must be a finite number")
    v = float(v)
    if not math.isfinite(v) or (positive and v <= 0):
        raise err(src, f, "must be a positive finite number" if positive else "must be a finite number")
    return v


def vector(v, n, src, f, positive=False) -> np.ndarray:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise err(src, f, f"must be a list of {n} numbers")
    return np.array([number(x, src, f"{f}[{i}]", positive) for i, x in enumerate(v)])


def unknown(d: dict, allowed, src, f):
    for k in d:
        if k not in allowed:
            pre = f"{f}." if f else ""
            raise err(src, f"{pre}{k}", f"unknown key (allowed: {', '.join(allowed)})")


def rotation(d: dict, kind: str, src, f) -> np.ndarray | None:
    """The rotation an obstacle's orientation keys give (None: none given)."""
    keys = [k for k in ("orientation", "rpy_deg", DIRECTION_KEY.get(kind)) if k and k in d]
    if len(keys) > 1:
        raise err(src, f"{f}.{keys[1]}", f"give at most one of {', '.join(keys)}")
    if not keys:
        return None
    k = keys[0]
    if k == "rpy_deg":
        return rpy_matrix(*np.radians(vector(d[k], 3, src, f"{f}.rpy_deg")))
    try:
        if k == "orientation":
            return quat_matrix(*vector(d[k], 4, src, f"{f}.orientation"))
        return z_to(vector(d[k], 3, src, f"{f}.{k}"))
    except ValueError as e:
        raise err(src, f"{f}.{k}", f"{e} (w, x, y, z)" if k == "orientation" else str(e)) from None
