"""Single 3-vector helpers for the control loop's hot path.

numpy's general routines (``np.cross`` above all) spend microseconds on argument handling
for one 3-vector; these do the same arithmetic on Python floats. Use numpy's vectorized
forms for arrays of vectors.
"""

from __future__ import annotations

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two (3,) vectors."""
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
    """[w]x (3, 3) with [w]x v = w x v."""
    w0, w1, w2 = w.tolist()
    return np.array([[0.0, -w2, w1], [w2, 0.0, -w0], [-w1, w0, 0.0]])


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
