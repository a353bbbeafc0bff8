"""One control step, and the plants' advance over it: the part of a run a live loop, a
campaign worker or a test drives, free of files and progress bars.

The walk of a step at t = k dt, each quantity computed once:

    leader state -> leader Kinematics (+ G) -> leader PD torque -> leader ddq (ABA)
      -> leader tool motion (J dq, J ddq + Jdot dq) -> objective -> reference x_d, R_d, ...
    follower state -> follower Kinematics -> tracking error
      -> world.sense (distances within the sensing range) -> avoidance law (5.33), gamma
      -> follower law (6.20) -> torque (saturated)

(with ``[avoidance] method = "cbf_qp"`` the last two are one: the barrier QP of
:mod:`escort.control.cbf_qp` takes the contacts and the leader's motion and returns the
torque)

then :meth:`Simulation.advance` integrates both plants over dt, and
:meth:`Simulation.judge` measures the exact clearance (outside the timed control
computation). With a ``[camera]``, :meth:`Simulation.see` measures its lines of sight; with
the line-of-sight term on, the step itself measures them (the term needs them), aims the
orientation reference at the target and adds the term to what the follower law gets
(:mod:`escort.control.clear_view`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from escort import compiled
from escort.control._leader_kernels import tool_acceleration
from escort.control.avoidance import AvoidanceOutput
from escort.control.cbf_qp import FilterOutput
from escort.control.clear_view import ClearViewOutput
from escort.control.follower import ControlOutput
from escort.control.tracking import TrackingError, tracking_error_function
from escort.robots.model import Kinematics
from escort.sensing.contacts import Sensed
from escort.sensing.sight import Sight
from escort.sensing.world import World
from escort.sim.build import LeaderParts, Parts, build
from escort.sim.preflight import check_start, refuse_unsafe_start
from escort.sim.scenario import Scenario
from escort.spatial import MovingFrame

__all__ = ["LeaderStep", "Simulation", "Step"]


class LeaderStep(NamedTuple):
    """The leader's part of a step: its evaluated state, the torque applied [N m] and its
    joint acceleration [rad/s^2] (the plant reuses it as the first RK4 stage)."""

    kin: Kinematics
    tau: np.ndarray
    ddq: np.ndarray


class Step(NamedTuple):
    """What one control step computed: the log's, the summary's and the judge's input.

    ``t`` [s]; ``reference`` the follower's reference; ``kin`` the follower's evaluated
    state; ``error`` its tracking error; ``sensed`` the world's measurement and
    ``avoidance`` the avoidance terms (both None without obstacles); ``control`` the
    follower law's output; ``tau`` the torque applied (after saturation) and ``saturated``
    (nq,) bool; ``leader`` the leader's part (None without a leader); ``barrier`` the
    barrier QP's account (``method = "cbf_qp"`` only, else None); ``sight`` the
    camera's lines of sight and ``clear_view`` the line-of-sight term (both None unless
    the term is on; :meth:`Simulation.see` measures the sight otherwise); ``nominal`` the
    objective's reference when the term re-aimed ``reference`` at the target (else None).
    """

    t: float
    reference: MovingFrame
    kin: Kinematics
    error: TrackingError
    sensed: Sensed | None
    avoidance: AvoidanceOutput | None
    control: ControlOutput
    tau: np.ndarray
    saturated: np.ndarray
    leader: LeaderStep | None
    barrier: FilterOutput | None = None
    sight: Sight | None = None
    clear_view: ClearViewOutput | None = None
    nominal: MovingFrame | None = None

    @property
    def nominal_reference(self) -> MovingFrame:
        """The objective's reference before the line-of-sight term re-aimed it."""
        return self.reference if self.nominal is None else self.nominal


class Simulation:
    """A run's objects (:class:`~escort.sim.build.Parts`) and state, stepped by
    :meth:`step` and :meth:`advance`.

    ``follower``, ``controller``, ``follower_plant``; ``leader`` and ``reference`` (one of
    them is None) and ``avoidance`` (None without obstacles) are the parts of
    :func:`~escort.sim.build.build`; ``q_f``, ``dq_f`` (and ``q_l``, ``dq_l``) the state.
    """

    def __init__(self, scenario: Scenario | Parts) -> None:
        parts = scenario if isinstance(scenario, Parts) else build(scenario)
        #: what the checks before the first step found (escort.sim.preflight); a run that
        #: gets here had nothing, or opted in to it
        self.start = check_start(parts)
        refuse_unsafe_start(parts.scenario, self.start)
        self.scenario = parts.scenario
        self.dt, self.n_steps = parts.dt, parts.n_steps
        self.follower, self.controller = parts.follower, parts.controller
        self.follower_plant = parts.follower_plant
        self.leader, self.reference = parts.leader, parts.reference
        self.avoidance = parts.avoidance
        self.camera = parts.camera
        self._tracking_error = tracking_error_function()  # its path chosen now
        self.q_f = parts.q0_follower
        self.dq_f = np.zeros(self.follower.nq)
        if self.leader is not None:
            self.q_l = self.leader.law.q0.copy()
            self.dq_l = np.zeros(self.leader.robot.nq)
        self._fast = compiled.active()  # the leader tool's acceleration in one kernel

    @property
    def world(self) -> World | None:
        """What the follower's controller senses (None without obstacles)."""
        return None if self.avoidance is None else self.avoidance.world

    def _leader_step(self, leader: LeaderParts, k: int) -> tuple[MovingFrame, LeaderStep]:
        """The reference and the leader's part of step ``k``."""
        # evaluate(): the unchecked per-step snapshot (Robot.kinematics is its checked twin)
        kin = leader.robot.evaluate(self.q_l, self.dq_l, gravity=True, dynamics=False)
        tau, _ = leader.plant.saturate(leader.law.torque(kin, k))
        ddq = leader.plant.acceleration(self.q_l, self.dq_l, tau)
        J, v = kin.J, kin.v
        if self._fast:
            a, domega = tool_acceleration(J, ddq, kin.jdot_dq)
            T = kin.T
            tool = MovingFrame(T[:3, 3], T[:3, :3], v[:3], v[3:], a, domega)
        else:
            acc = J @ ddq + kin.jdot_dq
            tool = MovingFrame(kin.x, kin.R, v[:3], v[3:], acc[:3], acc[3:])
        return leader.objective.reference(tool), LeaderStep(kin, tau, ddq)

    def step(self, k: int) -> Step:
        """Compute one control step at t = k dt (the timed part of the loop)."""
        t = k * self.dt
        leader = None
        if self.leader is not None:
            reference, leader = self._leader_step(self.leader, k)
        elif self.reference is not None:
            reference = self.reference.at(t)
        kin = self.follower.evaluate(self.q_f, self.dq_f)  # unchecked per-step snapshot
        nominal = reference
        camera = self.camera
        law = None if camera is None else camera.law
        if law is not None and camera is not None and camera.aim:
            reference = law.aim(reference, kin, self._aim_target(leader))
        error = self._tracking_error(kin, reference)
        sensed = avoidance = barrier = None
        parts = self.avoidance
        if parts is not None:
            sensed = parts.world.sense(t, kin, None if leader is None else leader.kin)
            if parts.law is not None:
                avoidance = parts.law.compute(
                    kin,
                    sensed.contacts,
                    error,
                    nominal=lambda: self.controller.command(kin, reference, error=error, t=t).ddq,
                )
        sight = clear_view = None
        if parts is not None and parts.filter is not None and sensed is not None:
            # method = "cbf_qp": one QP is the avoidance and the follower law
            control, avoidance, barrier = parts.filter.filter(
                kin, reference, sensed.contacts, error=error, t=t, leader=leader
            )
        else:
            command = avoidance
            if law is not None and camera is not None and avoidance is not None:
                q_l = v_l = None
                if leader is not None:
                    q_l, v_l = leader.kin.q, leader.kin.capsule_velocities()
                sight = camera.lines.measure(
                    t, kin.T, kin.q, q_l, nominal.T, reach=law.reach, leader_velocities=v_l
                )
                contacts = None if sensed is None else sensed.contacts
                nominal_camera = camera.camera.pose(nominal.T)[:3, 3]
                clear_view = law.compute(
                    kin, sight, avoidance, contacts, error.orientation, nominal_camera
                )
                command = clear_view.command
            control = self.controller.command(kin, reference, command, error=error, t=t)
        tau, saturated = self.follower_plant.saturate(control.tau)
        return Step(
            t,
            reference,
            kin,
            error,
            sensed,
            avoidance,
            control,
            tau,
            saturated,
            leader,
            barrier,
            sight,
            clear_view,
            None if nominal is reference else nominal,
        )

    def _aim_target(self, leader: LeaderStep | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration [m, m/s, m/s^2] of the first camera target
        (on the leader's tool or fixed in the world)."""
        assert self.camera is not None
        target = self.camera.spec.targets[0]
        offset = np.asarray(target.offset, dtype=float)
        if target.frame == "world" or leader is None:
            return offset, np.zeros(3), np.zeros(3)
        kin = leader.kin
        acc = kin.J @ leader.ddq + kin.jdot_dq
        tool = MovingFrame(kin.x, kin.R, kin.v[:3], kin.v[3:], acc[:3], acc[3:])
        return tool.rigid_point(kin.R @ offset)

    def see(self, step: Step) -> Sight | None:
        """The camera's lines of sight at this step (None without a ``[camera]``): the
        step's own measurement when the line-of-sight term is on, else measured here,
        outside the timed control computation."""
        if self.camera is None:
            return None
        if step.sight is not None:
            return step.sight
        q_l = None if step.leader is None else step.leader.kin.q
        T_nominal = step.nominal_reference.T
        return self.camera.lines.measure(step.t, step.kin.T, step.kin.q, q_l, T_nominal)

    def judge(self, step: Step) -> np.ndarray | None:
        """Exact clearances (Kf [+1], M + Kl) [m] of this step (coal), outside the timed
        control computation; None without obstacles."""
        if self.avoidance is None:
            return None
        leader_caps = step.leader.kin.capsules if step.leader is not None else None
        return self.avoidance.judge(step.t, step.kin.capsules, leader_caps, step.kin.x)

    def advance(self, step: Step) -> None:
        """Integrate both plants over one control step under the step's torques."""
        if self.leader is not None and step.leader is not None:
            self.q_l, self.dq_l = self.leader.plant.step(
                self.q_l, self.dq_l, step.leader.tau, self.dt, ddq0=step.leader.ddq
            )
        self.q_f, self.dq_f = self.follower_plant.step(self.q_f, self.dq_f, step.tau, self.dt)
