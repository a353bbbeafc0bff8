"""The follower's link sensing as numba kernels (the fast path): capsule velocities, the
leader-link and self pairs by closed-form segment distances, and the step's block and
contacts in one pass.

**Distances.** Every pair that :class:`~escort.sensing.coal_pairs.CoalPairs` measures when
it holds no environment obstacle is a capsule against a capsule (the follower's, the
leader's) or, for end-effector-only avoidance, the tool sphere against a leader capsule. coal
computes both in closed form: ``ShapeShapeDistance<Capsule, Capsule>``, the closest points
of two segments as in Ericson's *Real-Time Collision Detection* 5.1.9 with its own
degenerate-segment and parallel branches, and ``sphereCapsuleDistance``, the closest point
of a segment to the centre. :func:`capsule_pair` is the first, branch for branch, on the
capsules' segments as :class:`~escort.robots.model.Kinematics` gives them (coal places the
same segments from the joint placements: they agree to rounding), followed by what
:meth:`CoalPairs._witnesses` makes of coal's result (the witness difference as the normal
when separated, coal's normal reversed when touching or penetrating). The tool sphere is
the capsule of a segment of zero length: its degenerate branch is the second formula (the
centre's closest point on the other segment, clamped), equal to rounding, except for the
normal of a centre on the other axis, which neither defines (coal picks (1, 0, 0)).

**Rates** are the reference's: the velocities of the points of the two axes under the
witnesses, from the end points' velocities, along the normal. Sign conventions:
:mod:`escort.sensing.contacts`.
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import helper, kernel

#: coal's threshold on squared segment lengths and on the parallel determinant.
COAL_EPSILON = np.finfo(float).eps * 100
#: Keys of self contacts (escort.sensing.coal_pairs.SELF_KEY, SELF_OTHER_SIDE).
SELF_KEY, SELF_OTHER_SIDE = 10**6, 10**5


@kernel
def capsule_velocities(
    Jj: np.ndarray, dq: np.ndarray, support: np.ndarray, capsules: np.ndarray, K: int
) -> np.ndarray:
    """(K, 2, 3) [m/s] velocities of the first K capsules' end points
    (Kinematics.capsule_velocities): each capsule moves with the twist [v_O; omega] = sum of
    its supporting joint Jacobian columns times dq (world axes, at the world origin); an end
    point p at v_O + omega x p."""
    nq = support.shape[1]
    out = np.empty((K, 2, 3))
    tw = np.empty(6)
    for k in range(K):
        for i in range(6):
            s = 0.0
            for j in range(nq):
                if support[k, j]:
                    s += Jj[i, j] * dq[j]
            tw[i] = s
        for e in range(2):
            x, y, z = capsules[k, e, 0], capsules[k, e, 1], capsules[k, e, 2]
            out[k, e, 0] = tw[0] + (tw[4] * z - tw[5] * y)
            out[k, e, 1] = tw[1] + (tw[5] * x - tw[3] * z)
            out[k, e, 2] = tw[2] + (tw[3] * y - tw[4] * x)
    return out


@kernel
def segments(
    Jj: np.ndarray, dq: np.ndarray, support: np.ndarray, capsules: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """FollowerBodies.segments of the whole robot: a contiguous copy of the capsules
    (K, 2, 3) [m] and their end points' velocities [m/s] (:func:`capsule_velocities`)."""
    K = capsules.shape[0]
    seg = np.empty((K, 2, 3))
    for k in range(K):
        for e in range(2):
            for i in range(3):
                seg[k, e, i] = capsules[k, e, i]
    return seg, capsule_velocities(Jj, dq, support, capsules, K)


@helper
def _clamped(num: float, den: float) -> float:
    """coal's clamped_linear parameter: num / den within [0, 1] (0 and 1 exactly at and past
    the ends)."""
    if num <= 0.0:
        return 0.0
    if num >= den:
        return 1.0
    return num / den


@helper
def _at(a: np.ndarray, b: np.ndarray, s: float, out: np.ndarray) -> None:
    """out = a + s (b - a), with coal's exact end points a + d for s = 1 and a for s = 0."""
    for i in range(3):
        if s == 0.0:
            out[i] = a[i]
        elif s == 1.0:
            out[i] = a[i] + (b[i] - a[i])
        else:
            out[i] = a[i] + s * (b[i] - a[i])


@kernel
def capsule_pair(
    s1: np.ndarray, r1: float, s2: np.ndarray, r2: float, w1: np.ndarray, w2: np.ndarray
) -> tuple[float, float, float, float]:
    """coal's capsule-capsule distance of segments ``s1``, ``s2`` (2, 3) with radii r1, r2:
    returns (distance [m], coal's normal from 1 to 2 as three floats) and leaves the
    witnesses on the two surfaces in ``w1``, ``w2``. Segment i runs from p_i = s_i[0] along
    d_i = s_i[1] - s_i[0]."""
    a = b = c = e = f = 0.0
    for i in range(3):
        d1 = s1[1, i] - s1[0, i]
        d2 = s2[1, i] - s2[0, i]
        r = s1[0, i] - s2[0, i]
        a += d1 * d1
        b += d1 * d2
        c += d1 * r
        e += d2 * d2
        f += d2 * r
    s_ = 0.0
    t_ = 0.0
    if a <= COAL_EPSILON:
        t_ = 0.0 if e <= COAL_EPSILON else _clamped(f, e)
    elif e <= COAL_EPSILON:
        s_ = _clamped(-c, a)
    else:
        denom = max(a * e - b * b, 0.0)
        if denom > COAL_EPSILON:
            s = _clamped(b * f - c * e, denom)
            t = b * s + f
        else:
            s = 0.0
            t = f
        if t <= 0.0:
            s_ = _clamped(-c, a)
        elif t >= e:
            s_ = _clamped(b - c, a)
            t_ = 1.0
        else:
            s_ = s
            t_ = t / e
    _at(s1[0], s1[1], s_, w1)
    _at(s2[0], s2[1], t_, w2)
    g0, g1, g2 = w2[0] - w1[0], w2[1] - w1[1], w2[2] - w1[2]
    sq = g0 * g0 + g1 * g1 + g2 * g2
    norm = math.sqrt(sq)
    distance = norm - (r1 + r2)
    if sq > 0.0:
        g0, g1, g2 = g0 / norm, g1 / norm, g2 / norm
    w1[0], w1[1], w1[2] = w1[0] + r1 * g0, w1[1] + r1 * g1, w1[2] + r1 * g2
    w2[0], w2[1], w2[2] = w2[0] - r2 * g0, w2[1] - r2 * g1, w2[2] - r2 * g2
    return distance, g0, g1, g2


@kernel
def _witness_normal(
    d: float, w1: np.ndarray, w2: np.ndarray, c0: float, c1: float, c2: float, n: np.ndarray
) -> None:
    """CoalPairs._witnesses' normal from the other body to the robot's: the unit witness
    difference when separated, coal's normal (c0, c1, c2) reversed otherwise."""
    g0, g1, g2 = w1[0] - w2[0], w1[1] - w2[1], w1[2] - w2[2]
    length = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if d > 1e-9 and length > 1e-12:
        n[0], n[1], n[2] = g0 / length, g1 / length, g2 / length
    else:
        n[0], n[1], n[2] = -c0, -c1, -c2


@kernel
def _axis_velocity(
    seg: np.ndarray,
    vel: np.ndarray,
    surface_point: np.ndarray,
    sign: float,
    normal: np.ndarray,
    radius: float,
) -> tuple[float, float, float]:
    """Velocity of the point of segment ``seg`` (2, 3) under ``surface_point`` (the closest
    point of the axis to it, found from the surface point moved by the radius along
    ``sign`` ``normal``), from the end points' velocities ``vel`` (2, 3)
    (coal_pairs._axis_velocity)."""
    a = seg[0]
    u0, u1, u2 = seg[1, 0] - a[0], seg[1, 1] - a[1], seg[1, 2] - a[2]
    uu = u0 * u0 + u1 * u1 + u2 * u2
    s = 0.0
    if uu > 1e-24:
        x0 = surface_point[0] + radius * (sign * normal[0]) - a[0]
        x1 = surface_point[1] + radius * (sign * normal[1]) - a[1]
        x2 = surface_point[2] + radius * (sign * normal[2]) - a[2]
        s = min(max((x0 * u0 + x1 * u1 + x2 * u2) / uu, 0.0), 1.0)
    return (
        vel[0, 0] + s * (vel[1, 0] - vel[0, 0]),
        vel[0, 1] + s * (vel[1, 1] - vel[0, 1]),
        vel[0, 2] + s * (vel[1, 2] - vel[0, 2]),
    )


@kernel
def _rate(
    seg1: np.ndarray,
    vel1: np.ndarray,
    r1: float,
    w1: np.ndarray,
    seg2: np.ndarray,
    vel2: np.ndarray,
    r2: float,
    w2: np.ndarray,
    n: np.ndarray,
) -> float:
    """d_dot = (v_1 - v_2) . n of a pair of axis points under the witnesses w1, w2."""
    a0, a1, a2 = _axis_velocity(seg1, vel1, w1, 1.0, n, r1)
    b0, b1, b2 = _axis_velocity(seg2, vel2, w2, -1.0, n, r2)
    return (a0 - b0) * n[0] + (a1 - b1) * n[1] + (a2 - b2) * n[2]


@kernel
def measure_pairs(
    seg: np.ndarray,
    vel: np.ndarray,
    radii: np.ndarray,
    pairs: np.ndarray,
    sensing_range: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The pairs (P, 2) of bodies i, j of ``seg``, ``vel`` (N, 2, 3) with ``radii`` (N,):
    (distance (P,) [m], normal from j to i (P, 3), witness on i (P, 3), witness on j (P, 3),
    rate (P,) [m/s]). Witnesses, normals and rates of pairs beyond the sensing range are left
    zero, as CoalPairs reads back only the near ones. The tool sphere is a segment of zero
    length (module docstring)."""
    P = pairs.shape[0]
    distance = np.empty(P)
    normal = np.zeros((P, 3))
    w1 = np.zeros((P, 3))
    w2 = np.zeros((P, 3))
    rate = np.zeros(P)
    for p in range(P):
        i, j = pairs[p, 0], pairs[p, 1]
        d, c0, c1, c2 = capsule_pair(seg[i], radii[i], seg[j], radii[j], w1[p], w2[p])
        distance[p] = d
        if not d <= sensing_range:
            for k in range(3):
                w1[p, k] = 0.0
                w2[p, k] = 0.0
            continue
        _witness_normal(d, w1[p], w2[p], c0, c1, c2, normal[p])
        rate[p] = _rate(seg[i], vel[i], radii[i], w1[p], seg[j], vel[j], radii[j], w2[p], normal[p])
    return distance, normal, w1, w2, rate


@kernel
def _bodies(
    seg: np.ndarray,
    vel: np.ndarray,
    radii: np.ndarray,
    caps_l: np.ndarray,
    Jj_l: np.ndarray,
    dq_l: np.ndarray,
    support_l: np.ndarray,
    radii_l: np.ndarray,
    n_leader: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The follower's K bodies, then the leader's first ``n_leader`` capsules (moving with
    the leader's world joint Jacobian ``Jj_l`` and ``dq_l``), as one contiguous set of
    segments, end-point velocities and radii: the bodies of :func:`measure_pairs`."""
    K, Kl = seg.shape[0], n_leader
    all_seg = np.empty((K + Kl, 2, 3))
    all_vel = np.empty((K + Kl, 2, 3))
    all_radii = np.empty(K + Kl)
    vel_l = capsule_velocities(Jj_l, dq_l, support_l, caps_l, Kl)
    for b in range(K + Kl):
        all_radii[b] = radii[b] if b < K else radii_l[b - K]
        for e in range(2):
            for i in range(3):
                all_seg[b, e, i] = seg[b, e, i] if b < K else caps_l[b - K, e, i]
                all_vel[b, e, i] = vel[b, e, i] if b < K else vel_l[b - K, e, i]
    return all_seg, all_vel, all_radii


@helper
def _self_contacts(
    pairs: np.ndarray,
    first: int,
    distance: np.ndarray,
    normal: np.ndarray,
    w1: np.ndarray,
    w2: np.ndarray,
    rate: np.ndarray,
    sensing_range: float,
    c_distance: np.ndarray,
    c_d_dot: np.ndarray,
    c_normal: np.ndarray,
    c_point: np.ndarray,
    c_capsule: np.ndarray,
    c_key: np.ndarray,
    start: int,
    near: int,
) -> None:
    """The self pairs (pairs[first:], measured) within the sensing range as contacts from
    row ``start`` on, two per pair (CoalPairs._self_contacts): the first capsules' ``near``
    rows, then the second capsules' with the opposite normals."""
    m = start
    for p in range(first, pairs.shape[0]):
        if not distance[p] <= sensing_range:
            continue
        a, b = pairs[p, 0], pairs[p, 1]
        for side in range(2):
            row = m + side * near
            c_distance[row] = distance[p]
            c_d_dot[row] = rate[p]
            for k in range(3):
                c_normal[row, k] = normal[p, k] if side == 0 else -normal[p, k]
                c_point[row, k] = w1[p, k] if side == 0 else w2[p, k]
            c_capsule[row] = a if side == 0 else b
            c_key[row] = SELF_KEY + a * 100 + b + (SELF_OTHER_SIDE if side else 0)
        m += 1


@helper
def _leader_columns(
    K: int,
    Kl: int,
    col0: int,
    distance: np.ndarray,
    normal: np.ndarray,
    w1: np.ndarray,
    w2: np.ndarray,
    rate: np.ndarray,
    b_distance: np.ndarray,
    b_d_dot: np.ndarray,
    b_normal: np.ndarray,
    b_robot: np.ndarray,
    b_other: np.ndarray,
    sensing_range: float,
) -> None:
    """The measured (body, leader capsule) pairs, the first K Kl (row-major), into columns
    col0.. of the dense block (CoalPairs._other_bodies: +inf and zeros beyond the range)."""
    for b in range(K):
        for k in range(Kl):
            p, col = b * Kl + k, col0 + k
            near = distance[p] <= sensing_range
            b_distance[b, col] = distance[p] if near else np.inf
            b_d_dot[b, col] = rate[p]
            for i in range(3):
                b_normal[b, col, i] = normal[p, i]
                b_robot[b, col, i] = w1[p, i]
                b_other[b, col, i] = w2[p, i]


@kernel
def measure_links(
    seg: np.ndarray,
    vel: np.ndarray,
    radii: np.ndarray,
    caps_l: np.ndarray,
    Jj_l: np.ndarray,
    dq_l: np.ndarray,
    support_l: np.ndarray,
    radii_l: np.ndarray,
    n_leader: int,
    pairs: np.ndarray,
    sensing_range: float,
) -> tuple[
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
]:
    """CoalPairs.measure without environment obstacles: ``pairs`` the K Kl (body, leader
    capsule) pairs row-major, then the self pairs, as indices into :func:`_bodies`; returns
    the (K, Kl) block's five arrays, then the self contacts' six (distance, d_dot, normal,
    point, capsule, key)."""
    K, Kl = seg.shape[0], n_leader
    all_seg, all_vel, all_radii = _bodies(
        seg, vel, radii, caps_l, Jj_l, dq_l, support_l, radii_l, n_leader
    )
    d, n, w1, w2, rate = measure_pairs(all_seg, all_vel, all_radii, pairs, sensing_range)
    block = (
        np.empty((K, Kl)), np.empty((K, Kl)), np.empty((K, Kl, 3)), np.empty((K, Kl, 3)),
        np.empty((K, Kl, 3)),
    )  # fmt: skip
    _leader_columns(
        K, Kl, 0, d, n, w1, w2, rate, block[0], block[1], block[2], block[3], block[4],
        sensing_range,
    )  # fmt: skip
    near = 0
    for p in range(K * Kl, len(d)):
        near += d[p] <= sensing_range
    own = (
        np.empty(2 * near), np.empty(2 * near), np.empty((2 * near, 3)),
        np.empty((2 * near, 3)), np.empty(2 * near, dtype=np.int64),
        np.empty(2 * near, dtype=np.int64),
    )  # fmt: skip
    _self_contacts(
        pairs, K * Kl, d, n, w1, w2, rate, sensing_range,
        own[0], own[1], own[2], own[3], own[4], own[5], 0, near,
    )  # fmt: skip
    return (
        block[0], block[1], block[2], block[3], block[4],
        own[0], own[1], own[2], own[3], own[4], own[5],
    )  # fmt: skip


@kernel
def sense(
    env_distance: np.ndarray,
    env_d_dot: np.ndarray,
    env_normal: np.ndarray,
    env_robot_point: np.ndarray,
    env_other_point: np.ndarray,
    seg: np.ndarray,
    vel: np.ndarray,
    radii: np.ndarray,
    caps_l: np.ndarray,
    Jj_l: np.ndarray,
    dq_l: np.ndarray,
    support_l: np.ndarray,
    radii_l: np.ndarray,
    n_leader: int,
    pairs: np.ndarray,
    sensing_range: float,
    body_capsule: np.ndarray,
) -> tuple[
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
]:
    """World.sense after the environment's block: that (K, M) block and the leader's
    (K, Kl) side by side (PairBlock.join), the active mask, and the contacts (the active
    pairs row-major, keyed row (M + Kl + 1) + column, then the self contacts): the five
    block arrays, ``active`` and the six contact arrays. ``pairs`` as for
    :func:`measure_links`."""
    K, M, Kl = seg.shape[0], env_distance.shape[1], n_leader
    C = M + Kl
    all_seg, all_vel, all_radii = _bodies(
        seg, vel, radii, caps_l, Jj_l, dq_l, support_l, radii_l, n_leader
    )
    d, n, w1, w2, rate = measure_pairs(all_seg, all_vel, all_radii, pairs, sensing_range)
    distance = np.empty((K, C))
    d_dot = np.empty((K, C))
    normal = np.empty((K, C, 3))
    robot_point = np.empty((K, C, 3))
    other_point = np.empty((K, C, 3))
    for b in range(K):
        for m in range(M):
            distance[b, m] = env_distance[b, m]
            d_dot[b, m] = env_d_dot[b, m]
            for i in range(3):
                normal[b, m, i] = env_normal[b, m, i]
                robot_point[b, m, i] = env_robot_point[b, m, i]
                other_point[b, m, i] = env_other_point[b, m, i]
    _leader_columns(
        K, Kl, M, d, n, w1, w2, rate, distance, d_dot, normal, robot_point, other_point,
        sensing_range,
    )  # fmt: skip
    active = np.empty((K, C), dtype=np.bool_)
    P = 0
    for b in range(K):
        for m in range(C):
            active[b, m] = distance[b, m] <= sensing_range
            P += active[b, m]
    near = 0
    for p in range(K * Kl, len(d)):
        near += d[p] <= sensing_range
    c = (
        np.empty(P + 2 * near), np.empty(P + 2 * near), np.empty((P + 2 * near, 3)),
        np.empty((P + 2 * near, 3)), np.empty(P + 2 * near, dtype=np.int64),
        np.empty(P + 2 * near, dtype=np.int64),
    )  # fmt: skip
    p = 0
    for b in range(K):
        for m in range(C):
            if active[b, m]:
                c[0][p] = distance[b, m]
                c[1][p] = d_dot[b, m]
                for i in range(3):
                    c[2][p, i] = normal[b, m, i]
                    c[3][p, i] = robot_point[b, m, i]
                c[4][p] = body_capsule[b]
                c[5][p] = b * (C + 1) + m
                p += 1
    _self_contacts(
        pairs, K * Kl, d, n, w1, w2, rate, sensing_range,
        c[0], c[1], c[2], c[3], c[4], c[5], P, near,
    )  # fmt: skip
    return (
        distance, d_dot, normal, robot_point, other_point, active,
        c[0], c[1], c[2], c[3], c[4], c[5],
    )  # fmt: skip
