"""One SO(3)/SE(3) toolkit for escort: rotations, roll-pitch-yaw, quaternions, moving frames.

Conventions (docs/architecture.md): SI units, point axis last, quaternions in (x, y, z, w)
order, twists and accelerations ordered ``[linear; angular]`` in world axes, the linear part
being the velocity (acceleration) of the frame origin.

**Roll-pitch-yaw** angles are the thesis's, eq. (3.44): Phi = (phi, theta, psi) with
R = Rot_z(phi) Rot_y(theta) Rot_x(psi). Pinocchio's ``rpy`` module orders the same angles the
other way round (roll about x first); :func:`rpy` and :func:`rpy_matrix` are the thesis's
order everywhere in escort (the controller, the logs, the report's figures).

Pinocchio provides the single-rotation operations (:func:`exp_so3`, :func:`log_so3`,
:func:`skew` of one vector). What it has no batched form of, :func:`quaternions_from_matrices`,
:func:`quaternion_matrices` and :func:`rpy_of_matrices`, is vectorized numpy here. A few
one-3-vector helpers (:func:`cross3`, :func:`skew3`) are written on Python floats because
they run on the control loop's hot path, where a numpy or binding call costs a microsecond.

A rotation parameter given by a user (shape or motion constructors, scenario files) may be

- ``None``: the identity;
- a float: an angle [rad] about the z axis (the natural choice for planar shapes);
- three numbers: a rotation vector (axis times angle [rad]);
- four numbers: a unit quaternion ``(x, y, z, w)``;
- a 3x3 nested list or array: a rotation matrix (checked for orthonormality);

see :func:`as_rotation`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from escort.errors import ShapeError

__all__ = [
    "MovingFrame",
    "as_point",
    "as_rotation",
    "cross",
    "cross3",
    "exp_so3",
    "frame_with_z",
    "log_so3",
    "pose_matrix",
    "quaternion_matrices",
    "quaternion_matrix",
    "quaternions_from_matrices",
    "rot_z",
    "rpy",
    "rpy_matrix",
    "rpy_of_matrices",
    "skew",
    "skew3",
]

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


# ---- cross products and skew matrices ---------------------------------------------------


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two (3,) vectors, on Python floats (hot path: ``np.cross`` costs ~10 us)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[2, 1, 0] = _LEVI_CIVITA[1, 0, 2] = -1.0


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis, broadcasting like numpy (einsum with the Levi-Civita
    tensor: the same numbers as ``np.cross``, at a fraction of its call overhead)."""
    return np.einsum("ijk,...j,...k->...i", _LEVI_CIVITA, a, b)


def skew3(w: np.ndarray) -> np.ndarray:
    """[w]x (3, 3) of one (3,) vector, on Python floats (hot path)."""
    w0, w1, w2 = w.tolist()
    return np.array([[0.0, -w2, w1], [w2, 0.0, -w0], [-w1, w0, 0.0]])


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix [w]x, [w]x @ v == cross(w, v); broadcasts over (..., 3)
    (one vector: pinocchio's ``skew``)."""
    w = np.asarray(w, dtype=float)
    if w.shape == (3,):
        return pin.skew(w)
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


# ---- rotations ------------------------------------------------------------------------------


def exp_so3(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis times angle [rad]): pinocchio's exp3."""
    return pin.exp3(np.asarray(rotvec, dtype=float).reshape(3))


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle [rad], angle in [0, pi]) of R: pinocchio's log3."""
    return pin.log3(np.asarray(R, dtype=float))


def rot_z(angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def frame_with_z(u: Sequence[float] | np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit vector ``u`` (3 floats), by Duff et al.'s
    branch-free orthonormal basis (2017): how a capsule or cylinder, symmetric about its z
    axis, is placed along a direction. Python floats: it runs per capsule and step."""
    zx, zy, zz = float(u[0]), float(u[1]), float(u[2])
    sign = 1.0 if zz >= 0.0 else -1.0
    s = -1.0 / (sign + zz)
    m = zx * zy * s
    return np.array(
        [
            [1.0 + sign * zx * zx * s, m, zx],
            [sign * m, sign + zy * zy * s, zy],
            [-sign * zx, -zy, zz],
        ]
    )


def pose_matrix(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The 4x4 homogeneous matrix of (R, p)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


# ---- roll-pitch-yaw (3.44)-(3.45), the thesis's order --------------------------------------


def rpy(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (phi, theta, psi) [rad] of a rotation matrix, eq. (3.45)."""
    phi = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(phi), math.sin(phi)
    theta = math.atan2(-R[2, 0], c * R[0, 0] + s * R[1, 0])
    psi = math.atan2(R[2, 1], R[2, 2])
    return np.array([phi, theta, psi])


def rpy_of_matrices(R: np.ndarray) -> np.ndarray:
    """:func:`rpy` of a stack of rotation matrices (..., 3, 3) -> (..., 3) [rad]."""
    R = np.asarray(R, dtype=float)
    phi = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    c, s = np.cos(phi), np.sin(phi)
    theta = np.arctan2(-R[..., 2, 0], c * R[..., 0, 0] + s * R[..., 1, 0])
    psi = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([phi, theta, psi], axis=-1)


def rpy_matrix(Phi: np.ndarray) -> np.ndarray:
    """Rot_z(phi) Rot_y(theta) Rot_x(psi), eq. (3.44)."""
    phi, theta, psi = Phi
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cf * ct, cf * st * sp - sf * cp, cf * st * cp + sf * sp],
            [sf * ct, sf * st * sp + cf * cp, sf * st * cp - cf * sp],
            [-st, ct * sp, ct * cp],
        ]
    )


# ---- quaternions (x, y, z, w) ----------------------------------------------------------------


def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) in (x, y, z, w) order
    (normalized here; a zero quaternion gives the identity)."""
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q / np.where(norm > 0, norm, 1.0), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of one quaternion (x, y, z, w) (normalized here)."""
    return quaternion_matrices(np.asarray(q, dtype=float).reshape(4))


def quaternions_from_matrices(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) in (x, y, z, w) order of rotation matrices (..., 3, 3).

    Shepperd's method, vectorized: for each matrix the largest of w, x, y, z is computed
    from the diagonal and the others from off-diagonal sums, so it is accurate everywhere.
    """
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = np.stack([trace, m00, m11, m22], axis=-1)
    pick = np.argmax(candidates, axis=-1)
    out = np.empty((*R.shape[:-2], 4))
    # case w largest
    s = np.sqrt(np.maximum(1.0 + trace, 1e-300)) * 2.0
    qw = np.stack(
        [
            (R[..., 2, 1] - R[..., 1, 2]) / s,
            (R[..., 0, 2] - R[..., 2, 0]) / s,
            (R[..., 1, 0] - R[..., 0, 1]) / s,
            0.25 * s,
        ],
        axis=-1,
    )
    sx = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300)) * 2.0
    qx = np.stack(
        [
            0.25 * sx,
            (R[..., 0, 1] + R[..., 1, 0]) / sx,
            (R[..., 0, 2] + R[..., 2, 0]) / sx,
            (R[..., 2, 1] - R[..., 1, 2]) / sx,
        ],
        axis=-1,
    )
    sy = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300)) * 2.0
    qy = np.stack(
        [
            (R[..., 0, 1] + R[..., 1, 0]) / sy,
            0.25 * sy,
            (R[..., 1, 2] + R[..., 2, 1]) / sy,
            (R[..., 0, 2] - R[..., 2, 0]) / sy,
        ],
        axis=-1,
    )
    sz = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300)) * 2.0
    qz = np.stack(
        [
            (R[..., 0, 2] + R[..., 2, 0]) / sz,
            (R[..., 1, 2] + R[..., 2, 1]) / sz,
            0.25 * sz,
            (R[..., 1, 0] - R[..., 0, 1]) / sz,
        ],
        axis=-1,
    )
    for case, q in enumerate((qw, qx, qy, qz)):
        mask = pick == case
        out[mask] = q[mask]
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


# ---- user rotation and point parameters ------------------------------------------------------


def as_rotation(value: object, name: str = "rotation") -> np.ndarray:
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


def as_point(value: object, name: str, dims: tuple[int, ...] = (2, 3)) -> np.ndarray:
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


# ---- a moving frame --------------------------------------------------------------------------


class MovingFrame(NamedTuple):
    """A frame's pose and its first two time derivatives, world axes (6.2).

    ``x`` (3,) [m] origin, ``R`` (3, 3) orientation; ``v`` (3,) [m/s] velocity of the origin
    and ``omega`` (3,) [rad/s]; ``a`` (3,) [m/s^2] and ``domega`` (3,) [rad/s^2]. The
    follower's reference (x_d, R_d, xdot_d, omega_d, xddot_d, omegadot_d) is one; so are the
    leader's tool and every obstacle's shape frame (a :class:`~escort.geometry.Motion` maps t
    to one). Planar robots use ``x[:2]``, ``v[:2]``, ``a[:2]``. Never modify the arrays in
    place: motions may hand back the same objects for what does not change.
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
        return pose_matrix(self.R, self.x)

    @property
    def twist(self) -> np.ndarray:
        """(6,) ``[v; omega]``."""
        return np.concatenate([self.v, self.omega])

    @property
    def acceleration(self) -> np.ndarray:
        """(6,) ``[a; domega]``."""
        return np.concatenate([self.a, self.domega])

    @classmethod
    def static(cls, T: np.ndarray) -> MovingFrame:
        """A frame standing still at pose ``T`` (4, 4)."""
        return cls.at_rest(T[:3, :3].copy(), T[:3, 3].copy())

    @classmethod
    def at_rest(cls, R: np.ndarray, x: np.ndarray) -> MovingFrame:
        """A frame standing still at (R, x); its rates are shared read-only zeros."""
        return cls(x, R, _ZERO3, _ZERO3, _ZERO3, _ZERO3)

    def transform(self, x_local: np.ndarray) -> np.ndarray:
        """World coordinates of local points ``(..., 3)``."""
        return np.asarray(x_local) @ self.R.T + self.x

    def point_velocity(self, x_world: np.ndarray) -> np.ndarray:
        """Velocity [m/s] of the frame-fixed material point now at ``x_world`` ``(..., 3)``."""
        r = np.asarray(x_world) - self.x
        return self.v + np.cross(self.omega, r)

    def point_acceleration(self, x_world: np.ndarray) -> np.ndarray:
        """Acceleration [m/s^2] of the frame-fixed point now at ``x_world`` ``(..., 3)``."""
        r = np.asarray(x_world) - self.x
        return self.a + np.cross(self.domega, r) + np.cross(self.omega, np.cross(self.omega, r))

    def rigid_point(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration of the point x + r fixed to the frame, ``r``
        (3,) its offset from the origin in world axes (hot path: Python-float crosses):
        v_p = v + omega x r, a_p = a + domega x r + omega x (omega x r)."""
        w_r = cross3(self.omega, r)
        a_p = self.a + cross3(self.domega, r) + cross3(self.omega, w_r)
        return self.x + r, self.v + w_r, a_p
