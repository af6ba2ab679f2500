"""Joint 1's symmetry. J1 turns every body above the base rigidly about its axis, so
configuration (q1_k, r) meets an obstacle O iff (q1_s, r) meets W(q1_s - q1_k) O, with W(t)
the rotation by t about J1's axis (a line in the world). One q1 slice of the OCQD therefore
describes all of it (layout "q1-slice", store.py): a query turns the obstacles into the
stored slice once per q1 value. The base (body 0) does not turn; it is not in the OCQD.

This holds when every moving body hangs from body 1 and no mimic joint follows joint 1
(``slice_applies``). The SCQD is q1-invariant when, besides, J1's axis is vertical (the
floor test sees the same heights) and every base shape is a solid of revolution about that
axis (a sphere centred on it, a cylinder coaxial with it): then every pair of shapes keeps
its relative pose, up to one rigid motion of both. Otherwise (a base box or mesh, an
off-axis base part, a tilted J1) it is computed and stored per configuration.
"""

from __future__ import annotations

import numpy as np

from ..model.robot import CYLINDER, SPHERE, axis_angle

ON_AXIS = 1e-9      # m (and rad): "on the axis", "parallel"


def j1_axis(robot) -> tuple[np.ndarray, np.ndarray]:
    """(a point, the unit direction) of joint 1's axis in the world (base) frame."""
    T = robot.joint_origins[0]
    a = T[:3, :3] @ robot.joint_axes[0]
    return T[:3, 3].copy(), a / np.linalg.norm(a)


def turn_about_j1(robot, angles) -> np.ndarray:
    """World transforms (..., 4, 4) turning by ``angles`` (rad) about joint 1's axis."""
    c, a = j1_axis(robot)
    angles = np.asarray(angles, dtype=np.float64)
    W = np.broadcast_to(np.eye(4), angles.shape + (4, 4)).copy()
    R = axis_angle(a, angles)
    W[..., :3, :3] = R
    W[..., :3, 3] = c - R @ c
    return W


def _distance_to_axis(p, c, a) -> float:
    d = p - c
    return float(np.linalg.norm(d - (d @ a) * a))


def slice_applies(robot) -> tuple[bool, str]:
    """Whether joint 1 turns every moving body rigidly (so that one q1 slice describes the
    OCQD), and why not."""
    for m in robot.mimic:
        if m.leader == 0:
            return False, f"the mimic joint {m.name!r} follows joint 1"
        p = m.parent
        while p > robot.dof:
            p = robot.mimic[p - robot.dof - 1].parent
        if p == 0:
            return False, f"the mimic joint {m.name!r} moves a body on the base"
    return True, "joint 1 turns every moving body rigidly"


def scqd_q1_invariant(robot) -> tuple[bool, str]:
    """Whether the SCQD provably does not depend on q1, and why (not)."""
    ok, why = slice_applies(robot)
    if not ok:
        return False, why
    c, a = j1_axis(robot)
    if abs(abs(a[2]) - 1.0) > ON_AXIS:
        return False, "joint 1's axis is not vertical (the floor test depends on q1)"
    for g in robot.geoms:
        if g.body != 0:
            continue
        centre, axis = g.pose[:3, 3], g.pose[:3, 2]
        if g.kind == SPHERE and _distance_to_axis(centre, c, a) <= ON_AXIS:
            continue
        if g.kind == CYLINDER and _distance_to_axis(centre, c, a) <= ON_AXIS \
                and np.linalg.norm(np.cross(axis, a)) <= ON_AXIS:
            continue
        return False, "a base shape is not a solid of revolution about joint 1's axis"
    return True, "joint 1's axis is vertical and every base shape is a solid of revolution about it"
