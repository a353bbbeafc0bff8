"""Repulsive fields (chapter 5): distance-based (5.1), time-to-collision (5.4), joint limits (6.97).

A field maps a pair's distance d [m] (surface to surface) and its rate d_dot [m/s] to the
magnitude of a repulsive acceleration [m/s^2] acting on the robot point along the unit
normal pointing from the obstacle to the robot. Fields are vectorized over pairs; a
scenario names one by its ``kind`` (``[avoidance] field``).

Both obstacle fields grow without bound as d -> 0, which is what makes collisions
impossible in the continuous-time analysis (6.6). A discrete controller must still return
numbers, so the distance used is floored at ``d_min`` and the magnitude is optionally capped
at ``max_force``: the output is finite and NaN-free for every input, including d <= 0
(penetration) and d_dot = 0. The distance field's floor is 1 mm; the time-to-collision
field's is 1e-300 m (only against a division by zero), because it lets the robot creep
towards the surface as d_dot -> 0 (6.6.2): d then shrinks geometrically, by 1e-9 within a
few seconds of a reference held inside a wall, and any coarser floor (1 um before) lets it
in exactly there.

**Mobility.** A field's acceleration is commanded at the robot point, but the point gets
only a part of it: mapped to the end effector (5.33) and back through the damped inverse, a
force F n at point p moves p along n by mu F, with the pair's *mobility*
mu = |(J J^T + k^2 I)^-1 J J_p^T n|^2 (1 for the tool point of end-effector-only
avoidance; measured 0.075-0.16 for the KR16's upper arm and forearm in scenario 7.5). A
caller that knows mu passes it (``mobility``): the cap then limits the acceleration the point
gets, max_force, not the commanded one (the cap divided by mu, with mu floored at
:data:`MOBILITY_FLOOR`), and the time-to-collision field uses it for its discretization.

**Discretization** (``discretization="implicit"``, the default): the time-to-collision field
depends on d_dot, and near contact its effective damping, eta (3 r^2 - 2 r / T0) / d with
r = -d_dot / d, reaches 1e4 1/s, far beyond the explicit step's stability limit of 2 / dt:
evaluated at the step's start, it switches on and off at 200 Hz (scenario 7.2-room-ttc: 5350
switches in 18 s). The implicit form evaluates the field at the closing rate it leaves at
the end of the step: F = F_5.4(d, d_dot + dt (a + mu F)), backward Euler on d_ddot = a + mu F,
with a the pair's closing acceleration without repulsion (what the follower law commands at
the point, from the caller: ``closing``); a cubic in r solved per pair by Newton's method
(unique root; F = 0 wherever the step leaves the pair separating). Without a (a = 0) a
steady push into a wall (a reference inside it) is not balanced within the step and the pair
creeps in; with it, d shrinks by the factor 1 - dt r per step, as d' = -r d shrinks it
continuously: it never reaches zero (the thesis's "collides at t = infinity", 6.6.2).
``discretization="explicit"`` is (5.4) at (d, d_dot) as printed.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from escort.errors import ControlError

#: Default floor on the distance used by the fields [m].
D_MIN = 1e-3

#: Mobility below which a pair counts as this mobile (bounds the scaled cap).
MOBILITY_FLOOR = 0.01

DISCRETIZATIONS = ("implicit", "explicit")


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ControlError(f"repulsive field: {name} must be positive and finite, got {value}")
    return value


class RepulsiveField(ABC):
    """Magnitude of the repulsive acceleration for pairs (d, d_dot) (module docstring).

    ``eta`` the gain; ``max_force`` [m/s^2] the cap on the acceleration a pair's point gets
    (None: no cap); ``d_min`` [m] the floor on the distance used.
    """

    kind: ClassVar[str]

    def __init__(self, eta: float, *, max_force: float | None = None, d_min: float = D_MIN):
        self.eta = _positive("eta", eta)
        self.max_force = None if max_force is None else _positive("max_force", max_force)
        self.d_min = _positive("d_min", d_min)

    #: Whether :meth:`__call__` uses the pairs' closing accelerations (``closing``).
    uses_closing = False

    def __call__(
        self,
        d: np.ndarray,
        d_dot: np.ndarray,
        mobility: np.ndarray | None = None,
        closing: np.ndarray | None = None,
    ) -> np.ndarray:
        """Magnitudes (same shape as d) [m/s^2], >= 0, finite; ``mobility`` (same shape) the
        pairs' mobilities (None: 1); ``closing`` their d_ddot without repulsion [m/s^2]
        (fields with :attr:`uses_closing` only; None: 0)."""
        F = self.magnitude(np.maximum(np.asarray(d, dtype=float), self.d_min), np.asarray(d_dot))
        return self.capped(F, mobility)

    def capped(self, F: np.ndarray, mobility: np.ndarray | None) -> np.ndarray:
        """``F`` limited to the cap divided by each pair's (floored) mobility."""
        if self.max_force is None:
            return F
        return np.minimum(F, self.cap(mobility))

    def cap(self, mobility: np.ndarray | None) -> np.ndarray | float:
        """The largest commanded magnitude [m/s^2]: max_force / max(mu, floor)."""
        if self.max_force is None:
            return np.inf
        if mobility is None:
            return self.max_force
        return self.max_force / np.maximum(np.asarray(mobility, dtype=float), MOBILITY_FLOOR)

    @abstractmethod
    def magnitude(self, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        """The field's formula for d >= d_min."""

    def kernel_params(self) -> np.ndarray | None:
        """The field's constants for the compiled fast path (laid out as
        :mod:`escort.control._repulsion_kernels` reads them), or None: a field the kernels do
        not know (the avoidance law then calls it)."""
        return None

    def _base_params(self, kind: float) -> np.ndarray:
        from escort.control import _repulsion_kernels as rk

        p = np.zeros(rk.N_PARAMS)
        p[rk.P_KIND], p[rk.P_ETA], p[rk.P_D_MIN] = kind, self.eta, self.d_min
        if self.max_force is not None:
            p[rk.P_HAS_CAP], p[rk.P_MAX_FORCE] = 1.0, self.max_force
        p[rk.P_MOBILITY_FLOOR], p[rk.P_MAX_RATE] = MOBILITY_FLOOR, MAX_RATE
        return p


class DistanceField(RepulsiveField):
    """F = eta (1/d - 1/rho0) / d^2 for d <= rho0, else 0 (5.1); eta [m^4/s^2], rho0 [m]."""

    kind = "distance"

    def __init__(self, eta: float, rho0: float, **kwargs: Any) -> None:
        super().__init__(eta, **kwargs)
        self.rho0 = _positive("rho0", rho0)

    def magnitude(self, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        inv = 1.0 / d
        return np.where(d <= self.rho0, self.eta * (inv - 1.0 / self.rho0) * inv * inv, 0.0)

    def kernel_params(self) -> np.ndarray | None:
        from escort.control import _repulsion_kernels as rk

        if type(self) is not DistanceField:  # a subclass may change the formula
            return None
        p = self._base_params(rk.KIND_DISTANCE)
        p[rk.P_RHO0] = self.rho0
        return p


#: Closing rates [1/s] beyond this are this (F stays finite: eta r^3 <= eta 1e300).
MAX_RATE = 1e100


def _rate(d_dot: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The closing rate r = -d_dot / d = 1 / T_c (5.3), bounded by :data:`MAX_RATE`."""
    return np.clip(-d_dot / d, -MAX_RATE, MAX_RATE)


def _fade_in(d: np.ndarray, reach: float, width: float = 0.25) -> np.ndarray:
    """Smoothstep weight: 1 for d <= (1 - width) reach, 0 for d >= reach."""
    s = np.clip((reach - d) / (width * reach), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


class TimeToCollisionField(RepulsiveField):
    """F = eta (1/T_c - 1/T0) / T_c^2 for 0 < T_c <= T0, else 0 (5.4), T_c = -d / d_dot (5.3).

    Written with the closing rate r = 1/T_c = -d_dot / d as eta (r - 1/T0) r^2 for
    r >= 1/T0: bounded and NaN-free as d_dot -> 0 (then r -> 0 and F = 0); zero when the pair
    separates (d_dot > 0, T_c < 0). T0 [s]; eta [m s] so that F is in m/s^2.

    Deviations from the printed field, all stated in docs/control.md and docs/errata.md:

    - ``discretization`` (module docstring): implicit over the control step ``dt`` [s] when
      one is given (the default then), else explicit;
    - a penetrating pair (d <= 0, where (5.4) is not defined) is pushed out with the cap;
    - ``guard``: an optional short-range distance field; the field is then
      max(F_5.4, F_guard(d)). (5.4) gives nothing when d_dot is about 0 close to an obstacle
      (a tangential motion; a link whose witness point is slow while another point of it
      descends fast) -- it "collides at t = infinity" (6.6.2) -- while section 5.3 asks the
      force to grow without bound near contact. The guard restores that;
    - ``reach`` [m]: (5.4) has no distance cut-off, but only pairs within the sensing range
      reach the field. A pair entering it while closing fast would start with a jump of the
      force (and of the torques); with ``reach`` the (5.4) part fades in over the outer
      quarter of the range (a smoothstep from 0 at ``reach`` to 1 at 0.75 ``reach``).
    """

    kind = "ttc"

    def __init__(
        self,
        eta: float,
        t0: float,
        *,
        d_min: float = 1e-300,
        dt: float | None = None,
        discretization: str | None = None,
        guard: DistanceField | None = None,
        reach: float | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(eta, d_min=d_min, **kwargs)
        self.t0 = _positive("t0", t0)
        if discretization is None:  # a field without a control step is the printed formula
            discretization = "explicit" if dt is None else "implicit"
        if discretization not in DISCRETIZATIONS:
            raise ControlError(
                f"repulsive field: discretization must be one of {DISCRETIZATIONS}, "
                f"got {discretization!r}"
            )
        if discretization == "implicit" and dt is None:
            raise ControlError("repulsive field: the implicit discretization needs the step dt")
        self.dt = None if dt is None else _positive("dt", dt)
        self.discretization = discretization
        self.uses_closing = discretization == "implicit"
        self.guard = guard
        self.reach = None if reach is None else _positive("reach", reach)

    def __call__(
        self,
        d: np.ndarray,
        d_dot: np.ndarray,
        mobility: np.ndarray | None = None,
        closing: np.ndarray | None = None,
    ) -> np.ndarray:
        d = np.asarray(d, dtype=float)
        d_safe = np.maximum(d, self.d_min)
        d_dot = np.asarray(d_dot, dtype=float)
        if self.discretization == "implicit" and self.dt is not None:
            mu = np.ones_like(d) if mobility is None else np.asarray(mobility, dtype=float)
            # the closing rate the step would leave without repulsion, then with it
            d_dot_free = d_dot if closing is None else d_dot + self.dt * np.asarray(closing)
            rate = self._implicit_rate(_rate(d_dot_free, d_safe), self.dt * mu / d_safe)
        else:
            rate = _rate(d_dot, d_safe)  # 1 / T_c
        rate = np.where(d > 0.0, rate, 0.0)  # (5.4) has no value inside: pushed out below
        F = self._of_rate(rate)
        if self.reach is not None:
            F = F * _fade_in(d, self.reach)
        if self.guard is not None:
            F = np.maximum(F, self.guard.magnitude(np.maximum(d, self.guard.d_min), d_dot))
        F = np.where(d <= 0.0, np.maximum(F, self._push_out(mobility)), F)
        return self.capped(F, mobility)

    def _push_out(self, mobility: np.ndarray | None) -> np.ndarray | float:
        """The magnitude that pushes a penetrating pair out: the cap (without a cap, the
        field of a pair closing at 2 / T0)."""
        cap = self.cap(mobility)
        if np.all(np.isfinite(cap)):
            return cap
        return float(self._of_rate(np.array(2.0 / self.t0)))

    def _implicit_rate(self, r0: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The closing rate r at the end of the step: the root in [1/T0, r0] of
        eta c r^2 (r - 1/T0) + r - r0 = 0 (F = (r0 - r) / c), by Newton's method from an upper
        bound (the function is increasing and convex there, so it converges monotonically)."""
        shape = np.shape(r0)
        a = 1.0 / self.t0
        r0 = np.atleast_1d(np.asarray(r0, dtype=float))
        k = np.broadcast_to(self.eta * np.asarray(c, dtype=float), r0.shape)
        pushing = (r0 > a) & (k > 0.0)
        if not pushing.any():
            return r0.reshape(shape)
        r0p, kp = r0[pushing], k[pushing]
        r = np.minimum(r0p, a + np.cbrt(r0p / kp))  # h(r) >= 0 here
        for _ in range(60):
            h = kp * r * r * (r - a) + r - r0p
            step = h / (kp * (3.0 * r * r - 2.0 * a * r) + 1.0)
            r = np.maximum(r - step, a)
            if np.all(np.abs(step) <= 1e-12 * r):
                break
        out = r0.copy()
        out[pushing] = r
        return out.reshape(shape)

    def _of_rate(self, rate: np.ndarray) -> np.ndarray:
        return np.where(rate >= 1.0 / self.t0, self.eta * (rate - 1.0 / self.t0) * rate * rate, 0.0)

    def magnitude(self, d: np.ndarray, d_dot: np.ndarray) -> np.ndarray:
        return self._of_rate(_rate(d_dot, d))

    def kernel_params(self) -> np.ndarray | None:
        from escort.control import _repulsion_kernels as rk

        guard = self.guard
        if type(self) is not TimeToCollisionField or (
            guard is not None and type(guard) is not DistanceField
        ):
            return None
        p = self._base_params(rk.KIND_TTC)
        p[rk.P_T0] = self.t0
        if self.discretization == "implicit" and self.dt is not None:
            p[rk.P_IMPLICIT], p[rk.P_DT] = 1.0, self.dt
        if self.reach is not None:
            p[rk.P_HAS_REACH], p[rk.P_REACH] = 1.0, self.reach
        if guard is not None:
            p[rk.P_HAS_GUARD] = 1.0
            p[rk.P_GUARD_ETA], p[rk.P_GUARD_RHO0], p[rk.P_GUARD_D_MIN] = (
                guard.eta,
                guard.rho0,
                guard.d_min,
            )
        return p


def distance_equilibrium(field: DistanceField, kp: float, gap: float) -> float:
    """The collision-free equilibrium of the 1-D system of section 6.6.2 for the distance field.

    A static reference lies ``gap`` [m] beyond (inside) the obstacle surface, measured along
    the normal; at equilibrium the point stands at distance d from the surface with error
    e = d + gap and -kp e + F(d) = 0 (6.61). Returns d [m], found by bisection on
    (d_min, rho0) where kp (d + gap) - F(d) changes sign once (F decreases, the spring grows).
    """
    lo, hi = field.d_min, field.rho0
    f = lambda d: kp * (d + gap) - float(field.magnitude(np.array(d), np.array(0.0)))  # noqa: E731
    if f(lo) > 0:
        return lo
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


class JointLimitField:
    """Joint-space repulsion from the joint limits (6.96)-(6.97), as joint accelerations.

    u_c,i = eta (1/(q_i - q_min) - 1/rho0) / (q_i - q_min)^2 near the lower limit (pushing q_i
    up) and - eta (1/(q_max - q_i) - 1/rho0) / (q_max - q_i)^2 near the upper one, each zero
    beyond rho0 [rad]. The printed (6.97) has the opposite signs, which would pull the joint
    into its limit (docs/errata.md). Distances are floored at ``d_min`` [rad].
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        eta: float,
        rho0: float,
        *,
        d_min: float = 1e-3,
        max_force: float | None = None,
    ) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.eta = _positive("joint_limit_eta", eta)
        self.rho0 = _positive("joint_limit_rho0", rho0)
        self.d_min = float(d_min)
        self.max_force = max_force
        # joints with ranges wider than a turn (A4, A6 of the KR16) still have limits
        self.active = np.isfinite(self.lower) & np.isfinite(self.upper)
        self._zero = np.zeros(len(self.lower))
        self._zero.setflags(write=False)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """u_c (nq,) [rad/s^2]."""
        if float(np.min(np.minimum(q - self.lower, self.upper - q))) > self.rho0:
            return self._zero if len(self._zero) == len(q) else np.zeros(len(q))
        lo = np.maximum(q - self.lower, self.d_min)
        hi = np.maximum(self.upper - q, self.d_min)
        push_up = np.where(lo <= self.rho0, self.eta * (1.0 / lo - 1.0 / self.rho0) / lo**2, 0.0)
        push_down = np.where(hi <= self.rho0, self.eta * (1.0 / hi - 1.0 / self.rho0) / hi**2, 0.0)
        u = np.where(self.active, push_up - push_down, 0.0)
        if self.max_force is not None:
            u = np.clip(u, -self.max_force, self.max_force)
        return u
