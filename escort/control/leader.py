"""The leader: a robot following a desired trajectory through a (badly tuned) joint PD (ch. 7).

Chapter 7 fits the leader with "a badly tuned PD controller such that we can see that the
follower is actually tracking the leader": the follower's reference comes from the leader's
*measured* state, never from the plan. The leader's law is

    u = Kp (q_d - q) + Kd (dq_d - dq) + G(q),

with per-joint gains that default to a slow, underdamped response: Kp = w^2 M_ii(q0),
Kd = 2 zeta w M_ii(q0) with w = 6 rad/s and zeta = 0.5, M_ii the diagonal of the mass
matrix at the start configuration.

Task-space trajectories go through the robot's inverse kinematics with branch continuity:
the start configuration is the solution on the requested branch (or given angles), and
every later sample takes the solution nearest to the previous one within the joint limits
(so passing through the wrist singularity keeps the motion continuous even where the
branch label changes). The IK runs at ``ik_rate_hz`` and is interpolated to the control
grid with cubic Hermite splines, which also give dq_d.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from escort import compiled
from escort.control import _leader_kernels as kernels
from escort.control.trajectory import Trajectory
from escort.errors import ControlError, UnreachablePose
from escort.robots.model import Kinematics, Robot

#: A joint step between consecutive IK samples larger than this [rad] means the trajectory
#: cannot be followed continuously (a branch jump).
MAX_IK_STEP = 0.5


def hermite(t: np.ndarray, times: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite interpolation (values and first derivatives) of samples (N, n).

    Node derivatives are second-order differences (central inside, one-sided second order
    at the ends), so the curve is C1 and third-order accurate between nodes.
    """
    slopes = np.gradient(values, times, axis=0, edge_order=2 if len(times) > 2 else 1)
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    h = (times[i + 1] - times[i])[:, None]
    s = np.clip((t - times[i])[:, None] / h, 0.0, 1.0)
    p0, p1, m0, m1 = values[i], values[i + 1], slopes[i] * h, slopes[i + 1] * h
    s2, s3 = s * s, s * s * s
    value = (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * m0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * m1
    )
    rate = (
        (6 * s2 - 6 * s) * p0
        + (3 * s2 - 4 * s + 1) * m0
        + (-6 * s2 + 6 * s) * p1
        + (3 * s2 - 2 * s) * m1
    ) / h
    return value, rate


def joint_path(
    robot: Robot,
    trajectory: Trajectory,
    times: np.ndarray,
    q_start: np.ndarray,
) -> np.ndarray:
    """Joint angles (N, nq) following ``trajectory`` at ``times``, continuous from q_start."""
    if trajectory.space == "joint":
        out = np.array([trajectory.sample(t) for t in times], dtype=float)
        if out.shape[1:] != (robot.nq,):
            raise ControlError(
                f"leader trajectory gives {out.shape[1]} joint angles, "
                f"robot {robot.name!r} has {robot.nq}"
            )
        return out
    out = np.empty((len(times), robot.nq))
    q = np.asarray(q_start, dtype=float)
    for k, t in enumerate(times):
        try:
            q_new = robot.ik_one(trajectory.sample(t), q_near=q, within_limits=True)
        except UnreachablePose as exc:
            raise ControlError(f"leader trajectory at t = {t:.3f} s: {exc}") from exc
        if k > 0 and np.max(np.abs(q_new - q)) > MAX_IK_STEP:
            raise ControlError(
                f"leader trajectory at t = {t:.3f} s: the nearest IK solution jumps by "
                f"{np.max(np.abs(q_new - q)):.2f} rad (a branch change); slow the trajectory "
                "down or keep it away from the workspace boundary"
            )
        out[k] = q = q_new
    return out


class Leader:
    """The leader robot's desired motion and its joint PD with gravity compensation.

    ``q0`` start configuration [rad]; ``trajectory`` the desired motion; the desired joint
    profile is precomputed on the control grid ``dt`` [s] for ``duration`` [s]. ``kp``,
    ``kd`` per-joint gains [N m/rad, N m s/rad] (scalars broadcast); ``None`` picks the
    default slow response (module docstring) from ``natural_frequency`` [rad/s] and
    ``damping_ratio``.
    """

    def __init__(
        self,
        robot: Robot,
        trajectory: Trajectory,
        q0: np.ndarray,
        *,
        duration: float,
        dt: float,
        kp: float | Sequence[float] | None = None,
        kd: float | Sequence[float] | None = None,
        natural_frequency: float = 6.0,
        damping_ratio: float = 0.5,
        ik_rate_hz: float = 200.0,
    ) -> None:
        self.robot = robot
        self.trajectory = trajectory
        self.q0 = np.asarray(q0, dtype=float)
        M_diag = np.diag(robot.mass_matrix(self.q0))
        w, zeta = float(natural_frequency), float(damping_ratio)
        self.kp = self._gain("kp", kp, w * w * M_diag)
        self.kd = self._gain("kd", kd, 2.0 * zeta * w * M_diag)
        n_steps = round(duration / dt) + 1
        control_times = np.arange(n_steps) * dt
        n_ik = max(2, int(np.ceil(duration * ik_rate_hz)) + 1)
        ik_times = np.linspace(0.0, duration, n_ik)
        path = joint_path(robot, trajectory, ik_times, self.q0)
        self.q_desired, self.dq_desired = hermite(control_times, ik_times, path)
        self._fast = compiled.active()  # the PD in one kernel (_leader_kernels)

    def _gain(self, name: str, value: object, default: np.ndarray) -> np.ndarray:
        if value is None:
            return default
        arr = np.broadcast_to(np.asarray(value, dtype=float), default.shape).copy()
        if np.any(arr < 0) or not np.all(np.isfinite(arr)):
            raise ControlError(f"leader gain {name} must be finite and >= 0")
        return arr

    def desired(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """(q_d, dq_d) at control step ``step``."""
        k = min(step, len(self.q_desired) - 1)
        return self.q_desired[k], self.dq_desired[k]

    def torque(self, kin: Kinematics, step: int) -> np.ndarray:
        """u = Kp (q_d - q) + Kd (dq_d - dq) + G(q); ``kin`` must carry G (gravity=True)."""
        if self._fast and kin.G is not None:
            return kernels.pd_torque(
                self.kp, self.kd, self.q_desired, self.dq_desired, step, kin.q, kin.dq, kin.G
            )
        q_d, dq_d = self.desired(step)
        return self.kp * (q_d - kin.q) + self.kd * (dq_d - kin.dq) + kin.G
