"""The singularity-robust inverse: against its SVD form, its gain bound, and the posture term."""

from __future__ import annotations

import numpy as np
import pytest

from escort.control.follower import TaskSpaceController
from escort.control.inverse import DampedInverse, singular_damping
from escort.errors import ControlError
from escort.robots import kr16, panda
from escort.spatial import MovingFrame


def svd_inverse(J: np.ndarray, mu: float) -> np.ndarray:
    """J^T (J J^T + mu I)^-1 written with the SVD: V diag(s / (s^2 + mu)) U^T."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    return Vt.T @ np.diag(s / (s**2 + mu)) @ U.T


def test_the_damping_is_zero_outside_its_region_and_bounds_the_gain():
    assert singular_damping(0.01, region=0.05, extra=0.1) == 0.0  # sigma = 0.1
    assert singular_damping(1e-8, region=0.05, extra=0.1) == pytest.approx(0.01 * (1 - 4e-6))
    assert singular_damping(0.0, region=0.0, extra=0.1) == 0.0  # region 0: constant damping
    # the damped gain sigma / (sigma^2 + lambda^2) along the smallest direction is bounded
    # by 1 / (2 lambda) whatever sigma is
    for sigma in [0.0, 1e-8, 1e-4, 1e-2, 0.04]:
        lam2 = singular_damping(sigma**2, region=0.05, extra=0.1)
        assert sigma / (sigma**2 + lam2) <= 1 / (2 * np.sqrt(lam2)) * (1 + 1e-12)


@pytest.mark.parametrize("q5", [0.9, 0.02, 2e-3, 0.0])
def test_the_factor_is_the_svd_damped_inverse(q5):
    kin = kr16().kinematics(np.array([0.2, -0.9, 1.1, 0.3, q5, 0.1]), np.zeros(6))
    factor = DampedInverse().factor(kin)
    sigma = np.linalg.svd(kin.J, compute_uv=False)
    assert factor.mu == pytest.approx(1e-6 + singular_damping(sigma[-1] ** 2, 0.05, 0.05))
    pinv = svd_inverse(kin.J, factor.mu)
    rng = np.random.default_rng(3)
    b, tau = rng.normal(size=6), rng.normal(size=6)
    scale = 1.0 / (2.0 * np.sqrt(factor.mu))  # the largest gain of the damped inverse
    np.testing.assert_allclose(factor.solve(b), pinv @ b, atol=1e-10 * scale)
    np.testing.assert_allclose(factor.transpose_solve(tau), pinv.T @ tau, atol=1e-10 * scale)
    v = rng.normal(size=6)
    np.testing.assert_allclose(factor.null_space(v), v - pinv @ kin.J @ v, atol=1e-10 * scale)


def test_the_gain_along_the_lost_direction_is_bounded():
    """Along the smallest singular direction the constant damping amplifies by
    sigma / (sigma^2 + k^2), up to 1 / (2 k) = 500 when sigma = k; the variable one by at
    most 1 / (2 lambda) = 10."""
    kin = kr16().kinematics(np.array([0.2, -0.9, 1.1, 0.3, 2e-3, 0.1]), np.zeros(6))
    U, sigma, _ = np.linalg.svd(kin.J)
    assert 5e-4 < sigma[-1] < 2e-3
    assert sigma[-2] > 0.05
    b = U[:, -1]
    plain = DampedInverse(1e-3, region=0.0).factor(kin)
    variable = DampedInverse(1e-3).factor(kin)
    assert plain.extra2 == 0.0
    assert variable.extra2 > 0.0
    assert np.linalg.norm(plain.solve(b)) == pytest.approx(sigma[-1] / (sigma[-1] ** 2 + 1e-6))
    assert np.linalg.norm(plain.solve(b)) > 400
    assert np.linalg.norm(variable.solve(b)) <= 1 / (2 * np.sqrt(variable.mu)) * (1 + 1e-9)
    assert np.linalg.norm(variable.solve(b)) < 11


def test_one_factor_per_evaluated_state():
    robot = kr16()
    inverse = DampedInverse()
    a = robot.kinematics(np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1]), np.zeros(6))
    b = robot.kinematics(np.array([0.2, -0.9, 1.1, 0.3, 0.8, 0.1]), np.zeros(6))
    assert inverse.factor(a) is inverse.factor(a)
    assert inverse.factor(b) is not inverse.factor(a)
    np.testing.assert_array_equal(inverse.factor(b).J, b.J)


def test_bad_settings_are_refused():
    with pytest.raises(ControlError, match="damping"):
        DampedInverse(-1.0)
    with pytest.raises(ControlError, match="singular_region"):
        DampedInverse(region=float("nan"))
    with pytest.raises(ControlError, match="singular_damping"):
        DampedInverse(extra=-0.1)
    with pytest.raises(ControlError, match="rows"):
        TaskSpaceController(100, 20, 100, 20, inverse=DampedInverse(rows=2))


def test_a_redundant_robots_posture_term_is_invisible_to_the_task():
    """panda: the posture term (I - J^# J) ddq_0 moves the 7th degree of freedom only; the
    tool acceleration it adds is of the order mu = 1e-6 of it."""
    robot = panda()
    q = np.array([0.1, -0.4, 0.2, -2.0, 0.1, 1.8, 0.5])
    kin = robot.kinematics(q, np.array([0.3, -0.2, 0.1, 0.2, -0.4, 0.3, 0.6]))
    ref = MovingFrame(kin.x, kin.R, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    posture = q + 0.3
    free = TaskSpaceController(100, 20, 100, 20, posture_kp=0.0, posture_kd=0.0)
    held = TaskSpaceController(100, 20, 100, 20, posture=posture)
    a, b = free.command(kin, ref), held.command(kin, ref)
    extra = b.ddq - a.ddq
    assert np.linalg.norm(extra) > 0.1  # the term is there
    assert np.linalg.norm(kin.J @ extra) <= 1e-5 * np.linalg.norm(extra)
    # and it is the null-space part of the posture pull
    pull = -held.posture_kd * kin.dq - held.posture_kp * (q - posture)
    factor = held.inverse.factor(kin)
    np.testing.assert_allclose(extra, factor.null_space(pull), atol=1e-10)
