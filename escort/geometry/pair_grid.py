"""The dense result of a distance backend: every (robot segment, obstacle) pair at one instant.

Both backends return it: :meth:`DistanceEstimator.update
<escort.geometry.estimator.DistanceEstimator.update>` (closed forms and the thesis's descent,
chapter 4) and :meth:`ExactDistance.update <escort.geometry.exact.ExactDistance.update>`
(coal). It is a (K, M) grid of all pairs, active or not; the avoidance layer's sparse
:class:`~escort.control.avoidance.Contacts` (one row per active pair) is built from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PairGrid"]


@dataclass(frozen=True)
class PairGrid:
    """Closest points of all (K robot segments x M obstacles) pairs at one instant.

    Attributes:
        distance: (K, M) [m] surface to surface, the robot capsule's radius included;
            negative when the capsule overlaps the obstacle (exact for closed-form pairs, an
            estimate for descent pairs whose axis enters the obstacle).
        d_dot: (K, M) [m/s] rate of the distance: (robot point velocity - obstacle point
            velocity) . normal, the robot point's velocity being (1 - s) v0 + s v1.
        segment_param: (K, M) s in [0, 1]: robot point = p0 + s (p1 - p0), the local
            coordinate for the point Jacobian of link k.
        robot_point: (K, M, 3) [m] the closest point on the segment *axis* (see
            :meth:`robot_surface_point` for the capsule surface).
        obstacle_point: (K, M, 3) [m] the closest point on the obstacle surface.
        normal: (K, M, 3) unit, from the obstacle towards the robot.
        active: (K, M) bool: unmasked and within the sensing range (the broad phase's survivors).
        penetrating: (K, M) bool: distance < 0.
        robot_radius: (K,) [m] the capsule radii used.
    """

    distance: np.ndarray
    d_dot: np.ndarray
    segment_param: np.ndarray
    robot_point: np.ndarray
    obstacle_point: np.ndarray
    normal: np.ndarray
    active: np.ndarray
    penetrating: np.ndarray
    robot_radius: np.ndarray

    @property
    def segment_index(self) -> np.ndarray:
        """(K, M) int: the robot segment (link) of each pair."""
        K, M = self.distance.shape
        return np.broadcast_to(np.arange(K)[:, None], (K, M))

    def robot_surface_point(self) -> np.ndarray:
        """(K, M, 3) [m] the closest point on the robot capsule's surface."""
        return self.robot_point - self.robot_radius[:, None, None] * self.normal
