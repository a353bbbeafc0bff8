"""From closest points to the follower's avoidance terms (chapters 5.8-5.9 and 6.3-6.11).

Input: the sensing layer's :class:`~escort.sensing.contacts.Contacts`, each a robot point (on
the follower's end effector or on one of its capsules) with the distance d, its rate d_dot
and the unit normal n from the obstacle to the robot, and the step's
:class:`~escort.control.tracking.TrackingError`. Output: what the follower law adds
(:class:`AvoidanceOutput`).

- Each contact's repulsive acceleration is F(d, d_dot) n (a field of :mod:`repulsion`).
- **End effector only** (6.3): the forces act on the tool point; W_p = sum F n, W_o = 0
  (5.19)-(5.20). The projected error uses the free-space projector of the normals of every
  contact within the influence distance (one contact: S(n), 6.11; several: the intersection
  of their tangent planes, 6.10).
- **Whole robot** (6.9): each force at its robot point p maps to the end effector by
  J^-T J_p^T F_p (5.33), with the follower law's singularity-robust inverse
  (:mod:`escort.control.inverse`); the *mapped* forces are summed (not the
  raw ones: figure 5.3, example 5.35-5.36), computed as W = J^-T (sum_p J_p^T F_p) with one
  solve. W = [W_p; W_o]: W_p enters the position loop with n = W_p / |W_p| (6.89)-(6.92), W_o
  the orientation loop through F_o = B^-1 R^T W_o (5.34), (6.91).
- The joint limits (6.97) are the follower law's (:mod:`escort.control.limits`): joint
  accelerations, ddq = u_2 + u_c, not forces mapped to the end effector (docs/control.md).
- gamma (6.47) on P (position) and beta (6.93) on P_o = S(F_o / |F_o|) (orientation), from
  backward differences of the projectors over control steps (:class:`ProjectorHistory`);
  optional, and the acceleration term separately so (6.4.1).

Sign conventions: e = x - x_d obeys e'' = -kp e - kd e' + W_p + gamma. For the orientation,
the controller's Phi_e is "desired relative to actual", so eps = -Phi_e obeys
eps'' = -kpo eps - kdo eps' + F_o + beta; beta is gamma's formula on eps (docs/errata.md).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from escort import compiled
from escort.control import _avoidance_kernels
from escort.control.inverse import DampedInverse
from escort.control.orientation import OrientationError
from escort.control.projection import ProjectorHistory, free_space_projector, gamma
from escort.control.repulsion import RepulsiveField
from escort.control.tracking import TrackingError
from escort.robots.model import Kinematics
from escort.sensing.contacts import Contacts

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


class AvoidanceOutput(NamedTuple):
    """The avoidance terms of one step.

    ``extra_position`` (3,) = W_p + gamma and ``extra_orientation`` (3,) = F_o + beta (or
    ``None``) for :meth:`TaskSpaceController.command`; ``W`` (6,) the mapped repulsion
    [W_p; W_o]; ``gamma``, ``beta`` (3,); ``projector`` (3, 3) for the projected error;
    ``normal`` (3,) the contact normal n (zero away from obstacles); ``force`` (P,) the
    magnitudes per contact [m/s^2]; ``joint_force`` (nq,) the repulsion in joint space, what
    the joint-space law adds (5.21): sum J_p^T F_p for the whole robot, J_v^T W_p for the
    end effector; ``contact_rows`` (K, nq) the pushing contacts' n_p^T J_p, whose product
    with ddq is their points' normal acceleration, and ``contact_demand`` (K,) [m/s^2] the
    acceleration each one's field gives its point alone, F_p mu_p (the follower law's
    contact fit, :func:`escort.control.effort.fit_command`; None: no pushing contact).
    """

    extra_position: np.ndarray
    extra_orientation: np.ndarray | None
    W: np.ndarray
    gamma: np.ndarray
    beta: np.ndarray
    projector: np.ndarray
    normal: np.ndarray
    force: np.ndarray
    joint_force: np.ndarray
    contact_rows: np.ndarray | None = None
    contact_demand: np.ndarray | None = None


class Avoidance:
    """The avoidance law: contacts -> task-space accelerations for the follower controller.

    ``field`` the repulsive field; ``whole_robot`` map forces from every capsule point (6.9)
    rather than treat the end effector alone (6.3); ``kd``, ``kdo`` the controller's
    derivative gains (gamma and beta use them); ``dt`` [s] the control step (projector
    rates); ``inverse`` the follower law's damped inverse (J^-T of 5.33 and the contacts'
    mobility); ``use_gamma`` include gamma/beta, ``gamma_acceleration`` include their
    second-derivative term; ``planar`` position rows only; ``orientation_loop`` whether the
    follower law has an orientation loop for F_o + beta (the task-space law does, the
    joint-space one does not).
    """

    def __init__(
        self,
        field: RepulsiveField,
        *,
        whole_robot: bool,
        kd: float,
        kdo: float,
        dt: float,
        inverse: DampedInverse | None = None,
        use_gamma: bool = False,
        gamma_acceleration: bool = False,
        planar: bool = False,
        orientation_loop: bool = True,
    ) -> None:
        self.field = field
        self.whole_robot = whole_robot
        self.kd, self.kdo = float(kd), float(kdo)
        self.rows = 2 if planar else 6
        self.inverse = DampedInverse(rows=self.rows) if inverse is None else inverse
        self.use_gamma = use_gamma
        self.gamma_acceleration = gamma_acceleration
        self.planar = planar
        self.orientation_loop = orientation_loop
        self.position_history = ProjectorHistory(dt)
        self.orientation_history = ProjectorHistory(dt)
        # the compiled path (escort.compiled), for the fields the kernels know
        self._params = field.kernel_params() if compiled.active() else None
        # stand-ins for the kernel's unused arguments (writable: numba types read-only apart)
        self._dummy = np.zeros((self.rows, self.rows)), np.zeros((self.rows, 0)), np.zeros(0)
        # (R a strided view, as the tool's R = T[:3, :3] is: one compiled signature)
        self._no_orientation = np.zeros(3), np.eye(4)[:3, :3]
        self._idle: dict[bool, AvoidanceOutput] = {}  # the outputs without contacts

    def compute(
        self,
        kin: Kinematics,
        contacts: Contacts,
        error: TrackingError,
        nominal: Callable[[], np.ndarray] | None = None,
    ) -> AvoidanceOutput:
        """The avoidance terms for the evaluated state ``kin``, this step's contacts and
        tracking error. ``nominal()`` gives the follower law's joint acceleration without
        avoidance (nq,) [rad/s^2]; a field that uses the pairs' closing accelerations (the
        implicit time-to-collision field) calls it when there are contacts."""
        if self._params is not None:
            return self._compute_fast(kin, contacts, error, nominal)
        Jp = self._point_jacobians(kin, contacts) if self.whole_robot else None
        # (P, nq) J_p^T n: each contact's normal row, for its mobility and the contact fit
        normal_rows = None if Jp is None else np.einsum("pij,pi->pj", Jp, contacts.normal)
        mobility = self._mobility(kin, normal_rows, len(contacts.distance))
        closing = None
        if self.field.uses_closing and nominal is not None and len(contacts.distance):
            closing = self._closing(kin, contacts, Jp, nominal())
        F = self.field(contacts.distance, contacts.d_dot, mobility, closing)  # (P,)
        pushing = F > 0.0
        forces = F[:, None] * contacts.normal  # (P, 3)
        if Jp is not None:
            W, joint_force, P, n, key = self._whole_robot(kin, contacts, Jp, forces, pushing)
            assert normal_rows is not None
            rows = normal_rows[pushing]
        else:
            W, joint_force, P, n, key = self._end_effector(kin, contacts, forces, pushing)
            rows = contacts.normal[pushing] @ kin.J[:3]
        g = _ZERO3
        if self.use_gamma:
            P_dot, P_ddot = self.position_history.update(P, key)
            ddot = P_ddot if self.gamma_acceleration else None
            g = gamma(P, P_dot, ddot, error.e, error.e_dot, self.kd)
        extra_orientation, beta = None, _ZERO3
        orientation = error.orientation if self.orientation_loop else None
        if orientation is not None and self.whole_robot:
            extra_orientation, beta = self._orientation_terms(orientation, W, key)
        return AvoidanceOutput(
            extra_position=W[:3] + g,
            extra_orientation=extra_orientation,
            W=W,
            gamma=g,
            beta=beta,
            projector=P,
            normal=n,
            force=F,
            joint_force=joint_force,
            contact_rows=rows if len(rows) else None,
            contact_demand=(F * mobility)[pushing] if len(rows) else None,
        )

    def _compute_fast(
        self,
        kin: Kinematics,
        contacts: Contacts,
        error: TrackingError,
        nominal: Callable[[], np.ndarray] | None,
    ) -> AvoidanceOutput:
        """:meth:`compute` by one kernel (escort.control._avoidance_kernels); gamma and beta
        and the end effector's projector of several normals as the reference computes them."""
        assert self._params is not None
        P = len(contacts.distance)
        orientation = error.orientation if self.orientation_loop else None
        with_o = orientation is not None and self.whole_robot
        if P == 0 and not self.use_gamma:
            idle = self._idle.get(with_o)
            if idle is not None and len(idle.joint_force) == len(kin.q):
                return idle
        G, Jr, ddq = self._dummy
        if self.whole_robot and P:
            factor = self.inverse.factor(kin)
            G, Jr = factor.gram_inverse, factor.J
        use_closing = self.field.uses_closing and nominal is not None and P > 0
        if use_closing:
            assert nominal is not None
            ddq = nominal()
        kernels = _avoidance_kernels
        no_o = self._no_orientation
        Phi, R = (orientation.Phi, orientation.R) if with_o else no_o  # type: ignore[union-attr]
        W, joint_force, F, rows, demand, W_p, n, P_, F_o = kernels.avoidance_terms(
            kin.joint_jacobians,
            kin.robot.capsule_support,
            kin.J,
            Jr,
            G,
            contacts.distance,
            contacts.d_dot,
            contacts.normal,
            contacts.point,
            contacts.capsule,
            self._params,
            ddq,
            kin.jdot_dq,
            use_closing,
            self.whole_robot,
            with_o,
            Phi,
            R,
        )
        if self.whole_robot and len(rows):
            W[: self.rows] = self.inverse.factor(kin).transpose_solve(joint_force)
            W_p, n, P_, F_o = kernels.finish(W, contacts.normal, True, with_o, Phi, R)
        if not self.whole_robot and P > 1:
            P_ = free_space_projector(contacts.normal)
        g = beta = _ZERO3
        extra_orientation = F_o if with_o else None
        if self.use_gamma:
            pushing = F > 0.0
            key = tuple((contacts.key[pushing] if self.whole_robot else contacts.key).tolist())
            P_dot, P_ddot = self.position_history.update(P_, key)
            g = gamma(
                P_,
                P_dot,
                P_ddot if self.gamma_acceleration else None,
                error.e,
                error.e_dot,
                self.kd,
            )
            W_p = W_p + g
            if with_o:
                assert orientation is not None
                extra_orientation, beta = self._orientation_terms(orientation, W, key)
        out = AvoidanceOutput(
            extra_position=W_p,
            extra_orientation=extra_orientation,
            W=W,
            gamma=g,
            beta=beta,
            projector=P_,
            normal=n,
            force=F,
            joint_force=joint_force,
            contact_rows=rows if len(rows) else None,
            contact_demand=demand if len(rows) else None,
        )
        if P == 0 and not self.use_gamma:
            # Without contacts the terms are constants (zeros, P = I): kept, read-only, and
            # handed out again at every such step instead of being computed anew.
            for a in out:
                if isinstance(a, np.ndarray):
                    a.setflags(write=False)
            self._idle[with_o] = out
        return out

    @staticmethod
    def _point_jacobians(kin: Kinematics, contacts: Contacts) -> np.ndarray:
        """(P, 3, nq) Jacobians of the contacts' robot points (3.32) (the tool point's for
        contacts on no capsule)."""
        nq = len(kin.q)
        Jp = np.empty((len(contacts.distance), 3, nq))
        on_capsule = contacts.capsule >= 0
        if on_capsule.any():
            Jp[on_capsule] = kin.point_jacobians(
                contacts.capsule[on_capsule], contacts.point[on_capsule]
            )
        if (~on_capsule).any():
            Jp[~on_capsule] = kin.J[:3]
        return Jp

    def _mobility(self, kin: Kinematics, normal_rows: np.ndarray | None, P: int) -> np.ndarray:
        """(P,) the P contacts' mobilities (module docstring of escort.control.repulsion): the
        normal acceleration its point gets per unit of repulsion commanded there, through
        (5.33) and the damped inverse: |(J J^T + mu I)^-1 J J_p^T n|^2, from the contacts'
        ``normal_rows`` J_p^T n (P, nq); 1 for the tool point of end-effector-only
        avoidance (``None``), whose repulsion is commanded directly."""
        if normal_rows is None or P == 0:
            return np.ones(P)
        v = self.inverse.factor(kin).transpose_solve(normal_rows.T)  # (rows, P)
        return np.einsum("ip,ip->p", v, v)

    @staticmethod
    def _closing(
        kin: Kinematics, contacts: Contacts, Jp: np.ndarray | None, ddq: np.ndarray
    ) -> np.ndarray:
        """(P,) d_ddot of each pair under the joint acceleration ``ddq`` and no repulsion:
        n^T (J_p ddq + Jdot_p dq) for the tool point (Jdot dq exact), n^T J_p ddq for points on
        capsules (their Jdot_p dq, the obstacles' accelerations and the normals' rates are
        neglected: docs/control.md)."""
        tool = kin.J[:3] @ ddq + kin.jdot_dq[:3]
        if Jp is None:
            return contacts.normal @ tool
        a = np.einsum("pij,j->pi", Jp, ddq)
        a[contacts.capsule < 0] = tool
        return np.einsum("pi,pi->p", a, contacts.normal)

    def _whole_robot(
        self,
        kin: Kinematics,
        contacts: Contacts,
        Jp: np.ndarray,
        forces: np.ndarray,
        pushing: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple]:
        """(W, joint force, projector, normal, contact key) of the whole robot (6.9): each
        force at its point, summed in joint space, then mapped to the end effector."""
        nq = len(kin.q)
        joint_force = np.zeros(nq)
        W = np.zeros(6)
        idx = np.flatnonzero(pushing)
        if len(idx):
            joint_force = np.einsum("pij,pi->j", Jp[idx], forces[idx])
            W[: self.rows] = self.inverse.factor(kin).transpose_solve(joint_force)
        W_p = W[:3]
        norm = float(np.linalg.norm(W_p))
        n = W_p / norm if norm > 0.0 else _ZERO3
        P = np.eye(3) - np.outer(n, n)
        return W, joint_force, P, n, tuple(contacts.key[pushing].tolist())

    def _end_effector(
        self, kin: Kinematics, contacts: Contacts, forces: np.ndarray, pushing: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple]:
        """(W, joint force, projector, normal, contact key) of the end effector alone (6.3):
        the forces act at the tool point, W_p = sum F n."""
        W = np.zeros(6)
        W[:3] = forces[pushing].sum(axis=0) if pushing.any() else _ZERO3
        # Every contact within the influence distance counts for the projection, not only
        # those pushing now: the time-to-collision field lets the tool rest against a
        # wall with a vanishing force, and the wall still blocks that direction.
        P = free_space_projector(contacts.normal)
        norm = float(np.linalg.norm(W[:3]))
        n = W[:3] / norm if norm > 0.0 else _ZERO3
        joint_force = kin.J[:3].T @ W[:3] if norm > 0.0 else np.zeros(len(kin.q))  # J_v^T W_p
        return W, joint_force, P, n, tuple(contacts.key.tolist())

    def _orientation_terms(
        self, orientation: OrientationError, W: np.ndarray, key: tuple
    ) -> tuple[np.ndarray, np.ndarray]:
        """(F_o + beta, beta): the repulsion in the orientation loop, F_o = B^-1 R^T W_o
        (5.34), and beta (6.93), gamma's formula on eps = -Phi_e (module docstring)."""
        F_o = orientation.B_inverse_times(orientation.R.T @ W[3:])
        beta = _ZERO3
        if self.use_gamma:
            norm_o = float(np.linalg.norm(F_o))
            n_o = F_o / norm_o if norm_o > 0.0 else _ZERO3
            P_o = np.eye(3) - np.outer(n_o, n_o)
            Po_dot, Po_ddot = self.orientation_history.update(P_o, key)
            ddot = Po_ddot if self.gamma_acceleration else None
            beta = gamma(P_o, Po_dot, ddot, -orientation.Phi, -orientation.Phi_dot, self.kdo)
        return F_o + beta, beta
