"""Input checks of the geometry's public entry points.

Every public entry point (shape and motion constructors, ``Shape.value`` and its siblings,
the ``Obstacle`` fields, :func:`~escort.geometry.closest_points`,
``DistanceEstimator.update``, ``ExactDistance.distances``...) turns its arguments into float
arrays here, or raises :class:`~escort.errors.ShapeError` naming the argument and the shape
it expects: a NaN or an infinity is never measured (a NaN point used to come back as NaN
from a sphere and as +inf, "far away", from a box or an ellipsoid).

The checks cost one or two numpy calls. The estimators' inner loops do not repeat them: they
call the unchecked kernels (``Shape.evaluate``, ``DistanceEstimator.update(...,
checked=False)``) on inputs checked once.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError

__all__ = [
    "ROTATION_TOLERANCE",
    "as_count",
    "as_finite",
    "as_nonnegative",
    "as_points",
    "as_positive",
    "as_rotation_matrix",
    "as_segments",
    "as_time",
]

#: Largest entry of |R R^T - I| accepted for a rotation matrix (the absolute tolerance of
#: :func:`escort.spatial.as_rotation`).
ROTATION_TOLERANCE = 1e-6

_POINT_SHAPES = {(2, 3): "(..., 3) or (..., 2)", (3,): "(..., 3)", (2,): "(..., 2)"}


def as_finite(value: object, name: str) -> float:
    """A finite float."""
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(out):
        raise ShapeError(f"{name} must be finite, got {value!r}")
    return out


def as_positive(value: object, name: str) -> float:
    """A finite, strictly positive float (a length [m], an exponent...)."""
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a positive number, got {value!r}") from exc
    if not math.isfinite(out) or out <= 0.0:
        raise ShapeError(f"{name} must be a positive finite number, got {value!r}")
    return out


def as_nonnegative(value: object, name: str) -> float:
    """A finite float >= 0 (a radius that may vanish, a frequency [Hz]...)."""
    out = as_finite(value, name)
    if out < 0.0:
        raise ShapeError(f"{name} must be >= 0, got {value!r}")
    return out


def as_count(value: object, name: str, minimum: int = 1) -> int:
    """An int >= ``minimum`` (a number of segments, of iterations...)."""
    try:
        out = int(value)  # type: ignore[call-overload]
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be an int, got {value!r}") from exc
    if out < minimum:
        raise ShapeError(f"{name} must be >= {minimum}, got {value!r}")
    return out


def as_time(t: object, owner: str) -> float:
    """A finite time [s] (a float, a numpy scalar or a 0-d array)."""
    return as_finite(t, f"{owner}: t")


def _float_array(value: ArrayLike, what: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{what}, got {value!r}") from exc


def as_points(
    x: ArrayLike, owner: str, name: str = "x", dims: tuple[int, ...] = (2, 3)
) -> np.ndarray:
    """``x`` as a float array of points ``(..., n)``, n in ``dims``, all finite."""
    expected = _POINT_SHAPES[dims]
    what = f"{owner}: {name} must be points of shape {expected} [m]"
    arr = _float_array(x, what)
    if arr.ndim == 0 or arr.shape[-1] not in dims:
        raise ShapeError(f"{what}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ShapeError(f"{what} with finite entries, got NaN or inf")
    return arr


def as_segments(
    segments: ArrayLike,
    owner: str,
    count: int | None = None,
    name: str = "segments",
    unit: str = "m",
) -> np.ndarray:
    """``segments`` as a finite float array ``(K, 2, 3)`` or ``(K, 2, 2)`` (K = ``count``
    when given): the two endpoints of each robot segment [m] (or their velocities [m/s],
    ``name="segment_velocities"``)."""
    k = "K" if count is None else str(count)
    what = f"{owner}: {name} must have shape ({k}, 2, 3) or ({k}, 2, 2) [{unit}]"
    seg = _float_array(segments, what)
    if (
        seg.ndim != 3
        or seg.shape[1:] not in ((2, 3), (2, 2))
        or (count is not None and seg.shape[0] != count)
    ):
        raise ShapeError(f"{what}, got shape {seg.shape}")
    if not np.isfinite(seg).all():
        raise ShapeError(f"{what} with finite entries, got NaN or inf")
    return seg


def as_rotation_matrix(value: ArrayLike, name: str) -> np.ndarray:
    """A finite (3, 3) rotation matrix: orthonormal within :data:`ROTATION_TOLERANCE`,
    det +1. Returned as given (not re-orthonormalized), so checked numbers do not change."""
    what = f"{name} must be a (3, 3) rotation matrix"
    R = _float_array(value, what)
    if R.shape != (3, 3):
        raise ShapeError(f"{what}, got shape {R.shape}")
    if not np.isfinite(R).all():
        raise ShapeError(f"{what} with finite entries, got NaN or inf")
    if float(np.abs(R @ R.T - np.eye(3)).max()) > ROTATION_TOLERANCE or np.linalg.det(R) < 0.0:
        raise ShapeError(
            f"{name} is not a rotation matrix (R R^T = I within {ROTATION_TOLERANCE:g}, "
            f"det +1): {R.tolist()}"
        )
    return R
