"""Small-array numpy helpers for the distance hot path.

With a handful of pairs every numpy call costs about a microsecond whatever its size, so the
estimator counts calls. numpy >= 2.0 has the ufuncs ``vecdot`` (and >= 2.2 ``matvec`` /
``vecmat``), about twice as fast as ``einsum`` on small stacks; older numpy gets the
``einsum``/``matmul`` equivalents.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["dot", "matvec", "vecmat"]

_Binary = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _einsum_dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:  # pragma: no cover - numpy < 2.0
    """Dot product over the last axis, broadcasting the others."""
    return np.einsum("...i,...i->...", x, y)


def _matmul_matvec(M: np.ndarray, x: np.ndarray) -> np.ndarray:  # pragma: no cover - < 2.2
    """``M @ x`` over stacks: M (..., 3, 3), x (..., 3)."""
    return np.matmul(M, x[..., None])[..., 0]


def _matmul_vecmat(x: np.ndarray, M: np.ndarray) -> np.ndarray:  # pragma: no cover - < 2.2
    """``x @ M`` (= M^T x) over stacks."""
    return np.matmul(x[..., None, :], M)[..., 0, :]


#: Dot product over the last axis, broadcasting the others.
dot: _Binary = np.vecdot if hasattr(np, "vecdot") else _einsum_dot
_new_matmul = hasattr(np, "matvec") and hasattr(np, "vecmat")
#: ``M @ x`` over stacks: M (..., 3, 3), x (..., 3) -> (..., 3).
matvec: _Binary = np.matvec if _new_matmul else _matmul_matvec
#: ``x @ M`` (= M^T x) over stacks.
vecmat: _Binary = np.vecmat if _new_matmul else _matmul_vecmat
