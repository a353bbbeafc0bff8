"""The joint limits' velocity envelope: its bounds, and over time a joint driven into its
limit stops before it, a fast joint slows to its rated speed, a joint outside comes back."""

from __future__ import annotations

import numpy as np
import pytest

from escort.control.limits import JointEnvelope, JointLimits
from escort.control.repulsion import JointLimitField

LOWER, UPPER = np.array([-1.0, -2.0]), np.array([1.0, 2.0])
SPEED = np.array([2.0, 3.0])
DT = 1e-3


def envelope(**kwargs):
    return JointEnvelope(LOWER, UPPER, SPEED, **kwargs)


def drive(env, q, dq, push, seconds):
    """A unit double integrator per joint at 1 kHz: ddq = clip(push); the joint positions."""
    qs = []
    for _ in range(round(seconds / DT)):
        ddq = env.clip(np.asarray(push, dtype=float), q, dq)
        dq = dq + DT * ddq
        q = q + DT * dq
        qs.append(q.copy())
    return np.array(qs), dq


def test_the_envelope_is_the_braking_speed_and_the_rated_speed():
    env = envelope()
    a = SPEED / 0.3  # the deceleration: the rated speed shed in 0.3 s
    q = np.array([UPPER[0] - 0.05, 0.0])
    low, high = env.velocity_bounds(q)
    assert high[0] == pytest.approx(np.sqrt(2 * a[0] * 0.05))
    assert low[0] == -SPEED[0]  # far from the lower limit: the rated speed
    np.testing.assert_array_equal([low[1], high[1]], [-SPEED[1], SPEED[1]])


def test_inside_the_envelope_nothing_is_clipped():
    env = envelope()
    ddq = np.array([37.0, -12.0])
    q, dq = np.array([0.2, -0.5]), np.array([1.0, -2.0])
    assert env.clip(ddq, q, dq) is not None
    np.testing.assert_array_equal(env.clip(ddq, q, dq), ddq)
    limits = JointLimits(env, None)
    assert limits.enforce(ddq, q, dq) is ddq  # the same array: nothing to recompute


@pytest.mark.parametrize("v0", [0.5, 2.0, 6.0])
def test_a_joint_driven_into_its_limit_stops_before_it(v0):
    """A push of 50 rad/s^2 towards the upper limit from 0.5 rad away at speed v0: the joint
    never passes the limit and comes to rest by it."""
    qs, dq = drive(envelope(), np.array([UPPER[0] - 0.5, 0.0]), np.array([v0, 0.0]), [50, 0], 3.0)
    assert qs[:, 0].max() <= UPPER[0] + 1e-3
    assert UPPER[0] - qs[-1, 0] < 1e-3
    assert abs(dq[0]) < 1e-2


def test_a_joint_above_its_rated_speed_slows_to_it():
    _qs, dq = drive(envelope(), np.zeros(2), np.array([4.0, -9.0]), [0.0, 0.0], 0.2)
    np.testing.assert_allclose(np.abs(dq), SPEED, rtol=1e-3)
    assert dq[1] < 0.0


def test_a_joint_outside_its_limit_comes_back_at_the_braking_speed():
    qs, _ = drive(envelope(), np.array([UPPER[0] + 0.05, 0.0]), np.zeros(2), [0.0, 0.0], 1.0)
    assert qs[-1, 0] <= UPPER[0] + 1e-4
    assert np.all(np.diff(qs[:, 0]) <= 1e-12)  # straight back, no overshoot past the range


def test_parts_can_be_switched_off():
    no_speed = envelope(speeds=False)
    # above the rated speeds, below the braking speeds at q = 0 (3.65 and 6.3 rad/s)
    _, dq = drive(no_speed, np.zeros(2), np.array([2.5, -3.5]), [0.0, 0.0], 0.05)
    np.testing.assert_allclose(dq, [2.5, -3.5])
    no_positions = envelope(positions=False)
    qs, _ = drive(no_positions, np.array([0.9, 0.0]), np.array([1.5, 0.0]), [0.0, 0.0], 0.2)
    assert qs[-1, 0] > UPPER[0]  # the position part is off


def test_the_thesis_field_is_pushed_alongside():
    field = JointLimitField(LOWER, UPPER, eta=1.0, rho0=0.2)
    limits = JointLimits(None, field)
    q = np.array([UPPER[0] - 0.1, 0.0])
    np.testing.assert_array_equal(limits.push(q), field(q))
    assert JointLimits(envelope(), None).push(q) is None
