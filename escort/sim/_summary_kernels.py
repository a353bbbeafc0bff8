"""Kernel of the run summary's per-step record (:meth:`escort.sim.summary.RunStats.add`):
the judge's minima and the estimator's error against the judge in one call instead of a
dozen numpy calls with their temporaries. Minima and differences are exact, so the results
are the reference's bit for bit (NaN propagated as numpy's ``min`` does).
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel


@kernel
def avoidance_record(
    clearance: np.ndarray,
    static: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    active: np.ndarray,
    distance: np.ndarray,
) -> tuple[float, float, float, bool, np.ndarray]:
    """(min over the pairs not ``static``, min over the ``static`` ones, min over all) of the
    judge's (R, C) ``clearance`` [m] (+inf for an empty set, NaN where a NaN takes part);
    then whether any pair is ``active`` and |measured - exact| of the active pairs whose
    exact distance is finite, row by row: the judge's ``rows`` (R', Pj) read at columns
    ``cols`` (n,) against the controller's ``active`` (Ke, Pm) and ``distance`` (Ke, Pm) in
    their first n columns (R' is Ke, or 1 broadcast over them); "any pair active" looks at
    every column."""
    dynamic = fixed = math.inf  # a NaN, once met, stays (numpy's min)
    for r in range(clearance.shape[0]):
        for c in range(clearance.shape[1]):
            d = clearance[r, c]
            if static[r, c]:
                fixed = fixed if fixed != fixed or d >= fixed else d
            else:
                dynamic = dynamic if dynamic != dynamic or d >= dynamic else d
    every = dynamic if dynamic != dynamic or fixed >= dynamic else fixed
    Ke, n = active.shape[0], cols.shape[0]
    any_active = False
    for r in range(Ke):
        for c in range(active.shape[1]):
            any_active = any_active or active[r, c]
    errors = np.empty(Ke * n)
    m = 0
    for r in range(Ke):
        row = r if rows.shape[0] == Ke else 0
        for c in range(n):
            exact = rows[row, cols[c]]
            if active[r, c] and math.isfinite(exact):
                errors[m] = abs(distance[r, c] - exact)
                m += 1
    return dynamic, fixed, every, any_active, errors[:m].copy()
