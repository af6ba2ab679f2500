"""Exact collision checks on the real geometry (FCL in the C++ core).

``Checker(robot, obstacles, margin=0.0, mode="certified")`` answers, for a batch of
configurations (N, n) in rad:
  collides(q)      -> bool (N,): closer than the margin to an obstacle, contact between
                      non-adjacent links, or any link below the floor z = 0. Mode
                      "certified": free only when separating-plane bounds prove every
                      pair apart (the margin from obstacles), and FCL (both GJK solvers)
                      finds no self or floor contact; mode "sampled": FCL's contact test
                      against the obstacles grown by the margin (armdb.scene.grown)
  obstacle_hits(q) -> bool (N,): the obstacle part of collides
  self_hits(q)     -> bool (N,): self-collision or floor only
  clearance(q)     -> float (N,): smallest distance between a link and an obstacle as given (m;
                      a separating-plane lower bound, within 0.04 mm of coal's distance in
                      tests; FCL 0.7's GJK distances overestimate by up to millimetres)
  axis_distance(q) -> float (N,): Eq. (1), sum over links and obstacles of the distance
                      between the link's axis segment and the obstacle (exact, analytic:
                      FCL's capsule-box distance is off by millimetres in some poses)
and certifies motions (C++ ``certify.cpp``, conservative advancement: every point of the
motion is covered by a ball of certified clearance):
  certify_edges(qa, qb)       -> EdgeCertificates: straight edges qa[i] -> qb[i]
  certify_spline(knots, ctrl) -> SplineCertificate: a quintic B-spline over u in [0, 1]
A certified motion keeps at least ``margin`` from every obstacle as given and does not
touch itself or the floor. ``mode`` says which check the planners use for edges and
trajectories: "certified", or "sampled" (every joint at most options.check_step_deg
apart; armdb.plan.validate). Polylines are checked by armdb.plan.validate.path_collisions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core
from ..model.robot import RobotModel
from ..model.shapes import core_obstacles
from ..scene import grown

COLLISION_CHECKS = ("certified", "sampled")
PAIR_KINDS = ("obstacle", "self", "floor")        # CertPair kinds in the C++ core
STATUS = ("certified", "too close", "grazing", "evaluation budget spent")
REPORT_TIGHT_M = 5e-4       # reported clearance bounds are within this of the smallest distance found
# ... unless the report's refinement runs out of configurations first (it then keeps the
# bound it has, still a lower bound): per edge and per trajectory. A mesh arm's
# configuration costs about a millisecond, a primitive arm's microseconds.
REPORT_MAX_EVALS = 200
REPORT_MAX_EVALS_SPLINE = 5000
MAX_EVALS = 100000          # the C++ core's default: configurations per edge or trajectory


def _obstacles(obstacles):
    return core_obstacles([o.shape for o in obstacles])


@dataclass(frozen=True)
class EdgeCertificates:
    """Per edge: ``ok`` certified; ``status`` (index into STATUS); ``fail_s`` the edge
    parameter in [0, 1] where certification failed (nan when ok); ``fail_kind`` (index
    into PAIR_KINDS, -1 when ok); ``clearance`` a certified lower bound of the obstacle
    clearance along the edge (m, inf without obstacles; meaningful when ok); ``seen`` the
    smallest obstacle distance bound at a configuration it evaluated (an upper bound of the
    edge's minimum to 0.04 mm); ``evals`` the configurations evaluated."""

    ok: np.ndarray
    status: np.ndarray
    fail_s: np.ndarray
    fail_kind: np.ndarray
    clearance: np.ndarray
    seen: np.ndarray
    evals: np.ndarray


@dataclass(frozen=True)
class SplineCertificate:
    """``ok``; ``fails`` every parameter u where certification failed (increasing);
    ``fail_kind`` of the first; ``clearance`` the certified lower bound of the obstacle
    clearance (m); ``seen`` the smallest obstacle distance bound at an evaluated
    configuration; ``evals``."""

    ok: bool
    status: int
    fails: np.ndarray
    fail_kind: int
    clearance: float
    seen: float
    evals: int


class Checker:
    def __init__(self, robot: RobotModel, obstacles=(), threads: int = 0, margin: float = 0.0,
                 mode: str = "certified"):
        if mode not in COLLISION_CHECKS:
            raise ValueError(f"mode must be one of {', '.join(COLLISION_CHECKS)}, got {mode!r}")
        self.robot = robot
        self.chain = robot.chain
        self.margin = float(margin)
        self.mode = mode
        obstacles = tuple(obstacles)
        self.real = _obstacles(obstacles)
        self.obstacles = _obstacles(grown(obstacles, self.margin)) if self.margin > 0 else self.real
        self.n_obstacles = len(obstacles)
        self.certifier = _core.Certifier(self.chain, self.real, self.margin)
        self.threads = threads
        self.n_checks = 0

    def _q(self, q):
        q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=np.float64)))
        if q.shape[-1] != self.robot.dof:
            raise ValueError(f"configurations need {self.robot.dof} joints, got shape {q.shape}")
        self.n_checks += len(q)
        return q

    def collides(self, q) -> np.ndarray:
        q = self._q(q)
        if self.mode == "certified":     # FCL's contact test (both solvers) on self and floor, and certified
            return _core.check_self(self.chain, q, self.threads) | self.certifier.violates(q, False, self.threads)
        return _core.check_all(self.chain, self.obstacles, q, self.threads)

    def obstacle_hits(self, q) -> np.ndarray:
        q = self._q(q)
        if self.mode == "certified":
            return self.certifier.violates(q, True, self.threads)
        return _core.check_obstacles(self.chain, self.obstacles, q, self.threads)

    def self_hits(self, q) -> np.ndarray:
        return _core.check_self(self.chain, self._q(q), self.threads)

    def clearance(self, q) -> np.ndarray:
        return self.certifier.clearance(self._q(q), self.threads)

    def axis_distance(self, q) -> np.ndarray:
        return _core.axis_distance(self.chain, self.obstacles, self._q(q), self.threads)

    def certify_edges(self, qa, qb, tight: float = 0.0, cap: float = np.inf,
                      max_evals: int = MAX_EVALS) -> EdgeCertificates:
        """Certify the straight edges qa[i] -> qb[i] (both (E, n) rad). tight > 0 refines
        until each edge's clearance bound is within ``tight`` (m) of the smallest distance
        found on it, or of ``cap`` (for reports; planning needs only the guarantee).
        max_evals: configurations per edge (an edge that needs more is not certified)."""
        qa = np.ascontiguousarray(np.atleast_2d(np.asarray(qa, dtype=np.float64)))
        qb = np.ascontiguousarray(np.atleast_2d(np.asarray(qb, dtype=np.float64)))
        r = self.certifier.edges(qa, qb, float(tight), self.threads, int(max_evals), float(cap))
        self.n_checks += int(r["evals"].sum())
        return EdgeCertificates(r["status"] == 0, r["status"], r["fail_s"], r["fail_kind"], r["clearance"],
                                r["seen"], r["evals"])

    def certify_spline(self, knots, ctrl, tight: float = 0.0, max_evals: int = MAX_EVALS) -> SplineCertificate:
        """Certify a quintic B-spline (knots (m,), control points (m - 6, n)) over u in [0, 1]."""
        r = self.certifier.spline(np.ascontiguousarray(knots, dtype=np.float64),
                                  np.ascontiguousarray(ctrl, dtype=np.float64), float(tight), self.threads,
                                  int(max_evals))
        self.n_checks += int(r["evals"])
        return SplineCertificate(r["status"] == 0, int(r["status"]), np.asarray(r["fails"]), int(r["fail_kind"]),
                                 float(r["clearance"]), float(r["seen"]), int(r["evals"]))


def certifies(checker) -> bool:
    """Whether a checker certifies motions (an armdb Checker in mode "certified") rather
    than being sampled (mode "sampled", or a checker with only ``collides``)."""
    return getattr(checker, "mode", "sampled") == "certified"


def scene_checker(robot: RobotModel, obstacles, check, threads: int = 0) -> Checker:
    """The checker a scene's armdb.settings.CheckSettings ask for (``margin_m``, ``mode``)."""
    return Checker(robot, obstacles, threads, margin=float(check.margin_m), mode=check.mode)
