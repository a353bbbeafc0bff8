"""Spheres, capsules and planar circles in closed form: segment-segment distances.

A sphere is a capsule of zero length and a planar circle (a disc prism) a long vertical
capsule (:data:`~escort.geometry.base.PRISM_HALF_LENGTH`), so all of them are one
segment-segment problem between the robot's K axes and the obstacles' axes, solved for every
pair at once with matrix products
(:func:`~escort.geometry.segment.segment_segment_grid`, the obstacle side cached).
"""

from __future__ import annotations

from typing import cast

import numpy as np

from escort.geometry.base import PRISM_HALF_LENGTH, Shape
from escort.geometry.estimator.batch import Batch, BatchInput
from escort.geometry.fast_ops import dot, matvec
from escort.geometry.shapes import Capsule, Sphere

__all__ = ["CapsuleBatch", "fallback_normal", "outer_dot"]

_EZ = np.array([0.0, 0.0, 1.0])
_EX = np.array([1.0, 0.0, 0.0])


def fallback_normal(u_robot: np.ndarray, u_obs: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to both axes (or to one of them), for coincident points."""
    c = np.cross(u_robot, u_obs)
    for helper in (u_robot, u_obs):
        alt = np.cross(helper, _EZ)
        alt = np.where((np.sum(alt * alt, -1) > 1e-24)[..., None], alt, np.cross(helper, _EX))
        c = np.where((np.sum(c * c, -1) > 1e-24)[..., None], c, alt)
    n2 = np.sum(c * c, -1)
    ok = n2 > 1e-24
    return np.where(ok[..., None], c / np.sqrt(np.where(ok, n2, 1.0))[..., None], _EZ)


def outer_dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(N, M): the dot products of the rows of ``x`` (N, 3) with the rows of ``y`` (M, 3),
    each computed on its own (a broadcast ``vecdot``): unlike a matrix product (BLAS, whose
    rounding depends on the matrices' sizes), each entry is the same whatever the other rows,
    so a batch measured on a subset of its columns (the broad phase's awake ones) gets the
    same bits as measured whole (tests/geometry/test_broad_phase.py holds it)."""
    return dot(x[:, None, :], y[None, :, :])


class CapsuleBatch(Batch):
    """Exact: the closest points between each robot axis and each obstacle axis, less the radii."""

    def __init__(self, columns: slice, shapes: list[Shape], static: bool):
        super().__init__(columns, shapes, static)
        start, end, radius = [], [], []
        for s in cast("list[Sphere | Capsule]", shapes):
            if isinstance(s, Sphere) and s.dim == 3:  # a capsule of zero length
                start.append(s.center)
                end.append(s.center)
            elif isinstance(s, Sphere):  # a disc prism: a long vertical capsule
                start.append(s.center - np.array([0.0, 0.0, PRISM_HALF_LENGTH]))
                end.append(s.center + np.array([0.0, 0.0, PRISM_HALF_LENGTH]))
            else:
                start.append(s.p0)
                end.append(s.p1)
            radius.append(s.radius)
        # The obstacles' axes b0-b1 in their frames (Mc, 3) [m] and radii (Mc,) [m].
        self.start, self.end, self.radius = np.array(start), np.array(end), np.array(radius)
        self._world: tuple[np.ndarray, ...] | None = None

    def _world_axes(self, inputs: BatchInput) -> tuple[np.ndarray, ...]:
        """The obstacles' axes in the world, with the products every update reuses."""
        if self._world is None or not self.static:
            R, p = inputs.rotation[self.columns], inputs.origin[self.columns]
            b0 = matvec(R, self.start) + p  # (Mc, 3)
            v = matvec(R, self.end - self.start)
            self._world = (
                b0,
                v,
                dot(v, v)[None, :] + 1e-300,
                dot(v, b0)[None, :],
            )
        return self._world

    def compute(self, inputs: BatchInput) -> None:
        b0, v, ee, vb0 = self._world_axes(inputs)
        seg = inputs.segments
        a0, u = seg.start, seg.axis
        K = seg.n_segments
        ua = outer_dot(seg.axis_start, v)  # (2K, Mc): d1 . d2, then a0 . d2
        bb = ua[:K]
        c = seg.axis_dot_start[:, None] - outer_dot(u, b0)  # d1 . (a0 - b0)
        f = ua[K:] - vb0  # d2 . (a0 - b0)
        aa = seg.axis_len2[:, None]
        s = np.minimum(np.maximum((bb * f - c * ee) / (aa * ee - bb * bb + 1e-300), 0.0), 1.0)
        t = np.minimum(np.maximum((bb * s + f) / ee, 0.0), 1.0)
        s = np.minimum(np.maximum((bb * t - c) / aa, 0.0), 1.0)
        P = a0[:, None, :] + s[..., None] * u[:, None, :]
        diff = P - (b0 + t[..., None] * v)
        dn = np.sqrt(dot(diff, diff))
        N = diff / (dn + 1e-300)[..., None]
        if dn.min() <= 1e-15:
            fb = fallback_normal(
                np.broadcast_to(u[:, None, :], diff.shape), np.broadcast_to(v[None], diff.shape)
            )
            N = np.where((dn > 1e-15)[..., None], N, fb)
        gap = dn - self.radius  # axis to obstacle surface
        inputs.out.write(self.columns, gap - seg.radius[:, None], s, P, P - gap[..., None] * N, N)
