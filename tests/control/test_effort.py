"""Torques and accelerations within their limits, avoidance before tracking (control/effort.py).

Properties on random instances: the scale found fits and is the largest that fits; avoidance
is kept whole whenever it fits alone; a command that fits is left alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from escort.control.effort import largest_scale, prioritized_torque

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
