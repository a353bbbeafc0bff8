"""Mapping contact forces to the end effector (5.33) and the avoidance terms (6.3, 6.9)."""

from __future__ import annotations

import numpy as np
import pytest

from escort.control.avoidance import Avoidance
from escort.control.inverse import DampedInverse
from escort.control.repulsion import DistanceField, RepulsiveField
from escort.control.tracking import TrackingError
from escort.robots import kr16, planar_elbow
from escort.sensing.contacts import Contacts

#: J^-1 itself (no damping), for comparisons with closed forms at regular configurations.
EXACT = DampedInverse(0.0, 0.0, 0.0)


class Constant(RepulsiveField):
    """A test field of magnitude ``eta`` for every pair."""

    kind = "constant"

    def magnitude(self, d, d_dot):
        return np.full(np.shape(d), self.eta)

    @property
    def reach(self):
        return np.inf


def contacts(points, normals, capsules, distance=0.1):
    points, normals = np.atleast_2d(points).astype(float), np.atleast_2d(normals).astype(float)
    P = len(points)
    return Contacts(
        np.full(P, distance), np.zeros(P), normals, points, np.asarray(capsules), np.arange(P)
    )


def test_example_5_35_the_mapped_sum_is_not_the_raw_sum():
    """Figure 5.3/5.4: F1 = (0, -1) at the elbow, F2 = (0, 1) at the tool of a unit elbow at
    q = (pi/4, -pi/2). The raw sum is zero; the mapped sum is not, as the thesis argues. Its
    printed numbers are wrong, though (docs/errata.md): J_o2^-T J_o1^T = 1/2 [[1, -1], [-1, 1]],
    so F1 maps to (1/2, -1/2), which gives the same joint torques J_o1^T F1 = (-1/sqrt 2, 0)
    (the printed (-1/2, -1/2) gives (-1/sqrt 2, -1/sqrt 2)); the sum is (1/2, 1/2)."""
    robot = planar_elbow()
    q = np.array([np.pi / 4, -np.pi / 2])
    kin = robot.kinematics(q, np.zeros(2))
    elbow = kin.capsules[0, 1]
    tool = kin.x
    c = contacts([elbow, tool], [[0, -1, 0], [0, 1, 0]], [0, 1])
    avoid = Avoidance(
        Constant(1.0),
        whole_robot=True,
        kd=10,
        kdo=10,
        dt=1e-3,
        inverse=DampedInverse(0.0, 0.0, 0.0, rows=2),
        planar=True,
    )
    out = avoid.compute(kin, c, TrackingError(np.zeros(3), np.zeros(3), None))
    np.testing.assert_allclose(out.W[:2], [0.5, 0.5], atol=1e-12)
    only_elbow = avoid.compute(
        kin, contacts([elbow], [[0, -1, 0]], [0]), TrackingError(np.zeros(3), np.zeros(3), None)
    )
    np.testing.assert_allclose(only_elbow.W[:2], [0.5, -0.5], atol=1e-12)  # (5.35) corrected
    J_o1 = np.array([[-np.sin(q[0]), 0.0], [np.cos(q[0]), 0.0]])
    np.testing.assert_allclose(kin.J[:2].T @ only_elbow.W[:2], J_o1.T @ [0.0, -1.0], atol=1e-12)
    assert np.allclose(np.sum([[0, -1], [0, 1]], axis=0), 0.0)  # what adding raw forces gives


def test_a_force_at_the_tool_maps_to_itself():
    """J^-T J_v^T F = [F; 0]: the end-effector case of (5.33) is (5.19)."""
    robot = kr16()
    q = np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1])
    kin = robot.kinematics(q, np.zeros(6))
    F = np.array([0.3, -0.4, 0.5])
    c = contacts([kin.x], [F / np.linalg.norm(F)], [-1])
    avoid = Avoidance(
        Constant(np.linalg.norm(F)), whole_robot=True, kd=10, kdo=10, dt=1e-3, inverse=EXACT
    )
    out = avoid.compute(kin, c, TrackingError(np.zeros(3), np.zeros(3), None))
    np.testing.assert_allclose(out.W, [*F, 0, 0, 0], atol=1e-12)
    # and on the flange capsule's end point (the same point) through the point Jacobian
    c = contacts([kin.capsules[4, 1]], [F / np.linalg.norm(F)], [4])
    out = avoid.compute(kin, c, TrackingError(np.zeros(3), np.zeros(3), None))
    np.testing.assert_allclose(out.W, [*F, 0, 0, 0], atol=1e-10)


def test_a_force_on_the_forearm_gives_an_apparent_torque():
    robot = kr16()
    q = np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1])
    kin = robot.kinematics(q, np.zeros(6))
    point = kin.capsules[2].mean(axis=0)
    c = contacts([point], [[0, 0, 1]], [2])
    avoid = Avoidance(Constant(1.0), whole_robot=True, kd=10, kdo=10, dt=1e-3, inverse=EXACT)
    from escort.control.orientation import OrientationError

    orientation = OrientationError(kin.R, np.zeros(3), kin.R, np.zeros(3))
    out = avoid.compute(kin, c, TrackingError(np.zeros(3), np.zeros(3), orientation))
    assert np.linalg.norm(out.W[3:]) > 1e-3  # (6.89): the orientation system feels it
    # consistency: the same tool motion does the same virtual work
    tau = kin.point_jacobians(np.array([2]), point[None])[0].T @ np.array([0, 0, 1.0])
    np.testing.assert_allclose(kin.J.T @ out.W, tau, atol=1e-10)
    np.testing.assert_allclose(out.normal, out.W[:3] / np.linalg.norm(out.W[:3]))
    np.testing.assert_allclose(
        out.extra_orientation, orientation.B_inverse_times(kin.R.T @ out.W[3:])
    )


def test_end_effector_mode_sums_forces_and_projects_on_every_contact():
    robot = kr16()
    kin = robot.kinematics(np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1]), np.zeros(6))
    field = DistanceField(eta=0.01, rho0=0.3)
    c = contacts([kin.x, kin.x], [[1, 0, 0], [0, 0, 1]], [-1, -1], distance=0.1)
    avoid = Avoidance(field, whole_robot=False, kd=10, kdo=10, dt=1e-3)
    out = avoid.compute(kin, c, TrackingError(np.zeros(3), np.zeros(3), None))
    F = float(field(np.array(0.1), np.array(0.0)))
    np.testing.assert_allclose(out.W, [F, 0, F, 0, 0, 0])
    np.testing.assert_allclose(out.projector, np.diag([0.0, 1.0, 0.0]), atol=1e-15)
    assert out.extra_orientation is None
    # beyond rho0 the field is zero, but a reported contact still constrains the projection
    # (the world reports only pairs within rho0; the TTC field can rest against a wall)
    far = contacts([kin.x], [[1, 0, 0]], [-1], distance=0.35)
    out = avoid.compute(kin, far, TrackingError(np.zeros(3), np.zeros(3), None))
    np.testing.assert_array_equal(out.W, 0.0)
    np.testing.assert_allclose(out.projector, np.diag([0.0, 1.0, 1.0]), atol=1e-15)
    np.testing.assert_array_equal(out.normal, 0.0)
    none = avoid.compute(kin, Contacts.empty(), TrackingError(np.zeros(3), np.zeros(3), None))
    np.testing.assert_array_equal(none.projector, np.eye(3))


def test_no_contacts_no_nan():
    robot = kr16()
    kin = robot.kinematics(np.zeros(6), np.zeros(6))  # singular pose, even
    for whole in (False, True):
        avoid = Avoidance(Constant(1.0), whole_robot=whole, kd=10, kdo=10, dt=1e-3, use_gamma=True)
        out = avoid.compute(kin, Contacts.empty(), TrackingError(np.ones(3), np.ones(3), None))
        assert np.all(np.isfinite(out.extra_position))
        np.testing.assert_array_equal(out.extra_position, 0.0)


@pytest.mark.parametrize("whole", [False, True])
def test_corner_of_three_walls_is_well_defined(whole):
    """A reference pushed into a corner: projected space of dimension 0, no NaN (6.10)."""
    robot = kr16()
    kin = robot.kinematics(np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1]), np.zeros(6))
    normals = np.eye(3)
    c = contacts([kin.x] * 3, normals, [-1] * 3)
    avoid = Avoidance(Constant(1.0), whole_robot=False, kd=10, kdo=10, dt=1e-3, use_gamma=True)
    for _ in range(4):
        out = avoid.compute(kin, c, TrackingError(np.array([0.1, 0.2, 0.3]), np.zeros(3), None))
        assert np.all(np.isfinite(out.extra_position))
    np.testing.assert_allclose(out.projector, 0.0, atol=1e-15)
    del whole


def test_beta_sign_makes_the_tangential_orientation_error_linear():
    """(6.93) on eps = -Phi_e: with beta = gamma(P_o; -Phi_e, -Phi_e'), the orientation error
    tangent to a turning n_o follows eps_m'' = -kpo eps_m - kdo eps_m' whatever the push along
    n_o; the printed sign (beta on +Phi_e) does not (docs/errata.md)."""
    import pinocchio as pin

    from escort.control.orientation import OrientationError, orientation_command
    from escort.control.projection import S, gamma_single
    from escort.spatial import rpy_matrix

    kpo, kdo, dt, T = 16.0, 8.0, 2e-4, 1.5
    times = np.arange(int(T / dt)) * dt

    def n_o(t):
        a, b = 0.6 * t + 0.2, 0.3 * np.sin(1.1 * t) + 1.0
        return np.array([np.sin(b) * np.cos(a), np.sin(b) * np.sin(a), np.cos(b)])

    def rates(t, h=1e-4):
        n0, np_, nm = n_o(t), n_o(t + h), n_o(t - h)
        return n0, (np_ - nm) / (2 * h), (np_ - 2 * n0 + nm) / (h * h)

    R_d = rpy_matrix(np.array([0.3, -0.2, 0.4]))

    def run(sign):
        R, w = rpy_matrix(np.array([0.5, 0.1, 0.2])), np.zeros(3)
        E = np.linalg.svd(S(n_o(0.0)))[0][:, :2]
        out = []
        for t in times:
            err = OrientationError(R, w, R_d, np.zeros(3))
            eps, deps = -err.Phi, -err.Phi_dot
            out.append(E.T @ eps)
            n, dn, ddn = rates(t)
            beta = sign * gamma_single(n, dn, ddn, eps, deps, kdo)
            push = (2.0 + np.sin(3 * t)) * n
            u = orientation_command(err, np.zeros(3), kpo, kdo, extra=push + beta)
            w_mid = w + 0.5 * dt * u
            R = pin.exp3(w_mid * dt) @ R
            w = w + dt * u
            P_dot = -(np.outer(dn, n) + np.outer(n, dn))
            E = E + dt * P_dot @ E
            Q, Rq = np.linalg.qr(E)
            E = Q * np.sign(np.diag(Rq))
        return np.array(out)

    mine, printed = run(1.0), run(-1.0)
    x0, v0 = mine[0], (mine[1] - mine[0]) / dt
    wn = np.sqrt(kpo)
    linear = (x0[None] + (v0 + wn * x0)[None] * times[:, None]) * np.exp(-wn * times)[:, None]
    gap_mine = np.abs(mine - linear).max()
    assert gap_mine < 0.02 * np.abs(x0).max()
    assert np.abs(printed - linear).max() > 5 * gap_mine
