"""Kernel of the watchdog's after-step checks (:meth:`escort.sim.watchdog.Watchdog.check`):
every check of a passing state in one call instead of a dozen numpy calls. It only says
whether the state passes; a state that fails (or comes within rounding of the divergence
threshold) goes to the reference checks, which decide and word the error.
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel


@kernel
def passes(
    q: np.ndarray,
    dq: np.ndarray,
    speed2_limit: float,
    max_speed: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    robot_lower: np.ndarray,
    robot_upper: np.ndarray,
    exempt: np.ndarray,
) -> bool:
    """Whether (q, dq) passes every check: finite, |dq|^2 below ``speed2_limit``, each
    |dq_i| within ``max_speed``, each q_i within [lower, upper] unless ``exempt``. Updates
    ``exempt`` (bool, in place) as the reference does: a joint stays exempt while it is
    outside [robot_lower, robot_upper]."""
    n = q.shape[0]
    speed2 = 0.0
    for i in range(n):
        if not (math.isfinite(q[i]) and math.isfinite(dq[i])):
            return False
        speed2 += dq[i] * dq[i]
    if not speed2 < speed2_limit:
        return False
    for i in range(n):
        if abs(dq[i]) > max_speed[i]:
            return False
    for i in range(n):
        if exempt[i]:
            exempt[i] = q[i] < robot_lower[i] or q[i] > robot_upper[i]
    for i in range(n):  # noqa: SIM110 (a loop: nopython numba has no all() of a generator)
        if (q[i] < lower[i] or q[i] > upper[i]) and not exempt[i]:
            return False
    return True
