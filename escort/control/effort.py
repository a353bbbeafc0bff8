"""Torques within the actuators' limits, with obstacle avoidance before tracking.

A follower law commands u = M(q) (ddq_track + ddq_avoid) + C(q, dq) dq + G(q) (6.20): the
tracking part follows the reference, the avoidance part is the repulsion (and gamma) of
chapter 6. When u does not fit the torque limits |u_i| <= u_max,i, clipping it joint by joint
(as the plant does) bends both parts alike, and a hard push from an obstacle can be lost to
a tracking demand. :func:`prioritized_torque` scales instead: first the tracking part by the
largest a in [0, 1] that fits, then, if even a = 0 does not fit, the avoidance part by the
largest b in [0, 1]; whatever still does not fit (gravity and Coriolis torques beyond the
limits) is left to the plant's clipping. Each joint's torque is affine in a (and in b), so
the largest scale is the minimum over joints of the bound each one sets.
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


def largest_scale(base: np.ndarray, part: np.ndarray, limits: np.ndarray) -> float:
    """The largest s in [0, 1] with |base + s part| <= limits for every joint (0 when even
    s = 0 does not fit)."""
    if np.all(np.abs(base + part) <= limits):
        return 1.0
    if np.any(np.abs(base) > limits):
        return 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(part > 0.0, (limits - base) / part, np.inf)
        down = np.where(part < 0.0, (-limits - base) / part, np.inf)
    return float(np.clip(min(up.min(), down.min()), 0.0, 1.0))


def prioritized_torque(
    M: np.ndarray,
    h: np.ndarray,
    ddq_track: np.ndarray,
    ddq_avoid: np.ndarray,
    limits: np.ndarray,
) -> Effort:
    """u = M (a ddq_track + b ddq_avoid) + h within ``limits`` (nq,) [N m], tracking scaled
    first (module docstring)."""
    track, avoid = M @ ddq_track, M @ ddq_avoid
    a = largest_scale(h + avoid, track, limits)
    b = 1.0 if a > 0.0 else largest_scale(h, avoid, limits)
    return Effort(h + b * avoid + a * track, a, b)
