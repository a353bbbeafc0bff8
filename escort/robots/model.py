"""What a robot is: a pinocchio model, its end-effector frame, limits and collision capsules.

:class:`Robot` wraps a :class:`pinocchio.Model` and answers one-off queries (``fk``,
``jacobian``, ``mass_matrix``...). The control loop instead evaluates a state once with
:meth:`Robot.kinematics`, which returns a :class:`Kinematics` snapshot holding everything
downstream needs (docs/architecture.md, "One control step"): nothing after it recomputes
forward kinematics.

Checked and unchecked entry points: every public method taking joint vectors or poses
checks them (shape, finite, proper rotations; :mod:`escort.robots.checks`) and raises
:class:`~escort.errors.ModelError` naming the argument. The one exception is
:meth:`Robot.evaluate`, the per-step snapshot of the control loop, which trusts its
input (the integrator's own arrays); :meth:`Robot.kinematics` is its checked twin.

Conventions (docs/architecture.md): SI units; poses are 4x4 homogeneous matrices in the world
frame; Jacobians are geometric, rows ``[v; omega]`` in world axes at the frame origin
(pinocchio's ``LOCAL_WORLD_ALIGNED``), eq. (3.30)-(3.34).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from escort import compiled
from escort.errors import ModelError, UnreachablePose
from escort.robots import _snapshot_kernels as kernels
from escort.robots import checks
from escort.robots.ik import Branch, IKSolution, branch_labels, numerical_ik, parse_branch
from escort.robots.memory import motion_vector_view, se3_vector_view
from escort.spatial import cross

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: An analytic inverse kinematics: ``ik(robot, T, q_near) -> list[IKSolution]``.
AnalyticIK = Callable[["Robot", np.ndarray, "np.ndarray | None"], list[IKSolution]]


@dataclass(frozen=True)
class CapsuleSpec:
    """A collision capsule rigidly attached to one joint's frame.

    ``p0``, ``p1`` are the segment end points in the frame of pinocchio joint ``joint``
    [m]; ``radius`` [m]. The capsule is the set of points within ``radius`` of the segment.
    """

    name: str
    joint: int
    p0: np.ndarray
    p1: np.ndarray
    radius: float


def as_se3(pose: np.ndarray | pin.SE3 | None, what: str = "pose") -> pin.SE3:
    """A 4x4 homogeneous matrix, a :class:`pinocchio.SE3` or ``None`` (identity) as SE3.

    Checked by :func:`escort.robots.checks.pose` (finite, proper rotation); ``what`` names
    the argument in the error.
    """
    if pose is None:
        return pin.SE3.Identity()
    T = checks.pose(pose, what)
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())


def _fold_base(model: pin.Model, base: pin.SE3) -> None:
    """Put ``base`` in front of every joint and frame attached to the model's root."""
    if base.isIdentity():
        return
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = base * model.jointPlacements[j]
    for f in model.frames:
        if f.parentJoint == 0 and f.name != "universe":
            f.placement = base * f.placement


class Robot:
    """A serial manipulator on pinocchio with an end-effector frame and collision capsules.

    Parameters
    ----------
    name:
        Short name used in tables and logs.
    model:
        The pinocchio model. Its root placement already includes the robot's base pose in
        the world (see ``base``): ``fk`` returns world poses.
    ee_frame:
        Name of the end-effector frame (e.g. the KR16 flange of table 3.1).
    capsules:
        Collision capsules, each attached to one joint.
    base:
        World pose of the base (4x4 or SE3). It is folded into the model's root joints.
    planar:
        True for robots moving in the world xy-plane (position-only task space, 2 rows).
    ik:
        Analytic inverse kinematics ``ik(robot, T, q_near) -> list[IKSolution]`` or ``None``
        for the numerical fallback (damped least squares with restarts).
    branches:
        Every :class:`~escort.robots.ik.Branch` the analytic ``ik`` labels solutions with
        (the KR16's eight, the planar elbow's two); they define :attr:`branch_labels`.
        Ignored for the numerical IK, whose solutions are all ``"numeric"``.
    home:
        A named rest configuration (nq,) [rad].
    self_collision_pairs:
        Pairs of capsule indices that can touch (non-adjacent links).

    Every public method taking ``q``, ``dq``, ... or a pose checks it and raises
    :class:`ModelError` naming the argument, except :meth:`evaluate` (see the module
    docstring).
    """

    def __init__(
        self,
        name: str,
        model: pin.Model,
        ee_frame: str,
        capsules: Sequence[CapsuleSpec],
        *,
        base: np.ndarray | pin.SE3 | None = None,
        planar: bool = False,
        ik: AnalyticIK | None = None,
        branches: Sequence[Branch] = (),
        home: np.ndarray | None = None,
        self_collision_pairs: Sequence[tuple[int, int]] = (),
        description: str = "",
    ) -> None:
        checks.name(name, "robot name")
        if not isinstance(ee_frame, str) or not model.existFrame(ee_frame):
            raise ModelError(f"robot {name!r}: no frame named {ee_frame!r} in the model")
        if model.nq != model.nv:
            raise ModelError(f"robot {name!r}: only revolute/prismatic chains are supported")
        self.name = name
        self.description = description
        self.model = model.copy() if hasattr(model, "copy") else model
        self.base = as_se3(base, f"robot {name!r}: base")
        _fold_base(self.model, self.base)
        self.data = self.model.createData()
        self.ee_frame = self.model.getFrameId(ee_frame)
        self.ee_frame_name = ee_frame
        self.planar = planar
        self.nq = self.model.nq
        self.task_rows = np.array([0, 1]) if planar else np.arange(6)
        self._ik = ik
        self.ik_branches = tuple(branches) if ik is not None else (Branch(),)
        self.home = (
            np.zeros(self.nq)
            if home is None
            else checks.finite_array(home, f"robot {name!r}: home", (self.nq,)).copy()
        )
        self.lower = np.asarray(self.model.lowerPositionLimit, dtype=float).copy()
        self.upper = np.asarray(self.model.upperPositionLimit, dtype=float).copy()
        self.velocity_limit = np.asarray(self.model.velocityLimit, dtype=float).copy()
        effort = np.asarray(self.model.effortLimit, dtype=float).copy()
        self.effort_limit = np.where(effort > 0, effort, np.inf)
        self._set_capsules(capsules)
        self.self_collision_pairs = tuple((int(a), int(b)) for a, b in self_collision_pairs)
        self.ik_seed = 0  # seed of the numerical IK's random restarts
        self._zero = np.zeros(self.nq)
        self._bind_views(compiled.active())

    # ---- the fast path's views -----------------------------------------------------------

    #: The attributes aliasing ``self.data``'s memory (never pickled: rebuilt on unpickling).
    _VIEWS = ("_oMi", "_v_data", "_a_data", "_joint_J", "_M_data", "_nle_data", "_g_data")

    def _bind_views(self, fast: bool) -> None:
        """Choose :meth:`evaluate`'s path: the compiled one (``fast``, escort.compiled)
        reads ``self.data`` through numpy views built here, once (the joints' world
        placements by :func:`~escort.robots.memory.se3_vector_view`, the joint Jacobians and
        the dynamics terms as the binding maps them); the reference path reads the binding.
        Without the views (a binding that copies) the robot stays on the reference path."""
        d = self.data
        empty = np.zeros((0, 0))
        self._oMi = self._joint_J = self._M_data = self._nle_data = self._g_data = empty
        self._v_data = self._a_data = empty
        self._capsule_joint_index = self.capsule_joints.astype(np.int64)
        # what the views and the frame's arrays were built for (a robot whose data or
        # end-effector frame is replaced afterwards falls back to the reference path)
        self._bound_data, self._bound_frame = d, self.ee_frame
        frame = self.model.frames[self.ee_frame]
        self._frame_joint = int(frame.parentJoint)
        self._frame_placement = frame.placement.homogeneous.copy()
        self._frame_support = np.zeros(self.nq, dtype=bool)
        for j in self.model.supports[self._frame_joint]:
            if j > 0:
                self._frame_support[self.model.joints[j].idx_v] = True
        self._fast = False
        if not fast:
            return
        arrays = {"J": d.J, "M": d.M, "nle": d.nle, "g": d.g}
        # a view onto Data's own matrix: no data of its own, the same address each read
        aliased = all(
            not a.flags.owndata and a.ctypes.data == getattr(d, name).ctypes.data
            for name, a in arrays.items()
        )
        oMi = se3_vector_view(d.oMi, self.model.njoints)
        v = motion_vector_view(d.v, self.model.njoints)
        a = motion_vector_view(d.a, self.model.njoints)
        if aliased and oMi is not None and v is not None and a is not None:
            self._oMi, self._v_data, self._a_data, self._joint_J = oMi, v, a, arrays["J"]
            self._M_data, self._nle_data, self._g_data = arrays["M"], arrays["nle"], arrays["g"]
            self._fast = True

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in self._VIEWS:
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views(bool(state.get("_fast", False)))

    def _set_capsules(self, capsules: Sequence[CapsuleSpec]) -> None:
        """Check the capsule specs and lay them out for batched placement."""
        self.capsule_specs = tuple(capsules)
        for c in self.capsule_specs:
            what = f"robot {self.name!r}: capsule {c.name!r}"
            if not 1 <= c.joint < self.model.njoints:
                raise ModelError(f"{what} on unknown joint {c.joint}")
            checks.finite_scalar(c.radius, f"{what}: radius", non_negative=True)
            checks.finite_array(c.p0, f"{what}: p0", (3,))
            checks.finite_array(c.p1, f"{what}: p1", (3,))
        K = len(self.capsule_specs)
        self.capsule_names = tuple(c.name for c in self.capsule_specs)
        self.capsule_radii = np.array([c.radius for c in self.capsule_specs], dtype=float)
        self.capsule_joints = np.array([c.joint for c in self.capsule_specs], dtype=int)
        #: (K, 2, 3) [m] capsule segment end points in the frame of the joint carrying each
        #: (``capsule_joints``); read-only.
        self.capsule_local_segments = np.array(
            [[c.p0, c.p1] for c in self.capsule_specs], dtype=float
        ).reshape(K, 2, 3)
        self.capsule_local_segments.flags.writeable = False
        # Homogeneous columns (K, 4, 2) so one batched product places every capsule.
        self._capsule_local_h = np.concatenate(
            [self.capsule_local_segments, np.ones((K, 2, 1))], axis=2
        ).transpose(0, 2, 1)
        self._capsule_joint_list = self.capsule_joints.tolist()
        # Columns of the joint Jacobian that move each capsule (the joints supporting it).
        self.capsule_support = np.zeros((K, self.nq), dtype=bool)
        for k, c in enumerate(self.capsule_specs):
            for j in self.model.supports[c.joint]:
                if j > 0:
                    self.capsule_support[k, self.model.joints[j].idx_v] = True

    # ---- input checks --------------------------------------------------------------------

    def check_q(self, q: np.ndarray, what: str = "q") -> np.ndarray:
        """``q`` as a finite float array of shape (nq,), else :class:`ModelError`.

        ``what`` names the argument in the message (``"dq"``, ``"tau"``...).
        """
        return checks.finite_array(q, f"robot {self.name!r}: {what}", (self.nq,))

    def check_pose(self, T: np.ndarray | pin.SE3, what: str = "T") -> np.ndarray:
        """``T`` as a finite (4, 4) homogeneous matrix with a proper rotation part.

        The rotation must be orthonormal to :data:`escort.robots.checks.ROTATION_TOLERANCE`.
        """
        return checks.pose(T, f"robot {self.name!r}: {what}")

    @property
    def branch_labels(self) -> tuple[str, ...]:
        """The labels ``ik_one(branch=...)`` accepts for this robot (``("numeric",)`` for
        the numerical IK); see :func:`escort.robots.ik.branch_labels`."""
        return branch_labels(self.ik_branches)

    def check_branch(self, branch: str) -> str:
        """``branch`` if every label in it is one of :attr:`branch_labels`, else
        :class:`ModelError` ``"unknown branch 'xyz'; known: ..."``."""
        try:
            parse_branch(branch, self.branch_labels)
        except ModelError as exc:
            raise ModelError(f"robot {self.name!r}: {exc}") from None
        return branch

    # ---- one-off queries ---------------------------------------------------------------

    @property
    def has_analytic_ik(self) -> bool:
        """Whether :meth:`ik_solutions` is a closed form (else numerical)."""
        return self._ik is not None

    @property
    def n_capsules(self) -> int:
        return len(self.capsule_specs)

    @property
    def total_mass(self) -> float:
        """Sum of the link masses [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def fk(self, q: np.ndarray) -> np.ndarray:
        """World pose (4, 4) of the end-effector frame, eq. (3.2)."""
        pin.forwardKinematics(self.model, self.data, self.check_q(q))
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame).homogeneous

    def frame_pose(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World pose (4, 4) of any named frame of the model."""
        if not isinstance(frame, str) or not self.model.existFrame(frame):
            raise ModelError(f"robot {self.name!r}: frame: no frame named {frame!r}")
        pin.forwardKinematics(self.model, self.data, self.check_q(q))
        fid = self.model.getFrameId(frame)
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, nq) of the end-effector frame, rows [v; omega], eq. (3.30)."""
        return pin.computeFrameJacobian(self.model, self.data, self.check_q(q), self.ee_frame, LWA)

    def jacobian_dot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Time derivative (6, nq) of :meth:`jacobian` along dq, eqs. (3.47)-(3.51)."""
        q, dq = self.check_q(q), self.check_q(dq, "dq")
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, dq)
        pin.updateFramePlacement(self.model, self.data, self.ee_frame)
        return pin.getFrameJacobianTimeVariation(self.model, self.data, self.ee_frame, LWA)

    def jdot_dq(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Jdot(q, dq) @ dq (6,): end-effector acceleration with zero joint acceleration."""
        q, dq = self.check_q(q), self.check_q(dq, "dq")
        pin.forwardKinematics(self.model, self.data, q, dq, self._zero)
        return pin.getFrameClassicalAcceleration(self.model, self.data, self.ee_frame, LWA).vector

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) (nq, nq), symmetric positive definite, eq. (3.38)."""
        return pin.crba(self.model, self.data, self.check_q(q)).copy()

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """C(q, dq) dq + G(q) (nq,) [N m]."""
        q, dq = self.check_q(q), self.check_q(dq, "dq")
        return pin.nonLinearEffects(self.model, self.data, q, dq).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) = dP/dq (nq,) [N m], eqs. (3.42)-(3.43)."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)).copy()

    def coriolis_matrix(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis matrix C(q, dq) (nq, nq) of eqs. (3.40)-(3.41) (Christoffel symbols)."""
        q, dq = self.check_q(q), self.check_q(dq, "dq")
        return pin.computeCoriolisMatrix(self.model, self.data, q, dq).copy()

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """M(q) ddq + C(q, dq) dq + G(q) (nq,) by pinocchio's RNEA."""
        q, dq, ddq = self.check_q(q), self.check_q(dq, "dq"), self.check_q(ddq, "ddq")
        return pin.rnea(self.model, self.data, q, dq, ddq).copy()

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations (nq,) solving M ddq + C dq + G = tau, by pinocchio's ABA."""
        q, dq, tau = self.check_q(q), self.check_q(dq, "dq"), self.check_q(tau, "tau")
        return pin.aba(self.model, self.data, q, dq, tau).copy()

    def capsules(self, q: np.ndarray) -> np.ndarray:
        """World end points (K, 2, 3) [m] of the collision capsules' segments."""
        pin.forwardKinematics(self.model, self.data, self.check_q(q))
        return self._capsules_from_data()

    def point_jacobian(self, q: np.ndarray, capsule: int, point: np.ndarray) -> np.ndarray:
        """Jacobian (3, nq) of the world velocity of a point fixed to capsule ``capsule``.

        ``capsule`` is an index in [0, K); ``point`` (3,) is the point's current world
        position [m], eq. (3.32).
        """
        q = self.check_q(q)
        index_ok = isinstance(capsule, int | np.integer) and not isinstance(capsule, bool)
        if not index_ok or not 0 <= capsule < self.n_capsules:
            raise ModelError(
                f"robot {self.name!r}: capsule must be an index in [0, {self.n_capsules}), "
                f"got {capsule!r}"
            )
        point = checks.finite_array(point, f"robot {self.name!r}: point", (3,))
        pin.computeJointJacobians(self.model, self.data, q)
        J = self.data.J
        mask = self.capsule_support[capsule]
        Jp = J[:3] + np.cross(J[3:].T, point).T
        return np.where(mask, Jp, 0.0)

    def _capsules_from_data(self) -> np.ndarray:
        oMi = self.data.oMi
        H = np.array([oMi[j].homogeneous for j in self._capsule_joint_list])  # (K, 4, 4)
        return (H[:, :3] @ self._capsule_local_h).transpose(0, 2, 1)

    # ---- the snapshot -------------------------------------------------------------------

    def kinematics(
        self, q: np.ndarray, dq: np.ndarray, *, gravity: bool = False, dynamics: bool = True
    ) -> Kinematics:
        """Evaluate a state once, with checked input: see :meth:`evaluate`."""
        return self.evaluate(
            self.check_q(q), self.check_q(dq, "dq"), gravity=gravity, dynamics=dynamics
        )

    def evaluate(
        self, q: np.ndarray, dq: np.ndarray, *, gravity: bool = False, dynamics: bool = True
    ) -> Kinematics:
        """Evaluate a state once: see :class:`Kinematics`. **Unchecked**: the control loop's
        per-step call (``q``, ``dq`` float arrays of shape (nq,), finite); use
        :meth:`kinematics` for anything else.

        ``gravity`` adds G(q) alone; ``dynamics=False`` skips M and C dq + G (``None``), for
        robots whose controller does not need them (the leader's joint PD).
        """
        if self._fast and self.data is self._bound_data and self.ee_frame == self._bound_frame:
            return self._evaluate_fast(q, dq, gravity, dynamics)
        m, d = self.model, self.data
        M = pin.crba(m, d, q) if dynamics else None
        h = pin.nonLinearEffects(m, d, q, dq) if dynamics else None
        G = pin.computeGeneralizedGravity(m, d, q) if gravity else None
        pin.forwardKinematics(m, d, q, dq, self._zero)
        pin.computeJointJacobians(m, d)
        oMf = pin.updateFramePlacement(m, d, self.ee_frame)
        J = pin.getFrameJacobian(m, d, self.ee_frame, LWA)
        jdot_dq = pin.getFrameClassicalAcceleration(m, d, self.ee_frame, LWA).vector
        return Kinematics(
            robot=self,
            q=q,
            dq=dq,
            T=oMf.homogeneous,
            J=J,
            v=J @ dq,
            jdot_dq=jdot_dq,
            M=M,
            h=h,
            G=G,
            capsules=self._capsules_from_data(),
            joint_jacobians=d.J.copy(),
        )

    def _evaluate_fast(
        self, q: np.ndarray, dq: np.ndarray, gravity: bool, dynamics: bool
    ) -> Kinematics:
        """:meth:`evaluate` on the compiled path: with the dynamics, one
        ``computeAllTerms`` (forward kinematics with ddq = 0, joint Jacobians, M, C dq + G
        and G in one pass) in place of five calls, and the end-effector frame's pose,
        Jacobian and Jdot dq, the capsules, J dq and the copies in one kernel
        (:mod:`escort.robots._snapshot_kernels`) from the forward pass's placements,
        velocities and accelerations. The same quantities as the reference to rounding."""
        m, d = self.model, self.data
        M: np.ndarray | None = None
        h: np.ndarray | None = None
        if dynamics:
            pin.computeAllTerms(m, d, q, dq)
            M, h = self._M_data.copy(), self._nle_data.copy()
            G = self._g_data.copy() if gravity else None
        else:
            G = pin.computeGeneralizedGravity(m, d, q) if gravity else None
            pin.forwardKinematics(m, d, q, dq, self._zero)
            pin.computeJointJacobians(m, d)
        T, J, v, jdot_dq, capsules, joint_jacobians = kernels.snapshot(
            self._oMi,
            self._capsule_joint_index,
            self.capsule_local_segments,
            dq,
            self._joint_J,
            self._v_data,
            self._a_data,
            self._frame_joint,
            self._frame_placement,
            self._frame_support,
        )
        return Kinematics(self, q, dq, T, J, v, jdot_dq, M, h, G, capsules, joint_jacobians)

    # ---- inverse kinematics --------------------------------------------------------------

    def ik_solutions(
        self,
        T: np.ndarray,
        q_near: np.ndarray | None = None,
        *,
        within_limits: bool = False,
    ) -> list[IKSolution]:
        """All inverse-kinematics solutions of world pose ``T`` (4, 4), each with its branch.

        Analytic where the robot has a closed form (the KR16, section 3.2; the planar
        elbow), else damped least squares warm-started from ``q_near`` then from seeded
        restarts (solutions within the joint limits). Sorted by distance to ``q_near``
        when given (joint angles are then shifted by multiples of 2 pi towards ``q_near``
        where the joint range allows). An unreachable pose gives an empty list, never NaN.
        """
        T = self.check_pose(T)
        if q_near is not None:
            q_near = self.check_q(q_near, "q_near")
        if self._ik is not None:
            solutions = self._ik(self, T, q_near)
        else:
            solutions = numerical_ik(self, T, q_near, seed=self.ik_seed)
        return self._arrange(solutions, q_near, within_limits)

    def _arrange(
        self, solutions: list[IKSolution], q_near: np.ndarray | None, within_limits: bool
    ) -> list[IKSolution]:
        """Unwrap towards q_near, keep those within the limits if asked, sort by distance."""
        if not solutions:
            return []
        Q = np.array([s.q for s in solutions])  # (k, nq)
        if q_near is not None:
            Q = self._unwrap_towards(Q, q_near)
        keep = np.ones(len(Q), dtype=bool)
        if within_limits:
            tol = 1e-9
            keep = np.all((Q >= self.lower - tol) & (Q <= self.upper + tol), axis=1)
        order = np.flatnonzero(keep)
        if q_near is not None:
            order = order[np.argsort(np.linalg.norm(Q[order] - q_near, axis=1), kind="stable")]
        return [IKSolution(Q[i], solutions[i].branch) for i in order]

    def ik(
        self, T: np.ndarray, q_near: np.ndarray | None = None, *, within_limits: bool = False
    ) -> np.ndarray:
        """All inverse-kinematics solutions (k, nq) of ``T``; see :meth:`ik_solutions`."""
        sols = self.ik_solutions(T, q_near, within_limits=within_limits)
        return np.array([s.q for s in sols]).reshape(len(sols), self.nq)

    def ik_one(
        self,
        T: np.ndarray,
        q_near: np.ndarray | None = None,
        *,
        branch: str | None = None,
        within_limits: bool = True,
    ) -> np.ndarray:
        """The solution closest to ``q_near`` (optionally on a named branch).

        ``branch`` is a spec of :attr:`branch_labels` (``"elbow_up"``, ``"right/up/noflip"``,
        ``"numeric"``); an unknown label raises :class:`ModelError`. For the numerical IK
        with ``q_near``, the solution continued from ``q_near`` (the warm start, as a path
        needs) when it converges; the restarts' nearest otherwise. Raises
        :class:`UnreachablePose` when there is none.
        """
        if branch is not None:
            self.check_branch(branch)
        T = self.check_pose(T)
        sols: list[IKSolution] = []
        if self._ik is None and q_near is not None:
            q_near = self.check_q(q_near, "q_near")
            warm = numerical_ik(self, T, q_near, restarts=0, seed=self.ik_seed)
            sols = self._arrange(warm, q_near, within_limits)
        if not sols:
            sols = self.ik_solutions(T, q_near, within_limits=within_limits)
        if branch is not None:
            sols = [s for s in sols if s.branch.matches(branch)]
        if not sols:
            where = f" on branch {branch!r}" if branch else ""
            limits = " within the joint limits" if within_limits else ""
            raise UnreachablePose(
                f"robot {self.name!r}: no inverse-kinematics solution{where}{limits} for "
                f"position {np.round(T[:3, 3], 4).tolist()} m"
            )
        return sols[0].q

    def _unwrap_towards(self, Q: np.ndarray, q_near: np.ndarray) -> np.ndarray:
        """Shift angles (k, nq) by 2 pi k towards q_near where the shifted angle stays in range."""
        two_pi = 2.0 * np.pi
        shifted = Q + np.round((q_near - Q) / two_pi) * two_pi
        ok = (shifted >= self.lower - 1e-9) & (shifted <= self.upper + 1e-9)
        return np.where(ok, shifted, Q)

    # ---- description ---------------------------------------------------------------------

    def reach(self, samples: int = 20000, seed: int = 0) -> float:
        """Largest distance [m] from the first joint's axis to the end-effector frame origin.

        Estimated over ``samples`` random configurations within the joint limits and the
        zero configuration (deterministic for a given seed).
        """
        rng = np.random.default_rng(seed)
        lo = np.maximum(self.lower, -np.pi)
        hi = np.minimum(self.upper, np.pi)
        qs = np.vstack([np.zeros(self.nq), self.home, rng.uniform(lo, hi, (samples, self.nq))])
        pin.forwardKinematics(self.model, self.data, self.home)
        axis_origin = self.data.oMi[1].translation.copy()
        axis = self.data.oMi[1].rotation[:, 2].copy()
        best = 0.0
        for q in qs:
            p = self.fk(q)[:3, 3] - axis_origin
            best = max(best, float(np.linalg.norm(p - (p @ axis) * axis)))
        return best

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, capsules={self.n_capsules})"


@dataclass(eq=False, slots=True)
class Kinematics:
    """One evaluated state of a robot (docs/architecture.md): read it, never recompute it.

    All vectors are in world axes. Fields:

    - ``q``, ``dq``: the state [rad, rad/s];
    - ``T`` (4, 4): end-effector pose; ``x`` (3,) and ``R`` (3, 3) are views of it;
    - ``J`` (6, nq): geometric Jacobian of the end-effector frame, rows [v; omega] (3.30);
    - ``v`` (6,): end-effector twist J dq [m/s; rad/s];
    - ``jdot_dq`` (6,): Jdot dq, the end-effector acceleration when ddq = 0 (5.8);
    - ``M`` (nq, nq): joint-space inertia (3.38); ``h`` (nq,): C(q, dq) dq + G(q)
      (both ``None`` when evaluated with ``dynamics=False``);
    - ``G`` (nq,) or ``None``: gravity alone, when asked for;
    - ``capsules`` (K, 2, 3): capsule segment end points [m];
    - ``joint_jacobians`` (6, nq): pinocchio's world-frame joint Jacobian (spatial velocity
      columns at the world origin), from which :meth:`point_jacobians` builds (3.32).
    """

    robot: Robot
    q: np.ndarray
    dq: np.ndarray
    T: np.ndarray
    J: np.ndarray
    v: np.ndarray
    jdot_dq: np.ndarray
    M: np.ndarray | None
    h: np.ndarray | None
    G: np.ndarray | None
    capsules: np.ndarray
    joint_jacobians: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """End-effector position (3,) [m]."""
        return self.T[:3, 3]

    @property
    def R(self) -> np.ndarray:
        """End-effector orientation (3, 3)."""
        return self.T[:3, :3]

    def dynamics(self) -> tuple[np.ndarray, np.ndarray]:
        """(M, C dq + G): the dynamics terms of a state evaluated with ``dynamics=True``."""
        if self.M is None or self.h is None:
            raise ModelError(
                f"robot {self.robot.name!r}: this state was evaluated without its dynamics "
                "(evaluate(..., dynamics=True))"
            )
        return self.M, self.h

    def point_jacobians(self, capsules: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Jacobians (P, 3, nq) of points (P, 3) [m] fixed to capsules (P,), eq. (3.32).

        Column i is z_i x (p - o_i) for the joints that move the capsule, zero otherwise;
        computed from the world joint Jacobian as v_i + omega_i x p.
        """
        J = self.joint_jacobians
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        Jp = J[:3].T[None] + cross(J[3:].T[None], points[:, None, :])  # (P, nq, 3)
        mask = self.robot.capsule_support[np.asarray(capsules, dtype=int).reshape(-1)]
        return np.where(mask[:, :, None], Jp, 0.0).transpose(0, 2, 1)

    def capsule_velocities(self) -> np.ndarray:
        """World velocities (K, 2, 3) [m/s] of the capsule segment end points.

        Each capsule moves with its carrying joint's twist [v_O; omega] (world axes, at the
        world origin), the sum of the supporting joint Jacobian columns times dq; an end
        point p moves at v_O + omega x p.
        """
        if self.robot._fast:
            return kernels.capsule_velocities(
                self.joint_jacobians, self.dq, self.robot.capsule_support, self.capsules
            )
        twists = (self.joint_jacobians * self.dq) @ self.robot.capsule_support.T  # (6, K)
        v, w = twists[:3].T[:, None, :], twists[3:].T[:, None, :]  # (K, 1, 3)
        p = self.capsules
        return v + cross(w, p)
