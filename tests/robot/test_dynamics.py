"""Generic properties of every robot: Jacobians, their derivatives, M, C, G (chapter 3).

Parametrized over all shipped robots (the KR16, the planar elbow, the UR5 and the Panda
from example-robot-data). Derivatives are checked with the one shared finite-difference
helper (``tests/finite_difference.py``); dynamics against pinocchio's RNEA.
"""

from __future__ import annotations

import finite_difference as fd
import numpy as np
import pinocchio as pin
import pytest
from jacobian_oracle import point_jacobian, point_jacobian_dot

from escort.robots import ROBOTS

ROBOT_NAMES = sorted(ROBOTS)
# Central 4th-order differences with h = 1e-4 on O(1) quantities: truncation ~h^4 * f^(5)
# ~ 1e-14 and rounding ~ eps/h ~ 1e-12; 1e-8 leaves room for second derivatives of M.
FD_STEP = 1e-4
FD_TOL = 1e-8


@pytest.fixture(scope="module", params=ROBOT_NAMES)
def robot(request):
    return ROBOTS[request.param]()


def states(robot, rng, n):
    lo = np.maximum(robot.lower, -np.pi)
    hi = np.minimum(robot.upper, np.pi)
    for _ in range(n):
        yield rng.uniform(lo, hi), rng.uniform(-1.0, 1.0, robot.nq)


def pose_log(T_ref, T):
    """[dp; rotation vector] of T relative to T_ref, world axes."""
    return np.concatenate([T[:3, 3] - T_ref[:3, 3], pin.log3(T[:3, :3] @ T_ref[:3, :3].T)])


def test_jacobian_matches_finite_differences(robot, rng):
    for q, _ in states(robot, rng, 30):
        T0 = robot.fk(q)
        J_fd = fd.jacobian(lambda x, T0=T0: pose_log(T0, robot.fk(x)), q, h=FD_STEP)
        np.testing.assert_allclose(robot.jacobian(q), J_fd, atol=FD_TOL)


def test_jacobian_time_derivative_three_ways(robot, rng):
    """pinocchio's dJ/dt, the thesis's (3.47)-(3.51) and finite differences agree."""
    for q, dq in states(robot, rng, 30):
        Jdot = robot.jacobian_dot(q, dq)
        Jdot_fd = fd.derivative(lambda t, q=q, dq=dq: robot.jacobian(q + t * dq), 0.0, h=FD_STEP)
        np.testing.assert_allclose(Jdot, Jdot_fd, atol=FD_TOL)
        np.testing.assert_allclose(robot.jdot_dq(q, dq), Jdot @ dq, atol=1e-12)
        axes, origins = joint_axes(robot, q)
        p = robot.fk(q)[:3, 3]
        support = np.ones(robot.nq, dtype=bool)
        np.testing.assert_allclose(
            point_jacobian(axes, origins, p, support), robot.jacobian(q), atol=1e-12
        )
        np.testing.assert_allclose(
            point_jacobian_dot(axes, origins, p, support, dq), Jdot, atol=1e-12
        )


def joint_axes(robot, q):
    """World joint axes (from pinocchio's joint Jacobian) and the joint frame origins."""
    pin.computeJointJacobians(robot.model, robot.data, q)
    axes = robot.data.J[3:].T.copy()
    origins = np.array([robot.data.oMi[j].translation for j in range(1, robot.model.njoints)])
    return axes, origins


def test_point_jacobians_of_capsule_points(robot, rng):
    for q, dq in states(robot, rng, 20):
        kin = robot.kinematics(q, dq)
        K = robot.n_capsules
        s = rng.uniform(0, 1, K)
        points = kin.capsules[:, 0] + s[:, None] * (kin.capsules[:, 1] - kin.capsules[:, 0])
        Jp = kin.point_jacobians(np.arange(K), points)

        def moved(x, s=s):
            c = robot.capsules(x)
            return c[:, 0] + s[:, None] * (c[:, 1] - c[:, 0])

        Jp_fd = fd.jacobian(moved, q, h=FD_STEP).reshape(K, 3, robot.nq)
        np.testing.assert_allclose(Jp, Jp_fd, atol=FD_TOL)
        np.testing.assert_allclose(
            kin.capsule_velocities(),
            fd.derivative(lambda t, q=q, dq=dq: robot.capsules(q + t * dq), 0.0, h=FD_STEP),
            atol=FD_TOL,
        )
        for k in range(K):
            np.testing.assert_allclose(robot.point_jacobian(q, k, points[k]), Jp[k], atol=1e-12)


def test_mass_matrix_symmetric_positive_definite(robot, rng):
    for q, _ in states(robot, rng, 50):
        M = robot.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0


def test_mdot_minus_two_c_is_skew_symmetric(robot, rng):
    for q, dq in states(robot, rng, 30):
        Mdot = fd.derivative(lambda t, q=q, dq=dq: robot.mass_matrix(q + t * dq), 0.0, h=FD_STEP)
        N = Mdot - 2.0 * robot.coriolis_matrix(q, dq)
        np.testing.assert_allclose(N, -N.T, atol=FD_TOL * max(1.0, np.abs(Mdot).max()))


def test_coriolis_matrix_is_the_christoffel_form_3_41(robot, rng):
    """C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) dq_i (erratum: last term)."""
    for q, dq in states(robot, rng, 10):
        dM = fd.jacobian(robot.mass_matrix, q, h=FD_STEP)  # dM[k, j, i] = dM_kj / dq_i
        christoffel = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 1, 0))
        C = np.einsum("kji,i->kj", christoffel, dq)
        np.testing.assert_allclose(
            robot.coriolis_matrix(q, dq), C, atol=FD_TOL * max(1.0, np.abs(dM).max())
        )


def test_coriolis_zero_at_rest_and_bias_is_c_dq_plus_g(robot, rng):
    for q, dq in states(robot, rng, 30):
        np.testing.assert_allclose(robot.coriolis_matrix(q, np.zeros(robot.nq)), 0.0, atol=1e-12)
        np.testing.assert_allclose(
            robot.bias(q, dq), robot.coriolis_matrix(q, dq) @ dq + robot.gravity(q), atol=1e-9
        )


def test_dynamics_equal_rnea(robot, rng):
    for q, dq in states(robot, rng, 30):
        ddq = rng.uniform(-2, 2, robot.nq)
        tau = robot.mass_matrix(q) @ ddq + robot.bias(q, dq)
        np.testing.assert_allclose(tau, robot.inverse_dynamics(q, dq, ddq), atol=1e-9)
        np.testing.assert_allclose(robot.forward_dynamics(q, dq, tau), ddq, atol=1e-8)


def test_gravity_is_gradient_of_potential_energy(robot, rng):
    """G = dP/dq, eqs. (3.42)-(3.43), with P = -m g . c summed over links."""

    def potential(q):
        return pin.computePotentialEnergy(robot.model, robot.data, q)

    for q, _ in states(robot, rng, 20):
        np.testing.assert_allclose(
            robot.gravity(q), fd.gradient(potential, q, h=FD_STEP), atol=1e-7
        )


def test_m_and_c_do_not_depend_on_q1(robot, rng):
    """The kinetic energy is independent of the base angle (section 3.5)."""
    for q, dq in states(robot, rng, 20):
        turned = q.copy()
        turned[0] += rng.uniform(-1, 1)
        np.testing.assert_allclose(robot.mass_matrix(turned), robot.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(
            robot.coriolis_matrix(turned, dq), robot.coriolis_matrix(q, dq), atol=1e-12
        )


def test_kinematics_snapshot_equals_one_off_queries(robot, rng):
    for q, dq in states(robot, rng, 20):
        kin = robot.kinematics(q, dq, gravity=True)
        np.testing.assert_allclose(kin.T, robot.fk(q), atol=1e-14)
        np.testing.assert_allclose(kin.J, robot.jacobian(q), atol=1e-14)
        np.testing.assert_allclose(kin.v, robot.jacobian(q) @ dq, atol=1e-14)
        np.testing.assert_allclose(kin.jdot_dq, robot.jdot_dq(q, dq), atol=1e-13)
        np.testing.assert_allclose(kin.M, robot.mass_matrix(q), atol=1e-14)
        np.testing.assert_allclose(kin.h, robot.bias(q, dq), atol=1e-12)
        np.testing.assert_allclose(kin.G, robot.gravity(q), atol=1e-12)
        np.testing.assert_allclose(kin.capsules, robot.capsules(q), atol=1e-14)
        assert kin.x is not None
        assert kin.R.shape == (3, 3)


def test_snapshots_do_not_alias_each_other(robot, rng):
    (q1, dq1), (q2, dq2) = states(robot, rng, 2)
    first = robot.kinematics(q1, dq1)
    copy = {
        k: np.array(getattr(first, k)) for k in ("T", "J", "M", "h", "capsules", "joint_jacobians")
    }
    robot.kinematics(q2, dq2)
    for key, value in copy.items():
        np.testing.assert_array_equal(getattr(first, key), value)


def test_ik_round_trip(robot, rng):
    for q, _ in states(robot, rng, 5 if robot.name in ("ur5", "panda") else 50):
        T = robot.fk(q)
        sols = robot.ik_solutions(T, q_near=q + rng.uniform(-0.05, 0.05, robot.nq))
        assert sols
        rows = robot.task_rows
        for s in sols:
            assert np.max(np.abs(pose_log(T, robot.fk(s.q))[rows])) < 1e-9


def test_the_kr16_torque_limits_are_the_stated_estimate():
    """docs/robots.md: hold the arm anywhere, reach the rated speed in 0.3 s, a wrist floor."""
    from escort.robots.kuka_kr16 import EFFORT, torque_estimate

    robot = ROBOTS["kr16"]()
    np.testing.assert_array_equal(robot.effort_limit, EFFORT)
    np.testing.assert_allclose(torque_estimate(robot), EFFORT, atol=0.5)
    # the gravity torque is within the limits at every configuration tried
    rng = np.random.default_rng(11)
    for q in rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi), (200, 6)):
        assert np.all(np.abs(robot.gravity(q)) < robot.effort_limit)
