"""Step 1: start and goal configurations.

Inverse kinematics of the TCP (its position; its orientation too when the scene gives
one) over all solution branches, then the choice the paper makes: among the solutions
within the limits and free of collision, the one whose links are farthest from the
obstacles by Eq. (1) (``checker.axis_distance``). Ties (arm5's mirror shoulder solutions
put the links on the same axes): the goal's go to the solution nearest the chosen start.
The choice is snapped to the nearest free grid configuration (the paper's "standard point
position"); the exact configuration stays the first/last point of the path and the short
segment between the two is checked exactly.

Analytic solver, for arms shaped like the shipped one (the geometry is read from the
model's kinematics, never hard-coded): J1 turns about an axis a1; J2, J3, J4 turn about
parallel axes perpendicular to a1 (a planar 3-link chain); the TCP lies on J5's axis, so
J5 does not move it. The spare freedoms are the approach pitch phi = q2 + q3 + q4
(sampled over a full turn) and q5 (sampled from the given values). Other arms fall back
to a numerical solver (bounded least squares from several seeds).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import _core
from ..errors import PlanningError, SceneError
from ..cspace.exact import Checker, certifies
from .validate import edges_collide


# --------------------------------------------------------------------------------------
# geometry of the yaw + planar 3R + roll structure
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class YawPlanarGeometry:
    p1: np.ndarray        # a point on J1's axis (world)
    ex: np.ndarray        # frame of the chain plane at q1 = 0: ez = J1 axis, ey = J2 axis
    ey: np.ndarray
    ez: np.ndarray
    p2: complex           # J2 axis in the plane, (z + i x) relative to p1
    d: float              # lateral (ey) coordinate of the TCP relative to p1: constant
    c: tuple              # link vectors J2->J3, J3->J4, J4->TCP in the plane at q = 0
    s: np.ndarray         # signs of the J2..J4 axes relative to ey

    @cached_property
    def core(self):
        """The geometry in the C++ core (``_core.YawPlanarIK``), made once."""
        return _core.YawPlanarIK(self.p1, self.ex, self.ey, self.ez, self.p2, self.d, list(self.c),
                                 self.s.astype(np.float64))


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _planar(v, ex, ez) -> complex:
    return complex(_dot(v, ez), _dot(v, ex))


_GEO_CACHE: dict = {}
_GEO_OF: dict = {}      # id(robot) -> (robot, tol, geometry): the last robots asked, found without hashing


def yaw_planar_geometry(robot, tol: float = 1e-9) -> YawPlanarGeometry | None:
    """The planar-chain description of the robot, or None if it is not of that shape."""
    hit = _GEO_OF.get(id(robot))
    if hit is not None and hit[0] is robot and hit[1] == tol:
        return hit[2]
    key = (robot.dof, robot.joint_origins.tobytes(), robot.joint_axes.tobytes(), robot.tool.tobytes(), tol)
    if key not in _GEO_CACHE:
        if len(_GEO_CACHE) > 16:
            _GEO_CACHE.clear()
        _GEO_CACHE[key] = _yaw_planar_geometry(robot, tol)
    if len(_GEO_OF) > 16:
        _GEO_OF.clear()
    _GEO_OF[id(robot)] = (robot, tol, _GEO_CACHE[key])
    return _GEO_CACHE[key]


def _yaw_planar_geometry(robot, tol):
    # in Python floats: numpy's small-array calls cost a fresh process 0.4 ms on first use
    if robot.dof != 5:
        return None
    F = robot.chain.fk(np.zeros((1, robot.dof)))[0].tolist()     # the core's FK, at q = 0
    tool = robot.tool.tolist()
    ja = robot.joint_axes.tolist()

    def apply(T, v, w=1.0):      # T (4x4) applied to v (w = 1: a point, 0: a direction)
        return tuple(T[r][0] * v[0] + T[r][1] * v[1] + T[r][2] * v[2] + T[r][3] * w for r in range(3))

    def sub(a, b):
        return (a[0] - b[0], a[1] - b[1], a[2] - b[2])

    pts = [tuple(F[i + 1][r][3] for r in range(3)) for i in range(5)]
    axes = [apply(F[i + 1], ja[i], 0.0) for i in range(5)]
    tcp = apply(F[5], [tool[r][3] for r in range(3)])
    ez, ey = axes[0], axes[1]
    if abs(_dot(ez, ey)) > tol:
        return None
    s = [_dot(ey, axes[k]) for k in (1, 2, 3)]
    if any(abs(abs(x) - 1.0) > tol for x in s):
        return None
    # TCP on J5's axis: then J5 does not move it
    r5 = sub(tcp, pts[4])
    a5 = _dot(r5, axes[4])
    if sum((r5[k] - a5 * axes[4][k]) ** 2 for k in range(3)) ** 0.5 > 1e-9:
        return None
    ex = (ey[1] * ez[2] - ey[2] * ez[1], ey[2] * ez[0] - ey[0] * ez[2], ey[0] * ez[1] - ey[1] * ez[0])
    p1 = pts[0]
    c = (_planar(sub(pts[2], pts[1]), ex, ez), _planar(sub(pts[3], pts[2]), ex, ez), _planar(sub(tcp, pts[3]), ex, ez))
    if abs(c[0]) < 1e-9 or abs(c[1]) < 1e-9:
        return None
    return YawPlanarGeometry(p1=np.array(p1), ex=np.array(ex), ey=np.array(ey), ez=np.array(ez),
                             p2=_planar(sub(pts[1], p1), ex, ez), d=_dot(sub(tcp, p1), ey), c=c,
                             s=np.sign(np.array(s)))


def analytic_ik(robot, geo: YawPlanarGeometry, p, n_phi: int = 36, q5_values=(0.0,)) -> np.ndarray:
    """All branch solutions (M, 5) rad within the limits: 2 shoulder x 2 elbow x n_phi x q5,
    in that order; each angle wrapped, moved by +-2 pi into the limits where that fits,
    rows outside them dropped, and rows equal to an earlier one at 1e-7 rad dropped (C++,
    ``_core.YawPlanarIK``)."""
    return geo.core.solve(np.asarray(p, dtype=np.float64), int(n_phi), [float(v) for v in np.atleast_1d(q5_values)],
                          robot.lower, robot.upper)


def _dedupe(q, tol=1e-7):
    if len(q) == 0:
        return q
    key = np.round(q / tol).astype(np.int64)
    order = np.lexsort(key.T[::-1])             # stable: a group's first row comes first
    k = key[order]
    first = np.r_[True, np.any(k[1:] != k[:-1], axis=1)]
    return q[np.sort(order[first])]


def numeric_ik(robot, p, n_seeds: int = 32, seed: int = 0, q5_values=None, tol: float = 1e-7,
               iterations: int = 60, rotation=None, w: float = 0.1) -> np.ndarray:
    """IK of any serial arm: damped least squares (Levenberg-Marquardt on the TCP position,
    and on its orientation when ``rotation`` (3x3) is given, its error a rotation vector
    weighted by w m/rad; analytic Jacobian, steps clipped to the joint limits; in C++,
    ``Chain.tcp_ik``) from ``n_seeds`` random configurations. Returns the distinct solutions
    (M, dof) rad within the limits whose error is below ``tol`` (m)."""
    rng = np.random.default_rng(seed)
    p = np.asarray(p, dtype=np.float64)
    lo, hi = robot.lower, robot.upper
    q = lo + (hi - lo) * rng.random((n_seeds, robot.dof))
    if q5_values is not None and robot.dof == 5:
        q[:, 4] = np.resize(np.asarray(q5_values, dtype=np.float64), n_seeds)
    if rotation is not None:
        rotation = np.asarray(rotation, dtype=np.float64)
        iterations = max(iterations, 100)
    q, err = robot.chain.tcp_ik(p, q, lo, hi, tol, iterations, rotation, w)
    return _dedupe(q[err < tol], 1e-5)


def ik_solutions(robot, p, n_phi: int = 36, q5_values=(0.0,), seed: int = 0, rotation=None) -> np.ndarray:
    """Configurations (M, dof) rad within the limits whose TCP is at p (and has the
    orientation ``rotation``, 3x3, when given: numerically)."""
    geo = yaw_planar_geometry(robot) if rotation is None else None
    if geo is not None:
        return analytic_ik(robot, geo, p, n_phi, q5_values)
    return numeric_ik(robot, p, n_seeds=max(8, n_phi), seed=seed, q5_values=q5_values, rotation=rotation)


# --------------------------------------------------------------------------------------
# choice by Eq. (1) and snapping to the grid
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class EndpointChoice:
    q: np.ndarray            # exact configuration (rad): the path's first/last point
    index: np.ndarray | None   # grid index of the snapped configuration (None without a grid)
    q_grid: np.ndarray | None  # its joint angles (rad)
    dis: float               # Eq. (1) of q (nan for joints_deg endpoints)
    candidates: np.ndarray   # IK candidates within limits (rad), one per branch and phi sample
    candidate_dis: np.ndarray  # Eq. (1) of each candidate (colliding ones too)
    # (clearance, seen) of the straight segment q - q_grid as the checker's certifier certified
    # it in Step 1 (EdgeCertificates' fields; validation takes it instead of certifying it
    # again), or None
    edge_cert: np.ndarray | None = None


SNAP_TRIES = 6      # snap's second batch: the nearest free grid points after the first
MAX_SNAPS = 24      # free candidates whose snapping pass 1 tries before it gives up


class _Callbacks:
    """The checks Step 1 asks of a checker that is not an armdb Checker (any object with
    collides, axis_distance, and self_hits and obstacle_hits where it certifies), for the
    core to call back."""

    def __init__(self, checker, max_step_rad: float):
        self.checker, self.max_step_rad = checker, max_step_rad
        self.certified = certifies(checker)
        self.axis_distance, self.collides = checker.axis_distance, checker.collides
        self.self_hits = getattr(checker, "self_hits", None)
        self.obstacle_hits = getattr(checker, "obstacle_hits", None)

    def edges_collide(self, qa, qb):
        return edges_collide(self.checker, qa, qb, self.max_step_rad)


def endpoint_checks(checker, max_step_rad: float):
    """Step 1's checks of ``checker`` in the core (``_core.EndpointChecks``: its own
    geometry; other checkers' methods are called back)."""
    if isinstance(checker, Checker):
        return _core.EndpointChecks(checker.chain, checker.obstacles,
                                    checker.certifier if certifies(checker) else None, max_step_rad)
    return _Callbacks(checker, max_step_rad)


def count_checks(checker, checks) -> None:
    """Add the configurations the core's checks evaluated to the checker's count."""
    if isinstance(checks, _core.EndpointChecks):
        checker.n_checks += int(checks.n_checks)


def snap(grid, blocked, checker, q, max_step_rad: float, tries: int = SNAP_TRIES):
    """The nearest free grid index whose straight segment from q is exactly free, or None.
    Tries the nearest free one of the floor/ceil box around q first, then the next few in
    one batch; then the same of the box grown by one grid layer, and every other free one
    there in one batch (next to a joint limit or an obstacle, the nearest few are often all
    blocked or too close). Free grid points by ``JointGrid.free_near``; in C++
    (``_core.snap_endpoint``)."""
    return _snap_cert(grid, blocked, checker, q, max_step_rad, tries)[0]


def _snap_cert(grid, blocked, checker, q, max_step_rad: float, tries: int = SNAP_TRIES):
    """(``snap``'s index, the certificate of the segment to it or None)."""
    checks = endpoint_checks(checker, max_step_rad)
    g, cert = _core.snap_endpoint(checks, grid.core, blocked, grid.step_rad, np.asarray(q, dtype=np.float64), tries)
    count_checks(checker, checks)
    return g, cert


def _snap(grid, blocked, checker, q, max_step_rad: float):
    """``_snap_cert``; without a grid (planners that do not search it) q itself stands: index ()."""
    return ((), None) if grid is None else _snap_cert(grid, blocked, checker, q, max_step_rad)


def _choice(grid, q, g, dis=float("nan"), candidates=None, candidate_dis=None, cert=None,
            q_grid=None) -> EndpointChoice:
    if candidates is None:
        candidates, candidate_dis = q[None], np.array([dis])
    if grid is None:
        return EndpointChoice(q=q.copy(), index=None, q_grid=None, dis=dis, candidates=candidates,
                              candidate_dis=candidate_dis)
    return EndpointChoice(q=q.copy(), index=g, q_grid=grid.config_rad(g) if q_grid is None else q_grid, dis=dis,
                          candidates=candidates, candidate_dis=candidate_dis, edge_cert=cert)


def choose_configuration(robot, grid, blocked, checker, candidates, q5_values, max_step_rad: float,
                         max_snaps: int = MAX_SNAPS, prefer=None, _pass1=None):
    """Step 1's choice: the Eq. (1) maximiser among the collision-free IK solutions that
    snap to a free grid configuration, preferring solutions at least half a grid step
    inside every joint limit.

    candidates: (M, 5) solutions with the preferred roll q5 = q5_values[0] (None: the last
    joint is not a free roll; candidates are used as they are). Pass 1 ranks all
    candidates by Eq. (1) (cheap: the links' axis segments), drops those with no free grid
    point within ``snap``'s reach (the database screens them, no exact check), and
    checks the rest exactly in that order, one at a time, until one is free and snaps: the
    same choice as checking them all first (C++, ``_core.choose_endpoint``). Eq. (1) values
    within 1e-9 m tie: the mirror shoulder solutions of an arm whose TCP has no lateral
    offset put the links on the same axes, so their values differ by rounding alone. Ties
    go to the candidate nearest ``prefer`` in joint space (the goal's to the chosen start),
    else to the earlier candidate. With a certifying checker each candidate reached is
    screened first (FCL's self-contact test, then the certified obstacle pairs, in batches
    of 1, 1, 2, 4, ... along the ranking: where many fail in a row, few calls do), and its
    first snap edge is certified before q itself is checked: an edge certified from q
    certifies q as ``collides`` does. Pass 2, only if pass 1 finds none,
    gives the candidates that are not free the other roll values (nearest the preferred
    first). Eq. (1) measures the links' axis segments, which J5's roll leaves in place, so
    it is evaluated once per candidate. Returns (EndpointChoice or None, reason when None).
    _pass1: (pass 1's result, the chosen grid point's joint angles) where resolve_endpoint
    had the core solve the IK and run pass 1 in one call (``_core.choose_ik_endpoint``).
    """
    m = len(candidates)
    if m == 0:
        return None, "unreachable"
    if _pass1 is None:
        checks = endpoint_checks(checker, max_step_rad)
        pick = _core.choose_endpoint(checks, None if grid is None else grid.core, blocked,
                                     grid.step_rad if grid is not None else 0.0, candidates,
                                     robot.lower, robot.upper, prefer, max_snaps, SNAP_TRIES)
        count_checks(checker, checks)
        q_grid = None
    else:
        pick, q_grid = _pass1
    i, g, free, dis, order, cert = pick

    def take(q, i, g, cert, q_grid=None):
        return _choice(grid, q, g, float(dis[i]), candidates, dis, cert, q_grid)

    if i >= 0:
        return take(candidates[i], i, g, cert, q_grid), ""
    any_free = bool(free.any())
    if q5_values is not None and len(q5_values) > 1 and not free.all():
        got, rolled = _other_rolls(grid, blocked, checker, candidates, order, free, q5_values[1:], max_snaps,
                                   max_step_rad)
        if got is not None:
            return take(*got), ""
        any_free = any_free or rolled
    if not any_free:
        return None, "collides"
    return None, "no free grid configuration near any collision-free solution"


def _other_rolls(grid, blocked, checker, candidates, order, free, q5_values, max_snaps, max_step_rad):
    """Pass 2, in the core (``_core.other_rolls``): the candidates not ``free``, in the
    ranking's ``order``, each with the first of the roll values q5_values it is free with (all
    of one candidate's in one check), snapped until one snaps or max_snaps of them with a free
    roll did not. Returns ((q, candidate index, grid index, certificate) or None, whether any
    was free with a roll). Checked in that order, candidates after the one chosen are not
    checked at all."""
    checks = endpoint_checks(checker, max_step_rad)
    i, q, g, cert, rolled = _core.other_rolls(checks, grid.core, blocked, grid.step_rad,
                                              np.ascontiguousarray(candidates, dtype=np.float64),
                                              np.asarray(order, dtype=np.int64), np.asarray(free, dtype=bool),
                                              [float(v) for v in q5_values], max_snaps, SNAP_TRIES)
    count_checks(checker, checks)
    return ((q, i, g, cert) if i >= 0 else None), rolled


def q5_samples(robot, grid):
    """J5 values tried for position endpoints: J5's grid values, nearest to 0 first."""
    return grid.zero_first_rad[4] if grid is not None and robot.dof == 5 else np.array([0.0])


def resolve_endpoint(robot, grid, blocked, checker, ep, field: str, source: str = "",
                     n_phi: int = 36, max_step_rad: float = np.radians(1.0), prefer=None,
                     checks=None) -> EndpointChoice:
    """Step 1 for one start or goal (``prefer``: the configuration its Eq. (1) ties go
    nearest to, see choose_configuration). checks: ``endpoint_checks(checker,
    max_step_rad)`` shared with the other endpoint, whose caller then counts them
    (``count_checks``); None: made and counted here. Raises SceneError (unreachable,
    collides, limits) or PlanningError (no free grid configuration near it)."""
    where = source or "scene"
    if ep.joints_rad is not None:
        q = np.array(ep.joints_rad, dtype=np.float64)
        if len(q) != robot.dof:
            raise SceneError(f"{where}: {field}.joints_deg: needs {robot.dof} joint angles, got {len(q)}")
        if not robot.within_limits(q, 1e-9):
            raise SceneError(f"{where}: {field}.joints_deg: outside the joint limits")
        q = np.clip(q, robot.lower, robot.upper)
        if bool(np.asarray(checker.collides(q[None]))[0]):
            raise SceneError(f"{where}: {field}.joints_deg: the arm collides there (obstacle, itself or the floor)")
        idx, cert = _snap(grid, blocked, checker, q, max_step_rad)
        if idx is None:
            raise PlanningError(f"{where}: {field}: no free grid configuration next to it "
                                f"(step {grid.step_deg:g} deg); try a finer --step")
        return _choice(grid, q, idx, cert=cert)
    p = np.asarray(ep.position, dtype=np.float64)

    def what():         # the endpoint as an error names it
        pos = "[" + ", ".join(f"{x:g}" for x in p) + "]"
        return f"{field}.position: {pos}" + (f" with {field}.orientation" if ep.orientation is not None else "")

    geo = yaw_planar_geometry(robot) if ep.orientation is None else None
    # sample the approach angle (seeds) coarsely first; only when every solution collides, finely
    for n in (n_phi, 4 * n_phi):
        q5v = q5_samples(robot, grid)
        pass1 = None
        if geo is None:      # generic arm or an orientation: the last joint may move the TCP
            cands, q5v = ik_solutions(robot, p, n_phi=n, q5_values=None, rotation=ep.orientation), None
        else:                # the IK and pass 1 of the choice in one call of the core
            own = endpoint_checks(checker, max_step_rad) if checks is None else checks
            cands, pick, q_grid = _core.choose_ik_endpoint(
                own, geo.core, p, int(n), [float(q5v[0])], None if grid is None else grid.core, blocked,
                grid.step_rad if grid is not None else 0.0, robot.lower, robot.upper, prefer, MAX_SNAPS, SNAP_TRIES)
            if checks is None:
                count_checks(checker, own)
            pass1 = (pick, q_grid)
        if len(cands) == 0:
            if geo is not None and len(_raw_reach(robot, geo, p, n)) > 0:
                raise SceneError(f"{where}: {what()} is reachable only outside the joint limits")
            raise SceneError(f"{where}: {what()} is out of the arm's reach"
                             + (" (or outside the joint limits)" if geo is None else ""))
        choice, why = choose_configuration(robot, grid, blocked, checker, cands, q5v, max_step_rad, prefer=prefer,
                                           _pass1=pass1)
        if choice is not None or why != "collides":
            break
    if choice is None:
        if why == "collides":
            raise SceneError(f"{where}: {what()}: the arm collides there in every "
                             f"inverse-kinematics solution ({len(cands)} tried)")
        raise PlanningError(f"{where}: {what()}: {why} (step {grid.step_deg:g} deg)")
    return choice


def _raw_reach(robot, geo, p, n_phi):
    """Branch solutions ignoring limits (to tell 'out of reach' from 'outside limits')."""
    import dataclasses
    wide = dataclasses.replace(robot, lower=np.full(robot.dof, -np.pi - 1e-9), upper=np.full(robot.dof, np.pi + 1e-9))
    return analytic_ik(wide, geo, p, n_phi, (0.0,))
