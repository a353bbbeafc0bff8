"""A control-barrier-function QP beside the thesis's fields (issue 15): ``[avoidance] method =
"cbf_qp"``.

One small QP per control step replaces the repulsive fields. Its decision variables are the
follower's joint accelerations ddq (nq,) and one slack per barrier; its objective is the
thesis's task-space controller (6.20) in the least-squares sense:

    minimize   1/2 |J ddq - (U - Jdot dq)|^2 + 1/2 lambda^2 |ddq - v|^2
               + sum_i rho_i (s_i + s_i^2 / 2)

with U = [U_p; U_o] the commanded tool acceleration of
:class:`~escort.control.follower.TaskSpaceController` (the same law, gains and reference:
U_p = xddot_d - kp e - kd e_dot, the orientation loop (5.13)-(5.18)) and lambda the damped
inverse's damping factor k (plus the variable damping near singularities when configured).
The regularization lambda^2 |ddq - v|^2 is exactly the damped inverse's with the task law's
posture term (v its posture pull, 0 where the law adds none): the unconstrained minimizer is
J^# (U - Jdot dq) + (I - J^# J) v, J^# = J^T (J J^T + lambda^2 I)^-1, the task-space
controller's ddq, for a redundant robot (panda) too. So with no active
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
_BIG = 1e30  # "no bound" for the solver (DAQP's infinity)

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
    G z <= h and lb <= z, with z = [ddq (nq); barrier slacks (B); joint slacks (L)]. The
    rows of G: the B collision barriers, 2 L joint bounds (upper, then lower), then the
    torque limits (hard)."""

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    nq: int
    n_barriers: int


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
        self.nq = n = robot.nq
        self.settings = s = settings or BarrierSettings()
        self.barriers = barriers
        self.dt = float(dt)
        self.rows = 2 if task.planar else 6
        a1, a2 = s.rates
        self._sum, self._product = a1 + a2, a1 * a2
        tau = np.broadcast_to(np.asarray(torque_limits, dtype=float), (n,))
        self.torque_joints = np.flatnonzero(np.isfinite(tau))
        self.tau_max = tau[self.torque_joints].copy()
        v_max = robot.velocity_limit.copy()
        v_max[~(v_max > 0)] = np.inf  # a zero "limit" in a URDF means none
        limited = np.isfinite(robot.lower) | np.isfinite(robot.upper) | np.isfinite(v_max)
        j = self.limit_joints = np.flatnonzero(limited)
        L = len(j)
        # the joint bounds as 2 L rows sigma ddq_j <= bound: upper (sigma = +1), then lower
        self._j2 = np.concatenate([j, j])
        self._sigma = np.concatenate([np.ones(L), -np.ones(L)])
        self._position = np.concatenate([robot.upper[j], -robot.lower[j]])
        self._speed = np.concatenate([v_max[j], v_max[j]])
        self._templates: dict[int, QpProblem] = {}
        self._previous: np.ndarray | None = None  # the last solution's ddq: the warm start
        self._no_rows = np.zeros((0, n)), np.zeros(0)
        self._identity = np.eye(3)
        self._identity.setflags(write=False)
        self._zero3 = np.zeros(3)
        self._zero3.setflags(write=False)
        self._zero6 = np.zeros(6)
        self._zero6.setflags(write=False)
        self._zero_n = np.zeros(n)
        self._zero_n.setflags(write=False)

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
        if kin.M is None or kin.h is None:
            raise ControlError("the barrier QP needs the follower's M and C dq + G")
        if error is None:
            error = tracking_error(kin, ref)
        nominal = self.task.command(kin, ref, None, error=error, t=t)  # the thesis's law
        ddq0 = nominal.ddq
        barriers = None
        C, c_lower = self._no_rows
        if contacts is not None and self.barriers is not None and len(contacts.distance):
            barriers = self.barriers.rows(t, kin, contacts, leader)
            C, c_lower = self._barrier_constraints(barriers)
        bound = self._joint_bounds(kin)
        T = len(self.torque_joints)
        if T:
            Mt = _M(kin)[self.torque_joints]
            t_lo, t_hi = self._torque_box(kin)
            torque = Mt @ ddq0
        feasible = (
            not np.count_nonzero(C @ ddq0 < c_lower)
            and not np.count_nonzero(self._sigma * ddq0[self._j2] > bound)
            and (not T or not np.count_nonzero((torque < t_lo) | (torque > t_hi)))
        )
        if feasible:  # the thesis's ddq is the QP's solution (module docstring)
            self._previous = None
            account = FilterOutput(UNCONSTRAINED, len(c_lower), 0, 0.0, _min(barriers), 0.0)
            return nominal, self._unchanged(contacts), account
        problem = self.problem(kin, nominal.U, C, c_lower, bound)
        tic = time.perf_counter()
        z, duals = self._solve(problem)
        solve_us = (time.perf_counter() - tic) * 1e6
        if z is None:
            status, ddq, slack, active = FALLBACK, self.braking(kin), 0.0, 0
            multipliers = np.zeros(len(c_lower))
        else:
            status, ddq = SOLVED, z[: self.nq]
            slack = float(z[self.nq :].max()) if len(z) > self.nq else 0.0
            multipliers = duals[: len(c_lower)]
            active = int(np.count_nonzero(duals > 0.0))
        self._previous = ddq if status == SOLVED else None
        tau = _M(kin) @ ddq + _h(kin)
        if T:  # the braking action's limits; a solution's tolerance
            tau[self.torque_joints] = np.clip(tau[self.torque_joints], -self.tau_max, self.tau_max)
        control = ControlOutput(tau, ddq, nominal.U, error)
        account = FilterOutput(status, len(c_lower), active, slack, _min(barriers), solve_us)
        terms = self._changed(kin, contacts, barriers, ddq - ddq0, multipliers)
        return control, terms, account

    # ---- the QP's parts ------------------------------------------------------------------

    def _barrier_constraints(self, barriers: BarrierRows) -> tuple[np.ndarray, np.ndarray]:
        """(A (B', nq), lower (B',)) with A ddq >= lower the barriers' constraints (without
        slack); the velocity damper keeps only pairs closer than d_i."""
        s = self.settings
        if s.constraint == "second_order":
            lower = -barriers.b - self._sum * barriers.h_dot - self._product * barriers.h
            return barriers.A, lower
        near = barriers.distance < s.damper_influence
        d = barriers.distance[near]
        floor = -s.damper_gain * (d - s.damper_stop) / (s.damper_influence - s.damper_stop)
        lower = -barriers.b[near] + (floor - barriers.h_dot[near]) / self.dt
        return barriers.A[near], lower

    def _joint_bounds(self, kin: Kinematics) -> np.ndarray:
        """bound (2 L,) [rad/s^2] with sigma ddq_j <= bound for the joints with limits, upper
        rows then lower ones: the tighter of the position barrier (second order, rates a1,
        a2: ddq <= -(a1 + a2) dq + a1 a2 (q_max - q)) and the velocity barrier (first order,
        rate a1: ddq <= a1 (v_max - dq)), and the same mirrored for the lower limits."""
        j2, sigma = self._j2, self._sigma
        q, dq = sigma * kin.q[j2], sigma * kin.dq[j2]
        position = self._product * (self._position - q) - self._sum * dq
        return np.minimum(position, self.settings.rates[0] * (self._speed - dq))

    def _torque_box(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) with lo <= M ddq <= hi the torque limits, rows of the limited joints."""
        h = _h(kin)[self.torque_joints]
        return -self.tau_max - h, self.tau_max - h

    def _template(self, B: int) -> QpProblem:
        """The arrays of a QP with B barriers, their constant parts filled (slack weights,
        slack columns, joint-bound rows), reused from step to step."""
        p = self._templates.get(B)
        if p is not None:
            return p
        n, L, T, s = self.nq, len(self.limit_joints), len(self.torque_joints), self.settings
        m = n + B + L
        weights = np.concatenate([np.full(B, s.slack_weight), np.full(L, s.limit_slack_weight)])
        P = np.zeros((m, m))
        P.flat[n * (m + 1) :: m + 1] = weights
        q = np.concatenate([np.zeros(n), weights])
        G = np.zeros((B + 2 * L + 2 * T, m))
        G[:B, n : n + B] = -np.eye(B)  # A ddq + s >= lower
        rows = B + np.arange(2 * L)
        G[rows, self._j2] = self._sigma  # sigma ddq_j - s_j <= bound
        G[rows, n + B + np.arange(2 * L) % max(L, 1)] = -1.0
        h = np.zeros(len(G))
        lb = np.concatenate([np.full(n, -_INF), np.zeros(B + L)])
        p = self._templates[B] = QpProblem(P, q, G, h, lb, n, B)
        return p

    def problem(
        self, kin: Kinematics, U: np.ndarray, C: np.ndarray, c_lower: np.ndarray, bound: np.ndarray
    ) -> QpProblem:
        """The step's QP (module docstring) in qpsolvers' form; its arrays are reused by the
        next step with as many barriers."""
        n, B, L, T = self.nq, len(c_lower), len(self.limit_joints), len(self.torque_joints)
        p = self._template(B)
        J = kin.J[: self.rows]
        P, G, h = p.P, p.G, p.h
        factor = self.task.inverse.factor(kin)
        P[:n, :n] = J.T @ J
        P.flat[: n * (len(P) + 1) : len(P) + 1] += factor.mu
        p.q[:n] = J.T @ (kin.jdot_dq[: self.rows] - U)
        pull = self.task.posture_pull(factor, kin)
        if pull is not None:  # mu |ddq - v|^2: the minimizer is J^# b + (I - J^# J) v
            p.q[:n] -= factor.mu * pull
        G[:B, :n] = -C
        h[:B] = -c_lower
        h[B : B + 2 * L] = np.minimum(bound, _BIG)  # a joint limited on one side only
        if T:
            Mt = _M(kin)[self.torque_joints]
            t_lo, t_hi = self._torque_box(kin)
            G[B + 2 * L : B + 2 * L + T, :n] = Mt  # M ddq <= tau_max - C dq - G
            G[B + 2 * L + T :, :n] = -Mt
            h[B + 2 * L : B + 2 * L + T] = t_hi
            h[B + 2 * L + T :] = -t_lo
        return p

    def _solve(self, p: QpProblem) -> tuple[np.ndarray | None, np.ndarray]:
        """(z, inequality multipliers (rows of G)) or (None, ...) when the solver fails."""
        initvals = None
        if self._previous is not None:
            initvals = np.zeros(len(p.q))
            initvals[: p.nq] = self._previous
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

    def _projector(self, contacts: Contacts | None, n: np.ndarray | None) -> np.ndarray:
        """The projector of the projected error, as the field law's: every contact's tangent
        planes for the end effector alone, I - n n^T (n = W_p / |W_p|) for the whole robot."""
        whole_robot = self.barriers is None or self.barriers.whole_robot
        if not whole_robot and contacts is not None and len(contacts.distance):
            return free_space_projector(contacts.normal)
        if n is None:
            return self._identity
        return np.eye(3) - np.outer(n, n)

    def _unchanged(self, contacts: Contacts | None) -> AvoidanceOutput:
        """The avoidance terms of a step whose QP did not change the thesis's ddq."""
        P = 0 if contacts is None else len(contacts.distance)
        return AvoidanceOutput(
            self._zero3, None, self._zero6, self._zero3, self._zero3,
            self._projector(contacts, None), self._zero3, np.zeros(P), self._zero_n,
        )  # fmt: skip

    def _changed(
        self,
        kin: Kinematics,
        contacts: Contacts | None,
        barriers: BarrierRows | None,
        added: np.ndarray,
        multipliers: np.ndarray,
    ) -> AvoidanceOutput:
        """The filter's effect in the field's terms: W = J (ddq - ddq_0), the task
        acceleration the QP added to the thesis controller's ddq_0; n = W_p / |W_p|; the
        projector (:meth:`_projector`); ``force`` each contact's barrier multiplier;
        ``joint_force`` the joint acceleration the QP added, ``added``."""
        W = np.zeros(6)
        W[: self.rows] = kin.J[: self.rows] @ added
        norm = float(np.linalg.norm(W[:3]))
        n = W[:3] / norm if norm > 1e-12 else None
        force = np.zeros(0 if contacts is None else len(contacts.distance))
        if barriers is not None and len(force):
            per_barrier = np.zeros(len(barriers.h))
            per_barrier[self._constrained(barriers)] = multipliers
            force = per_barrier[barriers.of_contact]
        return AvoidanceOutput(
            self._zero3, None, W, self._zero3, self._zero3, self._projector(contacts, n),
            self._zero3 if n is None else n, force, added,
        )  # fmt: skip

    def _constrained(self, barriers: BarrierRows) -> np.ndarray:
        """Which barriers have a constraint row (all of them, or those within d_i)."""
        if self.settings.constraint == "second_order":
            return np.ones(len(barriers.h), dtype=bool)
        return barriers.distance < self.settings.damper_influence


def _min(barriers: BarrierRows | None) -> float:
    """The smallest barrier value h [m] (NaN without barriers)."""
    return float(barriers.h.min()) if barriers is not None and len(barriers.h) else float("nan")


def _M(kin: Kinematics) -> np.ndarray:
    """The follower's M (checked present at the start of the step)."""
    assert kin.M is not None
    return kin.M


def _h(kin: Kinematics) -> np.ndarray:
    """The follower's C dq + G (checked present at the start of the step)."""
    assert kin.h is not None
    return kin.h
