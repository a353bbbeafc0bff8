"""Confidence intervals of a rate from k events in n trials (collision, divergence rates).

:func:`wilson` is the Wilson score interval (Wilson 1927), the default: close to its nominal
coverage even for rates near 0 or 1 and small n. :func:`clopper_pearson` is the exact
(conservative) interval from the beta distribution's quantiles (Clopper and Pearson 1934),
reported beside it: at 0 events out of n its upper end is 1 - (alpha / 2)^(1/n), about
3.7 / n at 95 %, the figure to quote for "no failure seen".
"""

from __future__ import annotations

import math

from scipy.stats import beta, norm

__all__ = ["clopper_pearson", "wilson"]


def _check(k: int, n: int, confidence: float) -> None:
    if not (0 <= k <= n and n >= 0):
        raise ValueError(f"need 0 <= k <= n, got k = {k}, n = {n}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval (low, high) of the rate k / n; (0, 1) when n = 0."""
    _check(k, n, confidence)
    if n == 0:
        return 0.0, 1.0
    z = float(norm.ppf(0.5 + confidence / 2))
    p = k / n
    center = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # at k = 0 (k = n) the end is 0 (1) exactly; the subtraction leaves rounding there
    low = 0.0 if k == 0 else max(0.0, center - half)
    high = 1.0 if k == n else min(1.0, center + half)
    return low, high


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact Clopper-Pearson interval (low, high) of the rate k / n; (0, 1) when n = 0."""
    _check(k, n, confidence)
    if n == 0:
        return 0.0, 1.0
    alpha = 1 - confidence
    low = 0.0 if k == 0 else float(beta.ppf(alpha / 2, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1 - alpha / 2, k + 1, n - k))
    return low, high
