"""Compiled kernels of the collision barriers' rows (escort.compiled; issue 13 and 15).

The same mathematics as :mod:`escort.control.barriers`, which stays the reference: one loop
over the P contacts instead of some forty numpy calls on (P, 3) arrays. Written in scalar
components, without array expressions or sub-array views: numba compiles those several times
slower (the four kernels: 9 s of cold compile with them, under 3 s without).
:class:`~escort.control.barriers.CollisionBarriers` calls them when it is built on the
compiled path; tests/control/test_barrier_kernels.py holds both paths to 1e-10.
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel

#: Below this 1 - (u_1^T u_2)^2 two sliding axes count as parallel (their closest points are
#: not unique): neither witness is taken to slide.
PARALLEL = 1e-9

#: A witness closer than this [m] to its segment's end is at the end (it does not slide).
AT_END = 1e-9


@kernel
def follower_rows(
    n: np.ndarray,
    point: np.ndarray,
    radius: np.ndarray,
    capsule: np.ndarray,
    JdJ: np.ndarray,
    dq: np.ndarray,
    support: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """(row (P, nq), bias (P,), c, v_c, omega (P, 3)) of the follower's axis points
    (``CollisionBarriers._follower_rows``, whole robot): ``n`` (P, 3) normals, ``point``
    (P, 3) the follower's surface witnesses, ``radius`` (P,) their capsules' radii,
    ``capsule`` (P,) their indices, ``JdJ`` (12, nq) [J; dJ] in world axes at the world
    origin, ``dq`` (nq,), ``support`` (nq, K) 1 where a joint carries a capsule."""
    P, nq = n.shape[0], dq.shape[0]
    row = np.zeros((P, nq))
    bias = np.empty(P)
    c = np.empty((P, 3))
    v_c = np.empty((P, 3))
    omega = np.empty((P, 3))
    VA = np.empty(12)  # [v_O; omega; A_lin; A_ang] of a capsule's body
    for p in range(P):
        k = capsule[p]
        VA[:] = 0.0
        for j in range(nq):
            s = support[j, k]
            if s != 0.0:
                for i in range(12):
                    VA[i] += JdJ[i, j] * dq[j] * s
        n0, n1, n2 = n[p, 0], n[p, 1], n[p, 2]
        c0 = point[p, 0] + radius[p] * n0
        c1 = point[p, 1] + radius[p] * n1
        c2 = point[p, 2] + radius[p] * n2
        x0, x1, x2 = c1 * n2 - c2 * n1, c2 * n0 - c0 * n2, c0 * n1 - c1 * n0  # c x n
        for j in range(nq):
            if support[j, k] != 0.0:
                acc = n0 * JdJ[0, j] + n1 * JdJ[1, j] + n2 * JdJ[2, j]
                acc += x0 * JdJ[3, j] + x1 * JdJ[4, j] + x2 * JdJ[5, j]
                row[p, j] = acc * support[j, k]
        w0, w1, w2 = VA[3], VA[4], VA[5]
        v0 = VA[0] + (w1 * c2 - w2 * c1)
        v1 = VA[1] + (w2 * c0 - w0 * c2)
        v2 = VA[2] + (w0 * c1 - w1 * c0)
        b = n0 * VA[6] + n1 * VA[7] + n2 * VA[8] + x0 * VA[9] + x1 * VA[10] + x2 * VA[11]
        b += n0 * (w1 * v2 - w2 * v1) + n1 * (w2 * v0 - w0 * v2) + n2 * (w0 * v1 - w1 * v0)
        bias[p] = b
        c[p, 0], c[p, 1], c[p, 2] = c0, c1, c2
        v_c[p, 0], v_c[p, 1], v_c[p, 2] = v0, v1, v2
        omega[p, 0], omega[p, 1], omega[p, 2] = w0, w1, w2
    return row, bias, c, v_c, omega


@kernel
def _axis(
    seg: np.ndarray, p: int, c0: float, c1: float, c2: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """The unit axis of segment ``seg[p]`` (2, 3) where witness (c0, c1, c2) slides along
    it, else zero (``barriers.axis_witness`` for one witness)."""
    a0 = seg[p, 1, 0] - seg[p, 0, 0]
    a1 = seg[p, 1, 1] - seg[p, 0, 1]
    a2 = seg[p, 1, 2] - seg[p, 0, 2]
    length = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    scale = length if length > AT_END else 1.0
    u0, u1, u2 = a0 / scale, a1 / scale, a2 / scale
    tau = u0 * (c0 - seg[p, 0, 0]) + u1 * (c1 - seg[p, 0, 1]) + u2 * (c2 - seg[p, 0, 2])
    if length > AT_END and tau > AT_END and tau < length - AT_END:
        return u0, u1, u2
    return 0.0, 0.0, 0.0


@kernel
def sliding(
    n: np.ndarray,
    c1: np.ndarray,
    v1: np.ndarray,
    w1: np.ndarray,
    seg1: np.ndarray,
    slides1: bool,
    c2: np.ndarray,
    v2: np.ndarray,
    w2: np.ndarray,
    seg2: np.ndarray,
    known: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """(P,) [m/s^2] the witnesses' sliding terms (``barriers.sliding_terms``) of the contacts
    ``known`` whose axis witnesses c1, c2 are more than AT_END apart, zero elsewhere: ``n``
    (P, 3) normals from body 2 to body 1, ``c*``, ``v*``, ``w*`` (P, 3) the witnesses, their
    material velocities and their bodies' angular velocities, ``seg*`` (P, 2, 3) the axes
    they lie on (a zero-length one: a point), ``slides1`` whether the follower's witness may
    slide (its bodies are capsules, not the tool point). Scalar code: array expressions
    would cost numba several times the compile time."""
    P = n.shape[0]
    out = np.zeros(P)
    for p in range(P):
        if not known[p]:
            continue
        g0, g1, g2 = c1[p, 0] - c2[p, 0], c1[p, 1] - c2[p, 1], c1[p, 2] - c2[p, 2]
        D = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if not D > AT_END:
            continue
        a0, a1, a2 = 0.0, 0.0, 0.0  # u1
        if slides1:
            a0, a1, a2 = _axis(seg1, p, c1[p, 0], c1[p, 1], c1[p, 2])
        b0, b1, b2 = _axis(seg2, p, c2[p, 0], c2[p, 1], c2[p, 2])  # u2
        n0, n1, n2 = n[p, 0], n[p, 1], n[p, 2]
        r0, r1_, r2_ = v1[p, 0] - v2[p, 0], v1[p, 1] - v2[p, 1], v1[p, 2] - v2[p, 2]  # v12
        x0, x1, x2 = D * n0, D * n1, D * n2
        o0, o1, o2 = w1[p, 0], w1[p, 1], w1[p, 2]
        e0, e1, e2 = o1 * a2 - o2 * a1, o2 * a0 - o0 * a2, o0 * a1 - o1 * a0  # w1 x u1
        o0, o1, o2 = w2[p, 0], w2[p, 1], w2[p, 2]
        f0, f1, f2 = o1 * b2 - o2 * b1, o2 * b0 - o0 * b2, o0 * b1 - o1 * b0  # w2 x u2
        rho1 = (e0 * x0 + e1 * x1 + e2 * x2) + (a0 * r0 + a1 * r1_ + a2 * r2_)
        rho2 = (f0 * x0 + f1 * x1 + f2 * x2) + (b0 * r0 + b1 * r1_ + b2 * r2_)
        s1 = (a0 * a0 + a1 * a1 + a2 * a2) > 0.5
        s2 = (b0 * b0 + b1 * b1 + b2 * b2) > 0.5
        cu = a0 * b0 + a1 * b1 + a2 * b2
        gap = 1.0 - cu * cu
        if s1 and s2 and gap > PARALLEL:
            tau1 = (cu * rho2 - rho1) / gap
            tau2 = cu * tau1 + rho2
        else:
            tau1 = -rho1 if (s1 and not s2) else 0.0
            tau2 = rho2 if (s2 and not s1) else 0.0
        d0 = r0 + a0 * tau1 - b0 * tau2  # the witnesses' relative velocity w'
        d1 = r1_ + a1 * tau1 - b1 * tau2
        d2 = r2_ + a2 * tau1 - b2 * tau2
        nw = n0 * d0 + n1 * d1 + n2 * d2
        q0, q1, q2 = d0 - n0 * nw, d1 - n1 * nw, d2 - n2 * nw
        t1 = n0 * e0 + n1 * e1 + n2 * e2
        t2 = n0 * f0 + n1 * f1 + n2 * f2
        out[p] = (q0 * q0 + q1 * q1 + q2 * q2) / D + 2.0 * tau1 * t1 - 2.0 * tau2 * t2
    return out


#: what the other body of a contact is, for :func:`other_body_terms`
OTHER_OBSTACLE, OTHER_LEADER, OTHER_SELF_A, OTHER_SELF_B = 0, 1, 2, 3


@kernel
def _obstacle(
    p: int,
    j: int,
    n: np.ndarray,
    o: tuple[float, float, float],
    moving: bool,
    axis: bool,
    radius: float,
    ob_ends: np.ndarray,
    ob_R: np.ndarray,
    ob_state: np.ndarray,
    c2: np.ndarray,
    v2: np.ndarray,
    w2: np.ndarray,
    seg2: np.ndarray,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Contact p against obstacle column j, whose surface witness is ``o``, state
    ``ob_state[j]`` (5, 3) = [x, v, omega, a, domega] and rotation ``ob_R[j]``: (-n^T a_o for
    a moving one, the turning sphere's or capsule's surface-to-axis witness correction
    radius ((n^T omega)^2 - |omega|^2)); for an ``axis`` obstacle (sliding on) writes its
    axis witness c2[p], that point's velocity v2[p], its angular velocity w2[p] and its
    world axis seg2[p]."""
    n0, n1, n2 = n[p, 0], n[p, 1], n[p, 2]
    x0, x1, x2 = ob_state[j, 0, 0], ob_state[j, 0, 1], ob_state[j, 0, 2]
    w0, w1, w2_ = ob_state[j, 2, 0], ob_state[j, 2, 1], ob_state[j, 2, 2]
    minus_acc, corr = 0.0, 0.0
    if moving:  # a + dw x r + w x (w x r), r = o - x
        r0, r1, r2 = o[0] - x0, o[1] - x1, o[2] - x2
        d0, d1, d2 = ob_state[j, 4, 0], ob_state[j, 4, 1], ob_state[j, 4, 2]
        k0, k1, k2 = w1 * r2 - w2_ * r1, w2_ * r0 - w0 * r2, w0 * r1 - w1 * r0  # w x r
        acc0 = ob_state[j, 3, 0] + (d1 * r2 - d2 * r1) + (w1 * k2 - w2_ * k1)
        acc1 = ob_state[j, 3, 1] + (d2 * r0 - d0 * r2) + (w2_ * k0 - w0 * k2)
        acc2 = ob_state[j, 3, 2] + (d0 * r1 - d1 * r0) + (w0 * k1 - w1 * k0)
        minus_acc = -(n0 * acc0 + n1 * acc1 + n2 * acc2)
    if axis:
        a0, a1, a2 = o[0] - radius * n0, o[1] - radius * n1, o[2] - radius * n2
        c2[p, 0], c2[p, 1], c2[p, 2] = a0, a1, a2
        r0, r1, r2 = a0 - x0, a1 - x1, a2 - x2
        v2[p, 0] = ob_state[j, 1, 0] + (w1 * r2 - w2_ * r1)
        v2[p, 1] = ob_state[j, 1, 1] + (w2_ * r0 - w0 * r2)
        v2[p, 2] = ob_state[j, 1, 2] + (w0 * r1 - w1 * r0)
        w2[p, 0], w2[p, 1], w2[p, 2] = w0, w1, w2_
        for e in range(2):
            for i in range(3):
                seg2[p, e, i] = (
                    ob_ends[j, e, 0] * ob_R[j, i, 0]
                    + ob_ends[j, e, 1] * ob_R[j, i, 1]
                    + ob_ends[j, e, 2] * ob_R[j, i, 2]
                    + ob_state[j, 0, i]
                )
        ww = w0 * w0 + w1 * w1 + w2_ * w2_
        if ww != 0.0:
            wn = n0 * w0 + n1 * w1 + n2 * w2_
            corr = radius * (wn * wn - ww)
    return minus_acc, corr


@kernel
def _leader(
    p: int,
    lk: int,
    n: np.ndarray,
    o: tuple[float, float, float],
    radius: float,
    VL: np.ndarray,
    AL: np.ndarray,
    c2: np.ndarray,
    v2: np.ndarray,
    w2: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """Contact p against leader capsule lk, whose surface witness is ``o``: -n^T a_c of its
    axis point c (the classical acceleration A_lin + A_ang x c + omega x v_c); writes c,
    v_c and omega into c2[p], v2[p], w2[p]."""
    n0, n1, n2 = n[p, 0], n[p, 1], n[p, 2]
    a0, a1, a2 = o[0] - radius * n0, o[1] - radius * n1, o[2] - radius * n2
    w0, w1, w2_ = VL[3, lk], VL[4, lk], VL[5, lk]
    v0 = VL[0, lk] + (w1 * a2 - w2_ * a1)
    v1 = VL[1, lk] + (w2_ * a0 - w0 * a2)
    v2_ = VL[2, lk] + (w0 * a1 - w1 * a0)
    d0, d1, d2 = AL[3, lk], AL[4, lk], AL[5, lk]
    acc0 = AL[0, lk] + (d1 * a2 - d2 * a1) + (w1 * v2_ - w2_ * v1)
    acc1 = AL[1, lk] + (d2 * a0 - d0 * a2) + (w2_ * v0 - w0 * v2_)
    acc2 = AL[2, lk] + (d0 * a1 - d1 * a0) + (w0 * v1 - w1 * v0)
    c2[p, 0], c2[p, 1], c2[p, 2] = a0, a1, a2
    v2[p, 0], v2[p, 1], v2[p, 2] = v0, v1, v2_
    w2[p, 0], w2[p, 1], w2[p, 2] = w0, w1, w2_
    return -(n0 * acc0 + n1 * acc1 + n2 * acc2)


@kernel
def other_body_terms(
    n: np.ndarray,
    d: np.ndarray,
    point: np.ndarray,
    c1: np.ndarray,
    v1: np.ndarray,
    w1: np.ndarray,
    seg1: np.ndarray,
    slides1: bool,
    witness_sliding: bool,
    other_kind: np.ndarray,
    other_index: np.ndarray,
    ob_moving: np.ndarray,
    ob_axis: np.ndarray,
    ob_radius: np.ndarray,
    ob_ends: np.ndarray,
    ob_R: np.ndarray,
    ob_state: np.ndarray,
    VL: np.ndarray,
    AL: np.ndarray,
    caps_l: np.ndarray,
    radii_l: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """(P,) [m/s^2] added to the follower's biases: minus the other bodies' witness
    accelerations along the normal (``CollisionBarriers._other_normal_accelerations``) plus
    the witnesses' sliding (``CollisionBarriers._sliding``).

    Per contact: ``n``, ``d``, ``point`` the sensing layer's normal, distance and follower
    witness; ``c1``, ``v1``, ``w1``, ``seg1`` the follower's axis point, its velocity, its
    body's angular velocity and its capsule's axis (:func:`follower_rows`); ``other_kind``
    one of OTHER_*, ``other_index`` the obstacle's column, the leader capsule, or for a self
    pair's a side its b side's contact. Per obstacle column (M): ``ob_moving``, ``ob_axis``
    (a sphere's centre or a capsule's axis lies under its surface), ``ob_radius``,
    ``ob_ends`` (M, 2, 3) that axis in the shape frame, and this step's state ``ob_R``
    (M, 3, 3) and ``ob_state`` (M, 5, 3) = [x, v, omega, a, domega] (read only where a
    contact has the column). The leader's capsules: twists ``VL`` and spatial accelerations
    ``AL`` (6, Kl) (:func:`~escort.control.barriers.body_motion`), axes ``caps_l`` (Kl, 2, 3)
    and radii ``radii_l``."""
    P = n.shape[0]
    out = np.zeros(P)
    corr = np.zeros(P)  # a turning axis obstacle: surface witness -> axis witness
    c2 = np.zeros((P, 3))
    v2 = np.zeros((P, 3))
    w2 = np.zeros((P, 3))
    seg2 = np.zeros((P, 2, 3))
    known = np.zeros(P, dtype=np.bool_)
    for p in range(P):
        kind, i = other_kind[p], other_index[p]
        o = (  # the other body's surface witness
            point[p, 0] - d[p] * n[p, 0],
            point[p, 1] - d[p] * n[p, 1],
            point[p, 2] - d[p] * n[p, 2],
        )
        if kind == OTHER_OBSTACLE:
            axis = witness_sliding and ob_axis[i]
            out[p], corr[p] = _obstacle(
                p, i, n, o, ob_moving[i], axis, ob_radius[i], ob_ends, ob_R, ob_state,
                c2, v2, w2, seg2,
            )  # fmt: skip
            known[p] = axis
        elif kind == OTHER_LEADER:
            out[p] = _leader(p, i, n, o, radii_l[i], VL, AL, c2, v2, w2)
            if witness_sliding:
                for e in range(2):
                    for k in range(3):
                        seg2[p, e, k] = caps_l[i, e, k]
                known[p] = True
        elif kind == OTHER_SELF_A and witness_sliding:
            for k in range(3):
                c2[p, k], v2[p, k], w2[p, k] = c1[i, k], v1[i, k], w1[i, k]
                seg2[p, 0, k], seg2[p, 1, k] = seg1[i, 0, k], seg1[i, 1, k]
            known[p] = True
    if witness_sliding:
        slide = sliding(n, c1, v1, w1, seg1, slides1, c2, v2, w2, seg2, known)
        for p in range(P):
            out[p] += corr[p] + slide[p]
    return out
