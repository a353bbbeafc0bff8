"""The follower's view of the world each control step: one measurement, one sensing range.

:class:`World` composes the sources of distances (module docstrings there):

- the environment's obstacles through a distance backend
  (:mod:`escort.sensing.environment`: the thesis's estimator, or coal);
- the leader's capsules as moving obstacles (``leader_links``) and the follower's own
  non-adjacent capsule pairs (``self_collision``, whole robot only: two contacts per pair
  with opposite normals, 6.11), both exactly by coal in one call
  (:class:`~escort.sensing.coal_pairs.CoalPairs`).

:meth:`World.sense` turns the follower's (and leader's) evaluated state into a
:class:`~escort.sensing.contacts.Sensed`: the dense block of every (body, obstacle or leader
capsule) pair for the log, and the contacts within the sensing range for the avoidance law.
The sensing range is applied here, once; the sources use it only to skip work (the estimator
freezes far descents and lets obstacles beyond twice the range sleep, coal reads back near
witnesses only).
"""

from __future__ import annotations

import numpy as np

from escort import compiled
from escort.geometry import Obstacle
from escort.robots.model import Kinematics, Robot
from escort.sensing import _link_kernels
from escort.sensing.bodies import FollowerBodies
from escort.sensing.coal_pairs import CoalPairs, no_leader
from escort.sensing.contacts import Contacts, PairBlock, Sensed
from escort.sensing.environment import EnvironmentSensor, environment_sensor

__all__ = ["World"]


class World:
    """Obstacles, leader links and self pairs as the follower's controller measures them.

    ``bodies`` the follower's measured bodies; ``obstacles`` the environment; ``leader`` the
    leader robot whose capsules are obstacles (None: they are not); ``self_collision``
    measure the follower's self pairs (whole robot only); ``sensing_range`` [m] the distance
    within which pairs become contacts; ``backend`` and ``estimator_options`` the
    environment's distance backend; ``ignore`` maps an obstacle's index to the follower
    capsules that may touch it (neither measured nor judged: a robot's base on its floor).
    """

    def __init__(
        self,
        bodies: FollowerBodies,
        obstacles: list[Obstacle],
        *,
        sensing_range: float,
        leader: Robot | None = None,
        self_collision: bool = False,
        backend: str = "estimator",
        estimator_options: dict | None = None,
        ignore: dict[int, list[int]] | None = None,
    ) -> None:
        self.bodies = bodies
        self.environment = list(obstacles)
        self.sensing_range = float(sensing_range)
        K, M = bodies.K, len(self.environment)
        mask = None
        if ignore and bodies.whole_robot:
            mask = np.ones((K, M), dtype=bool)
            for j, caps in ignore.items():
                mask[caps, j] = False
        self.environment_sensor: EnvironmentSensor | None = None
        if self.environment:
            self.environment_sensor = environment_sensor(
                backend,
                bodies,
                self.environment,
                sensing_range=sensing_range,
                mask=mask,
                options=estimator_options,
            )
        self_pairs = np.array(
            bodies.robot.self_collision_pairs if (self_collision and bodies.whole_robot) else [],
            dtype=int,
        ).reshape(-1, 2)
        self.Kl = leader.n_capsules if leader is not None else 0
        self.links: CoalPairs | None = None
        if self.Kl or len(self_pairs):
            self.links = CoalPairs(
                bodies, sensing_range=sensing_range, leader=leader, self_pairs=self_pairs
            )
        self.n_columns = M + self.Kl
        self._contact_rows = None
        # the compiled path (escort.sensing._link_kernels): links, join and contacts in one call
        self._fast = compiled.active() and (self.links is None or self.links.fast)
        self._no_environment = self._empty_block()
        self._no_pairs = np.zeros((0, 2), dtype=np.int64)
        self._no_leader = no_leader()

    @property
    def n_obstacles(self) -> int:
        return len(self.environment)

    def sense(self, t: float, kin: Kinematics, kin_leader: Kinematics | None) -> Sensed:
        """This step's measurement at time ``t`` [s] (module docstring)."""
        if self._fast and (kin_leader is not None or not self.Kl):
            return self._sense_fast(t, kin, kin_leader)
        seg, vel = self.bodies.segments(kin)
        blocks = []
        sensor = self.environment_sensor
        lent = False
        if sensor is not None:
            blocks.append(sensor.measure(t, kin, seg, vel))
            lent = getattr(sensor, "lends", False)
        self_contacts = None
        if self.links is not None:
            block, self_contacts = self.links.measure(
                t, seg, vel, kin.q, kin_leader if self.Kl else None
            )
            if self.Kl:
                blocks.append(block)
        if len(blocks) == 1 and lent:  # the sensor's own arrays: the step keeps a copy
            pairs = PairBlock(*(a.copy() for a in blocks[0]))
        else:
            pairs = PairBlock.join(blocks) if blocks else self._empty_block()
        active = pairs.distance <= self.sensing_range
        contacts = self._contacts(pairs, active)
        if self_contacts is not None:
            contacts = Contacts.join([contacts, self_contacts])
        return Sensed(contacts, pairs, active)

    def _sense_fast(self, t: float, kin: Kinematics, kin_leader: Kinematics | None) -> Sensed:
        """:meth:`sense` with the links, the join and the contacts in one kernel call."""
        bodies = self.bodies
        seg, vel = bodies.segments(kin)
        sensor = self.environment_sensor
        env = self._no_environment if sensor is None else sensor.measure(t, kin, seg, vel)
        links = self.links
        n_leader = self.Kl
        if links is None:
            leader, radii_l, pairs = self._no_leader, self._no_leader[2], self._no_pairs
        else:
            leader = links.leader_arrays(kin_leader)
            radii_l, pairs = links._leader_radii, links.kernel_pairs
        out = _link_kernels.sense(
            *env, seg, vel, bodies.radii, *leader, radii_l, n_leader, pairs,
            self.sensing_range, bodies.capsule,
        )  # fmt: skip
        return Sensed(Contacts(*out[6:]), PairBlock(*out[:5]), out[5])

    def _contacts(self, pairs: PairBlock, active: np.ndarray) -> Contacts:
        """The active pairs of the block as contacts (one per pair, row-major)."""
        k_idx, m_idx = np.nonzero(active)
        return Contacts(
            pairs.distance[k_idx, m_idx],
            pairs.d_dot[k_idx, m_idx],
            pairs.normal[k_idx, m_idx],
            pairs.robot_point[k_idx, m_idx],
            self.bodies.capsule[k_idx],
            k_idx * (self.n_columns + 1) + m_idx,
        )

    def _empty_block(self) -> PairBlock:
        K = self.bodies.K
        z = np.zeros((K, 0))
        return PairBlock(z, z, np.zeros((K, 0, 3)), np.zeros((K, 0, 3)), np.zeros((K, 0, 3)))
