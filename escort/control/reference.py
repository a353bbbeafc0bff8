"""A moving frame: pose, twist and acceleration (the follower's reference of 6.2)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from escort.vec3 import cross3


class MovingFrame(NamedTuple):
    """A frame's pose and its first two time derivatives, world axes (6.2).

    ``x`` (3,) [m], ``R`` (3, 3); ``v`` (3,) [m/s] and ``omega`` (3,) [rad/s];
    ``a`` (3,) [m/s^2] and ``domega`` (3,) [rad/s^2]. The follower's reference is one
    (x_d, R_d, xdot_d, omega_d, xddot_d, omegadot_d); so is the leader's tool. Planar robots
    use ``x[:2]``, ``v[:2]``, ``a[:2]``.
    """

    x: np.ndarray
    R: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    a: np.ndarray
    domega: np.ndarray

    @property
    def T(self) -> np.ndarray:
        """The pose as a 4x4 homogeneous matrix."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.x
        return T

    @classmethod
    def static(cls, T: np.ndarray) -> MovingFrame:
        """A frame standing still at pose ``T``."""
        z = np.zeros(3)
        return cls(T[:3, 3].copy(), T[:3, :3].copy(), z, z, z, z)


#: The follower's reference (x_d, R_d and their derivatives) is a moving frame.
Reference = MovingFrame


def rigid_point_motion(
    frame: MovingFrame, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of the point x + r fixed to a moving frame.

    ``r`` is the point's current offset from the frame origin in world axes:
    v_p = v + omega x r, a_p = a + domega x r + omega x (omega x r).
    """
    w_r = cross3(frame.omega, r)
    a_p = frame.a + cross3(frame.domega, r) + cross3(frame.omega, w_r)
    return frame.x + r, frame.v + w_r, a_p
