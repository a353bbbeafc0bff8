"""Collision barriers on the sensing layer's contacts: h, h' and h'' linear in ddq (issue 15).

For every pair the sensing layer reports within its range (a follower body against an
obstacle, a leader capsule or another follower capsule) the barrier is

    h = d - d_safe,        h' = d_dot,        h'' ~= a^T ddq + b,

with d the surface distance [m], d_dot its rate from the sensing layer, and the row
``a`` (nq,) and bias ``b`` [m/s^2] from the robot's point kinematics:

    h'' ~= n^T (J_c ddq + Jdot_c dq - a_o),

where n is the unit normal from the other body to the follower's, c the follower's *axis*
point under the witness (the closest point of the capsule's segment, or the tool point of
the end-effector sphere: the distance of a capsule is that of its segment minus the radius),
J_c its point Jacobian (3.32), Jdot_c dq its acceleration at ddq = 0, and a_o the other
body's acceleration at its witness: zero for a static obstacle, the rigid-body acceleration
a + domega x r + omega x (omega x r) of a moving one (r from its frame origin), the leader's
capsule-axis point acceleration J_l ddq_l + Jdot_l dq_l (its ddq from this step's ABA). A
self pair (two follower capsules) is one barrier: its two contacts' rows and biases are
summed, n^T (a_ca - a_cb) with n from b to a.

**Neglected** (the barrier's second derivative is not exact): the rate of the normal and
the sliding of the witnesses over the bodies,

    d'' - n^T (a_c - a_o) = n'^T (v_c - v_o) + n^T (omega_1 x s_1' - omega_2 x s_2'),

with s_i' the witnesses' velocities relative to the bodies' material points. For a relative
translation of two convex bodies the distance is a convex function of the displacement, so
the neglected part is >= 0 (the model under-predicts h'': conservative); for two spheres it
is |v_rel, tangential|^2 / |c_1 - c_2|. Against a flat wall n is constant and a capsule's
witness is a segment end point, so the model is exact. tests/control/test_barriers.py
measures all three cases against finite differences.

Jdot_c dq: with pinocchio's world-frame joint Jacobian J (spatial columns at the world
origin) and its time variation dJ (``computeJointJacobiansTimeVariation``), a body's spatial
acceleration at ddq = 0 is A = dJ dq over its supporting joints, its twist V = J dq =
[v_O; omega], and a material point c accelerates at A_lin + A_ang x c + omega x v_c with
v_c = v_O + omega x c (the classical acceleration; checked against
``getFrameClassicalAcceleration`` and by finite differences).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from escort.errors import ControlError
from escort.geometry import Obstacle
from escort.robots.model import Kinematics, Robot
from escort.sensing.coal_pairs import SELF_KEY, SELF_OTHER_SIDE
from escort.sensing.contacts import Contacts
from escort.spatial import cross

__all__ = [
    "KIND_LEADER",
    "KIND_OBSTACLE",
    "KIND_SELF",
    "BarrierRows",
    "CollisionBarriers",
    "LeaderMotion",
    "body_motion",
]

#: What the other body of a barrier is.
KIND_OBSTACLE, KIND_LEADER, KIND_SELF = 0, 1, 2


class LeaderMotion(Protocol):
    """The leader's part of a step as the barriers read it: its evaluated state ``kin`` and
    its joint acceleration ``ddq`` [rad/s^2] (escort.sim.loop.LeaderStep is one)."""

    @property
    def kin(self) -> Kinematics: ...

    @property
    def ddq(self) -> np.ndarray: ...


class BarrierRows(NamedTuple):
    """The collision barriers of one step (B of them, P contacts).

    ``h`` (B,) [m] = d - d_safe; ``h_dot`` (B,) [m/s]; ``A`` (B, nq) and ``b`` (B,) [m/s^2]
    with h'' ~= A ddq + b (module docstring); ``distance`` (B,) [m] the measured d;
    ``kind`` (B,) :data:`KIND_OBSTACLE`, :data:`KIND_LEADER` or :data:`KIND_SELF`;
    ``of_contact`` (P,) the barrier each contact belongs to (a self pair's two contacts share
    one).
    """

    h: np.ndarray
    h_dot: np.ndarray
    A: np.ndarray
    b: np.ndarray
    distance: np.ndarray
    kind: np.ndarray
    of_contact: np.ndarray

    @classmethod
    def empty(cls, nq: int) -> BarrierRows:
        z = np.zeros(0)
        i = np.zeros(0, dtype=int)
        return cls(z, z, np.zeros((0, nq)), z, z, i, i)


def body_motion(
    robot: Robot,
    data: pin.Data,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J, V, A) of every capsule's body: pinocchio's world joint Jacobian J (6, nq), the
    twists V (6, K) = [v_O; omega] and spatial accelerations A (6, K) = dJ dq (+ J ddq when
    ``ddq`` is given), world axes at the world origin, summed over each capsule's supporting
    joints. ``data`` is the caller's own workspace."""
    pin.computeJointJacobiansTimeVariation(robot.model, data, q, dq)
    J = data.J
    acc = data.dJ * dq
    if ddq is not None:
        acc = acc + J * ddq
    support = robot.capsule_support.T  # (nq, K)
    return J, (J * dq) @ support, acc @ support


def point_accelerations(
    V: np.ndarray, A: np.ndarray, body: np.ndarray, c: np.ndarray
) -> np.ndarray:
    """Classical accelerations (P, 3) [m/s^2] of material points c (P, 3) of bodies
    ``body`` (P,) with twists V and spatial accelerations A (6, K) (module docstring)."""
    v_o, w = V[:3, body].T, V[3:, body].T
    a_o, dw = A[:3, body].T, A[3:, body].T
    v_c = v_o + cross(w, c)
    return a_o + cross(dw, c) + cross(w, v_c)


class CollisionBarriers:
    """Contacts -> :class:`BarrierRows` for the follower (module docstring).

    ``robot`` the follower; ``radii`` (K,) [m] of the bodies the sensing layer measures
    (``FollowerBodies.radii``); ``whole_robot`` whether those bodies are the capsules (else
    the tool sphere, capsule -1); ``obstacles`` the environment (the sensing layer's
    columns 0..M-1); ``n_columns`` the sensing layer's column count (M, then the leader's
    capsules); ``leader`` the leader robot when its capsules are columns; ``safety_distance``
    [m] d_safe.

    Contacts carry the sensing layer's pair keys (escort.sensing.world: row * (columns + 1)
    + column; self pairs escort.sensing.coal_pairs.SELF_KEY + 100 a + b, plus
    SELF_OTHER_SIDE for b's side): :meth:`rows` decodes them to find the other body.
    """

    def __init__(
        self,
        robot: Robot,
        radii: np.ndarray,
        *,
        whole_robot: bool,
        obstacles: list[Obstacle],
        n_columns: int,
        leader: Robot | None = None,
        safety_distance: float = 0.0,
    ) -> None:
        self.robot = robot
        self.nq = robot.nq
        self.data = robot.model.createData()
        self.radii = np.asarray(radii, dtype=float)
        self.whole_robot = bool(whole_robot)
        self.obstacles = list(obstacles)
        self.M = len(self.obstacles)
        self.stride = int(n_columns) + 1
        self.leader = leader
        self.leader_data = None if leader is None else leader.model.createData()
        self.safety_distance = float(safety_distance)
        # per sensing column: what kind of body it is, and whether that body moves
        columns = np.arange(self.stride)
        self._kind = np.where(columns >= self.M, KIND_LEADER, KIND_OBSTACLE)
        self._moves = columns >= self.M
        self._moves[: self.M] = [o.motion.moving for o in self.obstacles]
        self._moving_obstacles = np.flatnonzero(self._moves[: self.M]).tolist()
        self._support = robot.capsule_support.T.astype(float)  # (nq, K)
        self._JdJ = np.empty((12, self.nq))  # [J; dJ] of the follower this step

    def rows(
        self, t: float, kin: Kinematics, contacts: Contacts, leader: LeaderMotion | None = None
    ) -> BarrierRows:
        """The barriers of this step's ``contacts`` at time ``t`` [s] for the follower's
        evaluated state ``kin``; ``leader`` its motion when leader capsules are columns."""
        P = len(contacts.distance)
        if P == 0:
            return BarrierRows.empty(self.nq)
        key = contacts.key
        row, bias = self._follower_rows(kin, contacts)
        column = key % self.stride  # meaningless for self pairs, masked out below
        is_self = key >= SELF_KEY
        n_self = np.count_nonzero(is_self)
        moving = self._moves[column]
        if n_self:
            moving &= ~is_self
        if np.count_nonzero(moving):
            bias = bias - self._other_normal_accelerations(t, contacts, column, moving, leader)
        kind = self._kind[column]
        if not n_self:
            d = contacts.distance
            return BarrierRows(
                d - self.safety_distance, contacts.d_dot, row, bias, d, kind, np.arange(P)
            )
        kind[is_self] = KIND_SELF
        # a self pair's two sides are one barrier: rows and biases summed (module docstring)
        side_b = key >= SELF_KEY + SELF_OTHER_SIDE
        keep = (~side_b).nonzero()[0]
        b_side = side_b.nonzero()[0]
        kept_keys = key[keep]
        order = np.argsort(kept_keys)
        partner = order[np.searchsorted(kept_keys, key[b_side] - SELF_OTHER_SIDE, sorter=order)]
        A, b = row[keep], bias[keep]
        A[partner] += row[b_side]  # each a side has exactly one b side
        b[partner] += bias[b_side]
        of_contact = np.empty(P, dtype=int)
        of_contact[keep] = np.arange(len(keep))
        of_contact[b_side] = partner
        d = contacts.distance[keep]
        return BarrierRows(
            d - self.safety_distance, contacts.d_dot[keep], A, b, d, kind[keep], of_contact
        )

    def _follower_rows(self, kin: Kinematics, contacts: Contacts) -> tuple[np.ndarray, np.ndarray]:
        """(n^T J_c (P, nq), n^T Jdot_c dq (P,)) at the follower's axis points c."""
        n = contacts.normal
        if not self.whole_robot:  # the tool sphere: its centre is the tool point
            return n @ kin.J[:3], n @ kin.jdot_dq[:3]
        capsule = contacts.capsule
        c = contacts.point + self.radii[capsule][:, None] * n  # axis points
        pin.computeJointJacobiansTimeVariation(self.robot.model, self.data, kin.q, kin.dq)
        JdJ = self._JdJ
        JdJ[:6] = self.data.J
        JdJ[6:] = self.data.dJ
        VA = ((JdJ * kin.dq) @ self._support)[:, capsule]  # [v_O; omega; A_lin; A_ang] (12, P)
        # n^T (v_O + omega x c) = [n; c x n]^T [v_O; omega]: the row is [n; c x n]^T J
        dual = np.empty((len(n), 6))
        dual[:, :3] = n
        dual[:, 3:] = cross(c, n)
        row = (dual @ JdJ[:6]) * self.robot.capsule_support[capsule]
        # n^T (A_lin + A_ang x c + omega x v_c), v_c = v_O + omega x c (module docstring)
        w = VA[3:6].T
        v_c = VA[:3].T + cross(w, c)
        bias = (dual * VA[6:].T).sum(axis=1) + (n * cross(w, v_c)).sum(axis=1)
        return row, bias

    def _other_normal_accelerations(
        self,
        t: float,
        contacts: Contacts,
        column: np.ndarray,
        moving: np.ndarray,
        leader: LeaderMotion | None,
    ) -> np.ndarray:
        """n^T a_o (P,) [m/s^2]: the other bodies' witness accelerations along the normal,
        for the contacts ``moving`` (moving obstacles and leader capsules; zero elsewhere)."""
        out = np.zeros(len(column))
        n = contacts.normal
        other = contacts.point - contacts.distance[:, None] * n  # the other body's witness
        on_leader = moving & (column >= self.M)
        for j in self._moving_obstacles:
            rows = (moving & (column == j)).nonzero()[0]
            if not len(rows):
                continue
            state = self.obstacles[j].state(t)
            w, dw = state.omega, state.domega
            if np.count_nonzero(w) or np.count_nonzero(dw):  # a + dw x r + w x (w x r)
                r = other[rows] - state.x
                a = state.a + cross(dw, r) + cross(w, cross(w, r))
                out[rows] = (n[rows] * a).sum(axis=1)
            else:  # a translating obstacle: every point accelerates at a
                out[rows] = n[rows] @ state.a
        if np.count_nonzero(on_leader):
            if leader is None or self.leader is None:
                raise ControlError("contacts with leader capsules need the leader's motion")
            rows = on_leader.nonzero()[0]
            lk = column[rows] - self.M
            radii = self.leader.capsule_radii[lk]
            c = other[rows] - radii[:, None] * n[rows]  # its axis points
            _, V, A = body_motion(
                self.leader, self.leader_data, leader.kin.q, leader.kin.dq, leader.ddq
            )
            out[rows] = (n[rows] * point_accelerations(V, A, lk, c)).sum(axis=1)
        return out
