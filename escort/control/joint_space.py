"""The joint-space baseline of section 5.9: joint PD on the IK of the reference + J_v^T F_rep.

Closed loop (5.21): ddq = -Kp (q - q_d) - Kd dq + J_v^T F_rep, realized by feedback
linearization u = M ddq + C dq + G, where q_d is the inverse kinematics of the reference
(the solution nearest the current configuration; the last one is kept while the reference
is out of reach). The *projected-reference* variant (5.23) first moves a reference that lies
inside an obstacle (or closer than a margin) out along the obstacle's normal, then solves
the IK of that point. Section 5.9 argues that neither reaches zero projected error in
steady state, unlike the task-space controller; scenario 5.9 measures both.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from escort.control.avoidance import AvoidanceOutput
from escort.control.effort import prioritized_torque
from escort.control.follower import (
    ControlOutput,
    FollowerController,
    effective_limits,
    enforce_limits,
    positive,
)
from escort.control.limits import JointLimits
from escort.control.tracking import TrackingError, tracking_error
from escort.robots.model import Kinematics, Robot
from escort.spatial import MovingFrame


class JointSpaceController(FollowerController):
    """Joint PD on q_d = IK(x_d) with the repulsion mapped by J_v^T (5.21)/(5.23).

    ``kp`` [1/s^2], ``kd`` [1/s] scalar joint gains; ``project`` an optional callable
    ``project(x_d, t) -> x_d'`` moving the reference out of the obstacles as they are at
    time t [s] (5.23); ``limits`` the joint limits (:mod:`escort.control.limits`): the
    (6.97) field joins the repulsion, the envelope clips the command.
    """

    def __init__(
        self,
        robot: Robot,
        kp: float,
        kd: float,
        *,
        project: Callable[[np.ndarray, float], np.ndarray] | None = None,
        limits: JointLimits | None = None,
        torque_limits: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.kp = positive("kp", kp)
        self.kd = positive("kd", kd)
        self.project = project
        self.q_d: np.ndarray | None = None
        self.limits = limits
        self.torque_limits = effective_limits(torque_limits)

    def desired_joints(self, kin: Kinematics, ref: MovingFrame, t: float) -> np.ndarray:
        """IK of the (possibly projected) reference, nearest the current configuration."""
        T = ref.T
        if self.project is not None:
            T[:3, 3] = self.project(ref.x, t)
        sols = self.robot.ik_solutions(T, q_near=kin.q, within_limits=True)
        if sols:
            self.q_d = sols[0].q
        elif self.q_d is None:
            self.q_d = kin.q.copy()
        return self.q_d

    def command(
        self,
        kin: Kinematics,
        ref: MovingFrame,
        avoidance: AvoidanceOutput | None = None,
        *,
        error: TrackingError | None = None,
        t: float = 0.0,
    ) -> ControlOutput:
        """Torques for (5.21): the repulsion enters in joint space, ``avoidance.joint_force``
        (J_v^T F_rep for a force on the tool point, sum J_p^T F_p for the whole robot) plus
        the joint-limit field (6.97); the envelope of ``limits`` clips the result."""
        q_d = self.desired_joints(kin, ref, t)
        track = -self.kp * (kin.q - q_d) - self.kd * kin.dq
        avoid = np.zeros_like(track) if avoidance is None else avoidance.joint_force
        u_c = None if self.limits is None else self.limits.push(kin.q)
        if u_c is not None:
            avoid = avoid + u_c
        if error is None:
            error = tracking_error(kin, ref)
        bounds = None if self.limits is None else self.limits.bounds(kin.q, kin.dq)
        if self.torque_limits is not None or bounds is not None:
            M, h = kin.dynamics()
            effort = prioritized_torque(M, h, track, avoid, self.torque_limits, bounds)
            ddq = effort.tracking * track + effort.avoidance * avoid
            out = ControlOutput(effort.tau, ddq, ddq, error, effort.tracking, effort.avoidance)
        else:
            ddq = track + avoid
            M, h = kin.dynamics()
            out = ControlOutput(M @ ddq + h, ddq, ddq, error)
        return enforce_limits(self.limits, out, kin, bounds)
