"""Torques within the actuators' limits and accelerations within the joint limits' envelope,
with obstacle avoidance before tracking.

A follower law commands u = M(q) (ddq_track + ddq_avoid) + C(q, dq) dq + G(q) (6.20): the
tracking part follows the reference, the avoidance part is the repulsion (and gamma) of
chapter 6. When u does not fit the torque limits |u_i| <= u_max,i, or ddq does not fit the
joint limits' envelope lo <= ddq <= hi (:mod:`escort.control.limits`), clipping it joint by
joint bends both parts alike, and a hard push from an obstacle can be lost to a tracking
demand. :func:`prioritized_torque` scales instead: first the tracking part by the largest a
in [0, 1] that fits both (on top of the avoidance part clipped to the envelope), then, if
even a = 0 does not fit the torques, the avoidance part by the largest b in [0, 1]. Each
joint's torque and acceleration are affine in a (and in b), so the largest scale is the
minimum over joints of the bound each one sets. The envelope never scales the avoidance
part as a whole: one joint at its rated speed would then stop every other joint's escape
(a UR5 elbow at 3.15 rad/s coasted 80 mm into a ball so); the law's final clip bounds it
joint by joint. Whatever still does not fit (gravity and Coriolis torques beyond the
limits, a joint that must brake) is left to that clip and to the plant's torque clipping.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Effort", "largest_scale", "prioritized_torque"]


class Effort(NamedTuple):
    """The torque (nq,) [N m] and the scales applied: ``tracking`` a, ``avoidance`` b (1: the
    part whole)."""

    tau: np.ndarray
    tracking: float
    avoidance: float


def largest_scale(
    base: np.ndarray, part: np.ndarray, high: np.ndarray, low: np.ndarray | None = None
) -> float:
    """The largest s in [0, 1] with low <= base + s part <= high for every joint (``low``
    defaults to -high; 0 when even s = 0 does not fit)."""
    if low is None:
        low = -high
    total = base + part
    if np.all((total <= high) & (total >= low)):
        return 1.0
    if np.any((base > high) | (base < low)):
        return 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(part > 0.0, (high - base) / part, np.inf)
        down = np.where(part < 0.0, (low - base) / part, np.inf)
    return float(np.clip(min(up.min(), down.min()), 0.0, 1.0))


def prioritized_torque(
    M: np.ndarray,
    h: np.ndarray,
    ddq_track: np.ndarray,
    ddq_avoid: np.ndarray,
    limits: np.ndarray | None,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> Effort:
    """u = M (a ddq_track + b ddq_avoid) + h within the torque ``limits`` (nq,) [N m] (None:
    none) and a ddq_track + b ddq_avoid within the acceleration ``bounds`` (lo, hi) (nq,)
    [rad/s^2] (None: none), tracking scaled first; only the torques scale the avoidance
    part (module docstring)."""
    track, avoid = M @ ddq_track, M @ ddq_avoid
    a = b = 1.0
    if limits is not None:
        a = largest_scale(h + avoid, track, limits)
    if bounds is not None:
        lo, hi = bounds
        a = min(a, largest_scale(np.clip(ddq_avoid, lo, hi), ddq_track, hi, lo))
    if a == 0.0 and limits is not None:
        b = largest_scale(h, avoid, limits)
    return Effort(h + b * avoid + a * track, a, b)
