"""Orientations as scene files and MoveIt write them: quaternions (w, x, y, z), roll-pitch-
yaw in degrees (URDF's fixed-axis convention: R = Rz(yaw) Ry(pitch) Rx(roll)), and the
rotation that takes z onto a direction (a cylinder's axis, a plane's normal)."""

from __future__ import annotations

import math

import numpy as np

# quaternions shorter than this are refused (they name no rotation)
MIN_QUATERNION_NORM = 1e-6


def quat_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    """The rotation of the quaternion, normalised; ValueError when its length is 0."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n >= MIN_QUATERNION_NORM:
        raise ValueError("a quaternion of zero length")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), angles in rad."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def z_to(direction) -> np.ndarray:
    """The smallest rotation taking z onto the direction; ValueError when it is 0."""
    a = np.asarray(direction, dtype=np.float64)
    n = float(np.linalg.norm(a))
    if not n > 1e-12:
        raise ValueError("a direction of zero length")
    a = a / n
    c = float(a[2])
    if c < -1 + 1e-12:                       # z onto -z: half a turn about x
        return np.diag([1.0, -1.0, -1.0])
    v = np.array([-a[1], a[0], 0.0])         # z x a
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def pose_matrix(R, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T
