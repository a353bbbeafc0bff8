"""The descent's update, compiled (the fast path of
:class:`~escort.geometry.estimator.descent_batch.DescentBatch`, :mod:`escort.compiled`).

The same mathematics as the readable batch, pair by pair instead of array by array, for the
batches whose shapes are one smooth piece each (spheres and ellipsoids, boxes by their exact
signed distance, cylinders, capsules) under the default ``"newton"`` rule with one iteration
per update: the broad phase (bounding spheres), the restarts on the bounding sphere (section
4.3.1), the curved projection onto the offset surface, the segment point (4.12), the Newton
slide in its trust radius and the far-side restarts.

The slide's metric has an eigenvalue of the damping (1e-9) along the segment, so the slide
amplifies rounding by about 1e9 there: the kernel repeats the reference's arithmetic to the
bit. numpy's ``vecdot``, ``matvec`` and ``vecmat`` run through OpenBLAS, whose length-3 dot
products are fused multiply-add chains (:func:`_dot`, :func:`_matvec`, :func:`_vecmat` repeat
their order), and the 3x3 solve is LAPACK's dgesv, called as numba's ``np.linalg.solve``
calls it. The rare cases (a projection whose line misses the model's zero set, which needs
the eigenvalues of the curved projection; an axis touching or entering a shape, the
penetration samples; an exactly singular metric) return :data:`FALLBACK` before any state is
changed, and the batch runs its reference update instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import cast

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.linalg import _LAPACK, F_INT_nptype

from escort.compiled import kernel

__all__ = ["BOX", "CAPSULE", "CYLINDER", "FALLBACK", "FAR", "OK", "QUADRIC", "update"]

#: Shape kinds (a batch's runs of primitives, one evaluation call each in the reference).
QUADRIC, BOX, CYLINDER, CAPSULE = 1, 2, 3, 4
#: What :func:`update` did: the step measured, the batch far (lower bounds written), or a case
#: left to the reference (nothing changed).
OK, FAR, FALLBACK = 0, 1, 2

#: LAPACK's dgesv as numba's np.linalg.solve calls it (scipy's LAPACK, the same bits as
#: numpy's on these systems), without that function's checks and copies (seconds of compile).
_xgesv = _LAPACK.numba_xgesv(types.float64)  # (scipy is imported when it is first called)
_KIND_D = ord("d")
_F_INT = F_INT_nptype
_TINY2 = 1e-60  # TINY_GRADIENT ** 2
_FAR_COS = 0.866
_NEAR_HYSTERESIS = 0.05


@intrinsic
def _fma_intrinsic(typingctx, a, b, c):  # type: ignore[no-untyped-def]
    """a * b + c rounded once (llvm.fma), as OpenBLAS's kernels compute."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                            "llvm.fma.f64")  # fmt: skip
        return builder.call(fn, args)

    return sig, codegen


#: (typed for mypy: the intrinsic's typing context is numba's, not the caller's)
_fma = cast("Callable[[float, float, float], float]", _fma_intrinsic)


@kernel
def _dot(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> float:
    """np.vecdot of two 3-vectors (OpenBLAS ddot: a chain of fused multiply-adds)."""
    return _fma(a2, b2, _fma(a1, b1, a0 * b0))


@kernel
def _matvec(R: np.ndarray, x0: float, x1: float, x2: float) -> tuple[float, float, float]:
    """np.matvec(R, x) for one 3x3 R (OpenBLAS dgemv's order)."""
    return (
        _fma(R[0, 2], x2, _fma(R[0, 0], x0, R[0, 1] * x1)),
        _fma(R[1, 2], x2, _fma(R[1, 0], x0, R[1, 1] * x1)),
        _fma(R[2, 2], x2, _fma(R[2, 0], x0, R[2, 1] * x1)),
    )


@kernel
def _vecmat(x0: float, x1: float, x2: float, R: np.ndarray) -> tuple[float, float, float]:
    """np.vecmat(x, R) = R^T x for one 3x3 R."""
    return (
        _fma(x2, R[2, 0], _fma(x1, R[1, 0], x0 * R[0, 0])),
        _fma(x2, R[2, 1], _fma(x1, R[1, 1], x0 * R[0, 1])),
        _fma(x2, R[2, 2], _fma(x1, R[1, 2], x0 * R[0, 2])),
    )


@kernel
def _max(a: float, b: float) -> float:
    """np.maximum (NaN propagates)."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@kernel
def _min(a: float, b: float) -> float:
    """np.minimum (NaN propagates)."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


@kernel
def _clip01(x: float) -> float:
    return _min(_max(x, 0.0), 1.0)


# ------------------------------------------------------------------ the shapes' evaluations
@kernel
def _cylinder_fast(prm: np.ndarray, Z1: np.ndarray, Z2: np.ndarray) -> np.ndarray:
    """Per run of shapes (prm[:, 15]: one evaluation call each in the reference), whether
    Cylinder._canonical takes its all-outside branch for the points Z1 and Z2 (n, Mg, 3)
    evaluated together (every point off the axis and outside: its radial unit x / rho is then
    computed as x * (1 / rho))."""
    n_runs = int(prm[-1, 15]) + 1
    rho_min = np.full(n_runs, np.inf)
    out_min = np.full(n_runs, np.inf)
    for j in range(Z1.shape[1]):
        if prm[j, 14] != CYLINDER:
            continue
        r = int(prm[j, 15])
        for i in range(Z1.shape[0] + Z2.shape[0]):
            z = Z1[i, j] if i < Z1.shape[0] else Z2[i - Z1.shape[0], j]
            rho = math.sqrt(z[0] * z[0] + z[1] * z[1])
            dr, dz = rho - prm[j, 0], abs(z[2]) - prm[j, 1]
            orr, ozz = _max(dr, 0.0), _max(dz, 0.0)
            out = math.sqrt(orr * orr + ozz * ozz)
            if not rho >= rho_min[r]:  # np.min: NaN wins
                rho_min[r] = rho
            if not out >= out_min[r]:
                out_min[r] = out
    fast = np.empty(n_runs, dtype=np.bool_)
    for r in range(n_runs):
        fast[r] = rho_min[r] > 0.0 and out_min[r] > 0.0
    return fast


@kernel
def _quadric(
    p: np.ndarray, z0: float, z1: float, z2: float, fast: bool, G: np.ndarray, H: np.ndarray
) -> float:
    """Sphere and Ellipsoid (shapes._quadric); p: scale (3), level, Hessian (9)."""
    g0, g1, g2 = (2.0 * p[0]) * z0, (2.0 * p[1]) * z1, (2.0 * p[2]) * z2
    bv = 0.5 * _dot(g0, g1, g2, z0, z1, z2) - p[3]
    G[0], G[1], G[2] = g0, g1, g2
    for r in range(3):
        for c in range(3):
            H[r, c] = p[4 + 3 * r + c]
    return bv


@kernel
def _box(
    p: np.ndarray, z0: float, z1: float, z2: float, fast: bool, G: np.ndarray, H: np.ndarray
) -> float:
    """Box.canonical_sdf (both of its branches, the same bits); p: half extents (3), dim."""
    q0, q1, q2 = abs(z0) - p[0], abs(z1) - p[1], abs(z2) - p[2]
    if p[3] == 2.0:
        q2 = -np.inf  # z never binds (a prism)
    qp0, qp1, qp2 = _max(q0, 0.0), _max(q1, 0.0), _max(q2, 0.0)
    out = math.sqrt(_dot(qp0, qp1, qp2, qp0, qp1, qp2))
    qmax = _max(_max(q0, q1), q2)
    bv = out + _min(qmax, 0.0)
    outside = out > 0.0
    inv_out = 1.0 / (out if outside else 1.0)
    s0 = 1.0 if z0 >= 0.0 else -1.0
    s1 = 1.0 if z1 >= 0.0 else -1.0
    s2 = 1.0 if z2 >= 0.0 else -1.0
    if outside:
        G[0], G[1], G[2] = (qp0 * inv_out) * s0, (qp1 * inv_out) * s1, (qp2 * inv_out) * s2
    else:  # the nearest face
        G[0] = (1.0 if q0 >= qmax else 0.0) * s0
        G[1] = (1.0 if q1 >= qmax else 0.0) * s1
        G[2] = (1.0 if q2 >= qmax else 0.0) * s2
    of = 1.0 if outside else 0.0
    qs = (q0, q1, q2)
    for r in range(3):
        ur = G[r] * of
        for c in range(3):
            d = ((1.0 if qs[r] > 0.0 else 0.0) * inv_out) if r == c else 0.0
            H[r, c] = (d - ur * ((G[c] * of) * inv_out)) * of
    return bv


@kernel
def _cylinder(
    p: np.ndarray, z0: float, z1: float, z2: float, fast: bool, G: np.ndarray, H: np.ndarray
) -> float:
    """Cylinder._canonical (``fast``: its all-outside branch); p: radius, half length."""
    r_, hl = p[0], p[1]
    rho = math.sqrt(z0 * z0 + z1 * z1)
    dr, dz = rho - r_, abs(z2) - hl
    orr, ozz = _max(dr, 0.0), _max(dz, 0.0)
    out = math.sqrt(orr * orr + ozz * ozz)
    bv = out + _min(_max(dr, dz), 0.0)
    sz = 1.0 if z2 >= 0.0 else -1.0
    if fast:
        outside, side_in = True, False
        inv_rho = 1.0 / rho
        ex, ey = z0 * inv_rho, z1 * inv_rho
        inv_out = 1.0 / out
        wr, wz = orr * inv_out, ozz * inv_out
    else:
        ok = rho > 0.0
        rho_s = rho if ok else 1.0
        ex = z0 / rho_s if ok else 1.0
        ey = z1 / rho_s if ok else 0.0
        outside = out > 0.0
        inv_out = 1.0 / (out if outside else 1.0)
        side_in = dr >= dz
        wr = orr * inv_out if outside else (1.0 if side_in else 0.0)
        wz = ozz * inv_out if outside else (0.0 if side_in else 1.0)
    G[0], G[1], G[2] = wr * ex, wr * ey, wz * sz
    rim = (orr > 0.0) and (ozz > 0.0)
    side = ((orr > 0.0) and (ozz == 0.0)) or ((not outside) and side_in)
    rim_inv = (1.0 if rim else 0.0) * inv_out
    c_rr = (rim_inv * wz) * wz
    c_rz = -(((rim_inv * wr) * wz) * sz)
    c_tt = ((1.0 if rim else 0.0) * wr + (1.0 if side else 0.0)) / _max(rho, 1e-6 * r_)
    exx, eyy, exy = ex * ex, ey * ey, ex * ey
    H[0, 0] = c_rr * exx + c_tt * eyy
    H[1, 1] = c_rr * eyy + c_tt * exx
    H[0, 1] = H[1, 0] = (c_rr - c_tt) * exy
    H[2, 2] = (rim_inv * wr) * wr
    H[0, 2] = H[2, 0] = c_rz * ex
    H[1, 2] = H[2, 1] = c_rz * ey
    return bv


@kernel
def _capsule(
    p: np.ndarray, z0: float, z1: float, z2: float, fast: bool, G: np.ndarray, H: np.ndarray
) -> float:
    """Capsule._canonical; p: p0 (3), u (3), |u|^2, radius, perp (3), the mask w (3)."""
    uu = p[6]
    uu_ok = uu > 1e-24
    d0, d1, d2 = z0 - p[0], z1 - p[1], z2 - p[2]
    s_raw = ((d0 * p[3] + d1 * p[4]) + d2 * p[5]) / (uu if uu_ok else 1.0)
    s = (_min(_max(s_raw, 0.0), 1.0)) if uu_ok else 0.0
    e0 = (d0 - s * p[3]) * p[11]
    e1 = (d1 - s * p[4]) * p[12]
    e2 = (d2 - s * p[5]) * p[13]
    rho = math.sqrt((e0 * e0 + e1 * e1) + e2 * e2)
    if rho > 1e-15:
        G[0], G[1], G[2] = e0 / rho, e1 / rho, e2 / rho
    else:
        G[0], G[1], G[2] = p[8], p[9], p[10]
    rho_c = _max(rho, 1e-6 * p[7])
    interior = (s_raw > 0.0) and (s_raw < 1.0) and uu_ok
    su = math.sqrt(uu if uu_ok else 1.0)
    inter = 1.0 if interior else 0.0
    uh = ((p[3] / su) * inter, (p[4] / su) * inter, (p[5] / su) * inter)
    for r in range(3):
        for c in range(3):
            e = p[11 + r] if r == c else 0.0
            H[r, c] = ((e - G[r] * G[c]) - uh[r] * uh[c]) / rho_c
    return rho - p[7]


@kernel
def _evaluate(
    prm: np.ndarray,
    j: int,
    z0: float,
    z1: float,
    z2: float,
    fast: bool,
    G: np.ndarray,
    H: np.ndarray,
) -> float:
    """beta (returned), its gradient G (3,) and Hessian H (3, 3) of shape j at the canonical
    point z: the one smooth piece of the shapes' canonical evaluations (shapes.py), order 2."""
    p = prm[j]
    kind = p[14]
    if kind == QUADRIC:
        return _quadric(p, z0, z1, z2, fast, G, H)
    if kind == BOX:
        return _box(p, z0, z1, z2, fast, G, H)
    if kind == CYLINDER:
        return _cylinder(p, z0, z1, z2, fast, G, H)
    return _capsule(p, z0, z1, z2, fast, G, H)


@kernel
def _evaluate_all(
    prm: np.ndarray,
    Z1: np.ndarray,
    Z2: np.ndarray,
    b1: np.ndarray,
    G1: np.ndarray,
    H1: np.ndarray,
    b2: np.ndarray,
    G2: np.ndarray,
    H2: np.ndarray,
) -> None:
    """The pieces at the points Z1 (n, Mg, 3) and Z2 (n or 0, Mg, 3) evaluated together (the
    reference's one call for both), into b1 (n, Mg), G1, H1 and b2, G2, H2."""
    fast = _cylinder_fast(prm, Z1, Z2)
    two = Z2.shape[0] > 0
    for j in range(Z1.shape[1]):
        f = fast[int(prm[j, 15])]
        for i in range(Z1.shape[0]):
            z = Z1[i, j]
            b1[i, j] = _evaluate(prm, j, z[0], z[1], z[2], f, G1[i, j], H1[i, j])
            if two:
                z = Z2[i, j]
                b2[i, j] = _evaluate(prm, j, z[0], z[1], z[2], f, G2[i, j], H2[i, j])


# ------------------------------------------------------------------ the broad phase
@kernel
def _canonical_segments(
    start: np.ndarray, axis: np.ndarray, rotation: np.ndarray, origin: np.ndarray, Mg: int
) -> tuple[np.ndarray, np.ndarray]:
    """The segments' starts A and axes U (K, Mg, 3) in the shapes' canonical frames."""
    K = start.shape[0]
    A, U = np.empty((K, Mg, 3)), np.empty((K, Mg, 3))
    for k in range(K):
        for j in range(Mg):
            R, p = rotation[j], origin[j]
            a0, a1, a2 = _vecmat(start[k, 0] - p[0], start[k, 1] - p[1], start[k, 2] - p[2], R)
            u0, u1, u2 = _vecmat(axis[k, 0], axis[k, 1], axis[k, 2], R)
            A[k, j, 0], A[k, j, 1], A[k, j, 2] = a0, a1, a2
            U[k, j, 0], U[k, j, 1], U[k, j, 2] = u0, u1, u2
    return A, U


@kernel
def _all_far(
    geo: np.ndarray,
    planar: bool,
    A: np.ndarray,
    U: np.ndarray,
    inv_len2: np.ndarray,
    seg_radius: np.ndarray,
    mask: np.ndarray,
    has_mask: bool,
    sensing_range: float,
    s_c: np.ndarray,
    dvec: np.ndarray,
    dc: np.ndarray,
    lower: np.ndarray,
) -> bool:
    """DescentBatch._broad_phase and whether every unmasked pair is beyond the sensing range
    by its bounding sphere (the ``(s, vector, distance, lower bound)`` written)."""
    near = False
    for k in range(A.shape[0]):
        for j in range(A.shape[1]):
            g = geo[j]
            m0, m1, m2 = g[5], g[6], g[7]
            u0, u1, u2 = U[k, j, 0], U[k, j, 1], U[k, j, 2]
            if planar:
                um0, um1, um2 = u0 * m0, u1 * m1, u2 * m2
                um = _dot(um0, um1, um2, um0, um1, um2)
                inv_m = 1.0 / (um if um > 1e-24 else 1.0) if um > 1e-24 else 0.0
            else:
                um0, um1, um2, inv_m = u0, u1, u2, inv_len2[k]
            a0, a1, a2 = A[k, j, 0], A[k, j, 1], A[k, j, 2]
            sc = _clip01(_dot(um0, um1, um2, g[0] - a0, g[1] - a1, g[2] - a2) * inv_m)
            v0 = ((a0 + sc * u0) - g[0]) * m0
            v1 = ((a1 + sc * u1) - g[1]) * m1
            v2 = ((a2 + sc * u2) - g[2]) * m2
            d = math.sqrt(_dot(v0, v1, v2, v0, v1, v2))
            lw = (d - g[3] if g[4] != 0.0 else -np.inf) - seg_radius[k]
            s_c[k, j], dc[k, j], lower[k, j] = sc, d, lw
            dvec[k, j, 0], dvec[k, j, 1], dvec[k, j, 2] = v0, v1, v2
            if lw <= sensing_range and (not has_mask or mask[k, j]):
                near = True
    return not near


@kernel
def _write_lower_bound(
    geo: np.ndarray,
    A: np.ndarray,
    U: np.ndarray,
    s_c: np.ndarray,
    dvec: np.ndarray,
    dc: np.ndarray,
    lower: np.ndarray,
    start: np.ndarray,
    axis: np.ndarray,
    rotation: np.ndarray,
    origin: np.ndarray,
    c0: int,
    out_d: np.ndarray,
    out_s: np.ndarray,
    out_P: np.ndarray,
    out_Q: np.ndarray,
    out_N: np.ndarray,
) -> None:
    """DescentBatch._write_lower_bound: far pairs, the bounding-sphere distance (a lower
    bound) and its points."""
    qc = np.empty(3)
    for k in range(A.shape[0]):
        for j in range(A.shape[1]):
            g = geo[j]
            d = dc[k, j]
            if d > 1e-12:
                nn = (dvec[k, j, 0] / d, dvec[k, j, 1] / d, dvec[k, j, 2] / d)
            else:
                nn = (1.0, 0.0, 0.0)
            sc = s_c[k, j]
            for x in range(3):
                pc = A[k, j, x] + sc * U[k, j, x]
                qc[x] = pc if g[5 + x] == 0.0 else g[x] + g[3] * nn[x]
            c = c0 + j
            lw = lower[k, j]
            out_d[k, c] = lw if abs(lw) < np.inf else np.inf
            out_s[k, c] = sc
            Q = _matvec(rotation[j], qc[0], qc[1], qc[2])
            Nw = _matvec(rotation[j], nn[0], nn[1], nn[2])
            for x in range(3):
                out_P[k, c, x] = start[k, x] + sc * axis[k, x]
                out_Q[k, c, x] = Q[x] + origin[j, x]
                out_N[k, c, x] = Nw[x]


# ------------------------------------------------------------------ starts
@kernel
def _unit(
    v0: float, v1: float, v2: float, f0: float, f1: float, f2: float
) -> tuple[float, float, float]:
    """descent._unit: v normalized, or the fallback f where it vanishes."""
    n2 = _dot(v0, v1, v2, v0, v1, v2)
    if n2 > 1e-60:
        r = math.sqrt(n2)
        return v0 / r, v1 / r, v2 / r
    return f0, f1, f2


@kernel
def _default_start(g: np.ndarray, A: np.ndarray, U: np.ndarray) -> tuple[float, float, float]:
    """descent.default_start of one pair: on the bounding sphere (centre g[0:3], radius g[3],
    metric g[5:8]), on the segment's side (section 4.3.1)."""
    m0, m1, m2 = g[5], g[6], g[7]
    u0, u1, u2 = U[0], U[1], U[2]
    a0, a1, a2 = A[0], A[1], A[2]
    um0, um1, um2 = u0 * m0, u1 * m1, u2 * m2
    um = _dot(um0, um1, um2, um0, um1, um2)
    inv_m = 1.0 / (um if um > 1e-24 else 1.0) if um > 1e-24 else 0.0
    w0, w1, w2 = g[0] * m0 - a0 * m0, g[1] * m1 - a1 * m1, g[2] * m2 - a2 * m2
    s = _clip01(_dot(um0, um1, um2, w0, w1, w2) * inv_m)
    P0, P1, P2 = a0 + s * u0, a1 + s * u1, a2 + s * u2
    if m2 == 0.0:  # planar: perpendicular in the plane
        q0, q1, q2 = -u1, u0, 0.0 * u2
    elif abs(u0) < 0.9 * math.sqrt(_dot(u0, u1, u2, u0, u1, u2)):  # np.cross(U, e_x)
        q0, q1, q2 = u1 * 0.0 - u2 * 0.0, u2 * 1.0 - u0 * 0.0, u0 * 0.0 - u1 * 1.0
    else:  # np.cross(U, e_y)
        q0, q1, q2 = u1 * 0.0 - u2 * 1.0, u2 * 0.0 - u0 * 0.0, u0 * 1.0 - u1 * 0.0
    f0, f1, f2 = _unit(q0, q1, q2, 1.0, 0.0, 0.0)
    e0, e1, e2 = _unit((P0 - g[0]) * m0, (P1 - g[1]) * m1, (P2 - g[2]) * m2, f0, f1, f2)
    return (
        P0 if m0 == 0.0 else g[0] + g[3] * e0,
        P1 if m1 == 0.0 else g[1] + g[3] * e1,
        P2 if m2 == 0.0 else g[2] + g[3] * e2,
    )


@kernel
def _start(
    prm: np.ndarray,
    geo: np.ndarray,
    restart: bool,
    A: np.ndarray,
    U: np.ndarray,
    psi: np.ndarray,
    fresh: np.ndarray,
    radius: np.ndarray,
    last_step: np.ndarray,
    last_len: np.ndarray,
    cur: np.ndarray,
    n_fresh: np.ndarray,
    n_radius: np.ndarray,
    n_last_step: np.ndarray,
    n_last_len: np.ndarray,
) -> bool:
    """The state this update starts from, into ``cur`` and the ``n_*`` arrays: the kept one,
    or (``restart``) DescentBatch._restart's, fresh pairs from the bounding sphere with a
    full trust radius. Returns ``restart``."""
    K, Mg = fresh.shape
    for k in range(K):
        for j in range(Mg):
            n_fresh[k, j] = fresh[k, j]
            n_radius[k, j] = radius[k, j]
            n_last_len[k, j] = last_len[k, j]
            for x in range(3):
                cur[k, j, x] = psi[k, j, x]
                n_last_step[k, j, x] = last_step[k, j, x]
            if restart:
                if fresh[k, j]:
                    cur[k, j, 0], cur[k, j, 1], cur[k, j, 2] = _default_start(
                        geo[j], A[k, j], U[k, j]
                    )
                    n_radius[k, j] = geo[j, 8]
                    n_last_step[k, j, 0] = n_last_step[k, j, 1] = n_last_step[k, j, 2] = 0.0
                    n_last_len[k, j] = np.inf
                n_fresh[k, j] = False
    return restart


# ------------------------------------------------------------------ one step of one pair
@kernel
def _trust_radius(dev: float, tl: float, rs: float, cap: float) -> float:
    """DescentBatch._slide's radius before the step: halved when the last step left the
    offset surface outwards, doubled (to the cap) when it used it and stayed on it."""
    grow = (abs(dev) < 0.05 * tl) and (tl >= 0.5 * rs) and abs(tl) < np.inf
    if dev > _max(0.25 * tl, 1e-9):
        rad = _min(rs, 0.5 * tl)
    elif grow:
        rad = _min(2.0 * rs, cap)
    else:
        rad = rs
    return _max(rad, 1e-6 * cap)


@kernel
def _slide(
    mu: float,
    convex: bool,
    U: np.ndarray,
    w: float,
    n: tuple[float, float, float],
    F: tuple[float, float, float],
    c: float,
    Hm: np.ndarray,
    rad: float,
    Mx: np.ndarray,
    rhs: np.ndarray,
    ipiv: np.ndarray,
) -> tuple[bool, float, float, float]:
    """descent._slide_one: the capped Riemannian Newton slide on one smooth piece (metric
    (1 + mu) I - w U U^T + c H, solved by LAPACK's dgesv as numpy does, in the buffers Mx
    (3, 3), rhs (2, 3), ipiv (3,)). (False, ...) where the metric is exactly singular."""
    n0, n1, n2 = n
    F0, F1, F2 = F
    Fn = _dot(n0, n1, n2, F0, F1, F2)
    S0, S1, S2 = F0 - Fn * n0, F1 - Fn * n1, F2 - Fn * n2
    for r in range(3):  # Fortran order: Mx[q, r] is the metric's (r, q)
        for q in range(3):
            Mx[q, r] = (((1.0 + mu) * (1.0 if r == q else 0.0)) - U[r] * (U[q] * w)) + c * Hm[r, q]
    rhs[0, 0], rhs[0, 1], rhs[0, 2] = S0, S1, S2  # the right-hand sides' columns
    rhs[1, 0], rhs[1, 1], rhs[1, 2] = n0, n1, n2
    if _xgesv(_KIND_D, 3, 2, Mx.ctypes, 3, ipiv.ctypes, rhs.ctypes, 3) != 0:
        return False, 0.0, 0.0, 0.0
    X = rhs.T
    y0, y1, y2 = X[0, 1], X[1, 1], X[2, 1]
    ratio = _dot(n0, n1, n2, X[0, 0], X[1, 0], X[2, 0]) / (_dot(n0, n1, n2, y0, y1, y2) + 1e-300)
    t0, t1, t2 = X[0, 0] - ratio * y0, X[1, 0] - ratio * y1, X[2, 0] - ratio * y2
    if not convex and not _dot(t0, t1, t2, S0, S1, S2) > 0.0:
        t0, t1, t2 = S0, S1, S2
    ln = math.sqrt(_dot(t0, t1, t2, t0, t1, t2))
    f = _min(1.0, rad / (ln + 1e-300))
    return True, t0 * f, t1 * f, t2 * f


@kernel
def _step(
    g: np.ndarray,
    A: np.ndarray,
    U: np.ndarray,
    inv_uu: float,
    psi: np.ndarray,
    b: float,
    G: np.ndarray,
    Hm: np.ndarray,
    radius: np.ndarray,
    last_step: np.ndarray,
    last_len: np.ndarray,
    k: int,
    j: int,
    psi_p: np.ndarray,
    psi_next: np.ndarray,
    P: np.ndarray,
    n: np.ndarray,
    F: np.ndarray,
    Mx: np.ndarray,
    rhs: np.ndarray,
    ipiv: np.ndarray,
) -> tuple[int, float, bool]:
    """One pair: descent.measure (the curved projection onto the offset level, the segment
    point (4.12)) then DescentBatch._advance (the slide in the trust radius). Writes psi_p,
    psi's next value, P, the normal n and F = P - psi_p, updates the trust radius and the
    last slide (radius[k, j], last_len[k, j], last_step (3,)); returns (status, s,
    landed)."""
    cap, level, mu, convex = g[8], g[9], g[10], g[11] != 0.0
    G0, G1, G2 = G[0], G[1], G[2]
    gg = _dot(G0, G1, G2, G0, G1, G2)
    inv_gn = 1.0 / math.sqrt(_max(gg, _TINY2))
    n0, n1, n2 = G0 * inv_gn, G1 * inv_gn, G2 * inv_gn
    # descent._projection_step with the Hessian
    target = b - level / inv_gn
    h0, h1, h2 = _matvec(Hm, G0, G1, G2)
    disc = gg * gg - (2.0 * target) * _dot(G0, G1, G2, h0, h1, h2)
    if not disc >= 0.0:
        return FALLBACK, 0.0, False  # the line misses: the curved projection (eigh)
    tau = (target + target) / ((gg + math.sqrt(_max(disc, 0.0))) + 1e-300)
    length = tau / inv_gn
    alen = abs(length)
    f = length * _max(-1.0, -cap / (alen + 1e-300))
    x0, x1, x2 = psi[0] + f * n0, psi[1] + f * n1, psi[2] + f * n2
    landed = alen <= cap
    # descent.at_segment
    u0, u1, u2 = U[0], U[1], U[2]
    a0, a1, a2 = A[0], A[1], A[2]
    s_raw = _dot(u0, u1, u2, x0 - a0, x1 - a1, x2 - a2) * inv_uu
    s = _clip01(s_raw)
    P0, P1, P2 = a0 + s * u0, a1 + s * u1, a2 + s * u2
    F0, F1, F2 = P0 - x0, P1 - x1, P2 - x2
    # DescentBatch._slide
    rad = _trust_radius(b * inv_gn - level, last_len[k, j], radius[k, j], cap)
    w = (1.0 if (s_raw > 0.0 and s_raw < 1.0) else 0.0) * inv_uu
    c = abs(_dot(n0, n1, n2, F0, F1, F2) * inv_gn)
    ok, t0, t1, t2 = _slide(mu, convex, U, w, (n0, n1, n2), (F0, F1, F2), c, Hm, rad, Mx, rhs, ipiv)
    if not ok:
        return FALLBACK, 0.0, False  # an exactly singular metric: the reference's plain step
    lf = 1.0 if landed else 0.0  # descent.newton_slide: no slide off the boundary
    t0, t1, t2 = t0 * lf, t1 * lf, t2 * lf
    if landed:
        rev = _dot(t0, t1, t2, last_step[0], last_step[1], last_step[2]) < 0.0
        radius[k, j] = 0.5 * rad if rev else rad
        last_step[0], last_step[1], last_step[2] = t0, t1, t2
        last_len[k, j] = math.sqrt(_dot(t0, t1, t2, t0, t1, t2))
    else:  # the radius this step's checks set, no step to judge next
        radius[k, j] = rad
        last_len[k, j] = np.inf
    psi_p[0], psi_p[1], psi_p[2] = x0, x1, x2
    psi_next[0], psi_next[1], psi_next[2] = x0 + t0, x1 + t1, x2 + t2
    P[0], P[1], P[2] = P0, P1, P2
    n[0], n[1], n[2] = n0, n1, n2
    F[0], F[1], F[2] = F0, F1, F2
    return OK, s, landed


# ------------------------------------------------------------------ the report
@kernel
def _below(x: np.ndarray, threshold: float) -> bool:
    """``x.min() < threshold`` as numpy reads it (a NaN minimum compares False)."""
    low = np.inf
    for v in x.ravel():
        if v != v:
            return False
        low = _min(low, v)
    return low < threshold


@kernel
def _far_side(b: float, G: np.ndarray, F: np.ndarray, settle: float) -> bool:
    """descent.far_side of one smooth piece: psi on the boundary and F pointing away."""
    F0, F1, F2 = F[0], F[1], F[2]
    G0, G1, G2 = G[0], G[1], G[2]
    fn = math.sqrt(_dot(F0, F1, F2, F0, F1, F2))
    gn = math.sqrt(_dot(G0, G1, G2, G0, G1, G2))
    return abs(b) <= settle * gn and _dot(G0, G1, G2, F0, F1, F2) < (-_FAR_COS * gn) * fn


@kernel
def _report(
    geo: np.ndarray,
    seg_radius: np.ndarray,
    sensing_range: float,
    cb: np.ndarray,
    cG: np.ndarray,
    b_at: np.ndarray,
    psi_p: np.ndarray,
    nrm: np.ndarray,
    Fv: np.ndarray,
    sv: np.ndarray,
    landed: np.ndarray,
    start: np.ndarray,
    axis: np.ndarray,
    rotation: np.ndarray,
    origin: np.ndarray,
    n_fresh: np.ndarray,
    c0: int,
    out_d: np.ndarray,
    out_s: np.ndarray,
    out_P: np.ndarray,
    out_Q: np.ndarray,
    out_N: np.ndarray,
) -> tuple[int, bool]:
    """DescentBatch._report: the points back from the offset level, the far-side restarts
    (into n_fresh), the outputs; (FALLBACK, _) where an axis touches or enters a shape (the
    penetration samples are the reference's). Returns (status, near)."""
    K, Mg = sv.shape
    gate = False
    dist = np.empty((K, Mg))
    for k in range(K):
        for j in range(Mg):
            level = geo[j, 9]
            F0, F1, F2 = Fv[k, j, 0], Fv[k, j, 1], Fv[k, j, 2]
            dF = math.sqrt(_dot(F0, F1, F2, F0, F1, F2)) + level
            if b_at[k, j] < 0.0 or dF <= 1e-9 + 3.0 * level:
                return FALLBACK, False
            if _dot(nrm[k, j, 0], nrm[k, j, 1], nrm[k, j, 2], F0, F1, F2) < -_FAR_COS * dF:
                gate = True
            dist[k, j] = dF - seg_radius[k]
    for k in range(K):
        for j in range(Mg):
            g = geo[j]
            F = Fv[k, j]
            if gate and landed[k, j] and _far_side(cb[k, j], cG[k, j], F, 0.05 * g[8]):
                n_fresh[k, j] = True
            e = math.sqrt(_dot(F[0], F[1], F[2], F[0], F[1], F[2])) + 1e-300
            N0, N1, N2 = F[0] / e, F[1] / e, F[2] / e
            level = g[9]
            Q = _matvec(
                rotation[j],
                psi_p[k, j, 0] - level * N0,
                psi_p[k, j, 1] - level * N1,
                psi_p[k, j, 2] - level * N2,
            )
            Nw = _matvec(rotation[j], N0, N1, N2)
            c = c0 + j
            s = sv[k, j]
            out_d[k, c] = dist[k, j]
            out_s[k, c] = s
            for x in range(3):
                out_P[k, c, x] = start[k, x] + s * axis[k, x]
                out_Q[k, c, x] = Q[x] + origin[j, x]
                out_N[k, c, x] = Nw[x]
    return OK, _below(dist, sensing_range - _NEAR_HYSTERESIS)


# ------------------------------------------------------------------ the update
@kernel
def update(
    prm: np.ndarray,
    geo: np.ndarray,
    flags: int,
    start: np.ndarray,
    axis: np.ndarray,
    inv_len2: np.ndarray,
    seg_radius: np.ndarray,
    rotation: np.ndarray,
    origin: np.ndarray,
    mask: np.ndarray,
    sensing_range: float,
    psi: np.ndarray,
    pb: np.ndarray,
    pG: np.ndarray,
    pH: np.ndarray,
    fresh: np.ndarray,
    radius: np.ndarray,
    last_step: np.ndarray,
    last_len: np.ndarray,
    n_psi: np.ndarray,
    n_b: np.ndarray,
    n_G: np.ndarray,
    n_H: np.ndarray,
    n_fresh: np.ndarray,
    n_radius: np.ndarray,
    n_last_step: np.ndarray,
    n_last_len: np.ndarray,
    c0: int,
    out_d: np.ndarray,
    out_s: np.ndarray,
    out_P: np.ndarray,
    out_Q: np.ndarray,
    out_N: np.ndarray,
) -> tuple[int, bool]:
    """One DescentBatch.compute (``"newton"``, one iteration, one smooth piece per shape).

    ``prm`` (Mg, 16): per shape its canonical parameters (14, by kind: see the shapes'
    functions above), its kind and its run (the reference's evaluation calls). ``geo``
    (Mg, 12): per shape the bounding centre (3), radius (0: unbounded), bounded (1/0), the
    metric (3), the trust-radius cap, the offset level, the damping and the convex flag.
    ``flags``: 1 check the broad phase (the batch was not near), 2 restart (fresh pairs or
    an adopted warm start), 4 the metric is planar somewhere, 8 a mask (K, Mg). Segments:
    ``start``, ``axis`` (K, 3) [m], ``inv_len2``, ``seg_radius`` (K,); ``rotation`` (Mg, 3,
    3), ``origin`` (Mg, 3) the columns' world frames. The state (psi (K, Mg, 3), its pieces
    b (K, Mg), G (K, Mg, 3), H (K, Mg, 3, 3), fresh, the trust radii, the last slide and its
    length) is read and its next value written to the ``n_*`` arrays; the outputs go to
    columns ``c0 ...`` of the (K, C) buffers. Returns (:data:`OK`, :data:`FAR` or
    :data:`FALLBACK`, near): with FAR the lower bounds are written and every pair is to be
    fresh; with FALLBACK nothing is usable."""
    K, Mg = psi.shape[0], psi.shape[1]
    A, U = _canonical_segments(start, axis, rotation, origin, Mg)
    if flags & 1:  # the broad phase, skipped while the batch was near
        s_c, dvec, dc, lower = (
            np.empty((K, Mg)),
            np.empty((K, Mg, 3)),
            np.empty((K, Mg)),
            np.empty((K, Mg)),
        )
        far = _all_far(geo, (flags & 4) != 0, A, U, inv_len2, seg_radius, mask, (flags & 8) != 0,
                       sensing_range, s_c, dvec, dc, lower)  # fmt: skip
        if far:
            _write_lower_bound(geo, A, U, s_c, dvec, dc, lower, start, axis, rotation, origin,
                               c0, out_d, out_s, out_P, out_Q, out_N)  # fmt: skip
            return FAR, False
    cur = np.empty((K, Mg, 3))
    restarted = _start(prm, geo, (flags & 2) != 0, A, U, psi, fresh, radius, last_step,
                       last_len, cur, n_fresh, n_radius, n_last_step, n_last_len)  # fmt: skip
    cb, cG, cH = pb, pG, pH
    if restarted:  # every pair evaluated again (DescentBatch._restart)
        cb, cG, cH = np.empty((K, Mg)), np.empty((K, Mg, 3)), np.empty((K, Mg, 3, 3))
        _evaluate_all(prm, cur, cur[:0], cb, cG, cH, cb, cG, cH)
    Mx, rhs, ipiv = np.empty((3, 3)), np.empty((2, 3)), np.empty(3, dtype=_F_INT)
    P = np.empty((K, Mg, 3))  # the segment points
    psi_p, nrm, Fv = np.empty((K, Mg, 3)), np.empty((K, Mg, 3)), np.empty((K, Mg, 3))
    sv = np.empty((K, Mg))
    landed = np.empty((K, Mg), dtype=np.bool_)
    for k in range(K):
        for j in range(Mg):
            status, sv[k, j], landed[k, j] = _step(
                geo[j], A[k, j], U[k, j], inv_len2[k], cur[k, j], cb[k, j], cG[k, j], cH[k, j],
                n_radius, n_last_step[k, j], n_last_len, k, j,
                psi_p[k, j], n_psi[k, j], P[k, j], nrm[k, j], Fv[k, j], Mx, rhs, ipiv,
            )  # fmt: skip
            if status != OK:
                return status, False
    # The pieces at psi's next value and at the segment points, one evaluation.
    b_at, G_at, H_at = np.empty((K, Mg)), np.empty((K, Mg, 3)), np.empty((K, Mg, 3, 3))
    _evaluate_all(prm, n_psi, P, n_b, n_G, n_H, b_at, G_at, H_at)
    return _report(geo, seg_radius, sensing_range, cb, cG, b_at, psi_p, nrm, Fv, sv, landed,
                   start, axis, rotation, origin, n_fresh, c0, out_d, out_s, out_P, out_Q,
                   out_N)  # fmt: skip
