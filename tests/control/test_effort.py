"""Torques and accelerations within their limits, avoidance before tracking (control/effort.py).

Properties on random instances: the scale found fits and is the largest that fits; avoidance
is kept whole whenever it fits alone; a command that fits is left alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from escort.control.effort import (
    CONTACT_WEIGHT,
    JOINT_WEIGHT,
    fit_command,
    largest_scale,
    prioritized_torque,
)

N = 6


def fits(x, low, high, tol=1e-9):
    return bool(np.all(x <= high + tol) and np.all(x >= low - tol))


def random_spd(rng):
    A = rng.normal(size=(N, N))
    return A @ A.T + N * np.eye(N)


@pytest.mark.parametrize("seed", range(20))
def test_the_largest_scale_fits_and_no_larger_one_does(seed):
    rng = np.random.default_rng(seed)
    high = rng.uniform(0.5, 2.0, N)
    low = -rng.uniform(0.5, 2.0, N)
    base = rng.uniform(low, high) * 0.9  # base fits
    part = rng.normal(scale=3.0, size=N)
    s = largest_scale(base, part, high, low)
    assert 0.0 <= s <= 1.0
    assert fits(base + s * part, low, high)
    if s < 1.0:
        assert not fits(base + (s + 1e-6) * part, low, high, tol=0.0)


def test_a_base_that_does_not_fit_gives_zero_and_symmetric_limits_by_default():
    assert largest_scale(np.array([3.0]), np.array([1.0]), np.array([2.0])) == 0.0
    assert largest_scale(np.array([0.0]), np.array([-4.0]), np.array([2.0])) == pytest.approx(0.5)


@pytest.mark.parametrize("seed", range(20))
def test_tracking_is_scaled_before_avoidance(seed):
    rng = np.random.default_rng(100 + seed)
    M, h = random_spd(rng), rng.normal(scale=5.0, size=N)
    track = rng.normal(scale=20.0, size=N)
    avoid = rng.normal(scale=2.0, size=N)
    limits = np.abs(h) + np.abs(M @ avoid) + rng.uniform(1.0, 5.0, N)  # avoidance fits alone
    lo, hi = -np.abs(avoid) - rng.uniform(0.1, 1.0, N), np.abs(avoid) + rng.uniform(0.1, 1.0, N)
    effort = prioritized_torque(M, h, track, avoid, limits, (lo, hi))
    assert effort.avoidance == 1.0
    ddq = effort.tracking * track + avoid
    np.testing.assert_allclose(effort.tau, M @ ddq + h, atol=1e-9)
    assert fits(effort.tau, -limits, limits)
    assert fits(ddq, lo, hi)
    if effort.tracking < 1.0:  # the largest: a little more breaks one of the two
        more = (effort.tracking + 1e-6) * track + avoid
        assert not (fits(M @ more + h, -limits, limits, 0.0) and fits(more, lo, hi, 0.0))


def test_avoidance_is_scaled_only_when_its_torque_does_not_fit_alone():
    M, h = np.eye(2), np.zeros(2)
    track, avoid = np.array([1.0, 0.0]), np.array([0.0, 4.0])
    effort = prioritized_torque(M, h, track, avoid, np.ones(2))
    assert effort.tracking == 0.0
    assert effort.avoidance == pytest.approx(0.25)


def test_the_envelope_scales_tracking_but_not_avoidance():
    """One joint at its envelope's bound must not stop the other joints' avoidance: the
    avoidance part is left whole (the law clips it joint by joint), tracking gets what is
    left on top of the clipped avoidance."""
    M, h = np.eye(3), np.zeros(3)
    track, avoid = np.array([1.0, 1.0, 0.0]), np.array([2.0, -3.0, 5.0])
    lo, hi = -np.full(3, 10.0), np.array([0.5, 10.0, 10.0])  # joint 1 can hardly speed up
    effort = prioritized_torque(M, h, track, avoid, None, (lo, hi))
    assert effort.avoidance == 1.0
    assert effort.tracking == 0.0  # clipped avoidance already fills joint 1's range


def test_a_command_that_fits_is_left_whole():
    rng = np.random.default_rng(7)
    M, h = random_spd(rng), rng.normal(size=N)
    track, avoid = rng.normal(size=N), rng.normal(size=N)
    effort = prioritized_torque(
        M, h, track, avoid, np.full(N, 1e6), (-np.full(N, 1e3), np.full(N, 1e3))
    )
    assert (effort.tracking, effort.avoidance) == (1.0, 1.0)
    np.testing.assert_allclose(effort.tau, M @ (track + avoid) + h)


# ---- the contact fit ---------------------------------------------------------------------


def _fit_instance(rng, n=7, k=2, rows=6):
    """A random fit problem: M, h, the target, a box that cuts it, contact rows, their
    demands and J."""
    A = rng.normal(size=(n, n))
    M, h = A @ A.T + n * np.eye(n), rng.normal(scale=2.0, size=n)
    target = rng.normal(scale=30.0, size=n)
    lo = -rng.uniform(1.0, 20.0, n)
    hi = rng.uniform(1.0, 20.0, n)
    G, demand = rng.normal(size=(k, n)), rng.uniform(0.0, 100.0, k)
    return M, h, target, (lo, hi), G, demand, rng.normal(size=(rows, n))


def _least_squares(G, demand, J, target):
    """(A, b) with |A x - b|^2 = rho |G x - a_c|^2 + |J (x - ddq*)|^2 + eps |x - ddq*|^2,
    the fit's objective, written independently of fit_command."""
    n = len(target)
    A = np.vstack([np.sqrt(CONTACT_WEIGHT) * G, J, np.sqrt(JOINT_WEIGHT) * np.eye(n)])
    b = np.concatenate([np.sqrt(CONTACT_WEIGHT) * demand, J @ target,
                        np.sqrt(JOINT_WEIGHT) * target])  # fmt: skip
    return A, b


@pytest.mark.parametrize("seed", range(10))
def test_the_fit_in_a_box_is_the_bounded_least_squares_solution(seed):
    """Without torque limits the fit is a bounded least-squares problem: scipy's lsq_linear
    (a trust-region reflective method, no code shared) is the oracle."""
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(seed)
    M, h, target, (lo, hi), G, demand, J = _fit_instance(rng)
    ddq = fit_command(M, h, target, None, (lo, hi), G, demand, J)
    assert ddq is not None
    assert fits(ddq, lo, hi)
    A, b = _least_squares(G, demand, J, target)
    oracle = lsq_linear(A, b, bounds=(lo, hi), tol=1e-12, lsmr_tol="auto").x
    cost = lambda x: float(np.sum((A @ x - b) ** 2))  # noqa: E731
    assert cost(ddq) <= cost(oracle) * (1 + 1e-7) + 1e-9
    np.testing.assert_allclose(ddq, oracle, atol=1e-5 * (1 + np.abs(oracle).max()))


@pytest.mark.parametrize("seed", range(10))
def test_the_fit_meets_the_torque_limits_and_no_feasible_point_is_nearer(seed):
    """With torque limits: the result fits both, and SLSQP from the clipped target finds no
    feasible point nearer in the fit's metric."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(50 + seed)
    M, h, target, (lo, hi), G, demand, J = _fit_instance(rng)
    limits = np.abs(h) + rng.uniform(5.0, 40.0, len(h))  # ddq = 0 fits
    ddq = fit_command(M, h, target, limits, (lo, hi), G, demand, J)
    assert ddq is not None
    assert fits(ddq, lo, hi, 1e-7)
    assert fits(M @ ddq + h, -limits, limits, 1e-6)
    A, b = _least_squares(G, demand, J, target)
    cost = lambda x: float(np.sum((A @ x - b) ** 2))  # noqa: E731
    torque = {"type": "ineq", "fun": lambda x: limits - np.abs(M @ x + h)}
    other = minimize(
        cost, np.zeros(len(target)), method="SLSQP", bounds=list(zip(lo, hi, strict=True)),
        constraints=[torque], options={"ftol": 1e-14, "maxiter": 500},
    ).x  # fmt: skip
    if fits(other, lo, hi, 1e-7) and fits(M @ other + h, -limits, limits, 1e-6):
        assert cost(ddq) <= cost(other) * (1 + 1e-6) + 1e-9


def test_a_target_that_fits_and_meets_the_demands_is_returned():
    rng = np.random.default_rng(3)
    M, h, _, _, G, _, J = _fit_instance(rng)
    target = rng.uniform(-1.0, 1.0, 7)
    box = (-np.full(7, 5.0), np.full(7, 5.0))
    ddq = fit_command(M, h, target, np.full(7, 1e6), box, G, G @ target, J)
    np.testing.assert_allclose(ddq, target, atol=1e-9)


def test_no_common_point_of_envelope_and_torques_returns_none():
    """A joint that must brake (lo > 0) harder than its torque allows: no fit."""
    M, h = np.eye(2), np.zeros(2)
    bounds = (np.array([5.0, -1.0]), np.array([6.0, 1.0]))
    rows, demand = np.eye(2)[:1], np.ones(1)
    assert fit_command(M, h, np.zeros(2), np.ones(2), bounds, rows, demand, np.eye(2)) is None


def test_the_fit_keeps_the_escape_that_clipping_loses():
    """The campaign's failure in miniature: a 3-joint arm whose contact point escapes along
    g = (1, 1, 1) (normal acceleration g ddq), joints 0 and 1 at their rated speed in the
    escape direction (no more acceleration there). The avoidance asks ddq_avoid = (10, 10,
    -2) -- mostly through the blocked joints, 18 m/s^2 at the contact; clipped joint by
    joint the contact gets -2 m/s^2, into the obstacle; the fit gives it all joint 2 can:
    +5 m/s^2."""
    M, h = np.eye(3), np.zeros(3)
    lo, hi = np.array([-50.0, -50.0, -5.0]), np.array([0.0, 0.0, 5.0])
    g = np.array([[1.0, 1.0, 1.0]])
    target = np.array([10.0, 10.0, -2.0])
    clipped = np.clip(target, lo, hi)
    fitted = fit_command(M, h, target, None, (lo, hi), g, g @ target, np.eye(3))
    assert float((g @ clipped)[0]) == pytest.approx(-2.0)
    assert fitted is not None
    assert float((g @ fitted)[0]) == pytest.approx(5.0, abs=1e-6)
