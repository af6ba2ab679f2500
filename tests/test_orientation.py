"""Orientation goals (scene files' ``orientation``, the IK with an orientation term):
parsed rotations against pinocchio's own quaternion and rpy conversions, and the IK's
solutions of the published 6- and 7-joint arms (and the 5-joint SO-101 at poses it can
take) against pinocchio's FK of the URDF."""

from __future__ import annotations

import numpy as np
import pytest

from armdb.cspace import exact
from armdb.errors import SceneError
from armdb.model.robot import load_robot
from armdb.model.urdf import ModelChoices
from armdb.plan.ik import resolve_endpoint
from armdb.scene import parse_scene
from armdb.scene.format import Endpoint

from test_urdf_model import PUBLISHED, erd, pin_tcp

pin = pytest.importorskip("pinocchio")

POS_TOL = 1e-6         # m
ANGLE_TOL = 1e-5       # rad


def angle_between(Ra, Rb) -> float:
    """The rotation angle of Ra^T Rb (pinocchio's log map)."""
    return float(np.linalg.norm(pin.log3(Ra.T @ Rb)))


def _scene(goal):
    return {"obstacles": [], "start": {"joints_deg": [0, 0, 0, 0, 0]}, "goal": goal}


def test_orientation_parsed_as_pinocchio_converts_it(rng):
    for _ in range(20):
        rpy = rng.uniform(-180, 180, 3)
        s = parse_scene(_scene({"position": [0.3, 0, 0.2], "rpy_deg": rpy.tolist()}))
        assert angle_between(s.goal.orientation, pin.rpy.rpyToMatrix(*np.radians(rpy))) < 1e-12
        w = rng.normal(size=4) * 3.0                   # any non-zero quaternion, normalised
        s = parse_scene(_scene({"position": [0.3, 0, 0.2], "orientation": w.tolist()}))
        qn = w / np.linalg.norm(w)
        assert angle_between(s.goal.orientation, pin.Quaternion(*qn).matrix()) < 1e-12
    s = parse_scene(_scene({"position": [0.3, 0, 0.2]}))
    assert s.goal.orientation is None


@pytest.mark.parametrize("goal, msg", [
    ({"position": [0.3, 0, 0.2], "orientation": [0, 0, 0, 0]}, "goal.orientation: a quaternion of zero length"),
    ({"position": [0.3, 0, 0.2], "orientation": [1, 0, 0]}, "goal.orientation: must be a list of 4"),
    ({"position": [0.3, 0, 0.2], "rpy": [0, 0, 0]}, "goal.rpy: unknown key"),
    ({"position": [0.3, 0, 0.2], "rpy_deg": [0, 0, 0], "orientation": [1, 0, 0, 0]},
     "goal.rpy_deg: give at most one of orientation, rpy_deg"),
    ({"position": [0.3, 0, 0.2], "rpy_deg": [0, "a", 0]}, r"goal.rpy_deg\[1\]: must be"),
    ({"joints_deg": [0, 0, 0, 0, 0], "rpy_deg": [0, 0, 0]},
     "goal.rpy_deg: goes with a position, not with joints_deg"),
])
def test_bad_orientation_is_one_line(goal, msg):
    with pytest.raises(SceneError, match=msg) as e:
        parse_scene(_scene(goal), "s.yaml")
    assert "\n" not in str(e.value) and str(e.value).startswith("s.yaml: ")


@pytest.fixture(scope="module", params=sorted(PUBLISHED))
def arm(request):
    rel, tool, _, _ = PUBLISHED[request.param]
    robot = load_robot(erd() / rel, ModelChoices(tool=tool, acm_samples=200))
    return request.param, erd() / rel, tool, robot


def test_ik_reaches_the_pose_by_pinocchio(arm, rng):
    """Targets: pinocchio's TCP pose at random collision-free configurations (so each is
    reachable); the chosen solution's pose by pinocchio within POS_TOL and ANGLE_TOL."""
    name, urdf, tool, robot = arm
    checker = exact.Checker(robot, ())
    q0 = rng.uniform(robot.lower, robot.upper, (40, robot.dof))
    q0 = q0[~np.asarray(checker.collides(q0), dtype=bool)][:8]
    assert len(q0) >= 5
    for T in pin_tcp(urdf, robot, q0, tool):
        c = resolve_endpoint(robot, None, None, checker, Endpoint(position=T[:3, 3], orientation=T[:3, :3]), "goal")
        assert not checker.collides(c.q[None])[0] and robot.within_limits(c.q)
        Tq = pin_tcp(urdf, robot, c.q[None], tool)[0]
        assert np.linalg.norm(Tq[:3, 3] - T[:3, 3]) < POS_TOL
        assert angle_between(Tq[:3, :3], T[:3, :3]) < ANGLE_TOL, name
        # Step 1's choice: the Eq. (1) maximiser among the free solutions found
        free = ~np.asarray(checker.collides(c.candidates), dtype=bool)
        assert c.dis == np.max(c.candidate_dis[free])


def test_ik_without_orientation_leaves_it_free(arm, rng):
    """Position goals of the 6- and 7-joint arms: several orientations among the solutions."""
    name, urdf, tool, robot = arm
    if robot.dof < 6:
        pytest.skip("a position goal of the 5-joint arm is solved analytically (test_ik)")
    checker = exact.Checker(robot, ())
    q0 = rng.uniform(robot.lower, robot.upper, (40, robot.dof))
    q0 = q0[~np.asarray(checker.collides(q0), dtype=bool)]
    T = pin_tcp(urdf, robot, q0[:1], tool)[0]
    c = resolve_endpoint(robot, None, None, checker, Endpoint(position=T[:3, 3]), "goal")
    Ts = pin_tcp(urdf, robot, c.candidates, tool)
    assert np.abs(Ts[:, :3, 3] - T[:3, 3]).max() < POS_TOL
    assert max(angle_between(Ts[0, :3, :3], R) for R in Ts[:, :3, :3]) > 0.1


def test_unreachable_orientation_is_one_line(arm):
    name, urdf, tool, robot = arm
    checker = exact.Checker(robot, ())
    # pointing the tool straight down at a point 5 cm above the floor far out: beyond reach
    R = pin.rpy.rpyToMatrix(np.pi, 0, 0)
    with pytest.raises(SceneError, match=r"s.yaml: goal.position: \[3, 0, 0.05\] with goal.orientation is out of "
                                         r"the arm's reach") as e:
        resolve_endpoint(robot, None, None, checker, Endpoint(position=np.array([3.0, 0, 0.05]), orientation=R),
                         "goal", "s.yaml")
    assert "\n" not in str(e.value)
