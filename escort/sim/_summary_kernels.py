"""Kernels of the run summary's per-step record (:meth:`escort.sim.summary.RunStats.add`):
the judge's minima and the estimator's error against the judge, each in one call instead of
a handful of numpy calls with their temporaries. Minima and differences are exact, so the
results are the reference's bit for bit (NaN propagated as numpy's ``min`` does).
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel


@kernel
def clearance_minima(clearance: np.ndarray, static: np.ndarray) -> tuple[float, float, float]:
    """(min over the pairs not ``static``, min over the ``static`` ones, min over all) of the
    judge's (R, C) clearances [m]; +inf for an empty set, NaN where a NaN takes part."""
    dynamic = fixed = every = math.inf
    dynamic_nan = fixed_nan = False
    rows, cols = clearance.shape
    for r in range(rows):
        for c in range(cols):
            d = clearance[r, c]
            if d != d:
                if static[r, c]:
                    fixed_nan = True
                else:
                    dynamic_nan = True
                continue
            if d < every:
                every = d
            if static[r, c]:
                if d < fixed:
                    fixed = d
            elif d < dynamic:
                dynamic = d
    if dynamic_nan:
        dynamic = math.nan
    if fixed_nan:
        fixed = math.nan
    if dynamic_nan or fixed_nan:
        every = math.nan
    return dynamic, fixed, every


@kernel
def estimator_error(
    rows: np.ndarray, cols: np.ndarray, active: np.ndarray, distance: np.ndarray
) -> tuple[bool, np.ndarray]:
    """(any pair active, |measured - exact| of the active pairs whose exact distance is
    finite), row by row: the judge's ``rows`` (R, Pj) read at columns ``cols`` (n,) against
    the controller's ``active`` (Ke, Pm) and ``distance`` (Ke, Pm) in their first n columns
    (R is Ke, or 1 broadcast over them); "any pair active" looks at every column."""
    n = cols.shape[0]
    Ke = active.shape[0]
    any_active = False
    for r in range(Ke):
        for c in range(active.shape[1]):
            if active[r, c]:
                any_active = True
    out = np.empty(Ke * n)
    m = 0
    for r in range(Ke):
        row = r if rows.shape[0] == Ke else 0
        for c in range(n):
            exact = rows[row, cols[c]]
            if active[r, c] and math.isfinite(exact):
                out[m] = abs(distance[r, c] - exact)
                m += 1
    return any_active, out[:m].copy()
