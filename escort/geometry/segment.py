"""Closed-form closest points: point-segment (4.12), segment-segment, segment-box.

All routines broadcast over leading dimensions and never divide by zero: zero-length
segments are points, parallel segments return one of their (many) closest pairs. These are
the exact paths of the distance estimator (sphere, capsule and box obstacles) and the tool
for robot self-collision.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "SegmentClosest",
    "point_segment",
    "segment_box",
    "segment_segment",
    "segment_segment_grid",
]

#: Squared lengths [m^2] below this make a segment a point.
_TINY2 = 1e-24


class SegmentClosest(NamedTuple):
    """Closest points ``p = a0 + s (a1 - a0)`` and ``q = b0 + t (b1 - b0)``, ``|p - q|``."""

    s: np.ndarray  # (...,) in [0, 1]
    t: np.ndarray  # (...,) in [0, 1]
    p: np.ndarray  # (..., 3) [m]
    q: np.ndarray  # (..., 3) [m]
    distance: np.ndarray  # (...,) [m]


def _dot(x, y):
    return np.sum(x * y, axis=-1)


def point_segment(x, a0, a1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest point on the segment a0-a1 to x: ``(s, point, distance)``, s by (4.12).

    s = Sat{(a1 - a0)^T (x - a0) / l^2}, which is (4.12) with o_i = a0, o_{i+1} = a1.
    """
    x, a0, a1 = (np.asarray(v, dtype=float) for v in (x, a0, a1))
    u = a1 - a0
    uu = _dot(u, u)
    ok = uu > _TINY2
    s = np.where(ok, np.clip(_dot(x - a0, u) / np.where(ok, uu, 1.0), 0.0, 1.0), 0.0)
    p = a0 + s[..., None] * u
    d = x - p
    return s, p, np.sqrt(_dot(d, d))


def segment_segment(a0, a1, b0, b1) -> SegmentClosest:
    """Closest points between segments a0-a1 and b0-b1 (Ericson, Real-Time Collision
    Detection, 5.1.9), vectorized and safe for points and parallel segments."""
    a0, a1, b0, b1 = (np.asarray(v, dtype=float) for v in (a0, a1, b0, b1))
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a, e = _dot(d1, d1), _dot(d2, d2)
    b, c, f = _dot(d1, d2), _dot(d1, r), _dot(d2, r)
    a_ok, e_ok = a > _TINY2, e > _TINY2
    a_s, e_s = np.where(a_ok, a, 1.0), np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    skew = denom > 1e-14 * a * e
    s = np.where(skew, np.clip((b * f - c * e) / np.where(skew, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_s
    s = np.where(
        t < 0.0, np.clip(-c / a_s, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a_s, 0.0, 1.0), s)
    )
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments (points).
    s = np.where(a_ok, np.where(e_ok, s, np.clip(-c / a_s, 0.0, 1.0)), 0.0)
    t = np.where(e_ok, np.where(a_ok, t, np.clip(f / e_s, 0.0, 1.0)), 0.0)
    p = a0 + s[..., None] * d1
    q = b0 + t[..., None] * d2
    d = p - q
    return SegmentClosest(s, t, p, q, np.sqrt(_dot(d, d)))


def segment_segment_grid(a0, a1, b0, b1) -> SegmentClosest:
    """:func:`segment_segment` for every pair of K segments a0-a1 (K, 3) and M segments b0-b1
    (M, 3): results are (K, M), at a cost that hardly grows with K and M.

    Dot products are matrix products, and Ericson's case analysis is folded into three
    clamped solves (s on the lines, t for that s, s for that t), which is exact for skew,
    parallel and zero-length segments alike (the denominators carry a 1e-300 guard).
    """
    a0, a1, b0, b1 = (np.asarray(v, dtype=float) for v in (a0, a1, b0, b1))
    u, v = a1 - a0, b1 - b0
    a = np.einsum("ki,ki->k", u, u)[:, None] + 1e-300
    e = np.einsum("mi,mi->m", v, v)[None, :] + 1e-300
    b = u @ v.T
    c = np.einsum("ki,ki->k", u, a0)[:, None] - u @ b0.T  # d1 . (a0 - b0)
    f = a0 @ v.T - np.einsum("mi,mi->m", v, b0)[None, :]  # d2 . (a0 - b0)
    s = np.minimum(np.maximum((b * f - c * e) / (a * e - b * b + 1e-300), 0.0), 1.0)
    t = np.minimum(np.maximum((b * s + f) / e, 0.0), 1.0)
    s = np.minimum(np.maximum((b * t - c) / a, 0.0), 1.0)
    p = a0[:, None, :] + s[..., None] * u[:, None, :]
    q = b0[None, :, :] + t[..., None] * v[None, :, :]
    d = p - q
    return SegmentClosest(s, t, p, q, np.sqrt(np.einsum("kmi,kmi->km", d, d)))


# The 12 edges of the box [-h, h]^3 as sign patterns (12, 2, 3): edge k along axis i runs
# from -h_i to +h_i with the other two coordinates at +-h_j, +-h_k.
def _edge_signs() -> np.ndarray:
    out = []
    for axis in range(3):
        j, k = (axis + 1) % 3, (axis + 2) % 3
        for sj in (-1.0, 1.0):
            for sk in (-1.0, 1.0):
                e0, e1 = np.zeros(3), np.zeros(3)
                e0[axis], e1[axis] = -1.0, 1.0
                e0[j] = e1[j] = sj
                e0[k] = e1[k] = sk
                out.append([e0, e1])
    return np.array(out)


_EDGE_SIGNS = _edge_signs()


class BoxClosest(NamedTuple):
    """Closest points between a segment and the box [-h, h]^3 (box frame)."""

    s: np.ndarray  # (...,) segment parameter of the robot point
    p: np.ndarray  # (..., 3) point on the segment [m]
    q: np.ndarray  # (..., 3) point on the box surface [m]
    distance: np.ndarray  # (...,) [m]; minus the depth estimate when the segment enters
    normal: np.ndarray  # (..., 3) unit, from the box towards the segment
    inside: np.ndarray  # (...,) bool: the segment touches or enters the box


def segment_box(a0, a1, h) -> BoxClosest:
    """Closest points between the segment a0-a1 and the axis-aligned box [-h, h] (box frame).

    Exact when the segment stays outside: the minimum over the two endpoint-to-box distances
    (clamping) and the twelve segment-edge distances (a closest pair with the segment's point
    inside it and the box's point inside a face means the segment is parallel to the face, and
    sliding along it reaches an endpoint or an edge at the same distance). When the segment
    enters the box the distance is minus a penetration estimate: the largest depth
    min_i (h_i - |x_i|) over the endpoints and the midpoint of the chord inside the box.
    """
    a0, a1, h = (np.asarray(v, dtype=float) for v in (a0, a1, h))
    lead = np.broadcast_shapes(a0.shape[:-1], a1.shape[:-1], h.shape[:-1])
    a0, a1, h = (np.broadcast_to(v, (*lead, 3)) for v in (a0, a1, h))
    u = a1 - a0
    # --- outside: endpoints and edges
    qa, qb = np.clip(a0, -h, h), np.clip(a1, -h, h)
    edges = _EDGE_SIGNS * h[..., None, None, :]  # (..., 12, 2, 3)
    ss = segment_segment(a0[..., None, :], a1[..., None, :], edges[..., 0, :], edges[..., 1, :])
    da, db = a0 - qa, a1 - qb
    cand_d = np.concatenate(
        [np.sqrt(_dot(da, da))[..., None], np.sqrt(_dot(db, db))[..., None], ss.distance], axis=-1
    )  # (..., 14)
    j = np.argmin(cand_d, axis=-1)
    cand_s = np.concatenate([np.zeros((*lead, 1)), np.ones((*lead, 1)), ss.s], axis=-1)
    cand_q = np.concatenate([qa[..., None, :], qb[..., None, :], ss.q], axis=-2)
    s = np.take_along_axis(cand_s, j[..., None], axis=-1)[..., 0]
    q = np.take_along_axis(cand_q, j[..., None, None], axis=-2)[..., 0, :]
    dist = np.take_along_axis(cand_d, j[..., None], axis=-1)[..., 0]
    p = a0 + s[..., None] * u
    diff = p - q
    # --- does the segment touch or enter the box? (slab clipping)
    u_ok = np.abs(u) > 1e-300
    u_s = np.where(u_ok, u, 1.0)
    t1, t2 = (-h - a0) / u_s, (h - a0) / u_s
    inside_slab = np.abs(a0) <= h
    lo = np.where(u_ok, np.minimum(t1, t2), np.where(inside_slab, -np.inf, np.inf))
    hi = np.where(u_ok, np.maximum(t1, t2), np.where(inside_slab, np.inf, -np.inf))
    t_in = np.maximum(np.max(lo, axis=-1), 0.0)
    t_out = np.minimum(np.min(hi, axis=-1), 1.0)
    inside = t_in <= t_out
    # --- normal of the outside case
    dn = np.sqrt(_dot(diff, diff))
    ok = dn > 1e-15
    normal = diff / np.where(ok, dn, 1.0)[..., None]
    if np.any(inside) or not np.all(ok):
        # Depth estimate at the endpoints and the chord midpoint; face normal of the
        # nearest face of the deepest of them.
        t_in_s = np.where(inside, t_in, 0.0)
        t_out_s = np.where(inside, t_out, 0.0)
        cands_t = np.stack([t_in_s, t_out_s, 0.5 * (t_in_s + t_out_s)], axis=-1)
        pts = a0[..., None, :] + cands_t[..., None] * u[..., None, :]  # (..., 3, 3)
        slack = h[..., None, :] - np.abs(pts)  # (..., 3 points, 3 axes)
        depth = np.min(slack, axis=-1)
        k = np.argmax(depth, axis=-1)
        best = np.take_along_axis(pts, k[..., None, None], axis=-2)[..., 0, :]
        best_slack = np.take_along_axis(slack, k[..., None, None], axis=-2)[..., 0, :]
        axis = np.argmin(best_slack, axis=-1)
        dep = np.take_along_axis(depth, k[..., None], axis=-1)[..., 0]
        onehot = np.arange(3) == axis[..., None]
        sgn = np.where(np.take_along_axis(best, axis[..., None], -1) >= 0.0, 1.0, -1.0)
        face_n = onehot * sgn
        face_q = np.where(onehot, sgn * h, best)
        ins_s = np.take_along_axis(cands_t, k[..., None], axis=-1)[..., 0]
        # Outside but touching with coincident points: use the face normal too.
        normal = np.where((inside | ~ok)[..., None], face_n, normal)
        s = np.where(inside, ins_s, s)
        p = np.where(inside[..., None], best, p)
        q = np.where(inside[..., None], face_q, q)
        dist = np.where(inside, -np.maximum(dep, 0.0), dist)
    return BoxClosest(s, p, q, dist, normal, inside)
