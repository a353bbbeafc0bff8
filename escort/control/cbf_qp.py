"""A control-barrier-function QP beside the thesis's fields (issue 15): ``[avoidance] method =
"cbf_qp"``.

One small QP per control step replaces the repulsive fields. Its decision variables are the
follower's joint accelerations ddq (nq,) and one slack per barrier; its objective is the
thesis's task-space controller (6.20) in the least-squares sense:

    minimize   1/2 |J ddq - (U - Jdot dq)|^2 + 1/2 lambda^2 |ddq|^2
               + sum_i rho_i (s_i + s_i^2 / 2)

with U = [U_p; U_o] the commanded tool acceleration of
:class:`~escort.control.follower.TaskSpaceController` (the same law, gains and reference:
U_p = xddot_d - kp e - kd e_dot, the orientation loop (5.13)-(5.18)) and lambda the damped
inverse's damping factor k (plus the variable damping near singularities when configured).
The regularization lambda^2 |ddq|^2 is exactly the damped inverse's: the unconstrained
minimizer is J^T (J J^T + lambda^2 I)^-1 (U - Jdot dq), the thesis controller's ddq, and for a
redundant robot (panda) it picks the same least-norm acceleration. So with no active
constraint the law *is* the thesis controller; the QP is solved only when that minimizer
violates a constraint (then it is the KKT point with zero multipliers and the solver is not
called: it would return the same point).

Constraints:

- **collision barriers** (:mod:`escort.control.barriers`), one per pair within the sensing
  range, h = d - d_safe, second order (exponential CBF, Nguyen and Sreenath 2016):
  h'' + (a1 + a2) h' + a1 a2 h >= 0, i.e. (d/dt + a1)(d/dt + a2) h >= 0, with
  h'' ~= A ddq + b:  A ddq + s >= -b - (a1 + a2) h' - a1 a2 h;
- or, ``constraint = "velocity_damper"``, NEO's first-order damper (Haviland and Corke 2021)
  for pairs closer than d_i: d_dot >= -xi (d - d_s) / (d_i - d_s), imposed on the velocity
  one control step ahead, d_dot + dt (A ddq + b), and written per dt so its slack has the
  same units as the second-order one: A ddq + s >= -b - (d_dot + xi (d - d_s)/(d_i - d_s)) / dt;
- **joint limits**: position barriers h = q - q_lower and q_upper - q of the same second
  order, and velocity barriers h = v_max -+ dq of first order with rate a1, one box per joint
  lo_j <= ddq_j <= hi_j (the tighter of the two) relaxed by one slack per joint;
- **torque limits** (the plant's, scenario ``[follower] torque_limits``):
  -tau_max <= M ddq + C dq + G <= tau_max, hard (they are what the plant can do); the
  torque is clipped to them, which changes a solution by at most the solver's tolerance.

Slacks cost rho (s + s^2 / 2): an exact penalty, so a slack stays exactly zero unless holding
its constraint would need a multiplier above rho (the quadratic part keeps the QP strictly
convex). rho = 1e3 for collision barriers and 1e5 for joint limits (OSCBF's weights). A
step with a slack above the solver's tolerance (1e-6) is counted (``barrier_slack_steps``).

Solver: qpsolvers on DAQP (a dual active-set method for small dense QPs; docs/performance.md
has the measurement), warm-started from the previous step's solution. With the torque limits
hard and every barrier relaxed the QP is always feasible; should the solver fail anyway
(status, non-finite output) the law falls back to the *braking action*: ddq = -kd dq (the
controller's velocity gain) with gravity and Coriolis compensation, tau = M ddq + C dq + G,
clipped to the torque limits; such steps are counted (``qp_fallback_steps``), never raised.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import qpsolvers

from escort.control.avoidance import AvoidanceOutput
from escort.control.barriers import BarrierRows, CollisionBarriers, LeaderMotion
from escort.control.follower import (
    ControlOutput,
    FollowerController,
    TaskSpaceController,
    singular_damping,
)
from escort.control.projection import free_space_projector
from escort.control.tracking import TrackingError, tracking_error
from escort.errors import ControlError
from escort.robots.model import Kinematics, Robot
from escort.sensing.contacts import Contacts
from escort.spatial import MovingFrame

__all__ = [
    "CONSTRAINTS",
    "FALLBACK",
    "SOLVED",
    "UNCONSTRAINED",
    "BarrierSettings",
    "CbfQpController",
    "FilterOutput",
    "QpProblem",
]

CONSTRAINTS = ("second_order", "velocity_damper")

#: What a step's QP did: its unconstrained minimizer (the thesis's ddq) was feasible, the
#: solver ran, or the solver failed and the braking action was applied.
UNCONSTRAINED, SOLVED, FALLBACK = 0, 1, 2

_INF = np.inf

#: Slacks at or below DAQP's primal feasibility tolerance are round-off: reported as zero.
SLACK_TOLERANCE = 1e-6


@dataclass(frozen=True)
class BarrierSettings:
    """The barrier QP's parameters (module docstring; docs/control.md has the defaults' why).

    ``constraint`` "second_order" or "velocity_damper"; ``rates`` (a1, a2) [1/s];
    ``damper_influence`` d_i [m], ``damper_stop`` d_s [m], ``damper_gain`` xi [m/s] of the
    velocity damper; ``slack_weight`` rho of the collision barriers, ``limit_slack_weight``
    rho of the joint limits [m/s^2 or rad/s^2]; ``solver`` a qpsolvers backend name.
    """

    constraint: str = "second_order"
    rates: tuple[float, float] = (10.0, 10.0)
    damper_influence: float = 0.3
    damper_stop: float = 0.05
    damper_gain: float = 1.0
    slack_weight: float = 1e3
    limit_slack_weight: float = 1e5
    solver: str = "daqp"

    def __post_init__(self) -> None:
        if self.constraint not in CONSTRAINTS:
            raise ControlError(f"constraint must be one of {CONSTRAINTS}, got {self.constraint!r}")
        a1, a2 = self.rates
        if not (a1 > 0 and a2 > 0 and np.isfinite(a1) and np.isfinite(a2)):
            raise ControlError(f"barrier rates must be positive and finite, got {self.rates}")
        if not self.damper_influence > self.damper_stop >= 0:
            raise ControlError("the velocity damper needs influence distance > stop distance >= 0")
        if not (self.damper_gain > 0 and self.slack_weight > 0 and self.limit_slack_weight > 0):
            raise ControlError("damper gain and slack weights must be positive")
        if self.solver not in qpsolvers.available_solvers:
            raise ControlError(
                f"QP solver {self.solver!r} is not installed "
                f"(available: {', '.join(qpsolvers.available_solvers)})"
            )


class FilterOutput(NamedTuple):
    """What the barrier QP did in one step (the log's and the summary's input).

    ``status`` :data:`UNCONSTRAINED`, :data:`SOLVED` or :data:`FALLBACK`; ``barriers`` the
    collision barriers in the QP; ``active`` constraints active at the solution (positive
    multiplier); ``slack`` the largest slack [m/s^2]; ``min_h`` [m] the smallest barrier
    value h = d - d_safe (NaN without barriers); ``solve_us`` [us] the solver's wall time
    (0 when it was not called).
    """

    status: int
    barriers: int
    active: int
    slack: float
    min_h: float
    solve_us: float


class QpProblem(NamedTuple):
    """One step's QP in qpsolvers' form: minimize 1/2 z^T P z + q^T z subject to
    G z <= h and lb <= z, with z = [ddq (nq); barrier slacks (B); joint slacks (L)];
    ``n_barrier_rows`` the first rows of G (the collision barriers), ``n_slack_rows`` the
    rows that have a slack (barriers and joint limits), the rest hard (torques)."""

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    nq: int
    n_barrier_rows: int
    n_slack_rows: int


class CbfQpController(FollowerController):
    """The barrier QP (module docstring) around the thesis's task-space law ``task``.

    ``robot`` the follower; ``torque_limits`` (nq,) [N m] the plant's (inf: none); ``dt``
    [s] the control step; ``barriers`` the collision barriers (None: joint and torque limits
    only); ``settings`` :class:`BarrierSettings`.
    """

    def __init__(
        self,
        task: TaskSpaceController,
        robot: Robot,
        *,
        torque_limits: np.ndarray,
        dt: float,
        barriers: CollisionBarriers | None = None,
        settings: BarrierSettings | None = None,
    ) -> None:
        self.task = task
        self.robot = robot
        self.nq = robot.nq
        self.settings = settings or BarrierSettings()
        self.barriers = barriers
        self.dt = float(dt)
        self.rows = 2 if task.planar else 6
        tau = np.broadcast_to(np.asarray(torque_limits, dtype=float), (self.nq,))
        self.torque_joints = np.flatnonzero(np.isfinite(tau))
        self.tau_max = tau[self.torque_joints].copy()
        self.lower, self.upper = robot.lower.copy(), robot.upper.copy()
        self.v_max = robot.velocity_limit.copy()
        self.v_max[~(self.v_max > 0)] = np.inf  # a zero "limit" in a URDF means none
        limited = np.isfinite(self.lower) | np.isfinite(self.upper) | np.isfinite(self.v_max)
        self.limit_joints = np.flatnonzero(limited)
        self._previous: np.ndarray | None = None  # last solution's ddq, the warm start

    # ---- the FollowerController interface ------------------------------------------------

    def command(
        self,
        kin: Kinematics,
        ref: MovingFrame,
        avoidance: AvoidanceOutput | None = None,
        *,
        error: TrackingError | None = None,
        t: float = 0.0,
    ) -> ControlOutput:
        """The QP with the joint and torque limits only (no contacts). Field terms
        (``avoidance``) have no place in it: the barriers take contacts, :meth:`filter`."""
        if avoidance is not None:
            raise ControlError("the barrier QP takes contacts (CbfQpController.filter), not fields")
        return self.filter(kin, ref, None, error=error, t=t)[0]

    # ---- one step ------------------------------------------------------------------------

    def filter(
        self,
        kin: Kinematics,
        ref: MovingFrame,
        contacts: Contacts | None,
        *,
        error: TrackingError | None = None,
        t: float = 0.0,
        leader: LeaderMotion | None = None,
    ) -> tuple[ControlOutput, AvoidanceOutput, FilterOutput]:
        """This step's torques from the QP, the avoidance terms for the log (what the filter
        changed) and the QP's account, for the evaluated state ``kin`` at ``t`` [s], the
        reference ``ref``, the sensed ``contacts`` (None: none) and the leader's motion."""
        if error is None:
            error = tracking_error(kin, ref)
        nominal = self.task.command(kin, ref, None, error=error, t=t)  # the thesis's law
        barriers = BarrierRows.empty(self.nq)
        if contacts is not None and self.barriers is not None and len(contacts.distance):
            barriers = self.barriers.rows(t, kin, contacts, leader)
        C, c_lower = self._barrier_constraints(barriers)
        lo, hi = self._joint_box(kin)
        t_lo, t_hi = self._torque_box(kin)
        ddq0 = nominal.ddq
        Mt = kin.M[self.torque_joints]
        feasible = (
            bool(np.all(C @ ddq0 >= c_lower))
            and bool(np.all(ddq0[self.limit_joints] >= lo))
            and bool(np.all(ddq0[self.limit_joints] <= hi))
            and (not len(Mt) or bool(np.all((Mt @ ddq0 >= t_lo) & (Mt @ ddq0 <= t_hi))))
        )
        slack = np.zeros(len(c_lower) + len(lo))
        multipliers = np.zeros(len(c_lower))
        solve_us, active = 0.0, 0
        if feasible:
            status, ddq = UNCONSTRAINED, ddq0
        else:
            problem = self.problem(kin, nominal.U, C, c_lower, lo, hi, t_lo, t_hi)
            tic = time.perf_counter()
            z, duals = self._solve(problem)
            solve_us = (time.perf_counter() - tic) * 1e6
            if z is None:
                status, ddq = FALLBACK, self.braking(kin)
            else:
                status, ddq = SOLVED, z[: self.nq]
                slack = z[self.nq :]
                multipliers = duals[: len(c_lower)]
                active = int(np.count_nonzero(duals > 0.0))
        self._previous = ddq if status == SOLVED else None
        tau = kin.M @ ddq + kin.h
        if len(self.torque_joints):  # the braking action's limits; a solution's tolerance
            tau[self.torque_joints] = np.clip(tau[self.torque_joints], -self.tau_max, self.tau_max)
        control = ControlOutput(tau, ddq, nominal.U, error)
        account = FilterOutput(
            status,
            len(c_lower),
            active,
            float(slack.max()) if len(slack) else 0.0,
            float(barriers.h.min()) if len(barriers.h) else float("nan"),
            solve_us,
        )
        terms = self._avoidance_terms(kin, contacts, barriers, control, multipliers, ddq0)
        return control, terms, account

    # ---- the QP's parts ------------------------------------------------------------------

    def _barrier_constraints(self, barriers: BarrierRows) -> tuple[np.ndarray, np.ndarray]:
        """(A (B', nq), lower (B',)) with A ddq >= lower the barriers' constraints (without
        slack); the velocity damper keeps only pairs closer than d_i."""
        s = self.settings
        if s.constraint == "second_order":
            a1, a2 = s.rates
            lower = -barriers.b - (a1 + a2) * barriers.h_dot - a1 * a2 * barriers.h
            return barriers.A, lower
        near = barriers.distance < s.damper_influence
        d = barriers.distance[near]
        bound = -s.damper_gain * (d - s.damper_stop) / (s.damper_influence - s.damper_stop)
        lower = -barriers.b[near] + (bound - barriers.h_dot[near]) / self.dt
        return barriers.A[near], lower

    def _joint_box(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (L,) [rad/s^2] of the joints with limits: the tighter of the position
        barriers (second order, rates a1, a2) and the velocity barriers (first order, a1)."""
        a1, a2 = self.settings.rates
        j = self.limit_joints
        q, dq = kin.q[j], kin.dq[j]
        with np.errstate(invalid="ignore"):  # inf - inf never occurs: limits are finite or inf
            lo = np.maximum(
                -(a1 + a2) * dq - a1 * a2 * (q - self.lower[j]), -a1 * (self.v_max[j] + dq)
            )
            hi = np.minimum(
                -(a1 + a2) * dq + a1 * a2 * (self.upper[j] - q), a1 * (self.v_max[j] - dq)
            )
        return lo, hi

    def _torque_box(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) with lo <= M ddq <= hi the torque limits, rows of the limited joints."""
        h = kin.h[self.torque_joints]
        return -self.tau_max - h, self.tau_max - h

    def damping2(self, kin: Kinematics) -> float:
        """lambda^2: the task law's k^2 plus its variable damping near singularities."""
        task = self.task
        k2 = task.damping**2
        if task.singular_region > 0.0 and task.singular_extra > 0.0:
            J = kin.J[: self.rows]
            k2 += singular_damping(J @ J.T, task.singular_region, task.singular_extra)
        return k2

    def problem(
        self,
        kin: Kinematics,
        U: np.ndarray,
        C: np.ndarray,
        c_lower: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        t_lo: np.ndarray,
        t_hi: np.ndarray,
    ) -> QpProblem:
        """The step's QP (module docstring) in qpsolvers' form."""
        n, B, L = self.nq, len(c_lower), len(lo)
        T = len(t_lo)
        s = self.settings
        J = kin.J[: self.rows]
        r = U - kin.jdot_dq[: self.rows]
        m = n + B + L
        P = np.zeros((m, m))
        P[:n, :n] = J.T @ J
        P.flat[: n * (m + 1) : m + 1] += self.damping2(kin)
        weights = np.concatenate([np.full(B, s.slack_weight), np.full(L, s.limit_slack_weight)])
        P.flat[n * (m + 1) :: m + 1] = weights
        q = np.concatenate([-J.T @ r, weights])
        G = np.zeros((B + 2 * L + 2 * T, m))
        h = np.empty(len(G))
        G[:B, :n] = -C
        G[:B, n : n + B] = -np.eye(B)
        h[:B] = -c_lower
        rows = np.arange(L)
        joints = self.limit_joints
        G[B + rows, joints] = -1.0  # -ddq_j - s_j <= -lo_j
        G[B + rows, n + B + rows] = -1.0
        h[B : B + L] = -lo
        G[B + L + rows, joints] = 1.0  # ddq_j - s_j <= hi_j
        G[B + L + rows, n + B + rows] = -1.0
        h[B + L : B + 2 * L] = hi
        Mt = kin.M[self.torque_joints]
        G[B + 2 * L : B + 2 * L + T, :n] = Mt  # M ddq <= tau_max - C dq - G
        h[B + 2 * L : B + 2 * L + T] = t_hi
        G[B + 2 * L + T :, :n] = -Mt
        h[B + 2 * L + T :] = -t_lo
        lb = np.concatenate([np.full(n, -_INF), np.zeros(B + L)])
        return QpProblem(P, q, G, h, lb, n, B, B + 2 * L)

    def _solve(self, p: QpProblem) -> tuple[np.ndarray | None, np.ndarray]:
        """(z, inequality multipliers (rows of G)) or (None, ...) when the solver fails."""
        initvals = None
        if self._previous is not None:
            initvals = np.concatenate([self._previous, np.zeros(len(p.q) - p.nq)])
        problem = qpsolvers.Problem(p.P, p.q, p.G, p.h, lb=p.lb)
        try:
            solution = qpsolvers.solve_problem(problem, self.settings.solver, initvals=initvals)
        except Exception:  # any solver error becomes the counted fallback, never a crash
            return None, np.zeros(len(p.h))
        z = solution.x
        if not solution.found or z is None or not np.all(np.isfinite(z)):
            return None, np.zeros(len(p.h))
        duals = np.zeros(len(p.h)) if solution.z is None else np.asarray(solution.z)
        slack = z[p.nq :]
        # a slack within the solver's primal tolerance of zero is round-off, not use
        z[p.nq :] = np.where(slack > SLACK_TOLERANCE, slack, 0.0)
        return z, duals

    def braking(self, kin: Kinematics) -> np.ndarray:
        """The fallback's joint acceleration: ddq = -kd dq (module docstring)."""
        return -self.task.kd * kin.dq

    # ---- what the log shows ----------------------------------------------------------------

    def _avoidance_terms(
        self,
        kin: Kinematics,
        contacts: Contacts | None,
        barriers: BarrierRows,
        control: ControlOutput,
        multipliers: np.ndarray,
        ddq0: np.ndarray,
    ) -> AvoidanceOutput:
        """The filter's effect in the field's terms: W = J (ddq - ddq_0), the task
        acceleration the QP added to the thesis controller's (ddq_0); n = W_p / |W_p|; the
        projector as the field law's (every contact's tangent planes for the end effector
        alone, I - n n^T for the whole robot);
        ``force`` each contact's barrier multiplier; ``joint_force`` the joint acceleration
        the QP added to the thesis's."""
        W = np.zeros(6)
        rows = self.rows
        added = control.ddq - ddq0
        W[:rows] = kin.J[:rows] @ added
        W_p = W[:3]
        norm = float(np.linalg.norm(W_p))
        n = W_p / norm if norm > 1e-12 else np.zeros(3)
        P = len(contacts.distance) if contacts is not None else 0
        force = np.zeros(P)
        if P and len(barriers.h):
            per_barrier = np.zeros(len(barriers.h))
            near = self._constrained(barriers)
            per_barrier[near] = multipliers
            force = per_barrier[barriers.of_contact]
        whole_robot = self.barriers is not None and self.barriers.whole_robot
        if contacts is not None and P and not whole_robot:
            projector = free_space_projector(contacts.normal)
        else:
            projector = np.eye(3) - np.outer(n, n)
        zero = np.zeros(3)
        return AvoidanceOutput(
            extra_position=zero,
            extra_orientation=None,
            W=W,
            gamma=zero,
            beta=zero,
            projector=projector,
            normal=n,
            force=force,
            joint_force=added,
        )

    def _constrained(self, barriers: BarrierRows) -> np.ndarray:
        """Which barriers have a constraint row (all of them, or those within d_i)."""
        if self.settings.constraint == "second_order":
            return np.ones(len(barriers.h), dtype=bool)
        return barriers.distance < self.settings.damper_influence
