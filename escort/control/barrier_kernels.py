"""Compiled kernels of the collision barriers' rows (escort.compiled; issue 13 and 15).

The same mathematics as :mod:`escort.control.barriers`, which stays the reference: one loop
over the P contacts instead of some forty numpy calls on (P, 3) arrays.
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
def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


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
    for p in range(P):
        k = capsule[p]
        VA = np.zeros(12)  # [v_O; omega; A_lin; A_ang] of capsule k's body
        for j in range(nq):
            s = support[j, k]
            if s != 0.0:
                for i in range(12):
                    VA[i] += JdJ[i, j] * dq[j] * s
        cp = point[p] + radius[p] * n[p]
        c[p] = cp
        cxn = _cross(cp, n[p])
        for j in range(nq):
            if support[j, k] != 0.0:
                acc = 0.0
                for i in range(3):
                    acc += n[p, i] * JdJ[i, j] + cxn[i] * JdJ[3 + i, j]
                row[p, j] = acc * support[j, k]
        w = VA[3:6]
        vc = VA[:3] + _cross(w, cp)
        v_c[p] = vc
        omega[p] = w
        wv = _cross(w, vc)
        b = 0.0
        for i in range(3):
            b += n[p, i] * VA[6 + i] + cxn[i] * VA[9 + i]
        bias[p] = b + (n[p, 0] * wv[0] + n[p, 1] * wv[1] + n[p, 2] * wv[2])
    return row, bias, c, v_c, omega


@kernel
def _axis(segment: np.ndarray, c: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The unit axis of ``segment`` (2, 3) where witness ``c`` slides along it, else zero
    (``barriers.axis_witness`` for one witness)."""
    axis = segment[1] - segment[0]
    length = math.sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2])
    u = axis / (length if length > AT_END else 1.0)
    tau = u[0] * (c[0] - segment[0, 0]) + u[1] * (c[1] - segment[0, 1])
    tau += u[2] * (c[2] - segment[0, 2])
    if length > AT_END and tau > AT_END and tau < length - AT_END:
        return u
    return np.zeros(3)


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
    slide (its bodies are capsules, not the tool point)."""
    P = n.shape[0]
    out = np.zeros(P)
    for p in range(P):
        if not known[p]:
            continue
        gap = c1[p] - c2[p]
        D = math.sqrt(gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2])
        if not D > AT_END:
            continue
        u1 = _axis(seg1[p], c1[p]) if slides1 else np.zeros(3)
        u2 = _axis(seg2[p], c2[p])
        v12 = v1[p] - v2[p]
        w = D * n[p]
        w1u1, w2u2 = _cross(w1[p], u1), _cross(w2[p], u2)
        r1 = (w1u1[0] * w[0] + w1u1[1] * w[1] + w1u1[2] * w[2]) + (
            u1[0] * v12[0] + u1[1] * v12[1] + u1[2] * v12[2]
        )
        r2 = (w2u2[0] * w[0] + w2u2[1] * w[1] + w2u2[2] * w[2]) + (
            u2[0] * v12[0] + u2[1] * v12[1] + u2[2] * v12[2]
        )
        s1 = (u1[0] * u1[0] + u1[1] * u1[1] + u1[2] * u1[2]) > 0.5
        s2 = (u2[0] * u2[0] + u2[1] * u2[1] + u2[2] * u2[2]) > 0.5
        cu = u1[0] * u2[0] + u1[1] * u2[1] + u1[2] * u2[2]
        gap2 = 1.0 - cu * cu
        if s1 and s2 and gap2 > PARALLEL:
            tau1 = (cu * r2 - r1) / gap2
            tau2 = cu * tau1 + r2
        else:
            tau1 = -r1 if (s1 and not s2) else 0.0
            tau2 = r2 if (s2 and not s1) else 0.0
        w_dot = v12 + u1 * tau1 - u2 * tau2
        nw = n[p, 0] * w_dot[0] + n[p, 1] * w_dot[1] + n[p, 2] * w_dot[2]
        across = w_dot - n[p] * nw
        sq = across[0] * across[0] + across[1] * across[1] + across[2] * across[2]
        t1 = n[p, 0] * w1u1[0] + n[p, 1] * w1u1[1] + n[p, 2] * w1u1[2]
        t2 = n[p, 0] * w2u2[0] + n[p, 1] * w2u2[1] + n[p, 2] * w2u2[2]
        out[p] = sq / D + 2.0 * tau1 * t1 - 2.0 * tau2 * t2
    return out


#: what the other body of a contact is, for :func:`other_body_terms`
OTHER_OBSTACLE, OTHER_LEADER, OTHER_SELF_A, OTHER_SELF_B = 0, 1, 2, 3


@kernel
def _axis_obstacle(
    other: np.ndarray,
    n: np.ndarray,
    radius: float,
    ends: np.ndarray,
    R: np.ndarray,
    x: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    c2: np.ndarray,
    v2: np.ndarray,
    w2: np.ndarray,
    seg2: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """Write a sphere's or capsule obstacle's axis witness c2 under its surface witness
    ``other``, its material velocity v2, angular velocity w2 and world axis seg2 (2, 3);
    return the turning obstacle's surface-to-axis witness correction [m/s^2]
    radius ((n^T omega)^2 - |omega|^2) (``CollisionBarriers._sliding``)."""
    c = other - radius * n
    c2[:] = c
    v2[:] = v + _cross(w, c - x)
    w2[:] = w
    for e in range(2):
        for i in range(3):
            seg2[e, i] = ends[e, 0] * R[i, 0] + ends[e, 1] * R[i, 1] + ends[e, 2] * R[i, 2] + x[i]
    ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    if ww == 0.0:
        return 0.0
    wn = n[0] * w[0] + n[1] * w[1] + n[2] * w[2]
    return radius * (wn * wn - ww)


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
        kind = other_kind[p]
        other = point[p] - d[p] * n[p]
        if kind == OTHER_OBSTACLE:
            j = other_index[p]
            x, v, w, a, dw = (
                ob_state[j, 0],
                ob_state[j, 1],
                ob_state[j, 2],
                ob_state[j, 3],
                ob_state[j, 4],
            )
            if ob_moving[j]:
                r = other - x
                acc = a + _cross(dw, r) + _cross(w, _cross(w, r))
                out[p] = -(n[p, 0] * acc[0] + n[p, 1] * acc[1] + n[p, 2] * acc[2])
            if witness_sliding and ob_axis[j]:
                corr[p] = _axis_obstacle(
                    other,
                    n[p],
                    ob_radius[j],
                    ob_ends[j],
                    ob_R[j],
                    x,
                    v,
                    w,
                    c2[p],
                    v2[p],
                    w2[p],
                    seg2[p],
                )
                known[p] = True
        elif kind == OTHER_LEADER:
            lk = other_index[p]
            c = other - radii_l[lk] * n[p]
            w = VL[3:, lk]
            vc = VL[:3, lk] + _cross(w, c)
            acc = AL[:3, lk] + _cross(AL[3:, lk], c) + _cross(w, vc)
            out[p] = -(n[p, 0] * acc[0] + n[p, 1] * acc[1] + n[p, 2] * acc[2])
            if witness_sliding:
                c2[p] = c
                w2[p] = w
                v2[p] = vc
                seg2[p] = caps_l[lk]
                known[p] = True
        elif kind == OTHER_SELF_A and witness_sliding:
            b = other_index[p]
            c2[p], v2[p], w2[p] = c1[b], v1[b], w1[b]
            seg2[p] = seg1[b]
            known[p] = True
    if witness_sliding:
        slide = sliding(n, c1, v1, w1, seg1, slides1, c2, v2, w2, seg2, known)
        for p in range(P):
            out[p] += corr[p] + slide[p]
    return out
