"""Exact distances of the follower's bodies to other bodies, all in one pinocchio/coal call.

The follower's bodies (:class:`~escort.sensing.bodies.FollowerBodies`) are measured against
any of: environment obstacles whose shapes coal represents (``backend = "exact"``), the
leader's capsules (``leader_links``) and the follower's own non-adjacent capsule pairs
(``self_collision``). :class:`CoalPairs` puts all of them in one ``pinocchio.GeometryModel``
over a model of both robots (the follower's joints, then the leader's,
:func:`pinocchio.appendModel`), so a single ``pinocchio.computeDistances`` places every
capsule from (q_follower, q_leader) and runs coal on every pair in C++: about 3 us for the
flagship's 65 pairs, against about 100 us for the same pairs as vectorized numpy.

Only the pairs within the sensing range have their witness points read back into Python;
the distance results are cached references into ``GeometryData`` (re-reading them through
the binding's vector costs about 0.3 us each, a cached reference about 0.08 us).

Sign conventions: :mod:`escort.sensing.contacts`.
"""

from __future__ import annotations

from collections.abc import Sequence

import coal
import numpy as np
import pinocchio as pin

from escort import compiled
from escort.errors import EscortError, ScenarioError
from escort.geometry import Obstacle
from escort.geometry.exact import to_coal
from escort.robots.model import Kinematics, Robot
from escort.sensing import _link_kernels
from escort.sensing.bodies import FollowerBodies
from escort.sensing.contacts import Contacts, PairBlock
from escort.spatial import MovingFrame, cross3

__all__ = ["CoalPairs", "prefixed_copy", "segment_frame"]

_Z = np.array([0.0, 0.0, 1.0])

#: Keys of self contacts: 10**6 + 100 a + b for the side of capsule a, plus 10**5 for b's
#: (distinct from the keys of pairs against other bodies, row * (columns + 1) + column).
SELF_KEY, SELF_OTHER_SIDE = 10**6, 10**5


def segment_frame(p0: np.ndarray, p1: np.ndarray) -> tuple[pin.SE3, float]:
    """The frame centered between p0 and p1 with z along p1 - p0, and the length [m]: how a
    coal capsule (centered, along its z axis) sits on the segment."""
    u = np.asarray(p1, float) - np.asarray(p0, float)
    length = float(np.linalg.norm(u))
    z = u / length if length > 1e-12 else _Z
    R = pin.Quaternion.FromTwoVectors(_Z, z).matrix()
    return pin.SE3(R, 0.5 * (np.asarray(p0, float) + np.asarray(p1, float))), length


def prefixed_copy(model: pin.Model, prefix: str) -> pin.Model:
    """A copy of ``model`` whose joint and frame names carry ``prefix`` (appendModel needs
    unique names, and two robots of one kind share theirs)."""
    out = pin.Model(model)
    for j in range(1, out.njoints):
        out.names[j] = prefix + out.names[j]
    for i in range(out.nframes):
        frame = out.frames[i]
        frame.name = prefix + frame.name
        out.frames[i] = frame
    return out


def _axis_velocity(
    segments: np.ndarray,
    velocities: np.ndarray,
    body: np.ndarray,
    surface_point: np.ndarray,
    normal: np.ndarray,
    radius: np.ndarray,
) -> np.ndarray:
    """Velocity [m/s] of the point of segment ``body`` under ``surface_point`` (the closest
    point of the capsule's axis to it), from the end-point velocities."""
    a = segments[body, 0]
    u = segments[body, 1] - a
    uu = np.einsum("pi,pi->p", u, u)
    axis = surface_point + radius[:, None] * normal
    s = np.clip(np.einsum("pi,pi->p", axis - a, u) / np.maximum(uu, 1e-24), 0.0, 1.0)
    s = np.where(uu > 1e-24, s, 0.0)
    v = velocities[body]
    return v[:, 0] + s[:, None] * (v[:, 1] - v[:, 0])


def no_leader() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stand-ins for the leader's arrays in the link kernels when there is no leader (with a
    leader count of 0): capsules (1, 2, 3) strided like Kinematics.capsules (a transposed
    view), so that both cases share one compiled signature, and empty Jacobian, dq and
    support."""
    return np.zeros((1, 2, 6))[:, :, ::2], np.zeros((6, 0)), np.zeros(0), np.zeros((0, 0), bool)


class CoalPairs:
    """Exact distances, witnesses and rates of the follower's bodies against other bodies.

    ``bodies`` the follower's measured bodies; ``obstacles`` environment obstacles to
    measure here (they must be coal shapes), with ``mask`` (K, M) False for pairs not
    measured; ``leader`` the leader robot whose capsules are obstacles (None: none);
    ``self_pairs`` (S, 2) follower capsule pairs; ``sensing_range`` [m]: witnesses and
    rates are read back only for pairs this close.

    The columns of the block :meth:`measure` returns: the M obstacles, then the Kl leader
    capsules.
    """

    def __init__(
        self,
        bodies: FollowerBodies,
        *,
        sensing_range: float,
        obstacles: Sequence[Obstacle] = (),
        mask: np.ndarray | None = None,
        leader: Robot | None = None,
        self_pairs: np.ndarray | None = None,
    ) -> None:
        follower = bodies.robot
        self.sensing_range = float(sensing_range)
        self.K = bodies.K
        self.radii = bodies.radii
        self.M = len(obstacles)
        self.nq_f = follower.nq
        model = follower.model
        leader_offset = 0
        if leader is not None:
            leader_offset = model.njoints - 1
            model = pin.appendModel(
                model, prefixed_copy(leader.model, "leader/"), 0, pin.SE3.Identity()
            )
        self.model, self.data = model, model.createData()
        self.q = np.zeros(model.nq)
        self.geometry_model = pin.GeometryModel()
        body_ids = self._add_follower_bodies(bodies)
        pair_body: list[int] = []
        pair_column: list[int] = []
        self.pieces: list[tuple[int, np.ndarray, np.ndarray, Obstacle]] = []  # moving ones
        self.moving: dict[int, Obstacle] = {}  # column -> moving obstacle
        self._states: dict[int, MovingFrame] = {}  # this step's states of the moving obstacles
        for j, obstacle in enumerate(obstacles):
            for g in self._add_obstacle(j, obstacle):
                for k, body in enumerate(body_ids):
                    if mask is None or mask[k, j]:
                        self._pair(body, g, pair_body, pair_column, k, j)
        self.Kl = 0
        if leader is not None:
            self.Kl = leader.n_capsules
            for k, (joint, local) in enumerate(
                zip(leader.capsule_joints.tolist(), leader.capsule_local_segments, strict=True)
            ):
                name = f"leader.{leader.capsule_names[k]}"
                g = self._add_capsule(name, leader_offset + joint, local, leader.capsule_radii[k])
                for b, body in enumerate(body_ids):
                    self._pair(body, g, pair_body, pair_column, b, self.M + k)
            self.leader_radii = leader.capsule_radii.copy()
        self.n_other = len(pair_body)
        self.self_pairs = np.zeros((0, 2), dtype=int) if self_pairs is None else self_pairs
        for a, b in self.self_pairs:
            self.geometry_model.addCollisionPair(pin.CollisionPair(body_ids[a], body_ids[b]))
        self.pair_body = np.array(pair_body, dtype=int)
        self.pair_column = np.array(pair_column, dtype=int)
        self.geometry_data = pin.GeometryData(self.geometry_model)
        for request in self.geometry_data.distanceRequests:
            request.enable_signed_distance = True
        # references into GeometryData's result vector (valid while geometry_data lives)
        self._results = list(self.geometry_data.distanceResults)
        self._distances = np.empty(len(self._results))
        # The compiled path (escort.compiled, escort.sensing._link_kernels): without
        # environment obstacles every pair is a capsule (or the tool sphere) against a
        # capsule, which coal measures in closed form; the kernels use the same formulas.
        self.fast = compiled.active() and self.M == 0
        self._leader_support = leader.capsule_support if leader is not None else None
        self._no_leader = no_leader()
        self._leader_radii = self.leader_radii if leader is not None else np.zeros(0)
        # the kernels' pairs: (body, K + leader capsule) row-major, then the self pairs
        leader_pairs = [(b, self.K + k) for b in range(self.K) for k in range(self.Kl)]
        self.kernel_pairs = np.array(
            leader_pairs + [(int(a), int(b)) for a, b in self.self_pairs], dtype=np.int64
        ).reshape(-1, 2)

    # ---- construction -----------------------------------------------------------------------

    def _add(
        self, name: str, joint: int, placement: pin.SE3, geometry: coal.CollisionGeometry
    ) -> int:
        return self.geometry_model.addGeometryObject(
            pin.GeometryObject(name, joint, placement, geometry)
        )

    def _add_capsule(self, name: str, joint: int, local: np.ndarray, radius: float) -> int:
        frame, length = segment_frame(local[0], local[1])
        return self._add(name, joint, frame, coal.Capsule(float(radius), length))  # lz: length

    def _add_follower_bodies(self, bodies: FollowerBodies) -> list[int]:
        follower = bodies.robot
        if bodies.whole_robot:
            return [
                self._add_capsule(f"follower.{follower.capsule_names[k]}", joint, local, r)
                for k, (joint, local, r) in enumerate(
                    zip(
                        follower.capsule_joints.tolist(),
                        follower.capsule_local_segments,
                        bodies.radii,
                        strict=True,
                    )
                )
            ]
        ee = follower.model.frames[follower.ee_frame]
        tool = coal.Sphere(bodies.tool_radius)
        return [self._add("follower.tool", ee.parentJoint, ee.placement, tool)]

    def _add_obstacle(self, j: int, obstacle: Obstacle) -> list[int]:
        """The coal pieces of obstacle ``j``, placed at t = 0 (moving ones are re-placed every
        step)."""
        try:
            parts = to_coal(obstacle.shape)
        except EscortError as exc:
            raise ScenarioError(
                f"obstacle {obstacle.name!r}: backend 'exact' needs coal shapes: {exc}"
            ) from exc
        state = obstacle.state(0.0)
        ids = []
        for geometry, R0, p0 in parts:
            R0, p0 = np.asarray(R0, float), np.asarray(p0, float)
            placement = pin.SE3(state.R @ R0, state.R @ p0 + state.x)
            g = self._add(f"obstacle.{j}", 0, placement, geometry)
            if obstacle.motion.moving:
                self.pieces.append((g, R0, p0, obstacle))
                self.moving[j] = obstacle
            ids.append(g)
        return ids

    def _pair(
        self,
        body: int,
        other: int,
        pair_body: list[int],
        pair_column: list[int],
        row: int,
        column: int,
    ) -> None:
        self.geometry_model.addCollisionPair(pin.CollisionPair(body, other))
        pair_body.append(row)
        pair_column.append(column)

    # ---- one step ---------------------------------------------------------------------------

    @property
    def n_pairs(self) -> int:
        return len(self._results)

    def compute(self, t: float, q_follower: np.ndarray, q_leader: np.ndarray | None) -> np.ndarray:
        """Place everything at time t [s] and measure every pair: the (n_pairs,) distances
        [m] (pairs against other bodies first, then the self pairs)."""
        states = self._states
        states.clear()
        for g, R0, p0, obstacle in self.pieces:
            state = states.get(id(obstacle))
            if state is None:
                state = states[id(obstacle)] = obstacle.state(t)
            self.geometry_model.geometryObjects[g].placement = pin.SE3(
                state.R @ R0, state.R @ p0 + state.x
            )
        self.q[: self.nq_f] = q_follower
        if q_leader is not None:
            self.q[self.nq_f :] = q_leader
        pin.computeDistances(self.model, self.data, self.geometry_model, self.geometry_data, self.q)
        d = self._distances
        for i, result in enumerate(self._results):
            d[i] = result.min_distance
        return d

    def _witnesses(self, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Robot-side points, other-side points (P, 3) [m] and unit normals from the other
        body to the robot's, of the given pair indices."""
        p1 = np.empty((len(pairs), 3))
        p2 = np.empty((len(pairs), 3))
        n = np.empty((len(pairs), 3))
        for row, i in enumerate(pairs.tolist()):
            result = self._results[i]
            p1[row] = result.getNearestPoint1()
            p2[row] = result.getNearestPoint2()
            n[row] = result.normal  # from the robot's body towards the other
        gap = p1 - p2
        length = np.sqrt(np.einsum("pi,pi->p", gap, gap))
        # separated: the witness difference is the normal; touching or penetrating: coal's
        d = self._distances[pairs]
        use_gap = (d > 1e-9) & (length > 1e-12)
        n = np.where(use_gap[:, None], gap / np.where(use_gap, length, 1.0)[:, None], -n)
        return p1, p2, n

    def measure(
        self,
        t: float,
        segments: np.ndarray,
        velocities: np.ndarray,
        q_follower: np.ndarray,
        leader: Kinematics | None,
    ) -> tuple[PairBlock, Contacts | None]:
        """One step: the block (K, M + Kl) of pairs against other bodies (pairs beyond the
        sensing range: +inf, zero witnesses) and the self pairs' contacts within range (None
        if there are none).

        ``segments``, ``velocities`` (K, 2, 3): the follower's bodies (capsule axes, or the
        tool point twice) and their end-point velocities; ``leader`` the leader's
        :class:`~escort.robots.model.Kinematics` (None without leader capsules).
        """
        if self.fast and (leader is not None or not self.Kl):
            out = _link_kernels.measure_links(
                segments, velocities, self.radii, *self.leader_arrays(leader),
                self._leader_radii, self.Kl if leader is not None else 0, self.kernel_pairs,
                self.sensing_range,
            )  # fmt: skip
            own = Contacts(*out[5:]) if len(out[5]) else None
            return PairBlock(*out[:5]), own
        d = self.compute(t, q_follower, None if leader is None else leader.q)
        block = self._other_bodies(d, segments, velocities, leader)
        return block, self._self_contacts(d, segments, velocities)

    def leader_arrays(
        self, leader: Kinematics | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The leader's capsules (Kl, 2, 3), world joint Jacobian, dq and capsule support for
        the kernels (:func:`no_leader` without leader capsules)."""
        if leader is None or not self.Kl:
            return self._no_leader
        assert self._leader_support is not None
        return leader.capsules, leader.joint_jacobians, leader.dq, self._leader_support

    def _other_bodies(
        self,
        d: np.ndarray,
        segments: np.ndarray,
        velocities: np.ndarray,
        leader: Kinematics | None,
    ) -> PairBlock:
        K, C = self.K, self.M + self.Kl
        distance = np.full((K, C), np.inf)
        rate = np.zeros((K, C))
        normal = np.zeros((K, C, 3))
        robot_point = np.zeros((K, C, 3))
        obstacle_point = np.zeros((K, C, 3))
        near = np.flatnonzero(d[: self.n_other] <= self.sensing_range)
        if len(near):
            body, column = self.pair_body[near], self.pair_column[near]
            # several coal pieces of one obstacle: keep the nearest per (body, column)
            order = np.lexsort((d[near], column, body))
            body, column, near = body[order], column[order], near[order]
            first = np.ones(len(near), dtype=bool)
            first[1:] = (body[1:] != body[:-1]) | (column[1:] != column[:-1])
            body, column, near = body[first], column[first], near[first]
            p1, p2, n = self._witnesses(near)
            v_robot = _axis_velocity(segments, velocities, body, p1, n, self.radii[body])
            v_other = self._other_velocities(column, p2, n, leader)
            distance[body, column] = d[near]
            rate[body, column] = np.einsum("pi,pi->p", v_robot - v_other, n)
            normal[body, column] = n
            robot_point[body, column] = p1
            obstacle_point[body, column] = p2
        return PairBlock(distance, rate, normal, robot_point, obstacle_point)

    def _other_velocities(
        self, column: np.ndarray, p2: np.ndarray, n: np.ndarray, leader: Kinematics | None
    ) -> np.ndarray:
        """Velocities [m/s] of the other bodies' witness points."""
        v_other = np.zeros((len(column), 3))
        is_leader = column >= self.M
        if is_leader.any() and leader is not None:
            caps, caps_v = leader.capsules, leader.capsule_velocities()
            lk = column[is_leader] - self.M
            v_other[is_leader] = _axis_velocity(
                caps, caps_v, lk, p2[is_leader], -n[is_leader], self.leader_radii[lk]
            )
        if self.moving:
            for row in np.flatnonzero(~is_leader).tolist():
                obstacle = self.moving.get(int(column[row]))
                if obstacle is not None:  # static obstacles do not move their points
                    state = self._states[id(obstacle)]  # placed by compute() at t
                    v_other[row] = state.v + cross3(state.omega, p2[row] - state.x)
        return v_other

    def _self_contacts(
        self, d: np.ndarray, segments: np.ndarray, velocities: np.ndarray
    ) -> Contacts | None:
        """Two contacts per self pair within range, one on each capsule (opposite normals)."""
        if not len(self.self_pairs):
            return None
        n_other = self.n_other
        mine = n_other + np.flatnonzero(d[n_other:] <= self.sensing_range)
        if not len(mine):
            return None
        a, b = self.self_pairs[mine - n_other, 0], self.self_pairs[mine - n_other, 1]
        pa, pb, n = self._witnesses(mine)
        va = _axis_velocity(segments, velocities, a, pa, n, self.radii[a])
        vb = _axis_velocity(segments, velocities, b, pb, -n, self.radii[b])
        g = d[mine]
        d_dot = np.einsum("pi,pi->p", va - vb, n)
        keys = SELF_KEY + a * 100 + b  # one per (capsule, capsule) pair and side
        return Contacts(
            np.concatenate([g, g]),
            np.concatenate([d_dot, d_dot]),
            np.concatenate([n, -n]),
            np.concatenate([pa, pb]),
            np.concatenate([a, b]),
            np.concatenate([keys, keys + SELF_OTHER_SIDE]),
        )
