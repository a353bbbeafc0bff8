"""The follower's task-space synchronization controller (5.5)-(5.11), (5.13)-(5.18), (6.20).

Feedback linearization with resolved acceleration: with U the commanded tool acceleration
[xddot; omegadot] (world axes),

    ddq = J^# (U - Jdot dq),        u = M(q) ddq + C(q, dq) dq + G(q)

(eq. 5.5 with C dq, not G dq; eq. 6.20 with M, not M^-1: docs/errata.md), where J^# is the
damped least-squares inverse J^T (J J^T + mu I)^-1 of chapter 7, with mu = k^2 (the thesis's
"damping constant 1e-3" read as the damping factor k) plus a variable damping that grows
only near singularities (:mod:`escort.control.inverse`). The part of the joint space the task
leaves free gets a damped posture term. The position loop is the PD (5.11) with scalar gains,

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

from escort import compiled
from escort.control import _follower_kernels as fk
from escort.control.avoidance import AvoidanceOutput
from escort.control.effort import Effort, fit_command, prioritized_torque
from escort.control.inverse import EXTRA, REGION, DampedFactor, DampedInverse
from escort.control.limits import ENVELOPE_ROUNDING, JointLimits
from escort.control.orientation import OrientationError, orientation_command
from escort.control.tracking import TrackingError, tracking_error
from escort.errors import ControlError
from escort.robots.model import Kinematics
from escort.spatial import MovingFrame


class ControlOutput(NamedTuple):
    """What a follower controller computed in one step.

    ``tau`` (nq,) [N m] joint torques; ``ddq`` (nq,) commanded joint accelerations;
    ``U`` (6,) or (2,) commanded task acceleration (the joint-space law: ddq);
    ``error`` the step's :class:`TrackingError`; ``tracking_scale``, ``avoidance_scale``
    the scales that fitted the torques into the limits (:mod:`escort.control.effort`);
    ``limited`` whether the joint limits' envelope clipped the command
    (:mod:`escort.control.limits`).
    """

    tau: np.ndarray
    ddq: np.ndarray
    U: np.ndarray
    error: TrackingError
    tracking_scale: float = 1.0
    avoidance_scale: float = 1.0
    limited: bool = False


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
#: The kernel's orientation arguments where the law has no orientation loop (planar): a
#: zero error with R a view of a pose, as the real ones are (one compiled signature).
_NO_ORIENTATION = OrientationError(np.eye(4)[:3, :3], _ZERO3, np.eye(3), _ZERO3)
#: Default posture gains [1/s^2], [1/s]: critically damped, a 0.3 s time constant, well
#: below the task's (kp = 100).
POSTURE_KP = 10.0
POSTURE_KD = 2.0 * np.sqrt(POSTURE_KP)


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


def on_envelope(ddq: np.ndarray, bounds: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether ``ddq`` is inside the envelope ``bounds`` (lo, hi), to rounding."""
    lo, hi = bounds
    slack_lo = ENVELOPE_ROUNDING * np.maximum(1.0, np.abs(lo))
    slack_hi = ENVELOPE_ROUNDING * np.maximum(1.0, np.abs(hi))
    return bool(np.all((ddq >= lo - slack_lo) & (ddq <= hi + slack_hi)))


def enforce_limits(
    limits: JointLimits | None,
    out: ControlOutput,
    kin: Kinematics,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> ControlOutput:
    """``out`` with its joint acceleration clipped to the joint limits' envelope (``bounds``:
    its range at this state, when the caller has it) and its torque recomputed,
    M ddq + C dq + G (the plant clips what exceeds the torque limits); a command on the
    envelope's bound to rounding (:data:`ENVELOPE_ROUNDING`) is clipped only."""
    if limits is None:
        return out
    ddq = limits.enforce(out.ddq, kin.q, kin.dq, bounds)
    if ddq is out.ddq:
        return out
    moved = np.abs(ddq - out.ddq)
    if np.all(moved <= ENVELOPE_ROUNDING * np.maximum(1.0, np.abs(out.ddq))):
        return out._replace(ddq=ddq)
    M, h = kin.dynamics()
    return out._replace(tau=M @ ddq + h, ddq=ddq, limited=True)


class TaskSpaceController(FollowerController):
    """Resolved-acceleration tracking of the reference pose (sections 5.6-5.7, 6.3).

    ``kp`` [1/s^2], ``kd`` [1/s] position gains; ``kpo`` [1/s^2], ``kdo`` [1/s] orientation
    gains (all scalars, section 6.2). ``inverse`` the singularity-robust J^# shared with the
    avoidance law (:class:`~escort.control.inverse.DampedInverse`; by default one from
    ``damping`` k, ``singular_region`` epsilon and ``singular_extra`` lambda_max).
    ``posture_kp`` [1/s^2], ``posture_kd`` [1/s]: the joint-space term
    (I - J^# J)(-posture_kd dq - posture_kp (q - q_posture)) that the task leaves free (the
    self-motion of a redundant robot, the lost direction at a singularity), with
    ``posture`` (nq,) [rad] the follower's first commanded configuration unless given.
    ``limits`` the joint limits (:mod:`escort.control.limits`: the velocity envelope and
    the optional (6.97) field; None: none). ``torque_limits`` (nq,) [N m]: when the torques
    do not fit, the tracking part is scaled before the avoidance part
    (:mod:`escort.control.effort`; None or inf: no limit). ``contact_fit``: where that
    scaled command needs the envelope's clip or scales the avoidance part, the feasible
    command nearest it with the avoidance whole, the pushing contacts first
    (:func:`~escort.control.effort.fit_command`).

    Built on the compiled fast path (:mod:`escort.compiled`), :meth:`command` runs the law
    in one kernel (:mod:`escort.control._follower_kernels`; the contact fit's QP stays in
    Python); it reads the gains, limits and torque limits once, at its first call.
    """

    def __init__(
        self,
        kp: float,
        kd: float,
        kpo: float,
        kdo: float,
        *,
        damping: float = 1e-3,
        singular_region: float = REGION,
        singular_extra: float = EXTRA,
        inverse: DampedInverse | None = None,
        posture_kp: float = POSTURE_KP,
        posture_kd: float = POSTURE_KD,
        posture: np.ndarray | None = None,
        limits: JointLimits | None = None,
        planar: bool = False,
        torque_limits: np.ndarray | None = None,
        contact_fit: bool = True,
    ) -> None:
        self.kp = positive("kp", kp)
        self.kd = positive("kd", kd)
        self.kpo = positive("kpo", kpo)
        self.kdo = positive("kdo", kdo)
        self.planar = planar
        self.rows = 2 if planar else 6
        if inverse is None:
            inverse = DampedInverse(damping, singular_region, singular_extra, rows=self.rows)
        elif inverse.rows != self.rows:
            raise ControlError(f"the damped inverse has {inverse.rows} rows, the law {self.rows}")
        self.inverse = inverse
        for name, value in (("posture_kp", posture_kp), ("posture_kd", posture_kd)):
            if not np.isfinite(value) or value < 0:
                raise ControlError(f"{name} must be >= 0 and finite, got {value}")
        self.posture_kp, self.posture_kd = float(posture_kp), float(posture_kd)
        self.posture = None if posture is None else np.array(posture, dtype=float)
        self.limits = limits
        self.torque_limits = effective_limits(torque_limits)
        self.contact_fit = contact_fit
        self._fast = compiled.active()
        self._params: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def command(
        self,
        kin: Kinematics,
        ref: MovingFrame,
        avoidance: AvoidanceOutput | None = None,
        *,
        error: TrackingError | None = None,
        t: float = 0.0,
    ) -> ControlOutput:
        """Torques (6.20) for the reference, plus the avoidance terms (6.53), (6.91), (6.97).

        The tracking part is ddq_track = J^# (U - Jdot dq) plus the posture term; the
        avoidance part ddq_avoid = J^# U_avoid + u_c, where U_avoid = [W_p + gamma;
        R B(Phi_e) (F_o + beta)] (the orientation loop's extra term inside R B (.) as in
        (6.91)) and u_c the joint-limit field (6.97). The torque is
        M (ddq_track + ddq_avoid) + C dq + G, scaled within the torque limits and the joint
        limits' envelope tracking first; the envelope clips what still does not fit
        (:mod:`escort.control.effort`, :mod:`escort.control.limits`).
        """
        if error is None:
            error = tracking_error(kin, ref)
        if self._fast and (self.planar or error.orientation is not None):
            return self._command_fast(kin, ref, avoidance, error)
        factor = self.inverse.factor(kin)
        rows = self.rows
        U_p = ref.a - self.kp * error.e - self.kd * error.e_dot  # (5.11)
        orientation = error.orientation
        use_orientation = not self.planar and orientation is not None
        if use_orientation:
            assert orientation is not None
            U_o = orientation_command(orientation, ref.domega, self.kpo, self.kdo)
            U_track = np.concatenate([U_p, U_o])
        else:
            U_track = U_p[:rows]
        ddq_track = factor.solve(U_track - kin.jdot_dq[:rows]) + self._posture_term(factor, kin)
        M, h = kin.dynamics()
        u_c = None if self.limits is None else self.limits.push(kin.q)
        if avoidance is None:
            if self.torque_limits is None and self.limits is None:
                return ControlOutput(M @ ddq_track + h, ddq_track, U_track, error)
            U_avoid = np.zeros(rows)
            ddq_avoid = np.zeros_like(ddq_track)
        else:
            extra = avoidance.extra_orientation
            if use_orientation and extra is not None:
                assert orientation is not None
                R_B_extra = orientation.R @ orientation.B_times(extra.tolist())
                U_avoid = np.concatenate([avoidance.extra_position, R_B_extra])
            elif use_orientation:
                U_avoid = np.concatenate([avoidance.extra_position, _ZERO3])
            else:
                U_avoid = avoidance.extra_position[:rows]
            ddq_avoid = factor.solve(U_avoid)
        if u_c is not None:
            ddq_avoid = ddq_avoid + u_c
        bounds = None if self.limits is None else self.limits.bounds(kin.q, kin.dq)
        if self.torque_limits is None and bounds is None:
            out = ControlOutput(
                M @ (ddq_track + ddq_avoid) + h, ddq_track + ddq_avoid, U_track + U_avoid, error
            )
        else:
            effort = prioritized_torque(M, h, ddq_track, ddq_avoid, self.torque_limits, bounds)
            ddq = effort.tracking * ddq_track + effort.avoidance * ddq_avoid
            U = effort.tracking * U_track + effort.avoidance * U_avoid
            out = ControlOutput(effort.tau, ddq, U, error, effort.tracking, effort.avoidance)
            fitted = self._contact_fit(kin, avoidance, effort, ddq, ddq_track, ddq_avoid, bounds)
            if fitted is not None:
                return out._replace(tau=fitted[0], ddq=fitted[1], limited=True)
        return enforce_limits(self.limits, out, kin, bounds)

    def _contact_fit(
        self,
        kin: Kinematics,
        avoidance: AvoidanceOutput | None,
        effort: Effort,
        scaled: np.ndarray,
        ddq_track: np.ndarray,
        ddq_avoid: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray] | None,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(tau, ddq) of the contact fit (:func:`~escort.control.effort.fit_command`) where
        the ``scaled`` command (a ddq_track + b ddq_avoid) scales its avoidance part or needs
        the envelope's clip and some contact pushes; None where it is not needed, off, or
        has no solution."""
        if not self.contact_fit or avoidance is None or bounds is None:
            return None
        rows, demand = avoidance.contact_rows, avoidance.contact_demand
        if rows is None or demand is None:
            return None
        if effort.avoidance == 1.0 and on_envelope(scaled, bounds):
            return None
        return self._fit(kin, rows, demand, effort.tracking, ddq_track, ddq_avoid, bounds)

    def _fit(
        self,
        kin: Kinematics,
        rows: np.ndarray,
        demand: np.ndarray,
        tracking: float,
        ddq_track: np.ndarray,
        ddq_avoid: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(tau, ddq) of the contact fit for the contacts' ``rows`` and ``demand``, with
        the tracking part scaled by ``tracking``; None where it has no solution."""
        M, h = kin.dynamics()
        target = tracking * ddq_track + ddq_avoid
        J = kin.J[: self.rows]
        fitted = fit_command(M, h, target, self.torque_limits, bounds, rows, demand, J)
        if fitted is None:
            return None
        tau = M @ fitted + h
        if self.torque_limits is not None:  # the solver's tolerance
            tau = np.clip(tau, -self.torque_limits, self.torque_limits)
        return tau, fitted

    def _command_fast(
        self,
        kin: Kinematics,
        ref: MovingFrame,
        avoidance: AvoidanceOutput | None,
        error: TrackingError,
    ) -> ControlOutput:
        """:meth:`command` by the kernel :func:`~escort.control._follower_kernels.
        task_space_command` (the contact fit, where due, by :meth:`_fit`)."""
        factor = self.inverse.factor(kin)
        M, h = kin.dynamics()
        q = kin.q
        if self.posture is None:
            self.posture = q.copy()
        params = self._params
        if params is None or params[1].shape[1] != len(q):
            params = self._params = self._kernel_parameters(len(q))
        consts, joints, work = params
        o = error.orientation
        if self.planar or o is None:
            o = _NO_ORIENTATION
        use_orientation = not self.planar
        if avoidance is None:
            avoiding, extra_position, extra = False, _ZERO3, None
        else:
            avoiding, extra_position = True, avoidance.extra_position
            extra = avoidance.extra_orientation
        nq = len(q)
        tau, ddq, U = np.empty(nq), np.empty(nq), np.empty(self.rows)
        a, b, limited, inside, kind = fk.task_space_command(
            kin.J, self.rows, factor.gram_inverse, factor.extra2, kin.jdot_dq, M, h, q,
            kin.dq, error.e, error.e_dot, ref.a, ref.domega, use_orientation, o.Phi,
            o.Phi_dot, o._B, o._Bdot_Phidot, o.R, o.omega, o.omega_e, avoiding,
            extra_position, extra is not None, _ZERO3 if extra is None else extra,
            self.posture, consts, joints, work, tau, ddq, U,
        )  # fmt: skip
        out = ControlOutput(tau, ddq, U, error, a, b, limited)
        if (
            kind != fk.SCALED
            or not self.contact_fit
            or avoidance is None
            or consts[fk.HAS_ENVELOPE] == 0.0
            or (b == 1.0 and inside)
        ):
            return out
        rows, demand = avoidance.contact_rows, avoidance.contact_demand
        if rows is None or demand is None:
            return out
        bounds = (work[fk.LO, :nq].copy(), work[fk.HI, :nq].copy())
        ddq_track, ddq_avoid = work[fk.DDQ_TRACK, :nq].copy(), work[fk.DDQ_AVOID, :nq].copy()
        fitted = self._fit(kin, rows, demand, a, ddq_track, ddq_avoid, bounds)
        if fitted is None:
            return out
        return out._replace(tau=fitted[0], ddq=fitted[1], limited=True)

    def _kernel_parameters(self, nq: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(consts, joints, work) of :func:`~escort.control._follower_kernels.
        task_space_command` for a robot of ``nq`` joints."""
        consts = np.zeros(fk.N_CONSTS)
        joints = np.zeros((fk.N_JOINT_ROWS, nq))
        consts[[fk.KP, fk.KD, fk.KPO, fk.KDO]] = self.kp, self.kd, self.kpo, self.kdo
        consts[[fk.POSTURE_KP, fk.POSTURE_KD]] = self.posture_kp, self.posture_kd
        limits = self.limits
        if limits is not None:
            consts[fk.HAS_LIMITS] = 1.0
            envelope, field = limits.envelope, limits.field
            if envelope is not None:
                consts[fk.HAS_ENVELOPE], consts[fk.RATE] = 1.0, envelope.rate
                joints[fk.LOWER], joints[fk.UPPER] = envelope.lower, envelope.upper
                joints[fk.SPEED], joints[fk.TWO_A] = envelope.speed, envelope.two_a
                joints[fk.DECELERATION] = envelope.deceleration
            if field is not None:
                consts[fk.HAS_FIELD] = 1.0
                consts[[fk.ETA, fk.RHO0, fk.D_MIN]] = field.eta, field.rho0, field.d_min
                if field.max_force is not None:
                    consts[fk.HAS_MAX_FORCE], consts[fk.MAX_FORCE] = 1.0, field.max_force
                joints[fk.FIELD_LOWER], joints[fk.FIELD_UPPER] = field.lower, field.upper
                joints[fk.FIELD_ACTIVE] = field.active
        if self.torque_limits is not None:
            consts[fk.HAS_TORQUE_LIMITS] = 1.0
            joints[fk.TORQUE_LIMIT] = self.torque_limits
            joints[fk.NEG_TORQUE_LIMIT] = -self.torque_limits
        return consts, joints, np.zeros((fk.N_WORK, max(nq, 6)))

    def _posture_term(self, factor: DampedFactor, kin: Kinematics) -> np.ndarray | float:
        """(I - J^# J)(-posture_kd dq - posture_kp (q - q_posture)), or 0 when both gains
        are zero or the task leaves nothing free (a square J far from singularities, where
        the term is below 1e-6 of its argument)."""
        pull = self.posture_pull(factor, kin)
        return 0.0 if pull is None else factor.null_space(pull)

    def posture_pull(self, factor: DampedFactor, kin: Kinematics) -> np.ndarray | None:
        """v = -posture_kd dq - posture_kp (q - q_posture) (nq,) [rad/s^2], the joint
        acceleration whose null-space part the law adds, or None where it adds nothing
        (:meth:`_posture_term`)."""
        if self.posture is None:
            self.posture = kin.q.copy()
        if self.posture_kp == 0.0 and self.posture_kd == 0.0:
            return None
        if factor.extra2 == 0.0 and factor.J.shape[0] == factor.J.shape[1]:
            return None
        return -self.posture_kd * kin.dq - self.posture_kp * (kin.q - self.posture)
