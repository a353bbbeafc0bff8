"""One-off closest-point queries: the estimator run to convergence from its default start."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.base import Shape
from escort.geometry.checks import as_nonnegative, as_points
from escort.geometry.estimator.estimator import DistanceEstimator
from escort.geometry.obstacle import Obstacle

__all__ = ["Closest", "closest_points"]


class Closest(NamedTuple):
    """Result of :func:`closest_points` (leading dimensions of the query segments)."""

    distance: np.ndarray  # (...,) [m] minus ``radius``; negative on penetration
    robot_point: np.ndarray  # (..., 3) on the segment axis
    obstacle_point: np.ndarray  # (..., 3) on the shape surface
    normal: np.ndarray  # (..., 3) unit, from the shape towards the segment
    segment_param: np.ndarray  # (...,)
    penetrating: np.ndarray  # (...,) bool


def closest_points(
    shape: Shape | Obstacle,
    p0: ArrayLike,
    p1: ArrayLike,
    radius: float = 0.0,
    *,
    max_iterations: int = 200,
    tol: float = 1e-12,
    **options: Any,
) -> Closest:
    """Closest points between the segment p0-p1 (a point if p0 == p1) and ``shape``.

    ``shape`` is a :class:`Shape` (its frame is the world frame) or an :class:`Obstacle`
    (taken at t = 0). ``p0``, ``p1`` are ``(..., 3)`` (or ``(..., 2)``) [m], finite and
    broadcastable to one shape; every segment is solved at once. The estimator runs to
    convergence from its default start; ``radius`` [m] (a capsule) is subtracted from the
    distance. ``options`` go to :class:`DistanceEstimator` (e.g. ``closed_form=False`` to
    force the descent).
    """
    if not isinstance(shape, (Shape, Obstacle)):
        raise ShapeError(f"closest_points: shape must be a Shape or an Obstacle, got {shape!r}")
    a = as_points(p0, "closest_points", "p0")
    b = as_points(p1, "closest_points", "p1")
    if a.shape[-1] != b.shape[-1]:
        raise ShapeError(
            f"closest_points: p0 and p1 must both be (..., 3) or both (..., 2), got shapes "
            f"{a.shape} and {b.shape}"
        )
    try:
        a, b = np.broadcast_arrays(a, b)
    except ValueError as exc:
        raise ShapeError(
            f"closest_points: p0 and p1 must broadcast to one shape (..., {a.shape[-1]}), got "
            f"shapes {a.shape} and {b.shape}"
        ) from exc
    radius = as_nonnegative(radius, "closest_points: radius")
    lead = a.shape[:-1]
    planar = a.shape[-1] == 2
    seg = np.stack([a.reshape(-1, a.shape[-1]), b.reshape(-1, b.shape[-1])], axis=1)
    if planar:
        seg = np.concatenate([seg, np.zeros((*seg.shape[:-1], 1))], axis=-1)
    options.setdefault("sensing_range", 1e9)
    est = DistanceEstimator([shape], max(seg.shape[0], 1), radius, **options)
    c = est.converge(0.0, seg, max_iterations=max_iterations, tol=tol)
    d = c.distance[:, 0].reshape(lead)
    pts = [v[:, 0].reshape((*lead, 3)) for v in (c.robot_point, c.obstacle_point, c.normal)]
    if planar:
        pts = [v[..., :2] for v in pts]
    return Closest(
        d,
        pts[0],
        pts[1],
        pts[2],
        c.segment_param[:, 0].reshape(lead),
        c.penetrating[:, 0].reshape(lead),
    )
