"""Which parts of the follower are measured: its capsules, or the tool sphere alone.

- **end effector only** (6.3): one body, a sphere of radius ``tool_radius`` at the tool
  point (default: the radius of the follower's last capsule);
- **whole robot** (6.9): every follower capsule.

Every distance source measures the same K bodies (the rows of its
:class:`~escort.sensing.contacts.PairBlock`).
"""

from __future__ import annotations

import numpy as np

from escort import compiled
from escort.robots.model import Kinematics, Robot
from escort.sensing import _link_kernels

__all__ = ["FollowerBodies"]


class FollowerBodies:
    """The K follower bodies measured each step: segments, their end-point velocities and
    radii. ``whole_robot`` picks every capsule, else the tool sphere of ``tool_radius`` [m]
    (default: the last capsule's radius)."""

    def __init__(self, robot: Robot, whole_robot: bool, tool_radius: float | None = None):
        self.robot = robot
        self.whole_robot = bool(whole_robot)
        self.tool_radius = float(robot.capsule_radii[-1] if tool_radius is None else tool_radius)
        if whole_robot:
            self.radii = robot.capsule_radii.copy()
            self.names = tuple(robot.capsule_names)
        else:
            self.radii = np.array([self.tool_radius])
            self.names = ("tool",)
        self.K = len(self.radii)
        # the capsule carrying each body (-1: the tool point)
        self.capsule = np.arange(self.K) if whole_robot else np.array([-1])
        self._point_segment = np.zeros((1, 2, 3))
        self._point_velocity = np.zeros((1, 2, 3))
        self._fast = compiled.active()
        self._support = robot.capsule_support

    def segments(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """(segments, end-point velocities), both (K, 2, 3) [m, m/s]: the capsule axes, or
        the tool point as a segment of zero length."""
        if self.whole_robot:
            if self._fast:  # the capsules as a contiguous copy: one compiled signature
                return _link_kernels.segments(
                    kin.joint_jacobians, kin.dq, self._support, kin.capsules
                )
            return kin.capsules, kin.capsule_velocities()
        seg, vel = self._point_segment, self._point_velocity
        seg[0, 0] = seg[0, 1] = kin.x
        vel[0, 0] = vel[0, 1] = kin.v[:3]
        return seg, vel
