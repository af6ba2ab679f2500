"""Batched RNEA (armdb.model.dynamics) against pinocchio's RNEA on the same URDF, and hand cases."""

import numpy as np
import pytest

from armdb.model.dynamics import gravity_torque, inverse_dynamics

pin = pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def pin_model(robot):
    model = pin.buildModelFromUrdf(robot.urdf_path)
    names = [model.names[i] for i in range(1, model.njoints)]
    assert names == list(robot.joint_names)        # same joint order
    return model


def _pin_rnea(model, q, qd, qdd):
    data = model.createData()
    return np.array([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(len(q))])


def test_equals_pinocchio_on_random_states(robot, pin_model, rng):
    N = 300
    q = rng.uniform(robot.lower, robot.upper, (N, robot.dof))
    qd = rng.uniform(-1, 1, (N, robot.dof)) * robot.velocity
    qdd = rng.uniform(-1, 1, (N, robot.dof)) * 3 * robot.acceleration
    tau = inverse_dynamics(robot, q, qd, qdd)
    ref = _pin_rnea(pin_model, q, qd, qdd)
    assert np.abs(tau - ref).max() < 1e-8
    assert np.abs(ref).max() > 1.0                    # not a trivial comparison


def test_equals_pinocchio_with_other_gravity(robot, pin_model, rng):
    g = np.array([1.5, -2.0, -7.0])
    model = pin_model.copy()
    model.gravity.linear = g
    q = rng.uniform(robot.lower, robot.upper, (40, robot.dof))
    qd, qdd = rng.normal(size=(2, 40, robot.dof))
    assert np.abs(inverse_dynamics(robot, q, qd, qdd, gravity=g) - _pin_rnea(model, q, qd, qdd)).max() < 1e-8


def test_batch_shapes(robot, rng):
    q, qd, qdd = rng.normal(size=(3, 4, 6, robot.dof))
    tau = inverse_dynamics(robot, q, qd, qdd)
    assert tau.shape == (4, 6, robot.dof)
    flat = inverse_dynamics(robot, q.reshape(-1, robot.dof), qd.reshape(-1, robot.dof), qdd.reshape(-1, robot.dof))
    np.testing.assert_allclose(tau.reshape(-1, robot.dof), flat, atol=1e-13)
    one = inverse_dynamics(robot, q[1, 2], qd[1, 2], qdd[1, 2])
    np.testing.assert_allclose(one, tau[1, 2], atol=1e-13)


def test_hand_cases_upright_arm(robot):
    """Arm straight up (all coms on the z axis): no gravity torque; joint 1 alone sees
    the sum of the bodies' z inertias; joint 2 at 90 deg holds sum m g x."""
    n = robot.dof
    z = np.zeros(n)
    assert np.abs(gravity_torque(robot, z)).max() < 1e-12
    for b in robot.bodies[1:]:
        assert np.allclose(b.com[:2], 0)
    qdd = np.zeros(n)
    qdd[0] = 2.0
    tau = inverse_dynamics(robot, z, z, qdd)
    izz = sum(b.inertia[2, 2] for b in robot.bodies[1:])
    assert abs(tau[0] - 2.0 * izz) < 1e-12
    q = z.copy()
    q[1] = np.pi / 2                                   # shoulder pitch: arm along +x
    # horizontal distance of each body's com from joint 2's axis
    x, reach = 0.0, 0.0
    moment = 0.0
    for i in range(1, n):                              # bodies 2..n hang from joint 2
        if i >= 2:
            reach += robot.joint_origins[i][2, 3]
        x = reach + robot.bodies[i + 1].com[2]
        moment += robot.bodies[i + 1].mass * x
    tau = gravity_torque(robot, q)
    assert abs(tau[1] + 9.81 * moment) < 1e-10
    assert abs(tau[0]) < 1e-12


def test_large_batch_rows_equal_pinocchio(robot, pin_model, rng):
    N = 20000
    q = rng.uniform(robot.lower, robot.upper, (N, robot.dof))
    qd, qdd = rng.normal(size=(2, N, robot.dof))
    tau = inverse_dynamics(robot, q, qd, qdd)
    rows = rng.choice(N, 40, replace=False)
    assert np.abs(tau[rows] - _pin_rnea(pin_model, q[rows], qd[rows], qdd[rows])).max() < 1e-8
