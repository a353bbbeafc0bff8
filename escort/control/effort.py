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

**The contact fit** (:func:`fit_command`). Scaling and then clipping joint by joint keeps
the command's direction only while no joint is clipped. Near an obstacle that is when it
matters most: in the 60 collisions of the 1000-scene feasible campaign (docs/safety.md) the
envelope clipped the command in most of the last 0.25 s before contact (a Panda escaping
with three joints at their rated speed), and the clip left the nearest contact a median of
about 0 of the normal acceleration its field asked for, sometimes a negative one. Where the
scaled command needs the envelope's clip or its avoidance part is scaled (b < 1), the law
takes instead the feasible joint acceleration nearest the command with its avoidance part
whole, ddq* = a ddq_track + ddq_avoid, the pushing contacts served first:

    minimize   rho |G ddq - a_c|^2 + |J (ddq - ddq*)|^2 + eps |ddq - ddq*|^2
    subject to lo <= ddq <= hi,  -u_max <= M ddq + C dq + G <= u_max,

with G the pushing contacts' rows n_p^T J_p (G ddq: their points' normal accelerations),
a_c each contact's own demand F_p mu_p (the normal acceleration its field gives its point
through the law's mapping when alone: :mod:`escort.control.repulsion`), J the task Jacobian
(the tracking's share) and eps a small joint-space regularization (the null space of a
redundant robot). Each contact asks for its own push, so one contact's huge field does not
set another's target through the shared mapping (of 24 failed campaign scenes rerun both
ways, targets G ddq* left 20 colliding, the own demands 14: docs/safety.md). A small dense
QP, solved only in those steps (DAQP, as the barrier QP). When the envelope and the torque
limits have no common point (a joint that must brake harder than its torques allow), the
scaled-and-clipped command stays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import qpsolvers

__all__ = [
    "CONTACT_WEIGHT",
    "JOINT_WEIGHT",
    "Effort",
    "fit_command",
    "largest_scale",
    "prioritized_torque",
]

#: rho: weight of the pushing contacts' normal accelerations against the task's.
CONTACT_WEIGHT = 1e3
#: eps [m^2/rad^2]: weight of the joint-space distance, against J^T J of order 0.1-1.
JOINT_WEIGHT = 1e-3
_BIG = 1e30  # "no bound" for the solver (DAQP's infinity)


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


def fit_command(
    M: np.ndarray,
    h: np.ndarray,
    target: np.ndarray,
    limits: np.ndarray | None,
    bounds: tuple[np.ndarray, np.ndarray],
    contact_rows: np.ndarray,
    contact_demand: np.ndarray,
    J: np.ndarray,
    *,
    solver: str = "daqp",
) -> np.ndarray | None:
    """The contact fit (module docstring): the joint acceleration ddq (nq,) [rad/s^2] with
    lo <= ddq <= hi (``bounds``) and |M ddq + h| <= ``limits`` [N m] (None or inf: none)
    minimizing rho |G ddq - a_c|^2 + |J (ddq - ddq*)|^2 + eps |ddq - ddq*|^2, with G the
    ``contact_rows`` (K, nq), a_c their ``contact_demand`` (K,) [m/s^2], J (rows, nq) and
    ddq* the ``target``; None when the constraints have no common point or the solver
    fails."""
    lo, hi = (np.clip(b, -_BIG, _BIG) for b in bounds)
    n = len(target)
    P = CONTACT_WEIGHT * (contact_rows.T @ contact_rows) + J.T @ J
    P.flat[:: n + 1] += JOINT_WEIGHT
    q = -(CONTACT_WEIGHT * (contact_rows.T @ contact_demand) + J.T @ (J @ target))
    q -= JOINT_WEIGHT * target
    G = h_ub = None
    if limits is not None:
        rows = np.flatnonzero(np.isfinite(limits))
        if len(rows):
            Mt = M[rows]
            G = np.vstack([Mt, -Mt])
            h_ub = np.concatenate([limits[rows] - h[rows], limits[rows] + h[rows]])
    try:
        ddq = qpsolvers.solve_qp(P, q, G, h_ub, lb=lo, ub=hi, solver=solver)
    except Exception:  # a failed fit keeps the scaled-and-clipped command, never a crash
        return None
    if ddq is None or not np.all(np.isfinite(ddq)):
        return None
    return np.asarray(ddq, dtype=float)
