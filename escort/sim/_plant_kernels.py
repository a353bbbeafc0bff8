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
def saturate(tau: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tau clipped to [-limits, limits], per joint: the clipped value differs from tau).
    NaN stays NaN and counts as saturated, as with ``np.clip`` and ``!=``."""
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
        saturated[i] = value != t
    return applied, saturated


# ---- the articulated-body algorithm ---------------------------------------------------------
#
# Featherstone's ABA in pinocchio's local convention (aba.hxx): spatial vectors are
# [linear; angular], each body's in its joint's frame; liMi = (R, p) maps a child's
# coordinates to its parent's (x_parent = R x_child + p). The model is a tree of
# one-degree-of-freedom joints, revolute or prismatic about a unit axis of the joint frame,
# joint i carrying velocity index i - 1 (checked when the plant is built).

REVOLUTE, PRISMATIC = 0, 1


@kernel
def _velocities(
    parents: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    placement_R: np.ndarray,
    placement_p: np.ndarray,
    inertias: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    work: np.ndarray,
    h: np.ndarray,
) -> None:
    """ABA's first pass, root to leaves: each joint's placement liMi, the body's velocity
    v, its bias acceleration c = v x vJ and bias force pA = v x* (I v), into ``work``."""
    nj = parents.shape[0]
    for i in range(1, nj):
        j = parents[i]
        a0, a1, a2 = axes[i, 0], axes[i, 1], axes[i, 2]
        qi, dqi = q[i - 1], dq[i - 1]
        W, P = work[i], work[j]
        if kinds[i] == REVOLUTE:
            c, s = np.cos(qi), np.sin(qi)
            t = 1.0 - c
            j00, j01, j02 = t * a0 * a0 + c, t * a0 * a1 - s * a2, t * a0 * a2 + s * a1
            j10, j11, j12 = t * a0 * a1 + s * a2, t * a1 * a1 + c, t * a1 * a2 - s * a0
            j20, j21, j22 = t * a0 * a2 - s * a1, t * a1 * a2 + s * a0, t * a2 * a2 + c
            for r in range(3):
                x, y, z = placement_R[i, r, 0], placement_R[i, r, 1], placement_R[i, r, 2]
                W[3 * r] = x * j00 + y * j10 + z * j20
                W[3 * r + 1] = x * j01 + y * j11 + z * j21
                W[3 * r + 2] = x * j02 + y * j12 + z * j22
                W[9 + r] = placement_p[i, r]
        else:
            for r in range(3):
                x, y, z = placement_R[i, r, 0], placement_R[i, r, 1], placement_R[i, r, 2]
                W[3 * r], W[3 * r + 1], W[3 * r + 2] = x, y, z
                W[9 + r] = placement_p[i, r] + qi * (x * a0 + y * a1 + z * a2)
        p0, p1, p2 = W[9], W[10], W[11]
        # v_i = liMi^-1 v_parent + S dq_i
        wl0 = P[12] - (p1 * P[17] - p2 * P[16])
        wl1 = P[13] - (p2 * P[15] - p0 * P[17])
        wl2 = P[14] - (p0 * P[16] - p1 * P[15])
        for r in range(3):
            W[12 + r] = W[r] * wl0 + W[3 + r] * wl1 + W[6 + r] * wl2
            W[15 + r] = W[r] * P[15] + W[3 + r] * P[16] + W[6 + r] * P[17]
        j0, j1, j2 = a0 * dqi, a1 * dqi, a2 * dqi
        if kinds[i] == REVOLUTE:
            W[15] += j0
            W[16] += j1
            W[17] += j2
            l0, l1, l2, o0, o1, o2 = W[12], W[13], W[14], W[15], W[16], W[17]
            # c = v x [0; vJ]: [lin x vJ; omega x vJ]
            W[18], W[19], W[20] = l1 * j2 - l2 * j1, l2 * j0 - l0 * j2, l0 * j1 - l1 * j0
            W[21], W[22], W[23] = o1 * j2 - o2 * j1, o2 * j0 - o0 * j2, o0 * j1 - o1 * j0
        else:
            W[12] += j0
            W[13] += j1
            W[14] += j2
            l0, l1, l2, o0, o1, o2 = W[12], W[13], W[14], W[15], W[16], W[17]
            # c = v x [vJ; 0]: [omega x vJ; 0]
            W[18], W[19], W[20] = o1 * j2 - o2 * j1, o2 * j0 - o0 * j2, o0 * j1 - o1 * j0
        # pA = v x* (I v): [omega x h_lin; omega x h_ang + lin x h_lin]
        for r in range(6):
            acc = 0.0
            for k in range(6):
                acc += inertias[i, r, k] * W[12 + k]
            h[r] = acc
        W[24] = o1 * h[2] - o2 * h[1]
        W[25] = o2 * h[0] - o0 * h[2]
        W[26] = o0 * h[1] - o1 * h[0]
        W[27] = (o1 * h[5] - o2 * h[4]) + (l1 * h[2] - l2 * h[1])
        W[28] = (o2 * h[3] - o0 * h[5]) + (l2 * h[0] - l0 * h[2])
        W[29] = (o0 * h[4] - o1 * h[3]) + (l0 * h[1] - l1 * h[0])


@kernel
def _to_parent(
    W: np.ndarray,
    Ii: np.ndarray,
    pa: np.ndarray,
    XI: np.ndarray,
    S: np.ndarray,
    Ia_parent: np.ndarray,
    P: np.ndarray,
) -> None:
    """Add a body's articulated inertia ``Ii`` (6, 6) and bias force ``pa`` (6,) to its
    parent's (``Ia_parent``, ``P``'s columns 24:30): X Ii X^T and X pa with the force
    transform X = [[R, 0], [[p]x R, R]] of the body's placement (``W``'s columns 0:12);
    ``XI`` and ``S`` are scratch."""
    p0, p1, p2 = W[9], W[10], W[11]
    for k in range(3):
        r0, r1, r2 = W[k], W[3 + k], W[6 + k]  # column k of R
        S[0, k], S[1, k], S[2, k] = p1 * r2 - p2 * r1, p2 * r0 - p0 * r2, p0 * r1 - p1 * r0
    for c in range(6):
        for r in range(3):
            top = W[3 * r] * Ii[0, c] + W[3 * r + 1] * Ii[1, c] + W[3 * r + 2] * Ii[2, c]
            XI[r, c] = top
            XI[3 + r, c] = (S[r, 0] * Ii[0, c] + S[r, 1] * Ii[1, c] + S[r, 2] * Ii[2, c]) + (
                W[3 * r] * Ii[3, c] + W[3 * r + 1] * Ii[4, c] + W[3 * r + 2] * Ii[5, c]
            )
    for r in range(6):
        for k in range(3):
            Ia_parent[r, k] += (
                XI[r, 0] * W[3 * k] + XI[r, 1] * W[3 * k + 1] + XI[r, 2] * W[3 * k + 2]
            )
            Ia_parent[r, 3 + k] += (
                XI[r, 0] * S[k, 0] + XI[r, 1] * S[k, 1] + XI[r, 2] * S[k, 2]
            ) + (XI[r, 3] * W[3 * k] + XI[r, 4] * W[3 * k + 1] + XI[r, 5] * W[3 * k + 2])
    for r in range(3):
        P[24 + r] += W[3 * r] * pa[0] + W[3 * r + 1] * pa[1] + W[3 * r + 2] * pa[2]
        P[27 + r] += (S[r, 0] * pa[0] + S[r, 1] * pa[1] + S[r, 2] * pa[2]) + (
            W[3 * r] * pa[3] + W[3 * r + 1] * pa[4] + W[3 * r + 2] * pa[5]
        )


@kernel
def _articulated_inertias(
    parents: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    armature: np.ndarray,
    tau: np.ndarray,
    work: np.ndarray,
    Ia: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """ABA's second pass, leaves to root: U = Ia S, D^-1 and u = tau - S^T pA of each
    joint, the articulated inertia and bias force handed to the parent."""
    nj = parents.shape[0]
    Ii, XI, S, pa = scratch[0], scratch[1], scratch[2, :3, :3], scratch[3, 1]
    for i in range(nj - 1, 0, -1):
        j = parents[i]
        a0, a1, a2 = axes[i, 0], axes[i, 1], axes[i, 2]
        W = work[i]
        off = 3 if kinds[i] == REVOLUTE else 0  # S = [0; a] or [a; 0]
        for r in range(6):
            W[30 + r] = Ia[i, r, off] * a0 + Ia[i, r, off + 1] * a1 + Ia[i, r, off + 2] * a2
        D = (a0 * W[30 + off] + a1 * W[31 + off] + a2 * W[32 + off]) + armature[i - 1]
        ui = tau[i - 1] - (a0 * W[24 + off] + a1 * W[25 + off] + a2 * W[26 + off])
        W[36], W[37] = 1.0 / D, ui
        if j == 0:
            continue
        for r in range(6):
            UD = W[30 + r] / D
            for k in range(6):
                Ii[r, k] = Ia[i, r, k] - UD * W[30 + k]
        for r in range(6):
            acc = W[24 + r] + W[30 + r] / D * ui
            for k in range(6):
                acc += Ii[r, k] * W[18 + k]
            pa[r] = acc
        _to_parent(work[i], Ii, pa, XI, S, Ia[j], work[j])


@kernel
def _accelerations(
    parents: np.ndarray, kinds: np.ndarray, axes: np.ndarray, gravity: np.ndarray,
    work: np.ndarray, ddq: np.ndarray,
) -> None:  # fmt: skip
    """ABA's third pass, root to leaves: the bodies' accelerations (a_0 = -gravity) and
    ddq = D^-1 (u - U^T a)."""
    nj = parents.shape[0]
    # the accelerations, reusing v's columns 12:18: a_0 = -gravity
    work[0, 12], work[0, 13], work[0, 14] = -gravity[0], -gravity[1], -gravity[2]
    work[0, 15] = work[0, 16] = work[0, 17] = 0.0
    for i in range(1, nj):
        W, P = work[i], work[parents[i]]
        p0, p1, p2 = W[9], W[10], W[11]
        wl0 = P[12] - (p1 * P[17] - p2 * P[16])
        wl1 = P[13] - (p2 * P[15] - p0 * P[17])
        wl2 = P[14] - (p0 * P[16] - p1 * P[15])
        acc = 0.0
        for r in range(3):
            lin = (W[r] * wl0 + W[3 + r] * wl1 + W[6 + r] * wl2) + W[18 + r]
            ang = (W[r] * P[15] + W[3 + r] * P[16] + W[6 + r] * P[17]) + W[21 + r]
            W[12 + r], W[15 + r] = lin, ang
            acc += W[30 + r] * lin + W[33 + r] * ang
        x = W[36] * (W[37] - acc)
        ddq[i - 1] = x
        off = 15 if kinds[i] == REVOLUTE else 12
        W[off] += axes[i, 0] * x
        W[off + 1] += axes[i, 1] * x
        W[off + 2] += axes[i, 2] * x


@kernel
def _aba(
    parents: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    placement_R: np.ndarray,
    placement_p: np.ndarray,
    inertias: np.ndarray,
    armature: np.ndarray,
    gravity: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    work: np.ndarray,
    Ia: np.ndarray,
    scratch: np.ndarray,
    ddq: np.ndarray,
) -> None:
    """ddq (n,) solving M(q) ddq + C(q, dq) dq + G(q) = tau, into ``ddq``; ``work``
    (n + 1, 40), ``Ia`` (n + 1, 6, 6) and ``scratch`` (4, 6, 6) are workspace. See
    :func:`aba`."""
    nj = parents.shape[0]
    # work columns: R 0:9 (row major), p 9:12, v 12:18, c 18:24, pA 24:30, U 30:36,
    # Dinv 36, u 37
    for i in range(nj):
        for k in range(40):
            work[i, k] = 0.0
        for r in range(6):
            for k in range(6):
                Ia[i, r, k] = inertias[i, r, k]
    _velocities(
        parents, kinds, axes, placement_R, placement_p, inertias, q, dq, work, scratch[3, 0]
    )
    _articulated_inertias(parents, kinds, axes, armature, tau, work, Ia, scratch)
    _accelerations(parents, kinds, axes, gravity, work, ddq)


@kernel
def aba(
    parents: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    placement_R: np.ndarray,
    placement_p: np.ndarray,
    inertias: np.ndarray,
    armature: np.ndarray,
    gravity: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
) -> np.ndarray:
    """ddq (n,) solving M(q) ddq + C(q, dq) dq + G(q) = tau (1.6), by the articulated-body
    algorithm: pinocchio's ``aba`` to rounding.

    Per joint i = 1..n (index 0 the world): ``parents`` (n + 1,), ``kinds`` (n + 1,)
    (REVOLUTE or PRISMATIC), ``axes`` (n + 1, 3) unit axis in the joint frame,
    ``placement_R`` (n + 1, 3, 3) and ``placement_p`` (n + 1, 3) the joint's placement in
    its parent's frame, ``inertias`` (n + 1, 6, 6) the body's spatial inertia in the joint
    frame; ``armature`` (n,) [kg m^2]; ``gravity`` (3,) [m/s^2] in the world.
    """
    nj = parents.shape[0]
    ddq = np.empty(nj - 1)
    work, Ia, scratch = np.empty((nj, 40)), np.empty((nj, 6, 6)), np.empty((4, 6, 6))
    _aba(
        parents, kinds, axes, placement_R, placement_p, inertias, armature, gravity,
        q, dq, tau, work, Ia, scratch, ddq,
    )  # fmt: skip
    return ddq


@kernel
def rk4_aba(
    parents: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    placement_R: np.ndarray,
    placement_p: np.ndarray,
    inertias: np.ndarray,
    armature: np.ndarray,
    gravity: np.ndarray,
    friction: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    h: float,
    substeps: int,
    ddq0: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The state (q, dq) after ``substeps`` RK4 steps of ``h`` [s] under the constant
    applied torque ``tau`` with viscous ``friction`` (n,) [N m s/rad] (empty for none),
    the accelerations by :func:`aba` (the model's arrays as there); ``ddq0`` (n,) the
    acceleration at (q, dq) when the caller has it, else empty. The stages of
    :meth:`escort.sim.plant.Plant.step`, in its order of operations."""
    nj = parents.shape[0]
    n = nj - 1
    work, Ia, scratch = np.empty((nj, 40)), np.empty((nj, 6, 6)), np.empty((4, 6, 6))
    a = np.empty((4, n))
    x, v, u, v_prev = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    rubbing = friction.shape[0] == n
    q, dq = q.copy(), dq.copy()
    half, sixth, h2_6 = 0.5 * h, h / 6.0, h * h / 6.0
    for step in range(substeps):
        for stage in range(4):
            if stage == 0:
                if step == 0 and ddq0.shape[0] == n:
                    a[0] = ddq0
                    continue
                x[:] = q
                v[:] = dq
            else:
                c = h if stage == 3 else half
                w = dq if stage == 1 else v_prev
                for i in range(n):
                    x[i] = q[i] + c * w[i]
                    v[i] = dq[i] + c * a[stage - 1, i]
            for i in range(n):
                u[i] = tau[i] - friction[i] * v[i] if rubbing else tau[i]
            _aba(
                parents, kinds, axes, placement_R, placement_p, inertias, armature, gravity,
                x, v, u, work, Ia, scratch, a[stage],
            )  # fmt: skip
            v_prev[:] = v
        for i in range(n):
            q[i] = (q[i] + h * dq[i]) + h2_6 * ((a[0, i] + a[1, i]) + a[2, i])
            dq[i] = dq[i] + sixth * ((a[0, i] + 2.0 * (a[1, i] + a[2, i])) + a[3, i])
    return q, dq
