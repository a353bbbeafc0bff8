"""Independent references shared by the geometry tests."""

from __future__ import annotations

import numpy as np


def golden(f, n_iter=90):
    """Minimize convex functions of s in [0, 1] (vectorized golden section): (s, f(s))."""
    g = (np.sqrt(5) - 1) / 2
    shape = np.shape(f(0.0))
    lo, hi = np.zeros(shape), np.ones(shape)
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(n_iter):
        left = f1 < f2
        hi, lo = np.where(left, x2, hi), np.where(left, lo, x1)
        x1, x2 = np.where(left, hi - g * (hi - lo), x2), np.where(left, x1, lo + g * (hi - lo))
        f1, f2 = f(x1), f(x2)
    s = 0.5 * (lo + hi)
    cands = [np.zeros(shape), np.ones(shape), s]
    vals = np.stack([f(c) for c in cands])
    return np.choose(np.argmin(vals, axis=0), cands), np.min(vals, axis=0)


def point_ellipsoid_distance(y, a):
    """Exterior point to axis-aligned ellipsoid: x_i = a_i^2 y_i / (a_i^2 + t), bisection on t."""
    lo, hi = np.zeros(y.shape[:-1]), np.full(y.shape[:-1], 1e3)
    for _ in range(200):
        t = 0.5 * (lo + hi)
        f = np.sum((a * y / (a * a + t[..., None])) ** 2, axis=-1) - 1.0
        lo, hi = np.where(f > 0, t, lo), np.where(f > 0, hi, t)
    return np.linalg.norm(y - a * a * y / (a * a + t[..., None]), axis=-1)
