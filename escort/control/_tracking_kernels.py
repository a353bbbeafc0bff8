"""The compiled fast path of the step's tracking error (:mod:`escort.control.tracking`).

:func:`tracking_error` is :func:`escort.control.tracking.tracking_error` with
:class:`escort.control.orientation.OrientationError` for a spatial robot, its Python-float
algebra in one call. The caller computes R_e = R^T R_d with numpy, as the reference does,
so that R_e is the reference's to the bit; from it on every formula is the reference's, in
its order, on the same libm functions (the error angle is the reference's own
:func:`~escort.control.orientation.error_angle`, compiled).
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import kernel
from escort.control.orientation import error_angle

_error_angle = kernel(error_angle)

#: |cos(theta_e)| below this is the representation singularity of B (orientation.B_SINGULAR).
B_SINGULAR = 1e-9


@kernel
def tracking_error(
    Re: np.ndarray,
    R: np.ndarray,
    x: np.ndarray,
    v: np.ndarray,
    x_d: np.ndarray,
    v_d: np.ndarray,
    omega_d: np.ndarray,
    out: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float, bool]:
    """(angle, cos phi, sin phi, cos theta, sin theta, B' Phi_e' (3 floats), whether B is
    invertible) of the error R_e = ``Re`` (3, 3) of the pose (``x``, ``R``) with twist ``v``
    (6,) against the reference (``x_d``, ``v_d``, ``omega_d``); ``out`` (15,) receives e,
    e_dot, Phi_e, Phi_e' and omega_e (5.11), (5.13), (6.28)."""
    for i in range(3):
        out[i] = x[i] - x_d[i]
        out[3 + i] = v[i] - v_d[i]
        out[12 + i] = omega_d[i] - v[3 + i]
    r00, r10, r11, r20, r21, r22 = Re[0, 0], Re[1, 0], Re[1, 1], Re[2, 0], Re[2, 1], Re[2, 2]
    r01, r02, r12 = Re[0, 1], Re[0, 2], Re[1, 2]
    phi = math.atan2(r10, r00)
    cf, sf = math.cos(phi), math.sin(phi)
    theta = math.atan2(-r20, cf * r00 + sf * r10)
    psi = math.atan2(r21, r22)
    ct, st = math.cos(theta), math.sin(theta)
    if abs(ct) < B_SINGULAR:
        return 0.0, cf, sf, ct, st, 0.0, 0.0, 0.0, False
    angle = _error_angle(r01, r02, r10, r12, r20, r21, r00 + r11 + r22)
    # R^T omega_e = B(Phi_e) Phi_e'
    w0 = R[0, 0] * out[12] + R[1, 0] * out[13] + R[2, 0] * out[14]
    w1 = R[0, 1] * out[12] + R[1, 1] * out[13] + R[2, 1] * out[14]
    w2 = R[0, 2] * out[12] + R[1, 2] * out[13] + R[2, 2] * out[14]
    dpsi = (cf * w0 + sf * w1) / ct
    dtheta = -sf * w0 + cf * w1
    dphi = w2 + st * dpsi
    out[6], out[7], out[8] = phi, theta, psi
    out[9], out[10], out[11] = dphi, dtheta, dpsi
    c0 = -dphi * cf * dtheta + (-dphi * ct * sf - dtheta * cf * st) * dpsi
    c1 = -dphi * sf * dtheta + (dphi * cf * ct - dtheta * sf * st) * dpsi
    c2 = -dtheta * ct * dpsi
    return angle, cf, sf, ct, st, c0, c1, c2, True
