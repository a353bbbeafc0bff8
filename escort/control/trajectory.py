"""Desired trajectories for the leader: task-space curves, waypoints and recorded files.

A task-space trajectory gives the leader's desired tool pose (4x4, world) at any time; a
joint trajectory gives desired joint angles. Families (registered in :data:`TRAJECTORIES`):

- ``waypoints``: timed positions (and optional roll-pitch-yaw orientations), joined by
  minimum-jerk (quintic) segments that start and stop at rest, so the path is C2;
- ``circle``: a circle of ``radius`` about ``center`` in the plane with normal ``normal``;
- ``lissajous``: center + amplitude * sin(2 pi frequency t + phase) per axis (a figure
  eight with frequencies (f, 2f, 0));
- ``csv``: a recorded session, ``t,x,y,z,qx,qy,qz,qw`` (timed poses, quaternion x,y,z,w) or
  ``t,q1,...,qn`` (joint angles in rad), linearly interpolated (slerp for orientations).

Periodic families take an ``orientation`` (roll-pitch-yaw, deg) with an optional
sinusoidal ``wobble`` and a smooth start ``ramp`` [s]: time is warped so the motion starts
from rest and reaches full speed after ``ramp`` seconds.
"""

from __future__ import annotations

import csv
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import numpy as np
import pinocchio as pin

from escort.errors import ControlError
from escort.spatial import MovingFrame, rpy_matrix


class Trajectory(ABC):
    """A leader trajectory. ``space`` is ``"task"`` (poses) or ``"joint"`` (angles)."""

    kind: ClassVar[str]
    space: str = "task"

    @abstractmethod
    def sample(self, t: float) -> np.ndarray:
        """Desired tool pose (4, 4) [task] or joint angles (nq,) [joint] at time ``t`` [s]."""


def ramped_time(t: float, ramp: float) -> float:
    """Warped time tau(t) with tau'(0) = 0 rising smoothly to tau' = 1 at t = ramp.

    tau' follows the smoothstep 3 s^2 - 2 s^3 of s = t / ramp, so
    tau = ramp (s^3 - s^4 / 2) for t < ramp and tau = t - ramp / 2 after.
    """
    if ramp <= 0.0 or t >= ramp:
        return t - 0.5 * max(ramp, 0.0)
    s = t / ramp
    return ramp * (s**3 - 0.5 * s**4)


class Orientation:
    """Tool orientation: rpy0 (deg) + wobble_deg * sin(2 pi wobble_hz t), as R (3.44)."""

    def __init__(
        self,
        rpy_deg: Sequence[float] = (0.0, 0.0, 0.0),
        wobble_deg: Sequence[float] = (0.0, 0.0, 0.0),
        wobble_hz: float = 0.0,
    ) -> None:
        self.rpy0 = np.deg2rad(np.asarray(rpy_deg, dtype=float))
        self.amplitude = np.deg2rad(np.asarray(wobble_deg, dtype=float))
        self.frequency = float(wobble_hz)

    def at(self, tau: float) -> np.ndarray:
        return rpy_matrix(self.rpy0 + self.amplitude * np.sin(2.0 * np.pi * self.frequency * tau))


def _pose(p: np.ndarray, R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


class Circle(Trajectory):
    """A circle: center (3,) [m], radius [m], plane normal (3,), period [s]."""

    kind = "circle"

    def __init__(
        self,
        center: Sequence[float],
        radius: float,
        period: float,
        normal: Sequence[float] = (0.0, 0.0, 1.0),
        start_angle_deg: float = 0.0,
        orientation: Orientation | None = None,
        ramp: float = 1.0,
    ) -> None:
        if radius <= 0 or period <= 0:
            raise ControlError("circle: radius and period must be positive")
        n = np.asarray(normal, dtype=float)
        n /= np.linalg.norm(n)
        helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        self.e1 = np.cross(n, np.cross(helper, n))
        self.e1 /= np.linalg.norm(self.e1)
        self.e2 = np.cross(n, self.e1)
        self.center = np.asarray(center, dtype=float)
        self.radius = float(radius)
        self.period = float(period)
        self.phase = np.deg2rad(start_angle_deg)
        self.orientation = orientation or Orientation()
        self.ramp = float(ramp)

    def sample(self, t: float) -> np.ndarray:
        tau = ramped_time(t, self.ramp)
        angle = self.phase + 2.0 * np.pi * tau / self.period
        p = self.center + self.radius * (np.cos(angle) * self.e1 + np.sin(angle) * self.e2)
        return _pose(p, self.orientation.at(tau))


class Lissajous(Trajectory):
    """center + amplitude * sin(2 pi frequency_hz tau + phase) per axis [m, Hz, deg]."""

    kind = "lissajous"

    def __init__(
        self,
        center: Sequence[float],
        amplitude: Sequence[float],
        frequency_hz: Sequence[float],
        phase_deg: Sequence[float] = (0.0, 0.0, 0.0),
        orientation: Orientation | None = None,
        ramp: float = 1.0,
    ) -> None:
        self.center = np.asarray(center, dtype=float)
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.frequency = np.asarray(frequency_hz, dtype=float)
        self.phase = np.deg2rad(np.asarray(phase_deg, dtype=float))
        self.orientation = orientation or Orientation()
        self.ramp = float(ramp)

    def sample(self, t: float) -> np.ndarray:
        tau = ramped_time(t, self.ramp)
        p = self.center + self.amplitude * np.sin(2.0 * np.pi * self.frequency * tau + self.phase)
        return _pose(p, self.orientation.at(tau))


def minimum_jerk(s: float) -> float:
    """10 s^3 - 15 s^4 + 6 s^5: rest-to-rest quintic on [0, 1]."""
    s = min(1.0, max(0.0, s))
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def slerp(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    """Geodesic interpolation of rotations: R0 exp(s log(R0^T R1))."""
    return R0 @ pin.exp3(s * pin.log3(R0.T @ R1))


class WaypointTrajectory(Trajectory):
    """Timed waypoints joined by rest-to-rest minimum-jerk segments.

    ``times`` (N,) increasing [s]; ``positions`` (N, 3) [m]; ``rpy_deg`` (N, 3) or one
    (3,) orientation for all. Before the first time the first waypoint holds; after the last,
    the last.
    """

    kind = "waypoints"

    def __init__(
        self,
        times: Sequence[float],
        positions: Sequence[Sequence[float]],
        rpy_deg: Sequence[float] | Sequence[Sequence[float]] = (0.0, 0.0, 0.0),
    ) -> None:
        self.times = np.asarray(times, dtype=float)
        self.positions = np.asarray(positions, dtype=float)
        if self.times.ndim != 1 or len(self.times) < 2:
            raise ControlError("waypoints: at least two times are needed")
        if np.any(np.diff(self.times) <= 0):
            raise ControlError("waypoints: times must increase strictly")
        if self.positions.shape != (len(self.times), 3):
            raise ControlError(
                f"waypoints: {len(self.times)} times need {len(self.times)} positions of 3 "
                f"coordinates, got shape {self.positions.shape}"
            )
        rpy = np.deg2rad(np.asarray(rpy_deg, dtype=float))
        if rpy.shape == (3,):
            rpy = np.tile(rpy, (len(self.times), 1))
        if rpy.shape != (len(self.times), 3):
            raise ControlError("waypoints: rpy_deg must be one (3,) or one per waypoint")
        self.rotations = [rpy_matrix(r) for r in rpy]

    def sample(self, t: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))
        t0, t1 = self.times[i], self.times[i + 1]
        s = minimum_jerk((t - t0) / (t1 - t0))
        p = self.positions[i] + s * (self.positions[i + 1] - self.positions[i])
        return _pose(p, slerp(self.rotations[i], self.rotations[i + 1], s))


class CsvTrajectory(Trajectory):
    """A recorded session from a CSV file with a header row.

    Timed poses: columns ``t,x,y,z,qx,qy,qz,qw`` [s, m, unit quaternion x,y,z,w].
    Joint angles: columns ``t,q1,...,qn`` [s, rad]. Rows sorted by time; values between
    rows are interpolated linearly (slerp for orientations); outside, the ends hold.
    """

    kind = "csv"

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        try:
            with path.open(newline="") as fh:
                rows = list(csv.reader(fh))
        except OSError as exc:
            raise ControlError(f"{path}: cannot read the trajectory file ({exc.strerror})") from exc
        if len(rows) < 3:
            raise ControlError(f"{path}: a trajectory needs a header and at least two rows")
        header = [h.strip() for h in rows[0]]
        try:
            data = np.array([[float(v) for v in row] for row in rows[1:] if row], dtype=float)
        except ValueError as exc:
            raise ControlError(f"{path}: every value after the header must be a number") from exc
        if data.shape[1] != len(header):
            raise ControlError(
                f"{path}: rows have {data.shape[1]} values, the header {len(header)}"
            )
        if not np.all(np.isfinite(data)):
            raise ControlError(f"{path}: NaN or infinite values")
        if header[0] != "t" or np.any(np.diff(data[:, 0]) <= 0):
            raise ControlError(f"{path}: the first column must be 't' with increasing times")
        self.path = path
        self.times = data[:, 0]
        if header[1:] == ["x", "y", "z", "qx", "qy", "qz", "qw"]:
            self.space = "task"
            self.positions = data[:, 1:4]
            quats = data[:, 4:8]
            norms = np.linalg.norm(quats, axis=1)
            if np.any(np.abs(norms - 1.0) > 1e-3):
                raise ControlError(f"{path}: quaternions must have unit norm")
            unit = quats / norms[:, None]
            # pinocchio's Quaternion takes (w, x, y, z)
            self.rotations = [pin.Quaternion(*q[[3, 0, 1, 2]]).matrix() for q in unit]
        elif all(h == f"q{i + 1}" for i, h in enumerate(header[1:])):
            self.space = "joint"
            self.joints = data[:, 1:]
        else:
            raise ControlError(
                f"{path}: header must be 't,x,y,z,qx,qy,qz,qw' or 't,q1,...,qn', "
                f"got {','.join(header)}"
            )

    def sample(self, t: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))
        s = float(np.clip((t - self.times[i]) / (self.times[i + 1] - self.times[i]), 0.0, 1.0))
        if self.space == "joint":
            return self.joints[i] + s * (self.joints[i + 1] - self.joints[i])
        p = self.positions[i] + s * (self.positions[i + 1] - self.positions[i])
        return _pose(p, slerp(self.rotations[i], self.rotations[i + 1], s))


TRAJECTORIES: dict[str, type[Trajectory]] = {
    "waypoints": WaypointTrajectory,
    "circle": Circle,
    "lissajous": Lissajous,
    "csv": CsvTrajectory,
}


#: Central-difference step [s] for the derivatives of a reference trajectory.
REFERENCE_FD_STEP = 1e-4


class StaticReference:
    """A follower reference standing still at a pose (scenarios without a leader)."""

    def __init__(self, pose: np.ndarray) -> None:
        self.frame = MovingFrame.static(pose)

    def at(self, t: float) -> MovingFrame:
        """The reference frame at ``t`` [s]: always the same pose, at rest."""
        return self.frame


class TrajectoryReference:
    """A follower reference given directly as a task-space trajectory (scenarios without a
    leader).

    Velocities and accelerations are central differences of the (analytic) trajectory with
    step h = 1e-4 s: O(h^2) accurate, no filtering lag.
    """

    def __init__(self, trajectory: Trajectory) -> None:
        if trajectory.space != "task":
            raise ControlError("a follower reference must be a task-space trajectory")
        self.trajectory = trajectory

    def at(self, t: float) -> MovingFrame:
        """The reference frame (x_d, R_d and their first two derivatives) at ``t`` [s]."""
        sample, h = self.trajectory.sample, REFERENCE_FD_STEP
        T0, Tp, Tm = (sample(s) for s in (t, t + h, t - h))
        Tpp, Tmm = sample(t + 2 * h), sample(t - 2 * h)
        x0, xp, xm = T0[:3, 3], Tp[:3, 3], Tm[:3, 3]
        v = (xp - xm) / (2 * h)
        a = (xp - 2 * x0 + xm) / (h * h)

        def omega(Ta: np.ndarray, Tb: np.ndarray, span: float) -> np.ndarray:
            return pin.log3(Ta[:3, :3] @ Tb[:3, :3].T) / span

        w = omega(Tp, Tm, 2 * h)
        dw = (omega(Tpp, T0, 2 * h) - omega(T0, Tmm, 2 * h)) / (2 * h)
        return MovingFrame(x0.copy(), T0[:3, :3].copy(), v, w, a, dw)
