"""Test doubles: a checker with the interface of armdb.cspace.exact.Checker whose 'geometry' is a
set of axis-aligned boxes in joint space (rad), and synthetic CSpaces; and dense samples
of a joint-space polyline."""

from __future__ import annotations

import numpy as np

from armdb.grid import JointGrid
from armdb.cspace.cspace import CSpace


class BoxChecker:
    """collides(q): q inside any joint-space box (lo, hi), both (dof,) rad.
    axis_distance(q): distance to the nearest box centre (a stand-in for Eq. 1), or a
    given function."""

    def __init__(self, boxes=(), dis_fn=None):
        self.boxes = [(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in boxes]
        self.dis_fn = dis_fn
        self.n_checks = 0
        self.calls = 0

    def _q(self, q):
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        self.n_checks += len(q)
        self.calls += 1
        return q

    def collides(self, q):
        q = self._q(q)
        hit = np.zeros(len(q), dtype=bool)
        for lo, hi in self.boxes:
            hit |= np.all((q >= lo) & (q <= hi), axis=1)
        return hit

    obstacle_hits = collides

    def self_hits(self, q):
        return np.zeros(len(self._q(q)), dtype=bool)

    def axis_distance(self, q):
        q = self._q(q)
        if self.dis_fn is not None:
            return np.asarray(self.dis_fn(q), dtype=np.float64)
        if not self.boxes:
            return np.zeros(len(q))
        c = np.array([(lo + hi) / 2 for lo, hi in self.boxes])
        return np.linalg.norm(q[:, None, :] - c[None], axis=2).sum(axis=1)

    def clearance(self, q):
        return self.axis_distance(q)


def grid_of(robot, step=20.0):
    return JointGrid.for_robot(robot, step)


def cspace_from_boxes(grid, boxes):
    """CSpace whose blocked grid points are those inside the joint-space boxes."""
    vals = grid.values_rad
    mesh = np.meshgrid(*vals, indexing="ij")
    q = np.stack(mesh, axis=-1)
    blocked = np.zeros(grid.shape, dtype=bool)
    for lo, hi in boxes:
        blocked |= np.all((q >= np.asarray(lo)) & (q <= np.asarray(hi)), axis=-1)
    return CSpace(grid=grid, blocked=blocked)


def polyline(W, step):
    """Samples of the straight segments between the rows of W, at most `step` rad apart in
    every joint, both ends included."""
    out = []
    for a, b in zip(W[:-1], W[1:]):
        k = max(1, int(np.ceil(np.abs(b - a).max() / step)))
        out.append(a + np.linspace(0, 1, k + 1)[:-1, None] * (b - a))
    out.append(W[-1:])
    return np.concatenate(out)
