"""The follower's joint limits: the joint accelerations that keep each joint inside its range
and below its rated speed.

The thesis guards the joint ranges with a repulsive field in joint space, (6.96)-(6.97),
added after feedback linearization: ddq = u_2 + u_c (:class:`~escort.control.repulsion.
JointLimitField`, optional here). A field is blind to speed: a joint arriving fast is
stopped only when the field, growing as 1/d^3, outweighs its momentum, past the limit once
the torques are bounded; a joint that starts close to its limit is hit by the whole field at
once (a Panda starting 2 degrees from a limit reached twice its rated speed within 10 ms);
and nothing bounds the speed. What a robot controller's limit handling does instead is an
**envelope** on each joint's velocity, enforced on the commanded acceleration
(:class:`JointEnvelope`):

- **braking**: a joint d [rad] from a limit may move towards it no faster than
  sqrt(2 a d), the speed from which its deceleration a stops it at the limit;
- **speed**: no faster than its rated speed w (the model's velocity limit) either way;

with a = w / ``braking_time`` (a joint reaches, and sheds, its rated speed in that time;
0.3 s, the time the KR16's torque estimate gives it, docs/robots.md). The commanded joint
acceleration is clipped, joint by joint, to the range that brings the velocity back inside
the envelope within ``time_constant``:

    (v_low - dq) / tau  <=  ddq  <=  (v_high - dq) / tau,
    v_high = min(w, sqrt(2 a (q_max - q))),  v_low = -min(w, sqrt(2 a (q - q_min))).

A joint inside its envelope, far from its limits, is left alone. A joint that starts within
its range can never leave it (its allowed speed towards a limit vanishes there); one that
starts outside (``[scenario] allow_initial_outside_limits``) is brought back at the braking
speed. The laws in :mod:`escort.control.follower` and :mod:`escort.control.joint_space`
fit their command into this range and the torque limits together, scaling tracking before
avoidance (:func:`escort.control.effort.prioritized_torque`), and clip what still does not
fit: the joint limits come before avoidance, which comes before tracking.
"""

from __future__ import annotations

import numpy as np

from escort.control.repulsion import JointLimitField
from escort.errors import ControlError

__all__ = ["BRAKING_TIME", "ENVELOPE_ROUNDING", "TIME_CONSTANT", "JointEnvelope", "JointLimits"]


#: A command within this fraction of max(1, |bound|) outside the joint envelope is on its
#: bound: a command scaled to end on the bound lands there only to the last bits of its
#: products, and which side it lands on is rounding. It is clipped, but neither counted as
#: limited nor handed to the contact fit (both paths of the follower law decide the same way).
ENVELOPE_ROUNDING = 1e-12

#: Time [s] a joint takes to reach or shed its rated speed (its deceleration is w / this).
BRAKING_TIME = 0.3
#: Time [s] within which a velocity outside the envelope is brought back to it.
TIME_CONSTANT = 0.02


class JointEnvelope:
    """The velocity envelope of the module docstring for one robot.

    ``lower``, ``upper`` (nq,) [rad] position limits (inf: none); ``speed`` (nq,) [rad/s]
    the rated speeds (inf: none); ``positions``, ``speeds`` whether each part is enforced;
    ``braking_time``, ``time_constant`` [s].
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        speed: np.ndarray,
        *,
        positions: bool = True,
        speeds: bool = True,
        braking_time: float = BRAKING_TIME,
        time_constant: float = TIME_CONSTANT,
    ) -> None:
        for name, value in (("braking_time", braking_time), ("time_constant", time_constant)):
            if not np.isfinite(value) or value <= 0:
                raise ControlError(f"{name} must be positive and finite, got {value}")
        speed = np.asarray(speed, dtype=float)
        rated = np.isfinite(speed) & (speed > 0)
        self.speed = np.where(rated & speeds, speed, np.inf)
        # a joint without a rated speed brakes as one turning at 1 rad/s would
        self.deceleration = np.where(rated, speed, 1.0) / braking_time
        bounded = np.isfinite(lower) & np.isfinite(upper) & positions
        self.lower = np.where(bounded, lower, -np.inf)
        self.upper = np.where(bounded, upper, np.inf)
        self.rate = 1.0 / time_constant
        self.two_a = 2.0 * self.deceleration

    def velocity_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v_low, v_high) (nq,) [rad/s]: the envelope at q (module docstring)."""
        gap_high, gap_low = self.upper - q, q - self.lower  # inf where unbounded
        high = np.copysign(np.sqrt(self.two_a * np.abs(gap_high)), gap_high)
        low = np.copysign(np.sqrt(self.two_a * np.abs(gap_low)), gap_low)
        return -np.minimum(self.speed, low), np.minimum(self.speed, high)

    def bounds(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (nq,) [rad/s^2]: the envelope's range of joint accelerations at (q, dq),
        lo <= hi (module docstring).

        On the braking curves the bound includes the curve's own rate, -a (dq / v) towards
        a limit (at most a), so that a joint following the curve does not lag behind it by
        a tau and overshoot its limit by about that speed times tau."""
        v_low, v_high = self.velocity_bounds(q)
        lo = (v_low - dq) * self.rate
        hi = (v_high - dq) * self.rate
        on_high = np.abs(v_high) < self.speed
        if on_high.any():
            hi = hi - self.deceleration * np.where(on_high, _along(dq, v_high), 0.0)
        on_low = np.abs(v_low) < self.speed
        if on_low.any():
            lo = lo + self.deceleration * np.where(on_low, _along(-dq, v_low), 0.0)
        return lo, np.maximum(hi, lo)

    def clip(
        self,
        ddq: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """``ddq`` (nq,) [rad/s^2] clipped to the envelope's range at (q, dq) (``bounds``:
        that range, when the caller has it)."""
        lo, hi = self.bounds(q, dq) if bounds is None else bounds
        return np.minimum(np.maximum(ddq, lo), hi)


def _along(towards: np.ndarray, v: np.ndarray) -> np.ndarray:
    """How far along its braking curve a joint moving at ``towards`` [rad/s] towards a limit
    is, where the curve allows ``v``: towards / |v| in [0, 1] (at |v| = 0: 1, unless moving
    away)."""
    r = np.abs(v)
    safe = np.where(r > 0.0, r, 1.0)
    return np.where(r > 0.0, np.clip(towards / safe, 0.0, 1.0), (towards >= 0.0) * 1.0)


class JointLimits:
    """What a follower law does about its joint limits: the optional (6.97) ``field`` added
    to the avoidance part (:meth:`push`), and the ``envelope`` clip of the final command
    (:meth:`enforce`); either may be None."""

    def __init__(self, envelope: JointEnvelope | None, field: JointLimitField | None) -> None:
        self.envelope = envelope
        self.field = field

    def push(self, q: np.ndarray) -> np.ndarray | None:
        """u_c (nq,) [rad/s^2] of the (6.97) field at q, or None without one."""
        return None if self.field is None else self.field(q)

    def bounds(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The envelope's (lo, hi) joint accelerations [rad/s^2] at (q, dq), or None."""
        return None if self.envelope is None else self.envelope.bounds(q, dq)

    def enforce(
        self,
        ddq: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """``ddq`` clipped to the envelope (the same array when nothing was clipped);
        ``bounds`` the envelope's range at (q, dq) when the caller has it."""
        if self.envelope is None:
            return ddq
        clipped = self.envelope.clip(ddq, q, dq, bounds)
        return ddq if np.array_equal(clipped, ddq) else clipped
