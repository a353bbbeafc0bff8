"""How the follower measures the environment's obstacles: distance backends chosen by name.

Every backend is built the same way, ``BACKENDS[name](bodies, obstacles, sensing_range=...,
mask=..., options=...)``, and measured the same way, ``measure(t, kin, segments, velocities)
->`` :class:`~escort.sensing.contacts.PairBlock` of the (K bodies, M obstacles) pairs, masked
pairs +inf (``kin`` is the follower's evaluated state, ``segments`` and ``velocities`` its
bodies'). A scenario picks one with ``[avoidance] backend``:

- ``"estimator"`` (default): the thesis's dynamic shortest-distance estimator
  (:class:`~escort.geometry.DistanceEstimator`: closed forms for half-spaces, spheres,
  capsules and boxes, the warm-started steepest descent (4.15), (4.32) for everything else);
  ``options`` are its keyword arguments (``[avoidance.estimator]``), with its broad phase
  on unless ``broad_phase = false``. It reports every pair, the ones beyond the sensing
  range +inf, with witnesses (NaN for the obstacles its broad phase lets sleep, beyond twice
  the sensing range);
- ``"exact"``: coal (:class:`~escort.sensing.coal_pairs.CoalPairs`), for obstacles that coal
  represents; witnesses only within the sensing range.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from escort import compiled
from escort.errors import ScenarioError
from escort.geometry import DistanceEstimator, Obstacle, PairGrid
from escort.geometry.estimator.kernels import sensor_block, sensor_write
from escort.robots.model import Kinematics
from escort.sensing.bodies import FollowerBodies
from escort.sensing.coal_pairs import CoalPairs
from escort.sensing.contacts import PairBlock

__all__ = ["BACKENDS", "EnvironmentSensor", "environment_sensor"]


class EnvironmentSensor(Protocol):
    """A distance backend: the (K, M) pairs of the follower's bodies and the obstacles."""

    def measure(
        self, t: float, kin: Kinematics, segments: np.ndarray, velocities: np.ndarray
    ) -> PairBlock:
        """All pairs at time ``t`` [s] for the follower state ``kin`` whose bodies are the
        ``segments`` with end-point ``velocities`` (K, 2, 3)."""
        ...


class EstimatorSensor:
    """The thesis's estimator as a backend (module docstring)."""

    def __init__(
        self,
        bodies: FollowerBodies,
        obstacles: Sequence[Obstacle],
        *,
        sensing_range: float,
        mask: np.ndarray | None = None,
        options: dict[str, Any] | None = None,
    ) -> None:
        self.sensing_range = float(sensing_range)
        self.mask = mask
        self.estimator = DistanceEstimator(
            list(obstacles),
            bodies.K,
            bodies.radii,
            sensing_range=sensing_range,
            pair_mask=mask,
            **{"broad_phase": True, **(options or {})},
        )
        self._kept: PairBlock | None = None
        self._fast = compiled.active()  # the block written by a kernel
        self._mask = np.zeros((1, 1), dtype=bool) if mask is None else np.ascontiguousarray(mask)

    def measure(
        self, t: float, kin: Kinematics, segments: np.ndarray, velocities: np.ndarray
    ) -> PairBlock:
        """With the broad phase, the block may be this sensor's own arrays, valid until its
        next measure (:attr:`lends`: :meth:`World.sense <escort.sensing.world.World.sense>`
        copies them into the step's block)."""
        est = self.estimator
        some, g, slept = est.update_awake(t, segments, velocities, checked=False)  # 1 kHz
        if self._fast:
            return self._block_fast(some, g, slept)
        if some is None:
            distance = np.where(g.distance <= self.sensing_range, g.distance, np.inf)
            if self.mask is not None:
                distance[~self.mask] = np.inf
            return PairBlock(distance, g.d_dot, g.normal, g.robot_surface_point(), g.obstacle_point)
        # The broad phase measured the awake obstacles only: write them (and +inf / NaN for
        # those that fell asleep) into the kept block, so that no work is done on the others.
        block = self._kept
        if block is None:
            K, M = g.distance.shape[0], est.M
            block = self._kept = PairBlock(
                np.full((K, M), np.inf),
                *(np.full((K, M, 3) if i else (K, M), np.nan) for i in (0, 1, 1, 1)),
            )
        if len(slept):
            block.distance[:, slept] = np.inf
            for a in block[1:]:
                a[:, slept] = np.nan
        d = np.where(g.distance <= self.sensing_range, g.distance, np.inf)
        if self.mask is not None:
            d[~self.mask[:, some]] = np.inf
        block.distance[:, some] = d
        block.d_dot[:, some] = g.d_dot
        block.normal[:, some] = g.normal
        block.robot_point[:, some] = g.robot_surface_point()
        block.obstacle_point[:, some] = g.obstacle_point
        return block

    def _block_fast(self, some: np.ndarray | None, g: PairGrid, slept: np.ndarray) -> PairBlock:
        """:meth:`measure`'s block written by a kernel (the same numbers)."""
        has_mask = self.mask is not None
        if some is None:
            K, M = g.distance.shape
            distance, surface = np.empty((K, M)), np.empty((K, M, 3))
            sensor_block(
                g.distance,
                g.robot_point,
                g.normal,
                g.robot_radius,
                self.sensing_range,
                self._mask,
                has_mask,
                distance,
                surface,
            )
            return PairBlock(distance, g.d_dot, g.normal, surface, g.obstacle_point)
        block = self._kept
        if block is None:
            K, M = g.distance.shape[0], self.estimator.M
            block = self._kept = PairBlock(
                np.full((K, M), np.inf),
                *(np.full((K, M, 3) if i else (K, M), np.nan) for i in (0, 1, 1, 1)),
            )
        sensor_write(
            np.asarray(some, dtype=np.int64),
            np.asarray(slept, dtype=np.int64),
            g.distance,
            g.d_dot,
            g.robot_point,
            g.obstacle_point,
            g.normal,
            g.robot_radius,
            self.sensing_range,
            self._mask,
            has_mask,
            *block,
        )
        return block

    @property
    def lends(self) -> bool:
        """Whether :meth:`measure` may return arrays it writes again at its next call."""
        return self.estimator.broad_phase is not None


class CoalSensor:
    """coal as a backend (module docstring)."""

    def __init__(
        self,
        bodies: FollowerBodies,
        obstacles: Sequence[Obstacle],
        *,
        sensing_range: float,
        mask: np.ndarray | None = None,
        options: dict[str, Any] | None = None,
    ) -> None:
        if options:
            raise ScenarioError(
                f"backend 'exact' takes no estimator options, got {', '.join(sorted(options))}"
            )
        self.pairs = CoalPairs(bodies, sensing_range=sensing_range, obstacles=obstacles, mask=mask)

    def measure(
        self, t: float, kin: Kinematics, segments: np.ndarray, velocities: np.ndarray
    ) -> PairBlock:
        return self.pairs.measure(t, segments, velocities, kin.q, None)[0]


#: Backend factories by the name a scenario file uses.
BACKENDS: dict[str, Callable[..., Any]] = {"estimator": EstimatorSensor, "exact": CoalSensor}


def environment_sensor(
    name: str, bodies: FollowerBodies, obstacles: Sequence[Obstacle], **kwargs: Any
) -> EnvironmentSensor:
    """The backend ``name`` (a key of :data:`BACKENDS`) for ``bodies`` and ``obstacles``."""
    if name not in BACKENDS:
        raise ScenarioError(f"unknown distance backend {name!r} (known: {', '.join(BACKENDS)})")
    return BACKENDS[name](bodies, obstacles, **kwargs)
