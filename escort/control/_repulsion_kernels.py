"""The repulsive fields of :mod:`escort.control.repulsion` as numba kernels (the fast path).

The same formulas as :class:`~escort.control.repulsion.DistanceField` (5.1) and
:class:`~escort.control.repulsion.TimeToCollisionField` (5.4, with its implicit
discretization, guard, reach and push-out), pair by pair instead of as whole arrays, in the
reference's order of operations. A field hands its constants over as one float array
(:meth:`RepulsiveField.kernel_params <escort.control.repulsion.RepulsiveField.kernel_params>`,
laid out by the ``P_*`` indices below); a field of another kind has none and is evaluated by
the reference.

numpy's ``maximum``, ``minimum`` and ``clip`` propagate NaN where Python's ``max`` does not:
:func:`npmax` and :func:`npmin` are numpy's.
"""

from __future__ import annotations

import numpy as np

from escort.compiled import helper, kernel

# Layout of a field's parameter array (kernel_params).
P_KIND, P_ETA, P_D_MIN, P_HAS_CAP, P_MAX_FORCE = 0, 1, 2, 3, 4
P_RHO0, P_T0, P_DT, P_IMPLICIT = 5, 6, 7, 8
P_HAS_REACH, P_REACH, P_HAS_GUARD, P_GUARD_ETA, P_GUARD_RHO0, P_GUARD_D_MIN = 9, 10, 11, 12, 13, 14
P_MOBILITY_FLOOR, P_MAX_RATE = 15, 16
N_PARAMS = 17

KIND_DISTANCE, KIND_TTC = 0.0, 1.0


@helper
def npmax(x: float, y: float) -> float:
    """np.maximum of two floats (NaN if either is)."""
    if x >= y or x != x:
        return x
    return y


@helper
def npmin(x: float, y: float) -> float:
    """np.minimum of two floats (NaN if either is)."""
    if x <= y or x != x:
        return x
    return y


@helper
def distance_magnitude(eta: float, rho0: float, d: float) -> float:
    """(5.1) at a floored distance d [m]: eta (1/d - 1/rho0) / d^2 within rho0, else 0."""
    inv = 1.0 / d
    if d <= rho0:
        return eta * (inv - 1.0 / rho0) * inv * inv
    return 0.0


@helper
def _of_rate(eta: float, t0: float, rate: float) -> float:
    """(5.4) written with the closing rate r = 1 / T_c: eta (r - 1/T0) r^2 for r >= 1/T0."""
    if rate >= 1.0 / t0:
        return eta * (rate - 1.0 / t0) * rate * rate
    return 0.0


@helper
def _cap(fp: np.ndarray, mobility: float) -> float:
    """max_force / max(mu, floor) (the caller checks that the field has a cap)."""
    return fp[P_MAX_FORCE] / npmax(mobility, fp[P_MOBILITY_FLOOR])


@helper
def _implicit_rates(fp: np.ndarray, r0: np.ndarray, c: np.ndarray) -> None:
    """The implicit step's closing rates, in place of ``r0``: Newton's method on
    eta c r^2 (r - 1/T0) + r - r0 = 0 for the pushing pairs, all of them iterated until
    every one has converged (as the reference's vectorized loop does)."""
    a = 1.0 / fp[P_T0]
    eta = fp[P_ETA]
    n = len(r0)
    k = np.empty(n)
    pushing = np.zeros(n, dtype=np.bool_)
    r = np.empty(n)
    target = r0.copy()
    anyone = False
    for i in range(n):
        k[i] = eta * c[i]
        if r0[i] > a and k[i] > 0.0:
            pushing[i] = True
            anyone = True
            r[i] = npmin(r0[i], a + np.cbrt(r0[i] / k[i]))
    if not anyone:
        return
    for _ in range(60):
        done = True
        for i in range(n):
            if not pushing[i]:
                continue
            ri = r[i]
            h = k[i] * ri * ri * (ri - a) + ri - target[i]
            step = h / (k[i] * (3.0 * ri * ri - 2.0 * a * ri) + 1.0)
            ri = npmax(ri - step, a)
            r[i] = ri
            if not (abs(step) <= 1e-12 * ri):
                done = False
        if done:
            break
    for i in range(n):
        if pushing[i]:
            r0[i] = r[i]


@kernel
def field_magnitudes(
    fp: np.ndarray,
    d: np.ndarray,
    d_dot: np.ndarray,
    mobility: np.ndarray,
    closing: np.ndarray,
    use_closing: bool,
    out: np.ndarray,
) -> None:
    """The field ``fp`` at pairs (d [m], d_dot [m/s]) with mobilities ``mobility`` and, if
    ``use_closing``, closing accelerations ``closing`` [m/s^2], into ``out`` [m/s^2]: what
    ``field(d, d_dot, mobility, closing)`` returns (RepulsiveField.__call__)."""
    n = len(d)
    eta, d_min = fp[P_ETA], fp[P_D_MIN]
    has_cap = fp[P_HAS_CAP] != 0.0
    if fp[P_KIND] == KIND_DISTANCE:
        rho0 = fp[P_RHO0]
        for i in range(n):
            F = distance_magnitude(eta, rho0, npmax(d[i], d_min))
            out[i] = npmin(F, _cap(fp, mobility[i])) if has_cap else F
        return
    t0, dt, max_rate = fp[P_T0], fp[P_DT], fp[P_MAX_RATE]
    implicit = fp[P_IMPLICIT] != 0.0
    rate = np.empty(n)
    c = np.empty(n)
    for i in range(n):
        d_safe = npmax(d[i], d_min)
        if implicit:
            free = d_dot[i] + dt * closing[i] if use_closing else d_dot[i]
            rate[i] = npmin(npmax(-free / d_safe, -max_rate), max_rate)
            c[i] = dt * mobility[i] / d_safe
        else:
            rate[i] = npmin(npmax(-d_dot[i] / d_safe, -max_rate), max_rate)
    if implicit:
        _implicit_rates(fp, rate, c)
    reach = fp[P_REACH]
    for i in range(n):
        F = _of_rate(eta, t0, rate[i] if d[i] > 0.0 else 0.0)
        if fp[P_HAS_REACH] != 0.0:
            s = npmin(npmax((reach - d[i]) / (0.25 * reach), 0.0), 1.0)
            F = F * (s * s * (3.0 - 2.0 * s))
        if fp[P_HAS_GUARD] != 0.0:
            g = distance_magnitude(
                fp[P_GUARD_ETA], fp[P_GUARD_RHO0], npmax(d[i], fp[P_GUARD_D_MIN])
            )
            F = npmax(F, g)
        if d[i] <= 0.0:
            push = _cap(fp, mobility[i]) if has_cap else _of_rate(eta, t0, 2.0 / t0)
            F = npmax(F, push)
        out[i] = npmin(F, _cap(fp, mobility[i])) if has_cap else F
