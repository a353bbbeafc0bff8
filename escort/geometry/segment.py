"""Closed-form closest points: point-segment (4.12), segment-segment, segment-box.

All routines broadcast over leading dimensions and never divide by zero: zero-length
segments are points, parallel segments return one of their (many) closest pairs. These are
the exact paths of the distance estimator (sphere, capsule and box obstacles) and the tool
for robot self-collision. Their points are checked (finite, ``(..., 3)`` or ``(..., 2)``,
broadcastable; :class:`~escort.errors.ShapeError` naming the argument otherwise), except
where the estimator calls :func:`segment_box` with ``checked=False`` on checked inputs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.checks import as_points
from escort.geometry.fast_ops import dot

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


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.sum(x * y, axis=-1)


def _points(owner: str, dims: tuple[int, ...] = (2, 3), **points: ArrayLike) -> list[np.ndarray]:
    """The named point arguments as finite float arrays of one broadcastable shape."""
    arrays = [as_points(v, owner, name, dims) for name, v in points.items()]
    try:
        np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError as exc:
        shapes = ", ".join(f"{n} {a.shape}" for n, a in zip(points, arrays, strict=True))
        raise ShapeError(f"{owner}: the points must broadcast to one shape, got {shapes}") from exc
    return arrays


def point_segment(
    x: ArrayLike, a0: ArrayLike, a1: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest point on the segment a0-a1 to x: ``(s, point, distance)``, s by (4.12).

    s = Sat{(a1 - a0)^T (x - a0) / l^2}, which is (4.12) with o_i = a0, o_{i+1} = a1.
    """
    x, a0, a1 = _points("point_segment", x=x, a0=a0, a1=a1)
    u = a1 - a0
    uu = _dot(u, u)
    ok = uu > _TINY2
    s = np.where(ok, np.clip(_dot(x - a0, u) / np.where(ok, uu, 1.0), 0.0, 1.0), 0.0)
    p = a0 + s[..., None] * u
    d = x - p
    return s, p, np.sqrt(_dot(d, d))


def segment_segment(a0: ArrayLike, a1: ArrayLike, b0: ArrayLike, b1: ArrayLike) -> SegmentClosest:
    """Closest points between segments a0-a1 and b0-b1 (Ericson, Real-Time Collision
    Detection, 5.1.9), vectorized and safe for points and parallel segments."""
    a0, a1, b0, b1 = _points("segment_segment", a0=a0, a1=a1, b0=b0, b1=b1)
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


def segment_segment_grid(
    a0: ArrayLike, a1: ArrayLike, b0: ArrayLike, b1: ArrayLike
) -> SegmentClosest:
    """:func:`segment_segment` for every pair of K segments a0-a1 (K, 3) and M segments b0-b1
    (M, 3): results are (K, M), at a cost that hardly grows with K and M.

    Dot products are matrix products, and Ericson's case analysis is folded into three
    clamped solves (s on the lines, t for that s, s for that t), which is exact for skew,
    parallel and zero-length segments alike (the denominators carry a 1e-300 guard).
    """
    a0, a1 = _points("segment_segment_grid", a0=a0, a1=a1)
    b0, b1 = _points("segment_segment_grid", b0=b0, b1=b1)
    if a0.ndim != 2 or b0.ndim != 2 or a0.shape[-1] != b0.shape[-1]:
        raise ShapeError(
            f"segment_segment_grid: a0, a1 must be (K, 3) and b0, b1 (M, 3) [m], got shapes "
            f"{a0.shape} and {b0.shape}"
        )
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


class BoxClosest(NamedTuple):
    """Closest points between a segment and the box [-h, h]^3 (box frame)."""

    s: np.ndarray  # (...,) segment parameter of the robot point
    p: np.ndarray  # (..., 3) point on the segment [m]
    q: np.ndarray  # (..., 3) point on the box surface [m]
    distance: np.ndarray  # (...,) [m]; minus the depth estimate when the segment enters
    normal: np.ndarray  # (..., 3) unit, from the box towards the segment
    inside: np.ndarray  # (...,) bool: the segment touches or enters the box


def segment_box(a0: ArrayLike, a1: ArrayLike, h: ArrayLike, *, checked: bool = True) -> BoxClosest:
    """Closest points between the segment a0-a1 and the axis-aligned box [-h, h] (box frame).

    Exact when the segment stays outside. Along the segment p(s) = a0 + s (a1 - a0) the
    squared distance to the box, sum_i max(|p_i(s)| - h_i, 0)^2, is a convex piecewise
    quadratic in s whose pieces meet where a coordinate crosses a face plane (at most six
    breakpoints). Its minimum is at a breakpoint, an end, or the minimizer of one piece's
    quadratic: all of them are evaluated at once. When the segment enters the box the
    distance is minus a penetration estimate: the largest depth min_i (h_i - |x_i|) over the
    ends and the midpoint of the chord inside the box.

    ``a0``, ``a1`` and the half extents ``h`` (>= 0) are ``(..., 3)`` [m], broadcastable;
    ``checked=False`` (the estimator's box batch) skips the checks.
    """
    if checked:
        a0, a1, h = _points("segment_box", (3,), a0=a0, a1=a1, h=h)
        if np.any(h < 0.0):
            raise ShapeError("segment_box: h (the half extents) must be >= 0 [m]")
    a0, a1, h = (np.asarray(v, dtype=float) for v in (a0, a1, h))
    if a0.shape != a1.shape:
        a0, a1 = np.broadcast_arrays(a0, a1)
    u = a1 - a0
    lo, hi = -h - a0, h - a0  # broadcast to the pairs' shape
    lead = lo.shape[:-1]
    if a0.shape[:-1] != lead:
        a0, u = np.broadcast_to(a0, lo.shape), np.broadcast_to(u, lo.shape)
    # --- outside: breakpoints, piece minimizers, best candidate
    u_ok = np.abs(u) > 1e-300
    u_s = np.where(u_ok, u, 1.0)
    inv_u = np.where(u_ok, 1.0 / u_s, 0.0)  # zero for a coordinate that does not change
    bp = np.concatenate([lo * inv_u, hi * inv_u, np.zeros((*lead, 1))], axis=-1)
    bp = np.minimum(np.maximum(bp, 0.0), 1.0)  # (..., 7): where pieces start (and s = 0)
    a0e, ue, he = a0[..., None, :], u[..., None, :], h[..., None, :]
    # The piece starting at each breakpoint: its active coordinates just after it and the
    # minimizer of its quadratic (exact when it lies in that piece; a candidate anyway).
    z = a0e + (bp + 1e-7)[..., None] * ue
    au = (np.abs(z) > he) * ue
    num = dot(au, np.sign(z) * he - a0e)
    s_star = np.minimum(np.maximum(num / (dot(au, ue) + 1e-300), 0.0), 1.0)
    cands = np.concatenate([bp, s_star, np.ones((*lead, 1))], axis=-1)  # (..., 15)
    ex = np.maximum(np.abs(a0e + cands[..., None] * ue) - he, 0.0)
    j = np.argmin(dot(ex, ex), axis=-1)
    flat = cands.reshape(-1, cands.shape[-1])
    s = flat[np.arange(flat.shape[0]), j.reshape(-1)].reshape(lead)
    p = a0 + s[..., None] * u
    q = np.minimum(np.maximum(p, -h), h)
    diff = p - q
    dist = np.sqrt(_dot(diff, diff))
    ok = dist > 1e-15
    normal = diff / (dist + 1e-300)[..., None]
    inside = np.zeros(dist.shape, dtype=bool)
    if not ok.all():
        # The segment touches or enters the box: clip it against the slabs.
        t1, t2 = lo / u_s, hi / u_s
        inside_slab = np.abs(a0) <= h
        lo = np.where(u_ok, np.minimum(t1, t2), np.where(inside_slab, -np.inf, np.inf))
        hi = np.where(u_ok, np.maximum(t1, t2), np.where(inside_slab, np.inf, -np.inf))
        t_in = np.maximum(np.max(lo, axis=-1), 0.0)
        t_out = np.minimum(np.min(hi, axis=-1), 1.0)
        inside = t_in <= t_out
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
