"""How the follower measures the environment's obstacles: distance backends chosen by name.

Every backend is built the same way, ``BACKENDS[name](bodies, obstacles, sensing_range=...,
mask=..., options=...)``, and measured the same way, ``measure(t, kin, segments, velocities)
->`` :class:`~escort.sensing.contacts.PairBlock` of the (K bodies, M obstacles) pairs, masked
pairs +inf (``kin`` is the follower's evaluated state, ``segments`` and ``velocities`` its
bodies'). A scenario picks one with ``[avoidance] backend``:

- ``"estimator"`` (default): the thesis's dynamic shortest-distance estimator
  (:class:`~escort.geometry.DistanceEstimator`: closed forms for half-spaces, spheres,
  capsules and boxes, the warm-started steepest descent (4.15), (4.32) for everything else);
  ``options`` are its keyword arguments (``[avoidance.estimator]``). It reports every pair
  (with witnesses), the ones beyond the sensing range +inf;
- ``"exact"``: coal (:class:`~escort.sensing.coal_pairs.CoalPairs`), for obstacles that coal
  represents; witnesses only within the sensing range.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from escort.errors import ScenarioError
from escort.geometry import DistanceEstimator, Obstacle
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
            **(options or {}),
        )

    def measure(
        self, t: float, kin: Kinematics, segments: np.ndarray, velocities: np.ndarray
    ) -> PairBlock:
        g = self.estimator.update(t, segments, velocities, checked=False)  # the 1 kHz path
        distance = np.where(g.distance <= self.sensing_range, g.distance, np.inf)
        if self.mask is not None:
            distance[~self.mask] = np.inf
        return PairBlock(distance, g.d_dot, g.normal, g.robot_surface_point(), g.obstacle_point)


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
