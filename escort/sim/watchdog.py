"""Checks after every step: the follower's state is finite, under control and within limits.

What a robot's own safety controller would stop it for, checked on the simulated follower
after each integration step (escort.sim.preflight checks the start):

- **non-finite** or **diverging** state: |dq| beyond 1e4 rad/s (no manipulator turns that
  fast, and stopping there keeps the arithmetic finite);
- **over speed**: a joint turning faster than ``OVERSPEED`` times its rated speed (the
  model's velocity limit): the law has lost control of the arm, whatever the energy source
  (a push, a singular inverse, the integration);
- **outside the joint limits**: a joint past its position limit by more than
  ``LIMIT_MARGIN``, where the real arm's limit switch or its hard stop would end the motion.
  A joint that started outside its limits (``[scenario] allow_initial_outside_limits``) is
  exempt until it is back inside.

Each stops the run with a :class:`~escort.errors.SimulationError` whose message says which
joint, by how much and when; the runner keeps the log and marks the run interrupted with
that reason (summary.json ``stop_reason``).
"""

from __future__ import annotations

import numpy as np

from escort import compiled
from escort.errors import SimulationError
from escort.robots.model import Robot
from escort.sim import _watchdog_kernels as kernels

__all__ = ["DIVERGED_SPEED2", "LIMIT_MARGIN", "OVERSPEED", "Watchdog"]

#: |dq|^2 [rad^2/s^2] beyond which the integration is taken as diverged.
DIVERGED_SPEED2 = 1e8
#: A joint faster than this many times its rated speed is out of control.
OVERSPEED = 2.0
#: How far past a position limit [rad] a joint may go before the run stops (0.5 deg: the
#: overshoot of a limit-avoiding law braking at its last step, not a loss of control).
LIMIT_MARGIN = float(np.deg2rad(0.5))


class Watchdog:
    """The after-step checks of the module docstring for the follower ``robot`` starting
    at ``q0`` (nq,) [rad]."""

    def __init__(self, robot: Robot, q0: np.ndarray) -> None:
        self.robot = robot
        self.lower = robot.lower - LIMIT_MARGIN
        self.upper = robot.upper + LIMIT_MARGIN
        speed = np.asarray(robot.velocity_limit, dtype=float)
        self.max_speed = np.where(np.isfinite(speed) & (speed > 0), OVERSPEED * speed, np.inf)
        q0 = np.asarray(q0, dtype=float)
        self.exempt = (q0 < robot.lower) | (q0 > robot.upper)
        # the compiled path (escort.compiled) passes a state in one kernel call; a state
        # it does not pass goes through the checks below, which decide
        self._fast = compiled.active()
        # within rounding of the divergence threshold, the reference's dot product decides
        self._speed2_pass = DIVERGED_SPEED2 * (1.0 - 1e-9)

    def check(self, q: np.ndarray, dq: np.ndarray, t: float, k: int) -> None:
        """Raise :class:`SimulationError` if the state after step ``k`` (ending at time
        ``t`` [s]) fails a check."""
        if self._fast and kernels.passes(
            q,
            dq,
            self._speed2_pass,
            self.max_speed,
            self.lower,
            self.upper,
            self.robot.lower,
            self.robot.upper,
            self.exempt,
        ):
            return
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise SimulationError(
                f"the follower's state became non-finite at t = {t:.4f} s (step {k})"
            )
        with np.errstate(over="ignore"):
            if not float(dq @ dq) < DIVERGED_SPEED2:
                raise SimulationError(
                    f"the follower's state became diverging (|dq| > 1e4 rad/s) at "
                    f"t = {t:.4f} s (step {k})"
                )
        fast = np.abs(dq) > self.max_speed
        if fast.any():
            i = int(np.argmax(np.abs(dq) / self.max_speed))
            raise SimulationError(
                f"control lost at t = {t:.4f} s (step {k}): follower joint {i + 1} turned at "
                f"{abs(dq[i]):.1f} rad/s, more than {OVERSPEED:g} times its rated "
                f"{self.max_speed[i] / OVERSPEED:.2f} rad/s"
            )
        if self.exempt.any():
            self.exempt &= (q < self.robot.lower) | (q > self.robot.upper)
        outside = ((q < self.lower) | (q > self.upper)) & ~self.exempt
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            lo, hi = np.rad2deg(self.robot.lower[i]), np.rad2deg(self.robot.upper[i])
            raise SimulationError(
                f"follower joint {i + 1} left its limits at t = {t:.4f} s (step {k}): "
                f"{np.rad2deg(q[i]):.1f} deg, limits [{lo:.1f}, {hi:.1f}] deg"
            )
