"""The robot's K segments of one update, with the per-segment terms every batch reuses."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from escort.geometry.fast_ops import dot

__all__ = ["SegmentBatch"]


class SegmentBatch(NamedTuple):
    """The K robot segments (capsule axes) p0-p1 of one update, world frame.

    Built once per update and read by every batch (a NamedTuple: it is built every control
    step, where a frozen dataclass costs a microsecond more).
    """

    n_segments: int  # K
    endpoints: np.ndarray  # (2K, 3) [m] the K start points, then the K end points
    start: np.ndarray  # (K, 3) [m] p0 (a view of endpoints)
    end: np.ndarray  # (K, 3) [m] p1 (a view of endpoints)
    axis: np.ndarray  # (K, 3) [m] u = p1 - p0
    axis_start: np.ndarray  # (2K, 3) [m] u, then p0 (one product with an obstacle axis for both)
    axis_len2: np.ndarray  # (K,) [m^2] |u|^2 + 1e-300 (a safe divisor)
    axis_dot_start: np.ndarray  # (K,) [m^2] u . p0
    inv_len2: np.ndarray  # (K,) [1/m^2] 1 / |u|^2, 0 for a zero-length segment (a point)
    radius: np.ndarray  # (K,) [m] the capsule radii

    @classmethod
    def of(cls, segments: np.ndarray, radius: np.ndarray) -> SegmentBatch:
        """From checked ``segments`` (K, 2, 3) [m] and capsule radii (K,) [m]."""
        K = segments.shape[0]
        endpoints = segments.transpose(1, 0, 2).reshape(2 * K, 3)
        start = endpoints[:K]
        end = endpoints[K:]
        axis_start = np.empty((2 * K, 3))
        axis = axis_start[:K]
        np.subtract(end, start, out=axis)
        axis_start[K:] = start
        len2 = dot(axis, axis)
        axis_len2 = len2 + 1e-300
        return cls(
            K,
            endpoints,
            start,
            end,
            axis,
            axis_start,
            axis_len2,
            dot(axis, start),
            np.where(len2 > 1e-24, 1.0 / axis_len2, 0.0),
            radius,
        )
