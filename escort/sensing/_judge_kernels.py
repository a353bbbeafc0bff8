"""Kernel of the exact judge's placement of its bodies
(:meth:`escort.sensing.judge.ClearanceJudge._place_bodies`): the midpoints and joint angles
of every capsule body in one call instead of a handful of numpy calls, written in place into
pinocchio's joint placements and configuration as the reference writes them.
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel


@kernel
def place_bodies(
    segments: np.ndarray,
    points: np.ndarray,
    roll_free: bool,
    midpoints: np.ndarray,
    angles: np.ndarray,
) -> None:
    """From the bodies' segments (B, 2, 3) [m]: their midpoints (B, 3) and spherical ZYX
    joint angles (B, 3) (azimuth atan2(uy, ux), pitch atan2(-uz, hypot(ux, uy)) = tilt -
    pi / 2 and, unless ``roll_free``, the spin of :func:`~escort.spatial.frame_with_z`'s
    basis: -azimuth for an axis up, azimuth - pi down), u = b - a; a body in ``points``
    (B,) bool (no length) is along z. Both outputs are written in place (views onto
    pinocchio's memory)."""
    for b in range(segments.shape[0]):
        a0, a1, a2 = segments[b, 0, 0], segments[b, 0, 1], segments[b, 0, 2]
        b0, b1, b2 = segments[b, 1, 0], segments[b, 1, 1], segments[b, 1, 2]
        midpoints[b, 0] = 0.5 * a0 + 0.5 * b0
        midpoints[b, 1] = 0.5 * a1 + 0.5 * b1
        midpoints[b, 2] = 0.5 * a2 + 0.5 * b2
        if points[b]:
            ux, uy, minus_uz = 0.0, 0.0, -1.0
        else:
            ux, uy, minus_uz = b0 - a0, b1 - a1, a2 - b2
        azimuth = math.atan2(uy, ux)
        angles[b, 0] = azimuth
        angles[b, 1] = math.atan2(minus_uz, math.hypot(ux, uy))
        if not roll_free:
            angles[b, 2] = azimuth - math.pi if minus_uz > 0.0 else -azimuth
