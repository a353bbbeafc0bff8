"""The synchronization error of a step: position, velocity and orientation error (5.11), (5.13).

Computed once per control step by :func:`tracking_error` and read by the avoidance law
(gamma, beta and F_o need it) and by the follower law. Its compiled twin
(:mod:`escort.control._tracking_kernels`) is what :func:`tracking_error_function` hands a
stage built on the fast path (:mod:`escort.compiled`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from escort import compiled
from escort.control import _tracking_kernels
from escort.control.orientation import OrientationError
from escort.robots.model import Kinematics
from escort.spatial import MovingFrame

__all__ = ["TrackingError", "tracking_error", "tracking_error_function"]


class TrackingError(NamedTuple):
    """The synchronization error of one step, computed once and read by every stage.

    ``e`` (3,) = x - x_d [m] (5.11); ``e_dot`` (3,) = xdot - xdot_d [m/s];
    ``orientation`` the roll-pitch-yaw error (5.13), :class:`OrientationError` (``None`` for
    planar robots).
    """

    e: np.ndarray
    e_dot: np.ndarray
    orientation: OrientationError | None


def tracking_error(kin: Kinematics, ref: MovingFrame) -> TrackingError:
    """The :class:`TrackingError` of the evaluated state ``kin`` against the reference."""
    orientation = None if kin.robot.planar else OrientationError(kin.R, kin.v[3:], ref.R, ref.omega)
    return TrackingError(kin.x - ref.x, kin.v[:3] - ref.v, orientation)


def tracking_error_function() -> Callable[[Kinematics, MovingFrame], TrackingError]:
    """:func:`tracking_error`, or its compiled twin when a stage built now takes the fast
    path (:func:`escort.compiled.active`); the same errors either way."""
    return _compiled_tracking_error if compiled.active() else tracking_error


def _compiled_tracking_error(kin: Kinematics, ref: MovingFrame) -> TrackingError:
    """:func:`tracking_error` by the kernel (the planar error, which has no orientation
    part, and the raise at the roll-pitch-yaw singularity by the reference)."""
    if kin.robot.planar:
        return tracking_error(kin, ref)
    R, v, out = kin.R, kin.v, np.empty(15)
    angle, cf, sf, ct, st, c0, c1, c2, regular = _tracking_kernels.tracking_error(
        R.T @ ref.R, R, kin.x, v, ref.x, ref.v, ref.omega, out
    )
    if not regular:
        return tracking_error(kin, ref)
    orientation = OrientationError._of(
        out[6:9], out[9:12], R, (cf, sf, ct, st), (c0, c1, c2), angle, v[3:], out[12:15]
    )
    return TrackingError(out[:3], out[3:6], orientation)
