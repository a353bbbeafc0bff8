"""The agreement measure of the compiled fast path's tests (as tests/test_compiled.py's)."""

from __future__ import annotations

import numpy as np

#: Agreement of the two paths, relative to max(1, |x|).
TOL = 1e-10


def agree(fast: np.ndarray | float, reference: np.ndarray | float, what: str) -> None:
    a, b = np.asarray(fast, dtype=float), np.asarray(reference, dtype=float)
    assert a.shape == b.shape, what
    assert np.array_equal(np.isfinite(a), np.isfinite(b)), what
    scale = max(1.0, float(np.max(np.abs(b), initial=0.0)))
    err = float(np.max(np.abs(a - b), initial=0.0))
    assert err <= TOL * scale, f"{what}: {err:.3g} > {TOL:g} x {scale:.3g}"
