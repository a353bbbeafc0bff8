"""Roll-pitch-yaw orientation error and its kinematics (3.44)-(3.46), (5.13)-(5.18), (6.22)-(6.28).

Roll-pitch-yaw angles Phi = (phi, theta, psi) are the ZYX Euler angles of eq. (3.44):
R = Rot_z(phi) Rot_y(theta) Rot_x(psi) (:func:`escort.spatial.rpy`). The orientation error
is the roll-pitch-yaw of R_e = R^T R_d (5.13), the rotation from the tool frame to the desired
frame in tool axes, which is singular only for a pitch *error* of +-90 degrees (not for a
desired pitch of 90).

With world angular velocities omega = J_omega dq and omega_d, eq. (5.14) reads
omega_e = omega_d - omega = R B(Phi_e) Phi_e', because d/dt R_e = [R^T omega_e]x R_e.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from escort.errors import SimulationError
from escort.spatial import cross3

#: |cos(theta_e)| below this is the representation singularity of B (pitch error 90 deg).
B_SINGULAR = 1e-9


def B_matrix(Phi: np.ndarray) -> np.ndarray:
    """B(Phi) with omega = B(Phi) Phi' for R = R(Phi), eq. (3.46)/(6.25)."""
    phi, theta = Phi[0], Phi[1]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array([[0.0, -sf, cf * ct], [0.0, cf, sf * ct], [1.0, 0.0, -st]])


def B_inverse(Phi: np.ndarray) -> np.ndarray:
    """B(Phi)^-1 in closed form; raises :class:`SimulationError` at cos(theta) = 0."""
    phi, theta = Phi[0], Phi[1]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    if abs(ct) < B_SINGULAR:
        raise SimulationError(
            "orientation error at the roll-pitch-yaw singularity (pitch error of 90 deg): "
            "B(Phi_e) is not invertible (5.14)"
        )
    return np.array([[cf * st / ct, sf * st / ct, 1.0], [-sf, cf, 0.0], [cf / ct, sf / ct, 0.0]])


def B_dot(Phi: np.ndarray, Phi_dot: np.ndarray) -> np.ndarray:
    """d/dt B(Phi) along Phi', eq. (6.27)."""
    phi, theta = Phi[0], Phi[1]
    dphi, dtheta = Phi_dot[0], Phi_dot[1]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array(
        [
            [0.0, -dphi * cf, -dphi * ct * sf - dtheta * cf * st],
            [0.0, -dphi * sf, dphi * cf * ct - dtheta * sf * st],
            [0.0, 0.0, -dtheta * ct],
        ]
    )


def error_angle(
    r01: float, r02: float, r10: float, r12: float, r20: float, r21: float, trace: float
) -> float:
    """The geodesic angle [rad] of a rotation R (its off-diagonal entries r_ij and its
    trace): atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2), well-conditioned at every angle,
    where acos((tr R - 1) / 2) loses half the digits near zero (an ulp of the trace is
    1.5e-8 rad there). The compiled tracking error compiles this same function."""
    s0, s1, s2 = r21 - r12, r02 - r20, r10 - r01
    return math.atan2(0.5 * math.sqrt(s0 * s0 + s1 * s1 + s2 * s2), 0.5 * (trace - 1.0))


class OrientationError:
    """Phi_e, Phi_e' and the orientation loop's command at one instant (5.13)-(5.18).

    ``R``, ``omega``: tool orientation and world angular velocity; ``R_d``, ``omega_d``: the
    reference's. Fields: ``Phi`` (3,) = rpy(R^T R_d) (5.13, :func:`escort.spatial.rpy`);
    ``Phi_dot`` (3,) = B^-1(Phi_e) R^T (omega_d - omega) (6.28); ``omega_e`` = omega_d - omega
    (5.14); ``angle`` the geodesic error angle [rad]. The 3x3 algebra runs on Python floats (it is
    on the control loop's hot path); :func:`B_matrix`, :func:`B_inverse` and :func:`B_dot`
    are the same formulas as arrays.
    """

    __slots__ = ("Phi", "Phi_dot", "R", "_B", "_Bdot_Phidot", "angle", "omega", "omega_e")

    def __init__(self, R: np.ndarray, omega: np.ndarray, R_d: np.ndarray, omega_d: np.ndarray):
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (R.T @ R_d).tolist()
        phi = math.atan2(r10, r00)
        cf, sf = math.cos(phi), math.sin(phi)
        theta = math.atan2(-r20, cf * r00 + sf * r10)
        psi = math.atan2(r21, r22)
        ct, st = math.cos(theta), math.sin(theta)
        if abs(ct) < B_SINGULAR:
            raise SimulationError(
                "orientation error at the roll-pitch-yaw singularity (pitch error of 90 deg): "
                "B(Phi_e) is not invertible (5.14)"
            )
        self.angle = error_angle(r01, r02, r10, r12, r20, r21, r00 + r11 + r22)
        omega_e = omega_d - omega
        w0, w1, w2 = (R.T @ omega_e).tolist()  # R^T omega_e = B(Phi_e) Phi_e'
        # Phi_e' = B^-1 R^T omega_e (6.28), B^-1 written out as in B_inverse
        dpsi = (cf * w0 + sf * w1) / ct
        dtheta = -sf * w0 + cf * w1
        dphi = w2 + st * dpsi
        # B' Phi_e' (6.27)
        self._Bdot_Phidot = (
            -dphi * cf * dtheta + (-dphi * ct * sf - dtheta * cf * st) * dpsi,
            -dphi * sf * dtheta + (dphi * cf * ct - dtheta * sf * st) * dpsi,
            -dtheta * ct * dpsi,
        )
        self._B = (cf, sf, ct, st)
        self.Phi = np.array([phi, theta, psi])
        self.Phi_dot = np.array([dphi, dtheta, dpsi])
        self.R = R
        self.omega = omega
        self.omega_e = omega_e

    @classmethod
    def _of(
        cls,
        Phi: np.ndarray,
        Phi_dot: np.ndarray,
        R: np.ndarray,
        B: tuple[float, float, float, float],
        Bdot_Phidot: tuple[float, float, float],
        angle: float,
        omega: np.ndarray,
        omega_e: np.ndarray,
    ) -> OrientationError:
        """The error with these fields, computed elsewhere (the compiled tracking error,
        :mod:`escort.control._tracking_kernels`); ``B`` is (cos phi, sin phi, cos theta,
        sin theta) of Phi_e, ``Bdot_Phidot`` B'(Phi_e) Phi_e'."""
        self = cls.__new__(cls)
        self.Phi, self.Phi_dot, self.R = Phi, Phi_dot, R
        self._B, self._Bdot_Phidot = B, Bdot_Phidot
        self.angle, self.omega, self.omega_e = angle, omega, omega_e
        return self

    def B_times(self, u: Sequence[float]) -> tuple[float, float, float]:
        """B(Phi_e) u for three floats u (3.46)."""
        cf, sf, ct, st = self._B
        return (-sf * u[1] + cf * ct * u[2], cf * u[1] + sf * ct * u[2], u[0] - st * u[2])

    def B_inverse_times(self, v: np.ndarray) -> np.ndarray:
        """B(Phi_e)^-1 v (3,) as in :func:`B_inverse` (5.34)."""
        cf, sf, ct, st = self._B
        v0, v1, v2 = v.tolist()
        first = (cf * v0 + sf * v1) / ct
        return np.array([st * first + v2, -sf * v0 + cf * v1, first])

    @property
    def B(self) -> np.ndarray:
        """B(Phi_e) as a (3, 3) array."""
        return B_matrix(self.Phi)


def orientation_command(
    err: OrientationError,
    domega_d: np.ndarray,
    kpo: float,
    kdo: float,
    extra: np.ndarray | None = None,
) -> np.ndarray:
    """Commanded tool angular acceleration u_o [rad/s^2] (world axes), section 5.7.1.

    u_o = omegadot_d - d/dt(R B) Phi_e' + R B (kpo Phi_e + kdo Phi_e' + extra), which with
    omegadot = u_o gives Phi_e'' = -kdo Phi_e' - kpo Phi_e (+ extra): kpo multiplies the
    angle error and kdo its rate (docs/errata.md: (5.16)-(5.18), (6.21) swap them).
    d/dt(R B) Phi_e' = [omega]x R B Phi_e' + R B' Phi_e' (6.26) and R B Phi_e' = omega_e
    (5.14), so the first part is omega x omega_e + R B' Phi_e'. ``extra`` (3,) is the
    (6.91) term B^-1 R^T W_o + beta of the whole-robot controller.
    """
    p0, p1, p2 = err.Phi.tolist()
    d0, d1, d2 = err.Phi_dot.tolist()
    u = [kpo * p0 + kdo * d0, kpo * p1 + kdo * d1, kpo * p2 + kdo * d2]
    if extra is not None:
        e0, e1, e2 = extra.tolist()
        u = [u[0] + e0, u[1] + e1, u[2] + e2]
    b0, b1, b2 = err.B_times(u)
    c0, c1, c2 = err._Bdot_Phidot
    inner = np.array([b0 - c0, b1 - c1, b2 - c2])
    return domega_d - cross3(err.omega, err.omega_e) + err.R @ inner
