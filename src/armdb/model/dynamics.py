"""Inverse dynamics (recursive Newton–Euler) of a RobotModel, batched over samples.

Body ``i`` (1..n) is moved by joint ``i``; its frame is the joint frame after the joint
rotation, so the joint axis has the same coordinates in it. Everything is expressed in
body frames; gravity enters as an upward acceleration of the fixed base (default
9.81 m/s^2 along -z). The Python loops run over the joints only: every step is a numpy
operation over all N samples at once, held as (3, N) component arrays, and the joint
rotations are applied to vectors by Rodrigues' formula without building N matrices.
"""

from __future__ import annotations

import numpy as np

from .robot import RobotModel

GRAVITY = np.array([0.0, 0.0, -9.81])


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class _Joint:
    """Constants of joint i: parent->joint rotation R0, offset p, axis a, a's cross matrix K."""

    __slots__ = ("R0", "p", "a", "K", "aa")

    def __init__(self, T, a):
        self.R0 = T[:3, :3]
        self.p = T[:3, 3][:, None]
        self.a = a
        self.K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        self.aa = np.outer(a, a)

    def to_child(self, v, c, s):
        """R^T v with R = R0 Rot(a, q): child-frame coordinates of a parent-frame vector."""
        v = self.R0.T @ v
        return v * c - (self.K @ v) * s + (self.aa @ v) * (1 - c)

    def to_parent(self, v, c, s):
        """R v: parent-frame coordinates of a child-frame vector."""
        return self.R0 @ (v * c + (self.K @ v) * s + (self.aa @ v) * (1 - c))


def inverse_dynamics(robot: RobotModel, q, qd, qdd, gravity=GRAVITY) -> np.ndarray:
    """Joint torques (..., n) in N m for q, qd, qdd (..., n) in rad, rad/s, rad/s^2."""
    q = np.asarray(q, dtype=np.float64)
    shape = q.shape
    n = robot.dof
    if shape[-1] != n:
        raise ValueError(f"expected {n} joints, got shape {shape}")
    qT = q.reshape(-1, n).T
    qdT = np.broadcast_to(np.asarray(qd, dtype=np.float64), shape).reshape(-1, n).T
    qddT = np.broadcast_to(np.asarray(qdd, dtype=np.float64), shape).reshape(-1, n).T
    N = qT.shape[1]
    cos, sin = np.cos(qT), np.sin(qT)
    joints = [_Joint(robot.joint_origins[i], robot.joint_axes[i]) for i in range(n)]

    w = np.zeros((3, N))
    wd = np.zeros((3, N))
    vd = np.repeat(-np.asarray(gravity, dtype=np.float64)[:, None], N, axis=1)
    F, M = [], []
    for i, J in enumerate(joints):
        c, s = cos[i], sin[i]
        vd = J.to_child(vd + _cross(wd, J.p) + _cross(w, _cross(w, J.p)), c, s)
        wp = J.to_child(w, c, s)
        wq = J.a[:, None] * qdT[i]
        w = wp + wq
        wd = J.to_child(wd, c, s) + J.a[:, None] * qddT[i] + _cross(wp, wq)
        body = robot.bodies[i + 1]
        com = body.com[:, None]
        F.append(body.mass * (vd + _cross(wd, com) + _cross(w, _cross(w, com))))
        M.append(body.inertia @ wd + _cross(w, body.inertia @ w))

    tau = np.empty((n, N))
    f = m = None
    for i in range(n - 1, -1, -1):
        com = robot.bodies[i + 1].com[:, None]
        if f is None:
            f = F[i]
            m = M[i] + _cross(com, F[i])
        else:
            J = joints[i + 1]
            c, s = cos[i + 1], sin[i + 1]
            fc = J.to_parent(f, c, s)
            m = M[i] + J.to_parent(m, c, s) + _cross(J.p, fc) + _cross(com, F[i])
            f = F[i] + fc
        tau[i] = joints[i].a @ m
    return tau.T.reshape(shape)


def gravity_torque(robot: RobotModel, q, gravity=GRAVITY) -> np.ndarray:
    """Static torques (..., n) holding q against gravity."""
    q = np.asarray(q, dtype=np.float64)
    z = np.zeros_like(q)
    return inverse_dynamics(robot, q, z, z, gravity)
