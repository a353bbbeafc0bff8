"""The compiled fast path of the damped inverse (:mod:`escort.control.inverse`).

:func:`damped_factor` is :meth:`escort.control.inverse.DampedInverse.of` in loops over a
(rows, nq) Jacobian (rows <= 6): the Gram matrix J J^T, the variable damping lambda^2, and
(J J^T + mu I)^-1. Two things differ in method, not in result:

- lambda^2 needs the smallest eigenvalue sigma_min^2 of J J^T only below epsilon^2
  (``region`` squared); above it lambda^2 = 0. So a Cholesky factorization of
  J J^T - epsilon^2 I decides first (it exists exactly when every eigenvalue exceeds
  epsilon^2), and only where it does not does the caller compute the eigenvalue (numpy's
  ``eigvalsh``, as the reference) and call again with it. lambda^2 is continuous at
  sigma_min = epsilon, so the rounding of the decision there moves it by ~1e-16 extra^2.
- the inverse comes from the Cholesky factor L L^T = J J^T + mu I, as L^-T L^-1 (numpy's
  ``inv`` eliminates with pivoting instead): both are backward stable, the two agree to
  about cond 1e-16 relative. Where the factor does not exist (mu = 0 and J singular to
  rounding) the caller takes the reference's way, which also raises where it raises.

The kernels allocate nothing: the caller hands them their scratch and output arrays (it
keeps their compile time short).
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel

#: :func:`damped_factor`'s status: the factor is done; the smallest eigenvalue is needed
#: (pass it as ``sigma2_min``); the Cholesky factor of J J^T + mu I does not exist.
DONE, NEEDS_EIGENVALUE, NOT_POSITIVE = 0, 1, 2


@kernel
def cholesky(A: np.ndarray, shift: float, L: np.ndarray) -> bool:
    """L (lower) with L L^T = A + shift I for the symmetric ``A`` (n, n); false where a
    pivot is not positive (A + shift I not positive definite, or NaN)."""
    n = A.shape[0]
    for j in range(n):
        for i in range(j, n):
            v = A[i, j] + shift if i == j else A[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            if i == j:
                if not v > 0.0:
                    return False
                L[j, j] = math.sqrt(v)
            else:
                L[i, j] = v / L[j, j]
    return True


@kernel
def damped_factor(
    J: np.ndarray,
    damping: float,
    region: float,
    extra: float,
    sigma2_min: float,
    gram: np.ndarray,
    L: np.ndarray,
    X: np.ndarray,
) -> tuple[float, float, int]:
    """(mu, lambda^2, status) of the damped inverse of ``J`` (rows, nq), with ``gram``
    (rows, rows) = J J^T and ``X`` = (J J^T + mu I)^-1 where the status is :data:`DONE`.

    ``region``, ``extra``: epsilon and lambda_max (``region`` 0: constant damping);
    ``sigma2_min``: the smallest eigenvalue of J J^T where known, else NaN (then, inside
    the region, the status is :data:`NEEDS_EIGENVALUE` and ``gram`` is J J^T). ``L``
    (rows, rows) scratch."""
    rows = J.shape[0]
    for i in range(rows):
        for j in range(i + 1):
            v = 0.0
            for k in range(J.shape[1]):
                v += J[i, k] * J[j, k]
            gram[i, j] = v
            gram[j, i] = v
    extra2 = 0.0
    region2 = region * region
    if region > 0.0 and extra > 0.0:
        if sigma2_min != sigma2_min:  # unknown: does J J^T - epsilon^2 I have a factor?
            if not cholesky(gram, -region2, L):
                return 0.0, 0.0, NEEDS_EIGENVALUE
        elif not sigma2_min >= region2:
            extra2 = extra * extra * (1.0 - max(sigma2_min, 0.0) / region2)
    mu = damping * damping + extra2
    if not cholesky(gram, mu, L):
        return mu, extra2, NOT_POSITIVE
    invert_factor(L, X)
    return mu, extra2, DONE


@kernel
def invert_factor(L: np.ndarray, X: np.ndarray) -> None:
    """X = (L L^T)^-1 = (L^-1)^T L^-1 for the lower-triangular ``L`` (n, n), which it
    overwrites."""
    n = L.shape[0]
    for j in range(n):  # L^-1, column by column, into X's lower triangle
        for i in range(n):
            v = 1.0 if i == j else 0.0
            for k in range(j, i):
                v -= L[i, k] * X[k, j]
            X[i, j] = v / L[i, i] if i >= j else 0.0
    for i in range(n):  # (L^-1)^T L^-1, symmetric, into L
        for j in range(i + 1):
            v = 0.0
            for k in range(i, n):
                v += X[k, i] * X[k, j]
            L[i, j] = v
            L[j, i] = v
    for i in range(n):
        for j in range(n):
            X[i, j] = L[i, j]
