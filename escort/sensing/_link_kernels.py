"""The follower's link sensing as numba kernels (the fast path): capsule velocities, the
leader-link and self pairs by closed-form segment distances, and the step's block and
contacts in one pass.

**Distances.** Every pair that :class:`~escort.sensing.coal_pairs.CoalPairs` measures when
it holds no environment obstacle is a capsule against a capsule (the follower's, the
leader's) or, for end-effector-only avoidance, the tool sphere against a leader capsule. coal
computes both in closed form (``ShapeShapeDistance<Capsule, Capsule>``: the closest points
of two segments as in Ericson's *Real-Time Collision Detection* 5.1.9, with its own
degenerate-segment and parallel branches; ``sphereCapsuleDistance``). :func:`capsule_pair`
and :func:`sphere_capsule` are those formulas, branch for branch, on the capsules' segments
as :class:`~escort.robots.model.Kinematics` gives them (coal places the same segments from
the joint placements: they agree to rounding), followed by what
:meth:`CoalPairs._witnesses` makes of coal's result (the witness difference as the normal
when separated, coal's normal reversed when touching or penetrating).

**Rates** are the reference's: the velocities of the points of the two axes under the
witnesses, from the end points' velocities, along the normal. Sign conventions:
:mod:`escort.sensing.contacts`.
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel

#: coal's threshold on squared segment lengths and on the parallel determinant.
COAL_EPSILON = np.finfo(float).eps * 100
#: coal's threshold on the sphere-centre-to-segment distance.
COAL_SPHERE_EPSILON = np.finfo(float).eps
#: Keys of self contacts (escort.sensing.coal_pairs.SELF_KEY, SELF_OTHER_SIDE).
SELF_KEY, SELF_OTHER_SIDE = 10**6, 10**5


@kernel
def capsule_velocities(
    Jj: np.ndarray, dq: np.ndarray, support: np.ndarray, capsules: np.ndarray
) -> np.ndarray:
    """(K, 2, 3) [m/s] velocities of the capsules' end points (Kinematics.capsule_velocities):
    each capsule moves with the twist [v_O; omega] = sum of its supporting joint Jacobian
    columns times dq (world axes, at the world origin); an end point p at v_O + omega x p."""
    K, nq = support.shape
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
def _clamped(num: float, den: float) -> float:
    """coal's clamped_linear parameter: num / den within [0, 1] (0 and 1 exactly at and past
    the ends)."""
    if num <= 0.0:
        return 0.0
    if num >= den:
        return 1.0
    return num / den


@kernel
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
def sphere_capsule(
    centre: np.ndarray, r1: float, s2: np.ndarray, r2: float, w1: np.ndarray, w2: np.ndarray
) -> tuple[float, float, float, float]:
    """coal's sphere-capsule distance (sphereCapsuleDistance) of the sphere at ``centre``
    (3,) of radius r1 and the capsule on segment ``s2`` (2, 3) of radius r2: (distance,
    normal from the sphere to the capsule) and the witnesses in ``w1``, ``w2``. coal runs
    the segment from its +z end (s2[1]) to its -z end (s2[0])."""
    top, bottom = s2[1], s2[0]
    c1 = c2 = 0.0
    for i in range(3):
        v = bottom[i] - top[i]
        c1 += (centre[i] - top[i]) * v
        c2 += v * v
    if c1 <= 0.0:
        _at(top, bottom, 0.0, w2)
    elif c2 <= c1:
        w2[0], w2[1], w2[2] = bottom[0], bottom[1], bottom[2]
    else:
        beta = c1 / c2
        for i in range(3):
            w2[i] = top[i] + (bottom[i] - top[i]) * beta
    g0, g1, g2 = w2[0] - centre[0], w2[1] - centre[1], w2[2] - centre[2]
    norm = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    distance = norm - r1 - r2
    if norm > COAL_SPHERE_EPSILON:
        g0, g1, g2 = g0 / norm, g1 / norm, g2 / norm
    else:
        g0, g1, g2 = 1.0, 0.0, 0.0
    w1[0], w1[1], w1[2] = centre[0] + g0 * r1, centre[1] + g1 * r1, centre[2] + g2 * r1
    w2[0], w2[1], w2[2] = w2[0] - g0 * r2, w2[1] - g1 * r2, w2[2] - g2 * r2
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
def leader_block(
    seg: np.ndarray,
    vel: np.ndarray,
    radii: np.ndarray,
    sphere: bool,
    caps_l: np.ndarray,
    vel_l: np.ndarray,
    radii_l: np.ndarray,
    sensing_range: float,
    distance: np.ndarray,
    d_dot: np.ndarray,
    normal: np.ndarray,
    robot_point: np.ndarray,
    other_point: np.ndarray,
    col0: int,
) -> None:
    """The (K, Kl) pairs of the follower's bodies and the leader's capsules into columns
    col0.. of the dense arrays (CoalPairs._other_bodies): beyond the sensing range +inf with
    zero rate, normal and witnesses. ``sphere``: the one body is the tool sphere at
    seg[0, 0]."""
    K, Kl = seg.shape[0], caps_l.shape[0]
    w1 = np.empty(3)
    w2 = np.empty(3)
    n = np.empty(3)
    for b in range(K):
        for k in range(Kl):
            col = col0 + k
            if sphere:
                d, c0, c1, c2 = sphere_capsule(seg[b, 0], radii[b], caps_l[k], radii_l[k], w1, w2)
            else:
                d, c0, c1, c2 = capsule_pair(seg[b], radii[b], caps_l[k], radii_l[k], w1, w2)
            if not d <= sensing_range:
                distance[b, col] = np.inf
                d_dot[b, col] = 0.0
                for i in range(3):
                    normal[b, col, i] = 0.0
                    robot_point[b, col, i] = 0.0
                    other_point[b, col, i] = 0.0
                continue
            _witness_normal(d, w1, w2, c0, c1, c2, n)
            distance[b, col] = d
            d_dot[b, col] = _rate(
                seg[b], vel[b], radii[b], w1, caps_l[k], vel_l[k], radii_l[k], w2, n
            )
            for i in range(3):
                normal[b, col, i] = n[i]
                robot_point[b, col, i] = w1[i]
                other_point[b, col, i] = w2[i]


@kernel
def self_contacts(
    seg: np.ndarray,
    vel: np.ndarray,
    radii: np.ndarray,
    pairs: np.ndarray,
    sensing_range: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The self pairs (S, 2) within the sensing range as contacts, two per pair, the first
    capsules' then the second's (CoalPairs._self_contacts): (distance, d_dot, normal, point,
    capsule, key), 2 S' long."""
    S = pairs.shape[0]
    d_all = np.empty(S)
    w1_all = np.empty((S, 3))
    w2_all = np.empty((S, 3))
    n_all = np.empty((S, 3))
    near = 0
    for i in range(S):
        a, b = pairs[i, 0], pairs[i, 1]
        d, c0, c1, c2 = capsule_pair(seg[a], radii[a], seg[b], radii[b], w1_all[i], w2_all[i])
        d_all[i] = d
        if d <= sensing_range:
            _witness_normal(d, w1_all[i], w2_all[i], c0, c1, c2, n_all[i])
            near += 1
    distance = np.empty(2 * near)
    d_dot = np.empty(2 * near)
    normal = np.empty((2 * near, 3))
    point = np.empty((2 * near, 3))
    capsule = np.empty(2 * near, dtype=np.int64)
    key = np.empty(2 * near, dtype=np.int64)
    m = 0
    for i in range(S):
        if not d_all[i] <= sensing_range:
            continue
        a, b = pairs[i, 0], pairs[i, 1]
        n = n_all[i]
        rate = _rate(seg[a], vel[a], radii[a], w1_all[i], seg[b], vel[b], radii[b], w2_all[i], n)
        for side in range(2):
            row = m + side * near
            distance[row] = d_all[i]
            d_dot[row] = rate
            for j in range(3):
                normal[row, j] = n[j] if side == 0 else -n[j]
                point[row, j] = w1_all[i, j] if side == 0 else w2_all[i, j]
            capsule[row] = a if side == 0 else b
            key[row] = SELF_KEY + a * 100 + b + (SELF_OTHER_SIDE if side else 0)
        m += 1
    return distance, d_dot, normal, point, capsule, key


@kernel
def measure_links(
    seg: np.ndarray,
    vel: np.ndarray,
    radii: np.ndarray,
    sphere: bool,
    caps_l: np.ndarray,
    Jj_l: np.ndarray,
    dq_l: np.ndarray,
    support_l: np.ndarray,
    radii_l: np.ndarray,
    self_pairs: np.ndarray,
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
    """CoalPairs.measure without environment obstacles: the (K, Kl) block against the
    leader's capsules (``caps_l`` (Kl, 2, 3), moving with the leader's world joint Jacobian
    ``Jj_l`` and ``dq_l``) and the self contacts: the block's five arrays, then
    :func:`self_contacts`' six."""
    K, Kl = seg.shape[0], caps_l.shape[0]
    distance = np.empty((K, Kl))
    d_dot = np.empty((K, Kl))
    normal = np.empty((K, Kl, 3))
    robot_point = np.empty((K, Kl, 3))
    other_point = np.empty((K, Kl, 3))
    vel_l = capsule_velocities(Jj_l, dq_l, support_l, caps_l)
    leader_block(
        seg, vel, radii, sphere, caps_l, vel_l, radii_l, sensing_range,
        distance, d_dot, normal, robot_point, other_point, 0,
    )  # fmt: skip
    c = self_contacts(seg, vel, radii, self_pairs, sensing_range)
    return distance, d_dot, normal, robot_point, other_point, c[0], c[1], c[2], c[3], c[4], c[5]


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
    sphere: bool,
    caps_l: np.ndarray,
    Jj_l: np.ndarray,
    dq_l: np.ndarray,
    support_l: np.ndarray,
    radii_l: np.ndarray,
    self_pairs: np.ndarray,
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
    block arrays, ``active`` and the six contact arrays."""
    K, M, Kl = seg.shape[0], env_distance.shape[1], caps_l.shape[0]
    C = M + Kl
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
    if Kl:
        vel_l = capsule_velocities(Jj_l, dq_l, support_l, caps_l)
        leader_block(
            seg, vel, radii, sphere, caps_l, vel_l, radii_l, sensing_range,
            distance, d_dot, normal, robot_point, other_point, M,
        )  # fmt: skip
    active = distance <= sensing_range
    own = self_contacts(seg, vel, radii, self_pairs, sensing_range)
    P = int(np.sum(active)) + len(own[0])
    c_distance = np.empty(P)
    c_d_dot = np.empty(P)
    c_normal = np.empty((P, 3))
    c_point = np.empty((P, 3))
    c_capsule = np.empty(P, dtype=np.int64)
    c_key = np.empty(P, dtype=np.int64)
    p = 0
    for b in range(K):
        for m in range(C):
            if active[b, m]:
                c_distance[p] = distance[b, m]
                c_d_dot[p] = d_dot[b, m]
                c_normal[p] = normal[b, m]
                c_point[p] = robot_point[b, m]
                c_capsule[p] = body_capsule[b]
                c_key[p] = b * (C + 1) + m
                p += 1
    for q in range(len(own[0])):
        c_distance[p] = own[0][q]
        c_d_dot[p] = own[1][q]
        c_normal[p] = own[2][q]
        c_point[p] = own[3][q]
        c_capsule[p] = own[4][q]
        c_key[p] = own[5][q]
        p += 1
    return (
        distance, d_dot, normal, robot_point, other_point, active,
        c_distance, c_d_dot, c_normal, c_point, c_capsule, c_key,
    )  # fmt: skip
