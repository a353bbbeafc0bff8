"""Forward dynamics of a robot, M(q) ddq + C(q, dq) dq + G(q) + B dq = u (1.6).

Joint accelerations come from pinocchio's articulated-body algorithm (ABA). The torque is
held constant over a control step (zero-order hold) and the state is integrated with a
fixed-step classical Runge-Kutta 4 (default) or semi-implicit (symplectic) Euler, with
``substeps`` plant steps per control step. Optional viscous friction ``B`` (per joint,
[N m s/rad]) and torque limits (per joint, [N m]; the applied torque is clipped and the
clipping reported).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from escort import compiled
from escort.errors import ModelError
from escort.robots.model import Robot
from escort.sim import _plant_kernels as kernels

INTEGRATORS = ("rk4", "semi_implicit_euler")

#: A torque beyond its limit by at most this fraction of it is not counted as saturated: a
#: law that clips its own torque to the limit lands on it only to the last bits of its
#: products (M ddq + h), and which side it lands on is rounding, not saturation.
SATURATION_ROUNDING = 1e-12


class Plant:
    """Integrates one robot's rigid-body dynamics under a piecewise-constant torque."""

    def __init__(
        self,
        robot: Robot,
        *,
        integrator: str = "rk4",
        substeps: int = 1,
        friction: float | Sequence[float] | None = None,
        torque_limits: float | Sequence[float] | None = None,
    ) -> None:
        if integrator not in INTEGRATORS:
            raise ModelError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if int(substeps) < 1:
            raise ModelError(f"plant substeps must be >= 1, got {substeps}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()  # the plant's own workspace
        self.integrator = integrator
        self.substeps = int(substeps)
        n = robot.nq
        self.friction = None if friction is None else self._per_joint("friction", friction, n)
        limits = (
            robot.effort_limit
            if torque_limits is None
            else self._per_joint("torque_limits", torque_limits, n)
        )
        self.torque_limits = np.where(np.isfinite(limits), limits, np.inf)
        self.limited = bool(np.any(np.isfinite(self.torque_limits)))
        self._fast = compiled.active()  # the stages' arithmetic in kernels (_plant_kernels)
        model, data, aba, B = self.model, self.data, pin.aba, self.friction
        if B is None:
            self._accel = lambda q, dq, tau: aba(model, data, q, dq, tau)
        else:
            self._accel = lambda q, dq, tau: aba(model, data, q, dq, tau - B * dq)

    @staticmethod
    def _per_joint(name: str, value: float | Sequence[float], n: int) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape not in ((), (n,)):
            raise ModelError(f"plant {name} needs one value or {n}, got shape {arr.shape}")
        arr = np.broadcast_to(arr, (n,)).copy()
        if np.any(arr < 0) or np.any(np.isnan(arr)):
            raise ModelError(f"plant {name} must be >= 0 per joint")
        return arr

    def saturate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(applied torque, per-joint bool: limit active: |tau| beyond its limit by more
        than :data:`SATURATION_ROUNDING` of it, or NaN)."""
        if not self.limited:
            return tau, np.zeros(len(tau), dtype=bool)
        if self._fast:
            return kernels.saturate(tau, self.torque_limits, SATURATION_ROUNDING)
        applied = np.clip(tau, -self.torque_limits, self.torque_limits)
        return applied, ~(np.abs(tau) <= self.torque_limits * (1.0 + SATURATION_ROUNDING))

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ddq from (1.6) by ABA, friction included."""
        return self._accel(q, dq, tau)

    def step(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        tau: np.ndarray,
        dt: float,
        ddq0: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] under constant applied torque ``tau``.

        ``ddq0``, when given, is the acceleration at (q, dq) already computed by the caller
        (the first stage of the first substep), saving one ABA.
        """
        h = dt / self.substeps
        half, sixth, h2_6 = 0.5 * h, h / 6.0, h * h / 6.0
        f = self._accel
        if self.integrator == "rk4" and self._fast:
            stage, combine = kernels.rk4_stage, kernels.rk4_combine
            for i in range(self.substeps):
                a1 = ddq0 if (i == 0 and ddq0 is not None) else f(q, dq, tau)
                q2, v2 = stage(q, dq, dq, a1, half)
                a2 = f(q2, v2, tau)
                q3, v3 = stage(q, dq, v2, a2, half)
                a3 = f(q3, v3, tau)
                q4, v4 = stage(q, dq, v3, a3, h)
                a4 = f(q4, v4, tau)
                q, dq = combine(q, dq, a1, a2, a3, a4, h, h2_6, sixth)
        elif self.integrator == "rk4":
            for i in range(self.substeps):
                a1 = ddq0 if (i == 0 and ddq0 is not None) else f(q, dq, tau)
                v2 = dq + half * a1
                a2 = f(q + half * dq, v2, tau)
                v3 = dq + half * a2
                a3 = f(q + half * v2, v3, tau)
                v4 = dq + h * a3
                a4 = f(q + h * v3, v4, tau)
                # (dq + 2 v2 + 2 v3 + v4) with v_i = dq + c_i a_{i-1}, collected:
                q = q + h * dq + h2_6 * (a1 + a2 + a3)
                dq = dq + sixth * (a1 + 2.0 * (a2 + a3) + a4)
        else:
            for i in range(self.substeps):
                a = ddq0 if (i == 0 and ddq0 is not None) else f(q, dq, tau)
                dq = dq + h * a
                q = q + h * dq
        return q, dq

    def energy(self, q: np.ndarray, dq: np.ndarray) -> float:
        """Kinetic plus potential energy [J] (potential zero at the world origin's height)."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, q, dq)
        potential = pin.computePotentialEnergy(self.model, self.data, q)
        return float(kinetic + potential)
