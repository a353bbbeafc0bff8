"""The compiled fast path of the task-space follower law (:mod:`escort.control.follower`).

:func:`task_space_command` is :meth:`escort.control.follower.TaskSpaceController.command`
in one call, from the damped inverse's (J J^T + mu I)^-1 to the torque: the PD (5.11), the
orientation loop (:func:`escort.control.orientation.orientation_command`), ddq = J^# (U -
Jdot dq) with the posture term (:mod:`escort.control.inverse`), the avoidance terms and
the (6.97) joint-limit field (:class:`escort.control.repulsion.JointLimitField`), the
velocity envelope (:class:`escort.control.limits.JointEnvelope`), the torque scaling
tracking first (:func:`escort.control.effort.prioritized_torque`) and the envelope's final
clip. The contact fit's QP stays in Python (it runs in few steps): the kernel says where it
is due and leaves its inputs in the work array.

Every formula is the reference's, in the same order of operations within each expression;
matrix products are plain loops (numpy's BLAS may sum in another order: the two agree to a
few ulps). The kernels allocate nothing and use no array expressions (both cost seconds of
compile time): the caller hands them the outputs and a work array, ``W`` (:data:`N_WORK`,
max(nq, 6)), whose rows hold the intermediate vectors named below. The constant parameters
travel in ``consts`` (:data:`N_CONSTS`,) and ``joints`` (:data:`N_JOINT_ROWS`, nq), built
once by the controller.
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel
from escort.control.limits import ENVELOPE_ROUNDING

# consts: the law's scalars and switches (1.0 / 0.0)
KP, KD, KPO, KDO, POSTURE_KP, POSTURE_KD = 0, 1, 2, 3, 4, 5
RATE, ETA, RHO0, D_MIN, MAX_FORCE = 6, 7, 8, 9, 10
HAS_ENVELOPE, HAS_FIELD, HAS_MAX_FORCE, HAS_TORQUE_LIMITS, HAS_LIMITS = 11, 12, 13, 14, 15
N_CONSTS = 16
# joints: per-joint parameters
LOWER, UPPER, SPEED, DECELERATION, TWO_A = 0, 1, 2, 3, 4
FIELD_LOWER, FIELD_UPPER, FIELD_ACTIVE, TORQUE_LIMIT, NEG_TORQUE_LIMIT = 5, 6, 7, 8, 9
N_JOINT_ROWS = 10
# W: the intermediate vectors; the contact fit reads DDQ_TRACK, DDQ_AVOID, LO, HI
U_TRACK, U_AVOID, RHS, Y, PULL, J_PULL, BACK, DDQ_TRACK, DDQ_AVOID = 0, 1, 2, 3, 4, 5, 6, 7, 8
LO, HI, TRACK, AVOID, BASE, CLIPPED = 9, 10, 11, 12, 13, 14
N_WORK = 15

#: What :func:`task_space_command` returned (its last entry): the law's early return
#: without avoidance or limits, the unscaled sum, or the scaled command.
SHORTCUT, PLAIN, SCALED = 0, 1, 2


@kernel
def _product(A: np.ndarray, x: np.ndarray, out: np.ndarray, n: int, m: int) -> None:
    """out[:n] = A[:n, :m] x[:m]."""
    for i in range(n):
        v = 0.0
        for j in range(m):
            v += A[i, j] * x[j]
        out[i] = v


@kernel
def _product_t(A: np.ndarray, x: np.ndarray, out: np.ndarray, n: int, m: int) -> None:
    """out[:n] = A[:m, :n]^T x[:m]."""
    for i in range(n):
        v = 0.0
        for j in range(m):
            v += A[j, i] * x[j]
        out[i] = v


@kernel
def _task_acceleration(
    rows: int, e: np.ndarray, e_dot: np.ndarray, a_d: np.ndarray, domega_d: np.ndarray,
    use_orientation: bool, Phi: np.ndarray, Phi_dot: np.ndarray,
    B: tuple[float, float, float, float], Bdot_Phidot: tuple[float, float, float],
    R: np.ndarray, omega: np.ndarray, omega_e: np.ndarray, c: np.ndarray, W: np.ndarray,
) -> None:  # fmt: skip
    """W[U_TRACK] (rows,): the PD (5.11) and the orientation loop (orientation_command)."""
    Ut = W[U_TRACK]
    for i in range(min(rows, 3)):
        Ut[i] = a_d[i] - c[KP] * e[i] - c[KD] * e_dot[i]
    if not use_orientation:
        return
    cf, sf, ct, st = B
    u0 = c[KPO] * Phi[0] + c[KDO] * Phi_dot[0]
    u1 = c[KPO] * Phi[1] + c[KDO] * Phi_dot[1]
    u2 = c[KPO] * Phi[2] + c[KDO] * Phi_dot[2]
    i0 = (-sf * u1 + cf * ct * u2) - Bdot_Phidot[0]
    i1 = (cf * u1 + sf * ct * u2) - Bdot_Phidot[1]
    i2 = (u0 - st * u2) - Bdot_Phidot[2]
    a0, a1, a2, e0, e1, e2 = omega[0], omega[1], omega[2], omega_e[0], omega_e[1], omega_e[2]
    Ut[3] = (domega_d[0] - (a1 * e2 - a2 * e1)) + (R[0, 0] * i0 + R[0, 1] * i1 + R[0, 2] * i2)
    Ut[4] = (domega_d[1] - (a2 * e0 - a0 * e2)) + (R[1, 0] * i0 + R[1, 1] * i1 + R[1, 2] * i2)
    Ut[5] = (domega_d[2] - (a0 * e1 - a1 * e0)) + (R[2, 0] * i0 + R[2, 1] * i1 + R[2, 2] * i2)


@kernel
def _avoidance_acceleration(
    rows: int, use_orientation: bool, B: tuple[float, float, float, float], R: np.ndarray,
    avoiding: bool, extra_position: np.ndarray, has_extra_orientation: bool,
    extra_orientation: np.ndarray, W: np.ndarray,
) -> None:  # fmt: skip
    """W[U_AVOID] (rows,) = [W_p + gamma; R B(Phi_e) (F_o + beta)] (zeros without
    avoidance terms)."""
    for i in range(rows):
        W[U_AVOID, i] = extra_position[i] if avoiding and i < 3 else 0.0
    if avoiding and use_orientation and has_extra_orientation:
        cf, sf, ct, st = B
        u0, u1, u2 = extra_orientation[0], extra_orientation[1], extra_orientation[2]
        b0, b1, b2 = -sf * u1 + cf * ct * u2, cf * u1 + sf * ct * u2, u0 - st * u2
        for i in range(3):
            W[U_AVOID, 3 + i] = R[i, 0] * b0 + R[i, 1] * b1 + R[i, 2] * b2


@kernel
def _field(q: np.ndarray, c: np.ndarray, P: np.ndarray, W: np.ndarray) -> None:
    """W[DDQ_AVOID] += u_c of the (6.97) field (JointLimitField.__call__; its early zero
    return far from every limit is the same zeros)."""
    eta, rho0, d_min, cap = c[ETA], c[RHO0], c[D_MIN], c[MAX_FORCE]
    for i in range(q.shape[0]):
        lo = max(q[i] - P[FIELD_LOWER, i], d_min)
        hi = max(P[FIELD_UPPER, i] - q[i], d_min)
        up = eta * (1.0 / lo - 1.0 / rho0) / (lo * lo) if lo <= rho0 else 0.0
        down = eta * (1.0 / hi - 1.0 / rho0) / (hi * hi) if hi <= rho0 else 0.0
        u = up - down if P[FIELD_ACTIVE, i] != 0.0 else 0.0
        if c[HAS_MAX_FORCE] != 0.0:
            u = min(max(u, -cap), cap)
        W[DDQ_AVOID, i] = W[DDQ_AVOID, i] + u


@kernel
def _bounds(q: np.ndarray, dq: np.ndarray, c: np.ndarray, P: np.ndarray, W: np.ndarray) -> None:
    """W[LO], W[HI] = JointEnvelope.bounds(q, dq) [rad/s^2] (limits._along written out:
    towards / |v| clipped to [0, 1], at |v| = 0 1 unless moving away)."""
    rate = c[RATE]
    for i in range(q.shape[0]):
        speed, two_a, d = P[SPEED, i], P[TWO_A, i], dq[i]
        gap_high, gap_low = P[UPPER, i] - q[i], q[i] - P[LOWER, i]
        v_high = min(speed, math.copysign(math.sqrt(two_a * abs(gap_high)), gap_high))
        v_low = -min(speed, math.copysign(math.sqrt(two_a * abs(gap_low)), gap_low))
        lo = (v_low - d) * rate
        hi = (v_high - d) * rate
        r = abs(v_high)
        if r < speed:
            along = min(max(d / r, 0.0), 1.0) if r > 0.0 else (1.0 if d >= 0.0 else 0.0)
            hi = hi - P[DECELERATION, i] * along
        r = abs(v_low)
        if r < speed:
            along = min(max(-d / r, 0.0), 1.0) if r > 0.0 else (1.0 if -d >= 0.0 else 0.0)
            lo = lo + P[DECELERATION, i] * along
        W[LO, i] = lo
        W[HI, i] = max(hi, lo)


@kernel
def _largest_scale(
    base: np.ndarray, part: np.ndarray, high: np.ndarray, low: np.ndarray, n: int
) -> float:
    """effort.largest_scale: the largest s in [0, 1] with low <= base + s part <= high."""
    fits = True
    outside = False
    for i in range(n):
        total = base[i] + part[i]
        fits = fits and total <= high[i] and total >= low[i]
        outside = outside or base[i] > high[i] or base[i] < low[i]
    if fits:
        return 1.0
    if outside:
        return 0.0
    s = math.inf
    for i in range(n):
        if part[i] > 0.0:
            s = min(s, (high[i] - base[i]) / part[i])
        elif part[i] < 0.0:
            s = min(s, (low[i] - base[i]) / part[i])
    return min(max(s, 0.0), 1.0)


@kernel
def _sum(
    W: np.ndarray, a: float, b: float, kind: int, out: np.ndarray, n: int, i: int, j: int
) -> None:
    """out[:n] = a W[i] + b W[j] (SCALED), W[i] + W[j] (PLAIN) or W[i] (SHORTCUT)."""
    for k in range(n):
        if kind == SCALED:
            out[k] = a * W[i, k] + b * W[j, k]
        elif kind == PLAIN:
            out[k] = W[i, k] + W[j, k]
        else:
            out[k] = W[i, k]


@kernel
def task_space_command(  # noqa: C901 (one level of calls: numba re-optimizes each level)
    J: np.ndarray, rows: int, G: np.ndarray, extra2: float, jdot_dq: np.ndarray,
    M: np.ndarray, h: np.ndarray, q: np.ndarray, dq: np.ndarray, e: np.ndarray,
    e_dot: np.ndarray, a_d: np.ndarray, domega_d: np.ndarray, use_orientation: bool,
    Phi: np.ndarray, Phi_dot: np.ndarray, B: tuple[float, float, float, float],
    Bdot_Phidot: tuple[float, float, float], R: np.ndarray, omega: np.ndarray,
    omega_e: np.ndarray, avoiding: bool, extra_position: np.ndarray,
    has_extra_orientation: bool, extra_orientation: np.ndarray, posture: np.ndarray,
    c: np.ndarray, P: np.ndarray, W: np.ndarray, tau: np.ndarray, ddq: np.ndarray,
    U: np.ndarray,
) -> tuple[float, float, bool, bool, int]:  # fmt: skip
    """(tracking scale a, avoidance scale b, limited, inside, kind) of the law, its ``tau``
    (nq,), ``ddq`` (nq,) and ``U`` (rows,) written (module docstring).

    ``J`` (6, nq) the end-effector Jacobian (its first ``rows`` rows are the task's), ``G``
    and ``extra2`` the damped inverse's (J J^T + mu I)^-1 and lambda^2; the orientation
    arguments are the OrientationError's (ignored unless ``use_orientation``), the
    avoidance ones AvoidanceOutput's (ignored unless ``avoiding``). ``inside``: the scaled
    command is inside the envelope (the contact fit's test); ``kind`` :data:`SHORTCUT`,
    :data:`PLAIN` or :data:`SCALED`."""
    nq = q.shape[0]
    _task_acceleration(
        rows, e, e_dot, a_d, domega_d, use_orientation, Phi, Phi_dot, B, Bdot_Phidot, R, omega,
        omega_e, c, W,
    )  # fmt: skip
    for i in range(rows):  # ddq_track = J^# (U - Jdot dq)
        W[RHS, i] = W[U_TRACK, i] - jdot_dq[i]
    _product(G, W[RHS], W[Y], rows, rows)
    _product_t(J, W[Y], W[DDQ_TRACK], nq, rows)
    pkp, pkd = c[POSTURE_KP], c[POSTURE_KD]
    if not (pkp == 0.0 and pkd == 0.0) and not (extra2 == 0.0 and rows == nq):
        for j in range(nq):  # + (I - J^# J) v, v = -posture_kd dq - posture_kp (q - q_posture)
            W[PULL, j] = -pkd * dq[j] - pkp * (q[j] - posture[j])
        _product(J, W[PULL], W[J_PULL], rows, nq)
        _product(G, W[J_PULL], W[Y], rows, rows)
        _product_t(J, W[Y], W[BACK], nq, rows)
        for j in range(nq):
            W[DDQ_TRACK, j] = W[DDQ_TRACK, j] + (W[PULL, j] - W[BACK, j])
    has_torque_limits, has_envelope = c[HAS_TORQUE_LIMITS] != 0.0, c[HAS_ENVELOPE] != 0.0
    kind = SCALED if has_torque_limits or has_envelope else PLAIN
    if not avoiding and kind == PLAIN and c[HAS_LIMITS] == 0.0:
        kind = SHORTCUT
    else:  # ddq_avoid = J^# U_avoid + u_c
        _avoidance_acceleration(
            rows, use_orientation, B, R, avoiding, extra_position, has_extra_orientation,
            extra_orientation, W,
        )  # fmt: skip
        _product(G, W[U_AVOID], W[Y], rows, rows)
        _product_t(J, W[Y], W[DDQ_AVOID], nq, rows)
        if c[HAS_FIELD] != 0.0:
            _field(q, c, P, W)
    a = b = 1.0
    if kind == SCALED:  # effort.prioritized_torque
        if has_envelope:
            _bounds(q, dq, c, P, W)
        _product(M, W[DDQ_TRACK], W[TRACK], nq, nq)
        _product(M, W[DDQ_AVOID], W[AVOID], nq, nq)
        if has_torque_limits:
            for j in range(nq):
                W[BASE, j] = h[j] + W[AVOID, j]
            a = _largest_scale(W[BASE], W[TRACK], P[TORQUE_LIMIT], P[NEG_TORQUE_LIMIT], nq)
        if has_envelope:
            for j in range(nq):
                W[CLIPPED, j] = min(max(W[DDQ_AVOID, j], W[LO, j]), W[HI, j])
            s = _largest_scale(W[CLIPPED], W[DDQ_TRACK], W[HI], W[LO], nq)
            if s < a:  # Python's min(a, s)
                a = s
        if a == 0.0 and has_torque_limits:
            b = _largest_scale(h, W[AVOID], P[TORQUE_LIMIT], P[NEG_TORQUE_LIMIT], nq)
    _sum(W, a, b, kind, U, rows, U_TRACK, U_AVOID)
    _sum(W, a, b, kind, ddq, nq, DDQ_TRACK, DDQ_AVOID)
    limited, inside = False, True
    if kind == SCALED:
        for j in range(nq):  # the envelope's clip (limits.enforce)
            tau[j] = h[j] + b * W[AVOID, j] + a * W[TRACK, j]
            x = ddq[j]
            if has_envelope:  # on the bound to rounding is inside (follower.on_envelope)
                lo, hi = W[LO, j], W[HI, j]
                inside = (
                    inside
                    and x >= lo - ENVELOPE_ROUNDING * max(1.0, abs(lo))
                    and x <= hi + ENVELOPE_ROUNDING * max(1.0, abs(hi))
                )
                ddq[j] = min(max(x, lo), hi)
                limited = limited or abs(ddq[j] - x) > ENVELOPE_ROUNDING * max(1.0, abs(x))
    if kind != SCALED or limited:  # tau = M ddq + h
        _product(M, ddq, tau, nq, nq)
        for j in range(nq):
            tau[j] = tau[j] + h[j]
    return a, b, limited, inside, kind
