"""The follower's task-space synchronization controller (5.5)-(5.11), (5.13)-(5.18), (6.20).

Feedback linearization with resolved acceleration: with U the commanded tool acceleration
[xddot; omegadot] (world axes),

    ddq = J^# (U - Jdot dq),        u = M(q) ddq + C(q, dq) dq + G(q)

(eq. 5.5 with C dq, not G dq; eq. 6.20 with M, not M^-1: docs/errata.md), where J^# is the
damped least-squares inverse J^T (J J^T + k^2 I)^-1 of chapter 7. escort reads the thesis's
"damping constant 1e-3" as the damping factor k of that inverse (its usual definition), so
k^2 = 1e-6 is added to J J^T: the inverse differs from J^-1 only where a singular value of J
falls towards k. (Adding 1e-3 itself would cost ~1 mm of tracking near the singular
passages of scenario 7.1.) The position loop is the PD (5.11) with scalar gains,

    U_p = xddot_d - kp (x - x_d) - kd (xdot - xdot_d),

and the orientation loop (section 5.7.1) gives Phi_e'' = -kdo Phi_e' - kpo Phi_e for the
roll-pitch-yaw error of R^T R_d. The gains are scalars, as section 6.2 requires for the
projected-error result (a scalar gain commutes with every projection S(n)).

Planar robots use the position rows only (J is 2x2, U = U_p[:2]).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from escort.control.avoidance import AvoidanceOutput
from escort.control.effort import prioritized_torque
from escort.control.orientation import orientation_command
from escort.control.tracking import TrackingError, tracking_error
from escort.errors import ControlError
from escort.robots.model import Kinematics
from escort.spatial import MovingFrame


class ControlOutput(NamedTuple):
    """What a follower controller computed in one step.

    ``tau`` (nq,) [N m] joint torques; ``ddq`` (nq,) commanded joint accelerations;
    ``U`` (6,) or (2,) commanded task acceleration (the joint-space law: ddq);
    ``error`` the step's :class:`TrackingError`; ``tracking_scale``, ``avoidance_scale``
    the scales that fitted the torques into the limits (:mod:`escort.control.effort`).
    """

    tau: np.ndarray
    ddq: np.ndarray
    U: np.ndarray
    error: TrackingError
    tracking_scale: float = 1.0
    avoidance_scale: float = 1.0


class FollowerController(ABC):
    """A follower law: evaluated state, reference and avoidance terms -> joint torques.

    Every law has the same interface, :meth:`command`; the loop computes the step's
    :class:`TrackingError` once (:func:`tracking_error`), hands it to the avoidance law and
    to :meth:`command`.
    """

    @abstractmethod
    def command(
        self,
        kin: Kinematics,
        ref: MovingFrame,
        avoidance: AvoidanceOutput | None = None,
        *,
        error: TrackingError | None = None,
        t: float = 0.0,
    ) -> ControlOutput:
        """Joint torques for the evaluated state ``kin`` at time ``t`` [s], the reference
        ``ref`` and this step's avoidance terms (None: no obstacles). ``error`` is the
        step's :func:`tracking_error` when the caller already has it."""


_ZERO3 = np.zeros(3)


def effective_limits(limits: np.ndarray | None) -> np.ndarray | None:
    """Per-joint torque limits [N m] as an array, or None when no joint has one."""
    if limits is None:
        return None
    limits = np.asarray(limits, dtype=float)
    if not np.isfinite(limits).any():
        return None
    if np.any(limits <= 0.0) or np.any(np.isnan(limits)):
        raise ControlError(f"torque limits must be positive per joint, got {limits}")
    return limits


def positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ControlError(f"controller gain {name} must be positive and finite, got {value}")
    return value


def damped_solve(J: np.ndarray, b: np.ndarray, damping_identity: np.ndarray) -> np.ndarray:
    """J^T (J J^T + k^2 I)^-1 b: the damped inverse of chapter 7 applied to b.

    ``damping_identity`` is k^2 I of J's row count.
    """
    return J.T @ np.linalg.solve(J @ J.T + damping_identity, b)


def singular_damping(JJt: np.ndarray, region: float, extra: float) -> float:
    """Extra squared damping near a singularity (Nakamura and Hanafusa's variable damping).

    With sigma the smallest singular value of J, it is extra^2 (1 - (sigma / region)^2)
    inside ``region`` and zero outside, so the inverse is untouched away from singular
    configurations and its gain 1 / sigma stays bounded by about 1 / (2 extra) near them.
    """
    sigma2 = float(np.linalg.eigvalsh(JJt)[0])
    if sigma2 >= region * region:
        return 0.0
    return extra * extra * (1.0 - max(sigma2, 0.0) / (region * region))


def variably_damped_solve(
    J: np.ndarray, b: np.ndarray, damping: float, region: float, extra: float
) -> np.ndarray:
    """J^T (J J^T + (k^2 + lambda^2) I)^-1 b with lambda^2 from :func:`singular_damping`."""
    JJt = J @ J.T
    JJt.flat[:: JJt.shape[0] + 1] += damping**2 + singular_damping(JJt, region, extra)
    return J.T @ np.linalg.solve(JJt, b)


class TaskSpaceController(FollowerController):
    """Resolved-acceleration tracking of the reference pose (sections 5.6-5.7, 6.3).

    ``kp`` [1/s^2], ``kd`` [1/s] position gains; ``kpo`` [1/s^2], ``kdo`` [1/s] orientation
    gains (all scalars, section 6.2); ``damping`` the damping factor k of the damped
    inverse (k^2 is added to J J^T); ``singular_region``, ``singular_extra``: variable
    damping near singularities (:func:`singular_damping`); ``torque_limits`` (nq,) [N m]:
    when the torques do not fit, the tracking part is scaled before the avoidance part
    (:mod:`escort.control.effort`; None or inf: no limit).
    """

    def __init__(
        self,
        kp: float,
        kd: float,
        kpo: float,
        kdo: float,
        *,
        damping: float = 1e-3,
        singular_region: float = 0.0,
        singular_extra: float = 0.0,
        planar: bool = False,
        torque_limits: np.ndarray | None = None,
    ) -> None:
        self.kp = positive("kp", kp)
        self.kd = positive("kd", kd)
        self.kpo = positive("kpo", kpo)
        self.kdo = positive("kdo", kdo)
        if not np.isfinite(damping) or damping < 0:
            raise ControlError(f"damping must be >= 0, got {damping}")
        self.damping = float(damping)
        if singular_region < 0 or singular_extra < 0:
            raise ControlError("singular_region and singular_damping must be >= 0")
        self.singular_region = float(singular_region)
        self.singular_extra = float(singular_extra)
        self.planar = planar
        self._damping_identity = self.damping**2 * np.eye(2 if planar else 6)
        self.torque_limits = effective_limits(torque_limits)

    def command(
        self,
        kin: Kinematics,
        ref: MovingFrame,
        avoidance: AvoidanceOutput | None = None,
        *,
        error: TrackingError | None = None,
        t: float = 0.0,
    ) -> ControlOutput:
        """Torques (6.20) for the reference, plus the avoidance terms (6.53), (6.91).

        The position loop adds ``avoidance.extra_position`` (3,) = W_p + gamma to U_p; the
        orientation loop adds ``avoidance.extra_orientation`` (3,) = F_o + beta inside
        R B (.) as in (6.91): U_o += R B(Phi_e) extra_orientation.
        """
        if error is None:
            error = tracking_error(kin, ref)
        if self.torque_limits is not None and avoidance is not None:
            return self._prioritized(kin, ref, avoidance, error, self.torque_limits)
        U_p = ref.a - self.kp * error.e - self.kd * error.e_dot  # (5.11)
        extra_orientation = None
        if avoidance is not None:
            U_p = U_p + avoidance.extra_position
            extra_orientation = avoidance.extra_orientation
        orientation = error.orientation
        if self.planar or orientation is None:
            J = kin.J[:2]
            U = U_p[:2]
            rhs = U - kin.jdot_dq[:2]
        else:
            J = kin.J
            U_o = orientation_command(
                orientation, ref.domega, self.kpo, self.kdo, extra=extra_orientation
            )
            U = np.concatenate([U_p, U_o])
            rhs = U - kin.jdot_dq
        ddq = self._solve(J, rhs)
        M, h = kin.dynamics()
        tau = M @ ddq + h
        if self.torque_limits is not None:  # no avoidance: the tracking part alone is scaled
            effort = prioritized_torque(
                *kin.dynamics(), ddq, np.zeros_like(ddq), self.torque_limits
            )
            return ControlOutput(effort.tau, effort.tracking * ddq, U, error, effort.tracking)
        return ControlOutput(tau, ddq, U, error)

    def _solve(self, J: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """J^# rhs with the (variably) damped inverse; ``rhs`` (rows,) or (rows, k)."""
        if self.singular_region > 0.0 and self.singular_extra > 0.0:
            return variably_damped_solve(
                J, rhs, self.damping, self.singular_region, self.singular_extra
            )
        return damped_solve(J, rhs, self._damping_identity)

    def _prioritized(
        self,
        kin: Kinematics,
        ref: MovingFrame,
        avoidance: AvoidanceOutput,
        error: TrackingError,
        limits: np.ndarray,
    ) -> ControlOutput:
        """(6.20) with the tracking and the avoidance parts solved apart and combined within
        the torque limits, avoidance first (:mod:`escort.control.effort`)."""
        U_p = ref.a - self.kp * error.e - self.kd * error.e_dot  # (5.11)
        orientation = error.orientation
        if self.planar or orientation is None:
            J = kin.J[:2]
            U_track = U_p[:2]
            U_avoid = avoidance.extra_position[:2]
            jdot_dq = kin.jdot_dq[:2]
        else:
            J = kin.J
            U_o = orientation_command(orientation, ref.domega, self.kpo, self.kdo)
            U_track = np.concatenate([U_p, U_o])
            extra = avoidance.extra_orientation
            R_B_extra = (
                _ZERO3 if extra is None else orientation.R @ orientation.B_times(extra.tolist())
            )
            U_avoid = np.concatenate([avoidance.extra_position, R_B_extra])
            jdot_dq = kin.jdot_dq
        both = self._solve(J, np.column_stack([U_track - jdot_dq, U_avoid]))
        effort = prioritized_torque(*kin.dynamics(), both[:, 0], both[:, 1], limits)
        ddq = effort.tracking * both[:, 0] + effort.avoidance * both[:, 1]
        U = effort.tracking * U_track + effort.avoidance * U_avoid
        return ControlOutput(effort.tau, ddq, U, error, effort.tracking, effort.avoidance)
