"""The estimator's closed forms and its gather, compiled (the fast path, :mod:`escort.compiled`).

The same mathematics as the readable batches, pair by pair instead of array by array:

- half-spaces as :class:`~escort.geometry.estimator.halfspaces.HalfSpaceBatch` (the lower
  endpoint of the segment, the midpoint when level);
- spheres, capsules and planar circles as
  :class:`~escort.geometry.estimator.capsules.CapsuleBatch` (segment-segment closest points,
  the fallback normal of :func:`~escort.geometry.estimator.capsules.fallback_normal` where
  the axes meet);
- the gather of :func:`~escort.geometry.estimator.columns.closest_pieces` (a union keeps its
  piece closest to each segment, the first one on a tie, as ``np.argmin``) and the distance
  rate of ``DistanceEstimator._distance_rate``: (robot point velocity - obstacle point
  velocity) . normal.

Every pair is computed on its own, so a pair gets the same bits whether its batch is measured
whole or by the broad phase's awake subset. Columns of any other kind (the descent, boxes in
closed form) are left to their batches (compiled on their own:
:mod:`~escort.geometry.estimator.descent_kernels`,
:mod:`~escort.geometry.estimator.box_kernels`), which write the same column buffers between
the two stages of :func:`measure`.
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel

__all__ = [
    "BOTH",
    "CAPSULE",
    "COLUMNS",
    "FINISH",
    "HALFSPACE",
    "HAS_MASK",
    "HAS_VELOCITY",
    "MOVING",
    "OTHER",
    "SPIN",
    "measure",
    "pack_plan",
    "sensor_block",
    "sensor_write",
]

#: Column kinds of :func:`measure`.
OTHER, HALFSPACE, CAPSULE = 0, 1, 2
#: Flags of :func:`measure`: its stages (the closed-form columns, the gather and rates, or
#: both), and what the update has: segment velocities, moving obstacles, turning ones, a mask.
COLUMNS, FINISH, BOTH = 1, 2, 3
HAS_VELOCITY, MOVING, SPIN, HAS_MASK = 4, 8, 16, 32


@kernel
def _clip01(x: float) -> float:
    """``min(max(x, 0), 1)`` as numpy computes it (NaN stays NaN)."""
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@kernel
def _halfspace(
    seg: np.ndarray,
    k: int,
    radius: float,
    n: np.ndarray,
    offset: float,
    out_d: np.ndarray,
    out_s: np.ndarray,
    out_P: np.ndarray,
    out_Q: np.ndarray,
    out_N: np.ndarray,
    c: int,
) -> None:
    """Segment k against the world plane n . x = offset (HalfSpaceBatch.compute)."""
    a0, a1, a2 = seg[k, 0, 0], seg[k, 0, 1], seg[k, 0, 2]
    b0, b1, b2 = seg[k, 1, 0], seg[k, 1, 1], seg[k, 1, 2]
    h0 = a0 * n[0] + a1 * n[1] + a2 * n[2] - offset
    h1 = b0 * n[0] + b1 * n[1] + b2 * n[2] - offset
    dh = h0 - h1
    s = 0.5 + 0.5 * (1.0 if dh > 0.0 else (-1.0 if dh < 0.0 else 0.0))
    h = h0 if h0 <= h1 else h1
    P0 = a0 + s * (b0 - a0)
    P1 = a1 + s * (b1 - a1)
    P2 = a2 + s * (b2 - a2)
    out_d[k, c] = h - radius
    out_s[k, c] = s
    out_P[k, c, 0], out_P[k, c, 1], out_P[k, c, 2] = P0, P1, P2
    out_Q[k, c, 0] = P0 - h * n[0]
    out_Q[k, c, 1] = P1 - h * n[1]
    out_Q[k, c, 2] = P2 - h * n[2]
    out_N[k, c, 0], out_N[k, c, 1], out_N[k, c, 2] = n[0], n[1], n[2]


@kernel
def _fallback_normal(
    u0: float, u1: float, u2: float, v0: float, v1: float, v2: float
) -> tuple[float, float, float]:
    """capsules.fallback_normal for one pair of axes u, v: a unit vector perpendicular to both
    (or to one of them)."""
    c0, c1, c2 = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
    for i in range(2):
        h0, h1, h2 = (u0, u1, u2) if i == 0 else (v0, v1, v2)
        # helper x e_z, then helper x e_x, written out as np.cross computes them
        a0, a1, a2 = h1 * 1.0 - h2 * 0.0, h2 * 0.0 - h0 * 1.0, h0 * 0.0 - h1 * 0.0
        if not a0 * a0 + a1 * a1 + a2 * a2 > 1e-24:
            a0, a1, a2 = h1 * 0.0 - h2 * 0.0, h2 * 1.0 - h0 * 0.0, h0 * 0.0 - h1 * 1.0
        if not c0 * c0 + c1 * c1 + c2 * c2 > 1e-24:
            c0, c1, c2 = a0, a1, a2
    n2 = c0 * c0 + c1 * c1 + c2 * c2
    if n2 > 1e-24:
        n = math.sqrt(n2)
        return c0 / n, c1 / n, c2 / n
    return 0.0, 0.0, 1.0


@kernel
def _capsule(
    seg: np.ndarray,
    k: int,
    radius: float,
    b: np.ndarray,
    v: np.ndarray,
    ee: float,
    vb0: float,
    obstacle_radius: float,
    out_d: np.ndarray,
    out_s: np.ndarray,
    out_P: np.ndarray,
    out_Q: np.ndarray,
    out_N: np.ndarray,
    c: int,
) -> None:
    """Segment k against the world axis b + t v, t in [0, 1] (CapsuleBatch.compute)."""
    a0, a1, a2 = seg[k, 0, 0], seg[k, 0, 1], seg[k, 0, 2]
    u0, u1, u2 = seg[k, 1, 0] - a0, seg[k, 1, 1] - a1, seg[k, 1, 2] - a2
    v0, v1, v2 = v[0], v[1], v[2]
    aa = (u0 * u0 + u1 * u1 + u2 * u2) + 1e-300
    bb = u0 * v0 + u1 * v1 + u2 * v2
    cc = (u0 * a0 + u1 * a1 + u2 * a2) - (u0 * b[0] + u1 * b[1] + u2 * b[2])
    f = (a0 * v0 + a1 * v1 + a2 * v2) - vb0
    s = _clip01((bb * f - cc * ee) / (aa * ee - bb * bb + 1e-300))
    t = _clip01((bb * s + f) / ee)
    s = _clip01((bb * t - cc) / aa)
    P0, P1, P2 = a0 + s * u0, a1 + s * u1, a2 + s * u2
    x0, x1, x2 = P0 - (b[0] + t * v0), P1 - (b[1] + t * v1), P2 - (b[2] + t * v2)
    dn = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if dn > 1e-15:
        e = dn + 1e-300
        N0, N1, N2 = x0 / e, x1 / e, x2 / e
    else:
        N0, N1, N2 = _fallback_normal(u0, u1, u2, v0, v1, v2)
    gap = dn - obstacle_radius
    out_d[k, c] = gap - radius
    out_s[k, c] = s
    out_P[k, c, 0], out_P[k, c, 1], out_P[k, c, 2] = P0, P1, P2
    out_Q[k, c, 0], out_Q[k, c, 1], out_Q[k, c, 2] = P0 - gap * N0, P1 - gap * N1, P2 - gap * N2
    out_N[k, c, 0], out_N[k, c, 1], out_N[k, c, 2] = N0, N1, N2


@kernel
def _matvec(R: np.ndarray, x0: float, x1: float, x2: float) -> np.ndarray:
    """R x (fast_ops.matvec of one vector)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = R[i, 0] * x0 + R[i, 1] * x1 + R[i, 2] * x2
    return out


@kernel
def _columns(
    seg: np.ndarray,
    radius: np.ndarray,
    cols: np.ndarray,
    kind: np.ndarray,
    param: np.ndarray,
    rotation: np.ndarray,
    origin: np.ndarray,
    out_d: np.ndarray,
    out_s: np.ndarray,
    out_P: np.ndarray,
    out_Q: np.ndarray,
    out_N: np.ndarray,
) -> None:
    """The closed-form columns ``cols`` (layout columns) into the compact buffers."""
    K = seg.shape[0]
    for c in range(cols.shape[0]):
        j = cols[c]
        kd = kind[j]
        if kd == OTHER:
            continue
        R, p, q = rotation[j], origin[j], param[j]
        if kd == HALFSPACE:  # q: the plane's unit normal and offset in the obstacle frame
            n = _matvec(R, q[0], q[1], q[2])
            offset = q[3] + (n[0] * p[0] + n[1] * p[1] + n[2] * p[2])
            for k in range(K):
                _halfspace(seg, k, radius[k], n, offset, out_d, out_s, out_P, out_Q, out_N, c)
        else:  # q: the axis start, end and radius in the obstacle frame
            b = _matvec(R, q[0], q[1], q[2])
            for i in range(3):
                b[i] += p[i]
            v = _matvec(R, q[3] - q[0], q[4] - q[1], q[5] - q[2])
            ee = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) + 1e-300
            vb0 = v[0] * b[0] + v[1] * b[1] + v[2] * b[2]
            for k in range(K):
                _capsule(
                    seg, k, radius[k], b, v, ee, vb0, q[6], out_d, out_s, out_P, out_Q, out_N, c
                )


@kernel
def _finish(
    velocity: np.ndarray,
    has_velocity: bool,
    moving: bool,
    spin: bool,
    col_d: np.ndarray,
    col_s: np.ndarray,
    col_P: np.ndarray,
    col_Q: np.ndarray,
    col_N: np.ndarray,
    members: np.ndarray,
    ptr: np.ndarray,
    obstacle: np.ndarray,
    v_obs: np.ndarray,
    p_obs: np.ndarray,
    w_obs: np.ndarray,
    mask: np.ndarray,
    has_mask: bool,
    sensing_range: float,
    d: np.ndarray,
    d_dot: np.ndarray,
    s: np.ndarray,
    P: np.ndarray,
    Q: np.ndarray,
    N: np.ndarray,
    active: np.ndarray,
    penetrating: np.ndarray,
) -> None:
    """Columns to obstacles (the closest piece of a union), the distance rates, the active
    and penetrating pairs. Output obstacle i reads the columns members[ptr[i]:ptr[i+1]] and
    is the estimator's obstacle ``obstacle[i]``."""
    K = col_d.shape[0]
    for i in range(ptr.shape[0] - 1):
        m = obstacle[i]
        for k in range(K):
            j = members[ptr[i]]
            for jj in range(ptr[i] + 1, ptr[i + 1]):
                if col_d[k, members[jj]] < col_d[k, j]:
                    j = members[jj]
            dist = col_d[k, j]
            sk = col_s[k, j]
            d[k, i] = dist
            s[k, i] = sk
            for x in range(3):
                P[k, i, x] = col_P[k, j, x]
                Q[k, i, x] = col_Q[k, j, x]
                N[k, i, x] = col_N[k, j, x]
            r0 = r1 = r2 = 0.0
            if has_velocity:
                w0, w1, w2 = velocity[k, 0, 0], velocity[k, 0, 1], velocity[k, 0, 2]
                r0 = w0 + sk * (velocity[k, 1, 0] - w0)
                r1 = w1 + sk * (velocity[k, 1, 1] - w1)
                r2 = w2 + sk * (velocity[k, 1, 2] - w2)
            if moving:
                o0, o1, o2 = v_obs[m, 0], v_obs[m, 1], v_obs[m, 2]
                if spin:  # v + omega x (q - p)
                    q0 = col_Q[k, j, 0] - p_obs[m, 0]
                    q1 = col_Q[k, j, 1] - p_obs[m, 1]
                    q2 = col_Q[k, j, 2] - p_obs[m, 2]
                    w0, w1, w2 = w_obs[m, 0], w_obs[m, 1], w_obs[m, 2]
                    o0 = o0 + (w1 * q2 - w2 * q1)
                    o1 = o1 + (w2 * q0 - w0 * q2)
                    o2 = o2 + (w0 * q1 - w1 * q0)
                if has_velocity:
                    r0, r1, r2 = r0 - o0, r1 - o1, r2 - o2
                else:
                    r0, r1, r2 = -o0, -o1, -o2
            if has_velocity or moving:
                d_dot[k, i] = r0 * N[k, i, 0] + r1 * N[k, i, 1] + r2 * N[k, i, 2]
            else:
                d_dot[k, i] = 0.0
            act = dist <= sensing_range
            if has_mask:
                act = act and mask[k, m]
            active[k, i] = act
            penetrating[k, i] = dist < 0.0


@kernel
def measure(
    flags: int,
    seg: np.ndarray,
    radius: np.ndarray,
    velocity: np.ndarray,
    plan: np.ndarray,
    param: np.ndarray,
    rotation: np.ndarray,
    origin: np.ndarray,
    col_d: np.ndarray,
    col_s: np.ndarray,
    col_P: np.ndarray,
    col_Q: np.ndarray,
    col_N: np.ndarray,
    motion: np.ndarray,
    mask: np.ndarray,
    sensing_range: float,
    d: np.ndarray,
    d_dot: np.ndarray,
    s: np.ndarray,
    P: np.ndarray,
    Q: np.ndarray,
    N: np.ndarray,
    active: np.ndarray,
    penetrating: np.ndarray,
) -> None:
    """One update of the estimator's compiled part, world frame [m, m/s].

    ``flags``: :data:`COLUMNS` (fill the closed-form columns), :data:`FINISH` (gather them
    to the obstacles, see :func:`_finish`), or both, with :data:`HAS_VELOCITY`,
    :data:`MOVING`, :data:`SPIN`, :data:`HAS_MASK`. ``seg`` (K, 2, 3) the robot's segments,
    ``radius`` (K,) their capsule radii, ``velocity`` (K, 2, 3) their end points'
    velocities; ``plan`` the int64 plan of :func:`pack_plan` (the columns, their kinds,
    the gather); ``param`` (C, 7) the columns' parameters in their obstacles' frames and
    ``rotation`` (C, 3, 3), ``origin`` (C, 3) the columns' world frames; ``col_*`` the
    (K, n) column buffers; ``motion`` (3, M, 3) the obstacles' origins, velocities and
    angular velocities; ``mask`` (K, M); the outputs ``d`` ... ``penetrating`` (K, m).
    """
    n, n_members, n_out, C = plan[0], plan[1], plan[2], plan[3]
    o = 4
    cols = plan[o : o + n]
    o += n
    kind = plan[o : o + C]
    o += C
    members = plan[o : o + n_members]
    o += n_members
    ptr = plan[o : o + n_out + 1]
    o += n_out + 1
    obstacle = plan[o : o + n_out]
    if flags & COLUMNS:
        _columns(
            seg, radius, cols, kind, param, rotation, origin, col_d, col_s, col_P, col_Q, col_N
        )
    if flags & FINISH:
        _finish(
            velocity,
            (flags & HAS_VELOCITY) != 0,
            (flags & MOVING) != 0,
            (flags & SPIN) != 0,
            col_d,
            col_s,
            col_P,
            col_Q,
            col_N,
            members,
            ptr,
            obstacle,
            motion[1],
            motion[0],
            motion[2],
            mask,
            (flags & HAS_MASK) != 0,
            sensing_range,
            d,
            d_dot,
            s,
            P,
            Q,
            N,
            active,
            penetrating,
        )


def pack_plan(
    columns: np.ndarray,
    kind: np.ndarray,
    members: np.ndarray,
    ptr: np.ndarray,
    obstacle: np.ndarray,
) -> np.ndarray:
    """The int64 plan :func:`measure` reads: a header (n, the members' count, m, C), the n
    layout ``columns`` measured, the C columns' ``kind``, and the gather: output obstacle i
    (the estimator's ``obstacle[i]``) reads the compact columns members[ptr[i]:ptr[i+1]]."""
    header = [len(columns), len(members), len(obstacle), len(kind)]
    return np.concatenate([header, columns, kind, members, ptr, obstacle]).astype(np.int64)


@kernel
def sensor_block(
    distance: np.ndarray,
    robot_point: np.ndarray,
    normal: np.ndarray,
    radius: np.ndarray,
    sensing_range: float,
    mask: np.ndarray,
    has_mask: bool,
    out_distance: np.ndarray,
    out_surface: np.ndarray,
) -> None:
    """EstimatorSensor's block of a dense grid: distances beyond the sensing range or masked
    as +inf, and the witnesses on the capsules' surfaces (robot point - radius normal)."""
    K, M = distance.shape
    for k in range(K):
        for m in range(M):
            d = distance[k, m]
            if not d <= sensing_range or (has_mask and not mask[k, m]):
                d = np.inf
            out_distance[k, m] = d
            for x in range(3):
                out_surface[k, m, x] = robot_point[k, m, x] - radius[k] * normal[k, m, x]


@kernel
def sensor_write(
    some: np.ndarray,
    slept: np.ndarray,
    distance: np.ndarray,
    d_dot: np.ndarray,
    robot_point: np.ndarray,
    obstacle_point: np.ndarray,
    normal: np.ndarray,
    radius: np.ndarray,
    sensing_range: float,
    mask: np.ndarray,
    has_mask: bool,
    b_d: np.ndarray,
    b_dd: np.ndarray,
    b_n: np.ndarray,
    b_p: np.ndarray,
    b_q: np.ndarray,
) -> None:
    """EstimatorSensor's kept (K, M) block: the obstacles that fell asleep (``slept``) +inf
    and NaN, the awake ones ``some`` (the grid's columns) written as :func:`sensor_block`."""
    K = b_d.shape[0]
    for m in slept:
        for k in range(K):
            b_d[k, m] = np.inf
            b_dd[k, m] = np.nan
            for x in range(3):
                b_n[k, m, x] = np.nan
                b_p[k, m, x] = np.nan
                b_q[k, m, x] = np.nan
    for i in range(some.shape[0]):
        m = some[i]
        for k in range(K):
            d = distance[k, i]
            if not d <= sensing_range or (has_mask and not mask[k, m]):
                d = np.inf
            b_d[k, m] = d
            b_dd[k, m] = d_dot[k, i]
            for x in range(3):
                b_n[k, m, x] = normal[k, i, x]
                b_p[k, m, x] = robot_point[k, i, x] - radius[k] * normal[k, i, x]
                b_q[k, m, x] = obstacle_point[k, i, x]
