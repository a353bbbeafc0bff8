"""Boxes in closed form (``closed_form="all"``), compiled: the fast path of
:class:`~escort.geometry.estimator.boxes.BoxBatch` (:mod:`escort.compiled`).

:func:`~escort.geometry.segment.segment_box` pair by pair, with its arithmetic (numpy's
``vecdot`` as OpenBLAS's fused chains, :func:`~escort.geometry.estimator.descent_kernels._dot`):
the candidates (the breakpoints where a coordinate crosses a face plane, each piece's
minimizer, the ends) and the first one of least squared distance, as ``np.argmin``. Where a
segment touches or enters a box (the slab clipping and the depth estimate) the kernel returns
False and the batch runs its reference update (it keeps no state).
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel
from escort.geometry.estimator.descent_kernels import _dot, _matvec, _max, _min, _vecmat

__all__ = ["segment_boxes"]


@kernel
def _closest(
    a: np.ndarray,
    u: np.ndarray,
    h: np.ndarray,
    bp: np.ndarray,
    cands: np.ndarray,
    au: np.ndarray,
    w: np.ndarray,
) -> float:
    """segment_box's outside branch for one pair (box frame): the segment parameter s
    (bp (7,), cands (15,), au and w (3,) are scratch)."""
    for i in range(3):
        inv_u = 1.0 / u[i] if abs(u[i]) > 1e-300 else 0.0
        bp[i] = _min(_max((-h[i] - a[i]) * inv_u, 0.0), 1.0)
        bp[3 + i] = _min(_max((h[i] - a[i]) * inv_u, 0.0), 1.0)
    bp[6] = 0.0
    for c in range(7):  # the piece starting at each breakpoint: its quadratic's minimizer
        t = bp[c] + 1e-7
        for i in range(3):
            z = a[i] + t * u[i]
            au[i] = (1.0 if abs(z) > h[i] else 0.0) * u[i]
            sg = 1.0 if z > 0.0 else (-1.0 if z < 0.0 else (0.0 if z == 0.0 else z))
            w[i] = sg * h[i] - a[i]
        num = _dot(au[0], au[1], au[2], w[0], w[1], w[2])
        den = _dot(au[0], au[1], au[2], u[0], u[1], u[2]) + 1e-300
        cands[c] = bp[c]
        cands[7 + c] = _min(_max(num / den, 0.0), 1.0)
    cands[14] = 1.0
    best, s = np.inf, 0.0
    for c in range(15):  # np.argmin: the first least, or the first NaN
        e0 = _max(abs(a[0] + cands[c] * u[0]) - h[0], 0.0)
        e1 = _max(abs(a[1] + cands[c] * u[1]) - h[1], 0.0)
        e2 = _max(abs(a[2] + cands[c] * u[2]) - h[2], 0.0)
        d2 = _dot(e0, e1, e2, e0, e1, e2)
        if c == 0 or d2 < best or (d2 != d2 and best == best):
            best, s = d2, cands[c]
        if best != best:
            break
    return s


@kernel
def segment_boxes(
    start: np.ndarray,
    end: np.ndarray,
    axis: np.ndarray,
    seg_radius: np.ndarray,
    rotation: np.ndarray,
    origin: np.ndarray,
    h: np.ndarray,
    c0: int,
    out_d: np.ndarray,
    out_s: np.ndarray,
    out_P: np.ndarray,
    out_Q: np.ndarray,
    out_N: np.ndarray,
) -> bool:
    """BoxBatch.compute: segments ``start``, ``end``, ``axis`` (K, 3) [m] and radii (K,)
    against the boxes [-h, h] (Mb, 3) [m] in the frames ``rotation`` (Mb, 3, 3), ``origin``
    (Mb, 3), into columns ``c0 ...`` of the (K, C) buffers. False (nothing to use) where a
    segment touches or enters a box: the reference's."""
    K, Mb = start.shape[0], h.shape[0]
    a, b, u = np.empty(3), np.empty(3), np.empty(3)
    bp, cands, au, w = np.empty(7), np.empty(15), np.empty(3), np.empty(3)
    p, q, diff = np.empty(3), np.empty(3), np.empty(3)
    for k in range(K):
        for j in range(Mb):
            R, o, hj = rotation[j], origin[j], h[j]
            a[0], a[1], a[2] = _vecmat(
                start[k, 0] - o[0], start[k, 1] - o[1], start[k, 2] - o[2], R
            )
            b[0], b[1], b[2] = _vecmat(end[k, 0] - o[0], end[k, 1] - o[1], end[k, 2] - o[2], R)
            for i in range(3):
                u[i] = b[i] - a[i]
            s = _closest(a, u, hj, bp, cands, au, w)
            for i in range(3):
                p[i] = a[i] + s * u[i]
                q[i] = _min(_max(p[i], -hj[i]), hj[i])
                diff[i] = p[i] - q[i]
            dist = math.sqrt((diff[0] * diff[0] + diff[1] * diff[1]) + diff[2] * diff[2])
            if not dist > 1e-15:
                return False
            e = dist + 1e-300
            n0, n1, n2 = diff[0] / e, diff[1] / e, diff[2] / e
            Q = _matvec(R, q[0], q[1], q[2])
            N = _matvec(R, n0, n1, n2)
            c = c0 + j
            out_d[k, c] = dist - seg_radius[k]
            out_s[k, c] = s
            for i in range(3):
                out_P[k, c, i] = start[k, i] + s * axis[k, i]
                out_Q[k, c, i] = Q[i] + o[i]
                out_N[k, c, i] = N[i]
    return True
