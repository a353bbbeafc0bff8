"""Kernels of the leader's part of a control step: its joint PD (:meth:`Leader.torque
<escort.control.leader.Leader.torque>`) and its tool's acceleration
(:meth:`escort.sim.loop.Simulation._leader_step`), one call each instead of a handful of
numpy calls on 6-vectors.
"""

from __future__ import annotations

import numpy as np

from escort.compiled import kernel


@kernel
def pd_torque(
    kp: np.ndarray,
    kd: np.ndarray,
    q_desired: np.ndarray,
    dq_desired: np.ndarray,
    step: int,
    q: np.ndarray,
    dq: np.ndarray,
    G: np.ndarray,
) -> np.ndarray:
    """u = Kp (q_d - q) + Kd (dq_d - dq) + G(q) [N m] at control step ``step`` of the desired
    profile (N, n) (the last sample beyond its end), in the reference's order of operations
    (the same bits)."""
    k = min(step, q_desired.shape[0] - 1)
    n = q.shape[0]
    u = np.empty(n)
    for i in range(n):
        u[i] = (kp[i] * (q_desired[k, i] - q[i]) + kd[i] * (dq_desired[k, i] - dq[i])) + G[i]
    return u


@kernel
def tool_acceleration(
    J: np.ndarray, ddq: np.ndarray, jdot_dq: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The end effector's acceleration J ddq + Jdot dq (5.8) as (linear (3,) [m/s^2],
    angular (3,) [rad/s^2]) from the Jacobian (6, n) and Jdot dq (6,)."""
    out = np.empty(6)
    for r in range(6):
        acc = 0.0
        for c in range(ddq.shape[0]):
            acc += J[r, c] * ddq[c]
        out[r] = acc + jdot_dq[r]
    return out[:3].copy(), out[3:].copy()
