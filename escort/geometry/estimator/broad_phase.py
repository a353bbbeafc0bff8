"""The estimator's broad phase: obstacles far beyond the sensing range sleep, and cost nothing.

An obstacle is *awake* (measured by its batch) while the bounding-sphere distance of some
robot capsule to it is within the *wake distance* (twice the sensing range by default), and
falls asleep when every capsule is farther than that by a hysteresis. While it sleeps it is
not measured and its motion is not even read: its pairs are reported +inf (witnesses NaN)
until it may have come back within the wake distance, which is known without looking at it:

- the obstacle side from its motion's :meth:`~escort.geometry.motion.Motion.speed_bound`
  (a bound on the speed of its bounding sphere's centre, over all time): in t - t_sleep it
  moved at most ``speed (t - t_sleep)``;
- the robot side from an odometer per capsule: the sum over updates of the larger
  displacement of its two end points (every point of a segment moves by at most that, so
  this bounds how far any point of the capsule went since the obstacle fell asleep; no
  robot model or speed limit is assumed).

The bounding-sphere distance is 1-Lipschitz in both displacements, so an obstacle that fell
asleep with distances ``lb_k`` cannot be within the wake distance before ``odometer_k(t) -
odometer_k(t_sleep) + speed (t - t_sleep) >= lb_k - wake`` for some capsule k; at that
update it is checked again (its pose read, its bounding sphere measured) and either wakes
or sleeps on with a new budget. Checking every sleeper is a few operations on arrays of S
elements per update (with the largest odometer; the (K, n) check per capsule only for the
few it does not clear), a few nanoseconds per sleeper. An awake obstacle is checked for
sleep every :data:`CHECK_INTERVAL` updates (sleeping late costs time, never accuracy).

Obstacles that never sleep: unbounded ones (half-spaces), planar ones, and those whose
motion has no speed bound (a robot link's :class:`~escort.geometry.motion.LinkMotion`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from escort.geometry.fast_ops import dot, matvec
from escort.geometry.obstacle import Obstacle

__all__ = ["SLEEP_HYSTERESIS", "BroadPhase"]

#: An awake obstacle falls asleep when every capsule is farther than the wake distance plus
#: this fraction of the sensing range (so that one hovering at the wake distance does not
#: switch at every update).
SLEEP_HYSTERESIS = 0.25
#: Updates between two checks of whether an awake obstacle may sleep.
CHECK_INTERVAL = 50
_NONE = np.zeros(0, dtype=np.int_)


class BroadPhase:
    """Which obstacles the estimator measures at each update (module docstring).

    Attributes:
        awake: (M,) bool, the obstacles measured at the last update.
        sleepers: (S,) int, the obstacles that may sleep (the others are always awake).
        speed: (S,) [m/s] their bounding spheres' speed bounds.
        wake_distance: [m] an obstacle within it (bounding sphere) is awake.
        sleep_distance: [m] an awake obstacle beyond it (every capsule) falls asleep.
        odometer: (K,) [m] how far each capsule has moved (at most) since the reset.
    """

    def __init__(
        self,
        obstacles: Sequence[Obstacle],
        n_segments: int,
        radii: np.ndarray,
        wake_distance: float,
        sleep_distance: float,
    ):
        self.M, self.K = len(obstacles), n_segments
        self.radii = radii
        self.wake_distance, self.sleep_distance = wake_distance, sleep_distance
        sleepers, centre, radius, speed = [], [], [], []
        for m, o in enumerate(obstacles):
            c, r = o.shape.bounding_sphere()
            if o.shape.dim != 3 or not np.isfinite(r):
                continue
            c = np.asarray(c, dtype=float)
            v = float(o.motion.speed_bound(float(np.linalg.norm(c))))
            if not np.isfinite(v):
                continue
            sleepers.append(m)
            centre.append(c)
            radius.append(float(r))
            speed.append(v)
        self.sleepers = np.array(sleepers, dtype=np.int_)
        self.centre = np.array(centre, dtype=float).reshape(-1, 3)  # obstacle frames [m]
        self.radius = np.array(radius, dtype=float)  # (S,) [m]
        self.speed = np.array(speed, dtype=float)  # (S,) [m/s]
        self.reset()

    def reset(self) -> None:
        """Every obstacle awake (checked at the next update), the odometers at zero."""
        S = len(self.sleepers)
        self.awake = np.ones(self.M, dtype=bool)
        # Asleep sleepers: per (capsule, sleeper) the slack above the wake distance at sleep
        # plus the odometer then [m]; and its minimum over the capsules plus speed x the
        # time of sleep, so that the first check is one comparison per sleeper.
        self.budget = np.full((self.K, S), np.inf)
        self.deadline = np.full(S, np.inf)  # +inf: awake
        self.t_sleep = np.zeros(S)
        # Awake sleepers: the time of their next check (+inf: asleep), and the earliest.
        self.next_check = np.full(S, -np.inf)
        self._next_check = -math.inf
        self.odometer = np.zeros(self.K)
        self._odometer_max = 0.0  # [m] a bound on the largest odometer
        self._asleep = 0  # how many sleepers sleep
        self._previous: np.ndarray | None = None
        self._t: float | None = None

    def due(self, t: float, segments: np.ndarray) -> np.ndarray:
        """Advance the odometers to ``segments`` (K, 2, 3) at time ``t`` [s] and return the
        sleepers to check at this update (indices into :attr:`sleepers`): the asleep ones
        whose budget may be spent, and the awake ones whose check is due. Time going back
        wakes every obstacle."""
        if self._t is not None and t < self._t:
            self.reset()
        self._t = t
        if not self._asleep:  # only the odometers' advance from a sleep on counts
            self._previous = None
            if t < self._next_check:
                return _NONE
            return np.flatnonzero(self.next_check <= t)
        prev = self._previous
        if prev is None:
            self._previous = segments.copy()
        else:
            step = segments - prev
            d2 = dot(step, step)  # (K, 2): both end points
            self.odometer += np.sqrt(np.maximum(d2[:, 0], d2[:, 1]))
            self._odometer_max += math.sqrt(float(d2.max()))  # >= every capsule's
            prev[...] = segments
        if not len(self.sleepers):
            return self.sleepers
        # With the largest odometer first (cheap, conservative), then capsule by capsule:
        # asleep and due when min_k budget_k - odometer_k <= speed (t - t_sleep).
        maybe = self.deadline <= self.speed * t + self._odometer_max
        if t >= self._next_check:
            maybe |= self.next_check <= t
        if not maybe.any():
            return _NONE
        checked = np.flatnonzero(maybe)
        asleep = self.next_check[checked] == np.inf
        if asleep.any():
            c = checked[asleep]
            slack = (self.budget[:, c] - self.odometer[:, None]).min(axis=0)
            asleep[asleep] = slack > self.speed[c] * (t - self.t_sleep[c])  # certainly beyond
            checked = checked[~asleep]
        return checked

    def settle(
        self,
        t: float,
        checked: np.ndarray,
        segments: np.ndarray,
        rotation: np.ndarray,
        position: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Measure the bounding spheres of the ``checked`` sleepers (from :meth:`due`; their
        obstacles' world ``rotation`` (M, 3, 3) and ``position`` (M, 3) read at ``t``), wake
        those within the wake distance, put to sleep the awake ones beyond the sleep
        distance and give every sleeper checked a new budget (or check time). Returns the
        obstacles that woke and those that fell asleep (obstacle indices)."""
        if not len(checked):
            return checked, checked
        m = self.sleepers[checked]
        c = matvec(rotation[m], self.centre[checked]) + position[m]  # (n, 3) world
        a = segments[:, 0]
        u = segments[:, 1] - a
        uu = dot(u, u)[:, None]
        w = c[None, :, :] - a[:, None, :]  # (K, n, 3)
        s = np.clip(dot(w, u[:, None, :]) / np.where(uu > 0.0, uu, 1.0), 0.0, 1.0)
        gap = w - s[..., None] * u[:, None, :]
        lb = np.sqrt(dot(gap, gap)) - self.radius[checked] - self.radii[:, None]  # (K, n)
        nearest = lb.min(axis=0)
        was = self.awake[m]
        wake = np.where(was, nearest <= self.sleep_distance, nearest <= self.wake_distance)
        self.awake[m] = wake
        sleep = ~wake
        # Sleeping until the odometer and the obstacle's travel together may have closed
        # the slack above the wake distance.
        budget = np.where(sleep[None, :], lb - self.wake_distance + self.odometer[:, None], np.inf)
        self.budget[:, checked] = budget
        self.deadline[checked] = budget.min(axis=0) + self.speed[checked] * t
        self.t_sleep[checked] = t
        self.next_check[checked] = np.where(sleep, np.inf, t + CHECK_INTERVAL * dt * (1 - 1e-9))
        self._next_check = float(self.next_check.min())
        self._asleep = int(np.count_nonzero(~self.awake[self.sleepers]))
        if self._asleep and self._previous is None:  # the odometers run from here
            self._previous = segments.copy()
        return m[wake & ~was], m[sleep & was]
