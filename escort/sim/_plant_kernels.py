"""Kernels of the plant's integration step (:meth:`escort.sim.plant.Plant.step`) and its torque
saturation: the vector arithmetic between pinocchio's ABA calls, one call per RK4 stage
instead of four numpy calls. Each entry is computed with the reference's operations in the
reference's order (no fused multiply-add: numba without fastmath), so the results are the
reference's to the last bit.
"""

from __future__ import annotations

import numpy as np

from escort.compiled import kernel


@kernel
def rk4_stage(
    q: np.ndarray, dq: np.ndarray, v: np.ndarray, a: np.ndarray, c: float
) -> tuple[np.ndarray, np.ndarray]:
    """The state an RK4 stage evaluates the acceleration at: (q + c v, dq + c a)."""
    n = q.shape[0]
    q_next, dq_next = np.empty(n), np.empty(n)
    for i in range(n):
        q_next[i] = q[i] + c * v[i]
        dq_next[i] = dq[i] + c * a[i]
    return q_next, dq_next


@kernel
def rk4_combine(
    q: np.ndarray,
    dq: np.ndarray,
    a1: np.ndarray,
    a2: np.ndarray,
    a3: np.ndarray,
    a4: np.ndarray,
    h: float,
    h2_6: float,
    sixth: float,
) -> tuple[np.ndarray, np.ndarray]:
    """RK4's update: (q + h dq + h^2/6 (a1 + a2 + a3), dq + h/6 (a1 + 2 (a2 + a3) + a4))."""
    n = q.shape[0]
    q_next, dq_next = np.empty(n), np.empty(n)
    for i in range(n):
        q_next[i] = (q[i] + h * dq[i]) + h2_6 * ((a1[i] + a2[i]) + a3[i])
        dq_next[i] = dq[i] + sixth * ((a1[i] + 2.0 * (a2[i] + a3[i])) + a4[i])
    return q_next, dq_next


@kernel
def saturate(tau: np.ndarray, limits: np.ndarray, rounding: float) -> tuple[np.ndarray, np.ndarray]:
    """(tau clipped to [-limits, limits], per joint: |tau| beyond its limit by more than
    ``rounding`` of it, or NaN) (``Plant.saturate``)."""
    n = tau.shape[0]
    applied = np.empty(n)
    saturated = np.empty(n, dtype=np.bool_)
    for i in range(n):
        t, lim = tau[i], limits[i]
        if t != t:
            value = t
        elif t < -lim:
            value = -lim
        elif t > lim:
            value = lim
        else:
            value = t
        applied[i] = value
        saturated[i] = not abs(t) <= lim * (1.0 + rounding)
    return applied, saturated
