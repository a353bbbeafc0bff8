"""How a shape frame moves: pose, twist and acceleration at time t, all analytic.

A :class:`Motion` maps a time t [s] to a :class:`~escort.spatial.MovingFrame`: the world pose
(x, R) of the shape frame, its twist (v = dx/dt [m/s], omega [rad/s], world axes) and its
acceleration (a = d2x/dt2 [m/s^2], domega = d omega/dt [rad/s^2]). The time-to-collision
field and the gamma term of the controller need these rates, so no motion is differentiated
numerically.

Registered by name in :data:`MOTIONS` (``static``, ``linear``, ``circular``, ``oscillating``,
``waypoints``, ``swing``, ``link``) with plain constructor arguments (lists of floats, floats,
bools).
Planar scenes may give 2-element positions; they are placed at z = 0.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.checks import as_finite, as_nonnegative, as_rotation_matrix
from escort.geometry.registry import register
from escort.spatial import MovingFrame, as_point, as_rotation, cross3, exp_so3

__all__ = [
    "MOTIONS",
    "Circular",
    "Linear",
    "LinkMotion",
    "Motion",
    "Oscillating",
    "Static",
    "Swing",
    "Waypoints",
]

MOTIONS: dict[str, type[Motion]] = {}

#: A rotation parameter (:func:`escort.spatial.as_rotation`).
Rotation = ArrayLike | float | None
#: ``provider(t) -> (pose (4, 4), twist (6,), accel (6,))`` of a :class:`LinkMotion`.
LinkProvider = Callable[[float], tuple[ArrayLike, ArrayLike, ArrayLike]]

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


def _register(name: str) -> Callable[[type[Motion]], type[Motion]]:
    """Class decorator: record ``cls`` in :data:`MOTIONS` under ``name``."""
    return register(MOTIONS, name)


def _point3(value: ArrayLike, name: str) -> np.ndarray:
    v = as_point(value, name)
    return v if v.shape[0] == 3 else np.array([v[0], v[1], 0.0])


class Motion(ABC):
    """Where a shape frame is at time t: :meth:`state` (pose, twist, acceleration).

    :meth:`state` returns new arrays for what changes with t and may return the same array
    objects for what does not (a constant rotation, a zero spin): the distance estimator
    copies an array only when it is not the one it saw last. Never modify them in place.
    """

    kind: ClassVar[str] = "motion"
    #: False when the state never changes (the estimator then caches it).
    moving: bool = True
    #: False when the rotation never changes (the frame only translates: :meth:`position`
    #: then says where it is); True when it may.
    turns: bool = True

    @abstractmethod
    def state(self, t: float) -> MovingFrame:
        """The frame's pose, twist and acceleration at time ``t`` [s]."""

    def position(self, t: float) -> tuple[float, float, float]:
        """The frame's origin at ``t`` [s], the floats of ``state(t).x``: what the exact
        clearance judge reads of a motion that does not turn, every step (the motions below
        compute it alone, at a fifth of the cost of the state)."""
        x = self.state(t).x
        return float(x[0]), float(x[1]), float(x[2])

    def speed_bound(self, reach: float) -> float:
        """An upper bound [m/s] on the speed of every material point within ``reach`` [m] of
        the frame's origin, at every time (the estimator's broad phase lets an obstacle
        sleep on it). ``inf`` (the default) when the motion cannot bound it: such an
        obstacle is measured at every update."""
        return math.inf


@_register("static")
class Static(Motion):
    """A fixed pose: ``position`` [m] and ``rotation`` (see :func:`~escort.spatial.as_rotation`)."""

    moving = False
    turns = False

    def __init__(self, position: ArrayLike = (0.0, 0.0, 0.0), rotation: Rotation = None):
        self._state = MovingFrame.at_rest(
            as_rotation(rotation, "Static: rotation"), _point3(position, "Static: position")
        )

    def state(self, t: float) -> MovingFrame:
        return self._state

    def speed_bound(self, reach: float) -> float:
        return 0.0


@_register("linear")
class Linear(Motion):
    """Constant twist: p(t) = p0 + v (t - t0), R(t) = exp([omega] (t - t0)) R0.

    ``velocity`` [m/s] and ``angular_velocity`` [rad/s] in world axes.
    """

    def __init__(
        self,
        position: ArrayLike = (0.0, 0.0, 0.0),
        velocity: ArrayLike = (0.0, 0.0, 0.0),
        rotation: Rotation = None,
        angular_velocity: ArrayLike = (0.0, 0.0, 0.0),
        t0: float = 0.0,
    ):
        self.p0 = _point3(position, "Linear: position")
        self.v = _point3(velocity, "Linear: velocity")
        self.R0 = as_rotation(rotation, "Linear: rotation")
        self.omega = _point3(angular_velocity, "Linear: angular_velocity")
        self.t0 = as_finite(t0, "Linear: t0")
        self._spin = bool(np.any(self.omega != 0.0))
        self.turns = self._spin
        self._p, self._v = self.p0.tolist(), self.v.tolist()

    def state(self, t: float) -> MovingFrame:
        dt = t - self.t0
        R = exp_so3(self.omega * dt) @ self.R0 if self._spin else self.R0
        (px, py, pz), (vx, vy, vz) = self._p, self._v
        return MovingFrame(
            np.array([px + vx * dt, py + vy * dt, pz + vz * dt]),
            R,
            self.v,
            self.omega,
            _ZERO3,
            _ZERO3,
        )

    def position(self, t: float) -> tuple[float, float, float]:
        dt = t - self.t0
        (px, py, pz), (vx, vy, vz) = self._p, self._v
        return px + vx * dt, py + vy * dt, pz + vz * dt

    def speed_bound(self, reach: float) -> float:
        """|v| + |omega| reach: the twist is constant."""
        return float(np.linalg.norm(self.v) + np.linalg.norm(self.omega) * reach)


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit e1, e2 with (e1, e2, axis) right-handed; e1 is world x made orthogonal to axis."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = helper - (helper @ axis) * axis
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


@_register("circular")
class Circular(Motion):
    """Uniform circular motion about ``center`` [m] in the plane normal to ``axis``.

    p(t) = c + r (cos th e1 + sin th e2), th = angular_speed t + phase [rad], with e1 the
    world x axis made orthogonal to ``axis`` (world y if x is nearly parallel to it). With
    ``spin=True`` the frame also turns: R(t) = Rot(axis, angular_speed t) R0.
    """

    def __init__(
        self,
        center: ArrayLike = (0.0, 0.0, 0.0),
        radius: float = 1.0,
        angular_speed: float = 1.0,
        axis: ArrayLike = (0.0, 0.0, 1.0),
        phase: float = 0.0,
        rotation: Rotation = None,
        spin: bool = False,
    ):
        self.c = _point3(center, "Circular: center")
        self.radius = as_nonnegative(radius, "Circular: radius")
        self.w = as_finite(angular_speed, "Circular: angular_speed")
        ax = _point3(axis, "Circular: axis")
        if np.linalg.norm(ax) < 1e-12:
            raise ShapeError("Circular: axis must be non-zero")
        self.axis = ax / np.linalg.norm(ax)
        self.phase = as_finite(phase, "Circular: phase")
        self.R0 = as_rotation(rotation, "Circular: rotation")
        self.spin = bool(spin)
        self.turns = self.spin
        self.e1, self.e2 = _perpendicular_basis(self.axis)
        self._e1, self._e2, self._c = self.e1.tolist(), self.e2.tolist(), self.c.tolist()

    def state(self, t: float) -> MovingFrame:
        th = self.w * t + self.phase
        c, s = math.cos(th), math.sin(th)
        r, w = self.radius, self.w
        (e1x, e1y, e1z), (e2x, e2y, e2z) = self._e1, self._e2
        cx, cy, cz = self._c
        ux, uy, uz = c * e1x + s * e2x, c * e1y + s * e2y, c * e1z + s * e2z  # radial
        tx, ty, tz = c * e2x - s * e1x, c * e2y - s * e1y, c * e2z - s * e1z  # tangential
        rw, rww = r * w, -r * w * w
        p = np.array([cx + r * ux, cy + r * uy, cz + r * uz])
        v = np.array([rw * tx, rw * ty, rw * tz])
        a = np.array([rww * ux, rww * uy, rww * uz])
        if self.spin:
            R = exp_so3(self.axis * (w * t)) @ self.R0
            return MovingFrame(p, R, v, w * self.axis, a, _ZERO3)
        return MovingFrame(p, self.R0, v, _ZERO3, a, _ZERO3)

    def position(self, t: float) -> tuple[float, float, float]:
        th = self.w * t + self.phase
        c, s = math.cos(th), math.sin(th)
        r = self.radius
        (e1x, e1y, e1z), (e2x, e2y, e2z) = self._e1, self._e2
        cx, cy, cz = self._c
        return (
            cx + r * (c * e1x + s * e2x),
            cy + r * (c * e1y + s * e2y),
            cz + r * (c * e1z + s * e2z),
        )

    def speed_bound(self, reach: float) -> float:
        """r |w| for the origin, plus |w| reach when the frame spins."""
        w = abs(self.w)
        return self.radius * w + (w * reach if self.spin else 0.0)


@_register("oscillating")
class Oscillating(Motion):
    """Harmonic translation: p(t) = c + amplitude sin(2 pi frequency t + phase).

    ``amplitude`` [m] per axis, ``frequency`` [Hz], ``phase`` [rad]; constant ``rotation``.
    """

    turns = False

    def __init__(
        self,
        center: ArrayLike = (0.0, 0.0, 0.0),
        amplitude: ArrayLike = (0.1, 0.0, 0.0),
        frequency: float = 1.0,
        phase: float = 0.0,
        rotation: Rotation = None,
    ):
        self.c = _point3(center, "Oscillating: center")
        self.A = _point3(amplitude, "Oscillating: amplitude")
        self.f = as_nonnegative(frequency, "Oscillating: frequency")
        self.phase = as_finite(phase, "Oscillating: phase")
        self.R0 = as_rotation(rotation, "Oscillating: rotation")
        self._c, self._A = self.c.tolist(), self.A.tolist()

    def state(self, t: float) -> MovingFrame:
        w = 2.0 * math.pi * self.f
        th = w * t + self.phase
        s, c = math.sin(th), math.cos(th)
        (cx, cy, cz), (ax, ay, az) = self._c, self._A
        wc, ws = w * c, -w * w * s
        return MovingFrame(
            np.array([cx + ax * s, cy + ay * s, cz + az * s]),
            self.R0,
            np.array([ax * wc, ay * wc, az * wc]),
            _ZERO3,
            np.array([ax * ws, ay * ws, az * ws]),
            _ZERO3,
        )

    def position(self, t: float) -> tuple[float, float, float]:
        s = math.sin(2.0 * math.pi * self.f * t + self.phase)
        (cx, cy, cz), (ax, ay, az) = self._c, self._A
        return cx + ax * s, cy + ay * s, cz + az * s

    def speed_bound(self, reach: float) -> float:
        """2 pi f |amplitude| (a translation: every point moves alike)."""
        return 2.0 * math.pi * self.f * float(np.linalg.norm(self.A))


@_register("waypoints")
class Waypoints(Motion):
    """Smooth passage through ``points`` [m] at ``times`` [s]: a clamped cubic spline.

    Twice continuously differentiable, at rest at the first and last waypoints, held there
    before ``times[0]`` and after ``times[-1]``. Constant ``rotation``.
    """

    turns = False

    def __init__(self, points: ArrayLike, times: ArrayLike, rotation: Rotation = None):
        try:
            P = np.asarray(points, dtype=float)
            T = np.asarray(times, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ShapeError("Waypoints: points and times must be numbers") from exc
        if P.ndim != 2 or P.shape[1] not in (2, 3) or P.shape[0] < 2:
            raise ShapeError(
                f"Waypoints: points must be a list of >= 2 points of 2 or 3 "
                f"numbers, got shape {P.shape}"
            )
        if T.shape != (P.shape[0],):
            raise ShapeError(
                f"Waypoints: times must have one entry per point ({P.shape[0]}), "
                f"got shape {T.shape}"
            )
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(T))):
            raise ShapeError("Waypoints: points and times must be finite")
        if np.any(np.diff(T) <= 0.0):
            raise ShapeError("Waypoints: times must be strictly increasing")
        if P.shape[1] == 2:
            P = np.concatenate([P, np.zeros((P.shape[0], 1))], axis=1)
        self.points, self.times = P, T
        self.R0 = as_rotation(rotation, "Waypoints: rotation")
        self._M = self._second_derivatives(P, T)

    @staticmethod
    def _second_derivatives(P: np.ndarray, T: np.ndarray) -> np.ndarray:
        """Second derivatives at the knots of the cubic spline with zero end velocities."""
        n = P.shape[0]
        h = np.diff(T)
        A = np.zeros((n, n))
        rhs = np.zeros((n, P.shape[1]))
        slopes = np.diff(P, axis=0) / h[:, None]
        A[0, 0], A[0, 1] = 2.0 * h[0], h[0]
        rhs[0] = 6.0 * slopes[0]
        A[-1, -2], A[-1, -1] = h[-1], 2.0 * h[-1]
        rhs[-1] = -6.0 * slopes[-1]
        for i in range(1, n - 1):
            A[i, i - 1], A[i, i], A[i, i + 1] = h[i - 1], 2.0 * (h[i - 1] + h[i]), h[i]
            rhs[i] = 6.0 * (slopes[i] - slopes[i - 1])
        return np.linalg.solve(A, rhs)

    def state(self, t: float) -> MovingFrame:
        T, P, M = self.times, self.points, self._M
        if t <= T[0]:
            return MovingFrame.at_rest(self.R0, P[0].copy())
        if t >= T[-1]:
            return MovingFrame.at_rest(self.R0, P[-1].copy())
        i = int(np.searchsorted(T, t, side="right")) - 1
        h = T[i + 1] - T[i]
        a, b = (T[i + 1] - t) / h, (t - T[i]) / h
        p = a * P[i] + b * P[i + 1] + ((a**3 - a) * M[i] + (b**3 - b) * M[i + 1]) * h * h / 6.0
        v = (P[i + 1] - P[i]) / h + (-(3 * a * a - 1) * M[i] + (3 * b * b - 1) * M[i + 1]) * h / 6.0
        acc = a * M[i] + b * M[i + 1]
        return MovingFrame(p, self.R0, v, _ZERO3, acc, _ZERO3)

    def speed_bound(self, reach: float) -> float:
        """The spline's largest speed: on each interval every velocity component is a
        quadratic in the local time, whose largest magnitude is at an end or at its vertex;
        the norm of the per-component maxima bounds the speed (a translation)."""
        T, P, M = self.times, self.points, self._M
        h = np.diff(T)[:, None]
        slope = np.diff(P, axis=0) / h
        m0, m1 = M[:-1], M[1:]

        def velocity(b: np.ndarray) -> np.ndarray:  # b in [0, 1]: (t - T[i]) / h
            a = 1.0 - b
            return slope + (-(3 * a * a - 1) * m0 + (3 * b * b - 1) * m1) * h / 6.0

        dm = m0 - m1
        vertex = np.clip(np.divide(m0, dm, out=np.zeros_like(dm), where=dm != 0.0), 0.0, 1.0)
        peak = np.maximum.reduce(
            [
                np.abs(velocity(np.zeros_like(dm))),
                np.abs(velocity(np.ones_like(dm))),
                np.abs(velocity(vertex)),
            ]
        )
        return float(np.linalg.norm(peak.max(axis=0)))


@_register("swing")
class Swing(Motion):
    """A pendulum-like swing about a fixed axis through ``pivot`` (a box hanging from a
    cable, figure 6.6): theta(t) = amplitude sin(2 pi frequency t + phase),
    R(t) = Rot(axis, theta) R0, p(t) = pivot + Rot(axis, theta) offset.

    ``offset`` [m] is the shape frame's position relative to the pivot at theta = 0 (below
    it, for a hanging load); ``amplitude`` [rad], ``frequency`` [Hz], ``phase`` [rad]. The
    frame both translates and rotates, with analytic twist and acceleration.
    """

    def __init__(
        self,
        pivot: ArrayLike = (0.0, 0.0, 0.0),
        offset: ArrayLike = (0.0, -1.0, 0.0),
        axis: ArrayLike = (0.0, 0.0, 1.0),
        amplitude: float = 0.3,
        frequency: float = 0.5,
        phase: float = 0.0,
        rotation: Rotation = None,
    ):
        self.pivot = _point3(pivot, "Swing: pivot")
        self.offset = _point3(offset, "Swing: offset")
        k = _point3(axis, "Swing: axis")
        norm = float(np.linalg.norm(k))
        if norm < 1e-12:
            raise ShapeError("Swing: axis must be non-zero")
        self.axis = k / norm
        self.amplitude = as_finite(amplitude, "Swing: amplitude")
        self.frequency = as_nonnegative(frequency, "Swing: frequency")
        self.phase = as_finite(phase, "Swing: phase")
        self.R0 = as_rotation(rotation, "Swing: rotation")

    def state(self, t: float) -> MovingFrame:
        w = 2.0 * math.pi * self.frequency
        th = w * t + self.phase
        theta = self.amplitude * math.sin(th)
        dtheta = self.amplitude * w * math.cos(th)
        ddtheta = -self.amplitude * w * w * math.sin(th)
        Rk = exp_so3(theta * self.axis)
        r = Rk @ self.offset
        omega = dtheta * self.axis
        alpha = ddtheta * self.axis
        w_r = cross3(omega, r)  # per step, per query: np.cross costs ~100 us here
        return MovingFrame(
            self.pivot + r,
            Rk @ self.R0,
            w_r,
            omega,
            cross3(alpha, r) + cross3(omega, w_r),
            alpha,
        )

    def speed_bound(self, reach: float) -> float:
        """|theta'| <= |amplitude| 2 pi f about the pivot, times the farthest such point's
        distance from the pivot axis (at most |offset| + reach)."""
        w = abs(self.amplitude) * 2.0 * math.pi * self.frequency
        return w * (float(np.linalg.norm(self.offset)) + reach)


@_register("link")
class LinkMotion(Motion):
    """A frame carried by a robot link (so the leader's links are obstacles).

    Two ways to feed it, without importing escort.robot:

    - ``provider``: a callable ``provider(t) -> (pose (4, 4), twist (6,), accel (6,))``, called
      at every :meth:`state`; twist ``[v; omega]`` and accel ``[a; alpha]`` in world axes, v
      the velocity of the frame origin;
    - :meth:`set_state`, called by the simulator once per step before the distances are
      computed; :meth:`state` then returns the last state set, whatever ``t``.
    """

    def __init__(self, provider: LinkProvider | None = None, pose: ArrayLike | None = None):
        if provider is not None and not callable(provider):
            raise ShapeError(f"LinkMotion: provider must be callable, got {provider!r}")
        self.provider = provider
        self._state: MovingFrame | None = None
        if pose is not None:
            self.set_state(pose)

    def set_state(
        self, pose: ArrayLike, twist: ArrayLike | None = None, accel: ArrayLike | None = None
    ) -> None:
        """Set the link frame's pose (4x4: a rotation, checked orthonormal, and a position
        [m]), twist (6,) [m/s, rad/s] and acceleration (6,) [m/s^2, rad/s^2] (default zero)."""
        try:
            T = np.asarray(pose, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"LinkMotion: pose must be a finite 4x4 matrix, got {pose!r}") from exc
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ShapeError(f"LinkMotion: pose must be a finite 4x4 matrix, got shape {T.shape}")
        as_rotation_matrix(T[:3, :3], "LinkMotion: pose[:3, :3]")
        tw = _six(twist, "twist")
        ac = _six(accel, "accel")
        self._state = MovingFrame(T[:3, 3].copy(), T[:3, :3].copy(), tw[:3], tw[3:], ac[:3], ac[3:])

    def state(self, t: float) -> MovingFrame:
        if self.provider is not None:
            pose, twist, accel = self.provider(t)
            self.set_state(pose, twist, accel)
        if self._state is None:
            raise ShapeError("LinkMotion: no state yet; give a provider or call set_state()")
        return self._state


def _six(value: ArrayLike | None, name: str) -> np.ndarray:
    """A finite (6,) twist or acceleration of :meth:`LinkMotion.set_state` (zero if None)."""
    if value is None:
        return np.zeros(6)
    try:
        v = np.asarray(value, dtype=float).reshape(6)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"LinkMotion: {name} must be 6 finite numbers, got {value!r}") from exc
    if not np.all(np.isfinite(v)):
        raise ShapeError(f"LinkMotion: {name} must be 6 finite numbers, got {value!r}")
    return v
