"""Rotations, rigid poses and their rates: the small SE(3) toolbox the geometry layer needs.

Conventions (DESIGN.md section 4): SI units, point axis last, quaternions in (x, y, z, w)
order, twists and accelerations ordered ``[linear; angular]`` in world axes, the linear part
being the velocity (acceleration) of the frame origin.

A rotation parameter given by a user (shape or motion constructors, scenario files) may be

- ``None``: the identity;
- a float: an angle [rad] about the z axis (the natural choice for planar shapes);
- three numbers: a rotation vector (axis times angle [rad]);
- four numbers: a unit quaternion ``(x, y, z, w)``;
- a 3x3 nested list or array: a rotation matrix (checked for orthonormality).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from escort.errors import ShapeError

__all__ = [
    "Pose",
    "as_point",
    "as_rotation",
    "exp_so3",
    "pose_matrix",
    "quaternion_matrix",
    "rot_z",
    "rotation_between",
    "skew",
]


class Pose(NamedTuple):
    """A rigid pose: ``x_world = R @ x_local + p``."""

    R: np.ndarray  # (3, 3)
    p: np.ndarray  # (3,) [m]


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix [w]x, [w]x @ v == cross(w, v); broadcasts over (..., 3)."""
    w = np.asarray(w, dtype=float)
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def exp_so3(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis times angle [rad]), Rodrigues' formula.

    R = I + a K + b K^2 with K = [r]x, a = sin(th)/th, b = (1 - cos(th))/th^2 (second-order
    series below 1e-4 rad). Scalar arithmetic: this is on the per-step path of spinning motions.
    """
    x, y, z = (float(v) for v in np.asarray(rotvec, dtype=float).reshape(3))
    th2 = x * x + y * y + z * z
    if th2 < 1e-8:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    return np.array(
        [
            [1.0 - b * (yy + zz), b * xy - a * z, b * xz + a * y],
            [b * xy + a * z, 1.0 - b * (xx + zz), b * yz - a * x],
            [b * xz - a * y, b * yz + a * x, 1.0 - b * (xx + yy)],
        ]
    )


def rot_z(angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion in (x, y, z, w) order (normalized here)."""
    x, y, z, w = np.asarray(q, dtype=float).reshape(4) / float(np.linalg.norm(q))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A rotation taking the direction ``a`` onto the direction ``b`` (both non-zero, (3,))."""
    a = np.asarray(a, dtype=float) / np.linalg.norm(a)
    b = np.asarray(b, dtype=float) / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(a @ b)
    if s < 1e-12:
        if c > 0.0:
            return np.eye(3)
        # Half turn about any axis perpendicular to a.
        helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        perp = np.cross(a, helper)
        return exp_so3(math.pi * perp / np.linalg.norm(perp))
    return exp_so3(axis / s * math.atan2(s, c))


def as_rotation(value, name: str = "rotation") -> np.ndarray:
    """Parse a user rotation parameter (see the module docstring) into a (3, 3) matrix."""
    if value is None:
        return np.eye(3)
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        angle = float(value)
        if not math.isfinite(angle):
            raise ShapeError(f"{name} must be finite, got {value!r}")
        return rot_z(angle)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"{name} must be an angle, a rotation vector, a quaternion (x, y, z, w) "
            f"or a 3x3 matrix, got {value!r}"
        ) from exc
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name} must be finite, got {value!r}")
    if arr.shape == (3, 3):
        if not np.allclose(arr @ arr.T, np.eye(3), atol=1e-6) or np.linalg.det(arr) < 0.0:
            raise ShapeError(f"{name} is not a rotation matrix (orthonormal, det +1): {value!r}")
        # Re-orthonormalize so that rounding in a file does not accumulate.
        u, _, vt = np.linalg.svd(arr)
        return u @ vt
    if arr.shape == (3,):
        return exp_so3(arr)
    if arr.shape == (4,):
        if np.linalg.norm(arr) < 1e-12:
            raise ShapeError(f"{name} quaternion must be non-zero, got {value!r}")
        return quaternion_matrix(arr)
    if arr.shape == (1,):
        return rot_z(float(arr[0]))
    raise ShapeError(
        f"{name} must be an angle, a rotation vector, a quaternion (x, y, z, w) "
        f"or a 3x3 matrix, got shape {arr.shape}"
    )


def as_point(value, name: str, dims: tuple[int, ...] = (2, 3)) -> np.ndarray:
    """A finite vector with one of the allowed lengths (a user parameter) as a float array."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"{name} must be a list of {' or '.join(map(str, dims))} numbers, got {value!r}"
        ) from exc
    if arr.ndim != 1 or arr.shape[0] not in dims:
        raise ShapeError(
            f"{name} must be a list of {' or '.join(map(str, dims))} numbers, got {value!r}"
        )
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name} must be finite, got {value!r}")
    return arr.copy()


def pose_matrix(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The 4x4 homogeneous matrix of (R, p)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T
