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

**The witnesses' sliding** (the part of d'' that the material points' accelerations miss):

    d'' - n^T (a_c - a_o) = n'^T (v_c - v_o) + n^T (omega_1 x s_1' - omega_2 x s_2'),

with s_i' the witnesses' velocities relative to the bodies' material points. It is
computed exactly where the other body is a point or a segment under its surface (a sphere's
centre, a capsule obstacle's axis, a leader capsule's axis, the other capsule of a self
pair) and the follower's body a segment or the tool point: both axis witnesses c_1, c_2 at
distance D = |c_1 - c_2| slide along their axes u_i at rates tau_i' (zero at a segment's
end) fixed by the closest-point conditions u_i^T (c_1 - c_2) = 0, and then

    d'' - n^T (a_c1 - a_c2) = |P_n w'|^2 / D + 2 tau_1' n^T (omega_1 x u_1)
                              - 2 tau_2' n^T (omega_2 x u_2),

w' = v_c1 - v_c2 + u_1 tau_1' - u_2 tau_2' the witnesses' relative velocity and P_n the
projector across n (:func:`sliding_terms`). The first term is >= 0; the two others, the
Coriolis accelerations of a witness sliding along a turning axis, have either sign: a
turning wrist capsule whose witness slides along it can have its distance fall faster than
the material points say (the collision of campaign scene-0055 under ``cbf_qp``).
Against a flat wall n is constant and a capsule's witness is a segment end point, so the
material model is exact there. **Still neglected**: the sliding over any other shape (a
box, an ellipsoid, a cylinder, composites): the normal's rate and the Coriolis term of a
witness sliding over a curved or turning surface (for a relative translation of two convex
bodies the distance is a convex function of the displacement, so the neglected part is
>= 0 there; with rotation it has either sign: for the tool sphere at a turning face it is
2 n'^T v_rel - (d + r) |n'|^2 with n' = omega x n). tests/control/test_barriers.py measures
every case against finite differences.

Jdot_c dq: with pinocchio's world-frame joint Jacobian J (spatial columns at the world
origin) and its time variation dJ (``computeJointJacobiansTimeVariation``), a body's spatial
acceleration at ddq = 0 is A = dJ dq over its supporting joints, its twist V = J dq =
[v_O; omega], and a material point c accelerates at A_lin + A_ang x c + omega x v_c with
v_c = v_O + omega x c (the classical acceleration; checked against
``getFrameClassicalAcceleration`` and by finite differences).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from escort import compiled
from escort.control import _barrier_kernels as barrier_kernels
from escort.errors import ControlError
from escort.geometry import Obstacle
from escort.geometry.shapes import Capsule, Sphere
from escort.robots.model import Kinematics, Robot
from escort.sensing.coal_pairs import SELF_KEY, SELF_OTHER_SIDE
from escort.sensing.contacts import Contacts
from escort.spatial import MovingFrame, cross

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


#: Below PARALLEL, 1 - (u_1^T u_2)^2, two sliding axes count as parallel: their closest
#: points are not unique, and neither witness is taken to slide. A witness closer than
#: AT_END [m] to its segment's end is at the end (it does not slide). Both paths share them.
PARALLEL, AT_END = barrier_kernels.PARALLEL, barrier_kernels.AT_END


def axis_witness(segments: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u (P, 3), slides (P,)) for witnesses ``c`` (P, 3) on the axes ``segments`` (P, 2, 3):
    the unit axis, and whether the witness is inside the segment (farther than
    :data:`AT_END` from both ends), where it slides along the axis; u is zero where it
    does not (a segment's end, a zero-length axis)."""
    axis = segments[:, 1] - segments[:, 0]
    length = np.sqrt((axis * axis).sum(axis=1))
    u = axis / np.where(length > AT_END, length, 1.0)[:, None]
    tau = (u * (c - segments[:, 0])).sum(axis=1)
    slides = (length > AT_END) & (tau > AT_END) & (tau < length - AT_END)
    return np.where(slides[:, None], u, 0.0), slides


def sliding_terms(
    n: np.ndarray,
    D: np.ndarray,
    v12: np.ndarray,
    w1: np.ndarray,
    u1: np.ndarray,
    w2: np.ndarray,
    u2: np.ndarray,
) -> np.ndarray:
    """d'' - n^T (a_c1 - a_c2) (P,) [m/s^2]: what the axis witnesses' sliding adds to the
    material points' relative normal acceleration (module docstring).

    ``n`` (P, 3) unit from c_2 to c_1, ``D`` (P,) [m] = |c_1 - c_2| > 0, ``v12`` (P, 3) the
    material velocity of c_1 minus that of c_2 [m/s], ``w1``, ``w2`` (P, 3) the bodies'
    angular velocities [rad/s], ``u1``, ``u2`` (P, 3) the unit axes along which the
    witnesses slide (zero where one does not: a segment's end, a sphere's centre, the tool
    point). The slide rates solve the differentiated closest-point conditions
    u_i^T (c_1 - c_2) = 0:

        tau_1' - (u_1^T u_2) tau_2' = -r_1,   (u_1^T u_2) tau_1' - tau_2' = -r_2,
        r_i = (omega_i x u_i)^T (c_1 - c_2) + u_i^T v12.
    """
    w = D[:, None] * n
    w1u1, w2u2 = cross(w1, u1), cross(w2, u2)
    r1 = (w1u1 * w).sum(axis=1) + (u1 * v12).sum(axis=1)
    r2 = (w2u2 * w).sum(axis=1) + (u2 * v12).sum(axis=1)
    s1 = (u1 * u1).sum(axis=1) > 0.5
    s2 = (u2 * u2).sum(axis=1) > 0.5
    c = (u1 * u2).sum(axis=1)
    gap = 1.0 - c * c
    both = s1 & s2 & (gap > PARALLEL)
    tau1 = np.where(both, (c * r2 - r1) / np.where(both, gap, 1.0), np.where(s1 & ~s2, -r1, 0.0))
    tau2 = np.where(both, c * tau1 + r2, np.where(s2 & ~s1, r2, 0.0))
    w_dot = v12 + u1 * tau1[:, None] - u2 * tau2[:, None]
    across = w_dot - n * (n * w_dot).sum(axis=1)[:, None]
    return (
        (across * across).sum(axis=1) / D
        + 2.0 * tau1 * (n * w1u1).sum(axis=1)
        - 2.0 * tau2 * (n * w2u2).sum(axis=1)
    )


class CollisionBarriers:
    """Contacts -> :class:`BarrierRows` for the follower (module docstring).

    ``robot`` the follower; ``radii`` (K,) [m] of the bodies the sensing layer measures
    (``FollowerBodies.radii``); ``whole_robot`` whether those bodies are the capsules (else
    the tool sphere, capsule -1); ``obstacles`` the environment (the sensing layer's
    columns 0..M-1); ``n_columns`` the sensing layer's column count (M, then the leader's
    capsules); ``leader`` the leader robot when its capsules are columns; ``safety_distance``
    [m] d_safe; ``witness_sliding`` False leaves the sliding terms out (the material points'
    model alone, for measuring what they add).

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
        witness_sliding: bool = True,
    ) -> None:
        self.robot = robot
        self.witness_sliding = bool(witness_sliding)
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
        # (column, radius, axis end points (2, 3) in the shape frame, a sphere's the same
        # point twice) of the obstacles whose witness sliding is computed
        self._axis_obstacles: list[tuple[int, float, np.ndarray]] = []
        for j, o in enumerate(self.obstacles):
            if getattr(o.shape, "dim", 3) != 3:
                continue  # a planar disc or capsule is a prism: its witness slides along z
            if isinstance(o.shape, Sphere):
                centre = np.asarray(o.shape.center, dtype=float)
                self._axis_obstacles.append((j, o.shape.radius, np.stack([centre, centre])))
            elif isinstance(o.shape, Capsule):
                ends = np.stack([o.shape.p0, o.shape.p1]).astype(float)
                self._axis_obstacles.append((j, o.shape.radius, ends))
        self._support = np.ascontiguousarray(robot.capsule_support.T, dtype=float)  # (nq, K)
        # the same per column, for barrier_kernels.other_body_terms
        self._ob_axis = np.zeros(self.M, dtype=bool)
        self._ob_radius = np.zeros(self.M)
        self._ob_ends = np.zeros((self.M, 2, 3))
        for j, radius, ends in self._axis_obstacles:
            self._ob_axis[j], self._ob_radius[j], self._ob_ends[j] = True, radius, ends
        self._ob_moving = np.ascontiguousarray(self._moves[: self.M])
        self._ob_R = np.zeros((self.M, 3, 3))
        self._ob_state = np.zeros((self.M, 5, 3))  # [x, v, omega, a, domega] this step
        self._read_state = self._ob_moving | (self._ob_axis & self.witness_sliding)
        self._no_leader = (np.zeros((6, 0)), np.zeros((6, 0)), np.zeros((0, 2, 3)), np.zeros(0))
        self._JdJ = np.empty((12, self.nq))  # [J; dJ] of the follower this step
        self._fast = compiled.active()  # the rows' arithmetic in barrier_kernels
        self._states: tuple[float, dict[int, MovingFrame]] = (math.nan, {})

    def rows(
        self, t: float, kin: Kinematics, contacts: Contacts, leader: LeaderMotion | None = None
    ) -> BarrierRows:
        """The barriers of this step's ``contacts`` at time ``t`` [s] for the follower's
        evaluated state ``kin``; ``leader`` its motion when leader capsules are columns."""
        P = len(contacts.distance)
        if P == 0:
            return BarrierRows.empty(self.nq)
        key = contacts.key
        row, bias, follower = self._follower_rows(kin, contacts)
        column = key % self.stride  # meaningless for self pairs, masked out below
        is_self = key >= SELF_KEY
        n_self = np.count_nonzero(is_self)
        on_leader = column >= self.M
        moving = self._moves[column]
        self_pairs = None
        if n_self:
            moving &= ~is_self
            on_leader &= ~is_self
            # a self pair's two sides are one barrier: rows and biases summed (module docstring)
            side_b = key >= SELF_KEY + SELF_OTHER_SIDE
            keep = (~side_b).nonzero()[0]
            b_side = side_b.nonzero()[0]
            kept_keys = key[keep]
            order = np.argsort(kept_keys)
            partner = order[np.searchsorted(kept_keys, key[b_side] - SELF_OTHER_SIDE, sorter=order)]
            self_pairs = (keep[partner], b_side)  # (a side, b side) contact indices
        leader_motion = None
        if np.count_nonzero(on_leader):
            if leader is None or self.leader is None:
                raise ControlError("contacts with leader capsules need the leader's motion")
            assert self.leader_data is not None
            _, V, A = body_motion(
                self.leader, self.leader_data, leader.kin.q, leader.kin.dq, leader.ddq
            )
            leader_motion = (leader.kin, V, A)
        if self._fast:
            bias = bias + self._other_terms(
                t, kin, contacts, column, on_leader, leader_motion, follower, self_pairs
            )
        else:
            if np.count_nonzero(moving):
                bias = bias - self._other_normal_accelerations(
                    t, contacts, column, moving, on_leader, leader_motion
                )
            selves = () if self_pairs is None else (is_self, self_pairs)
            bias = bias + self._sliding(
                t, kin, contacts, column, on_leader, leader_motion, follower, *selves
            )
        kind = self._kind[column]
        if self_pairs is None:
            d = contacts.distance
            return BarrierRows(
                d - self.safety_distance, contacts.d_dot, row, bias, d, kind, np.arange(P)
            )
        kind[is_self] = KIND_SELF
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

    def _follower_rows(
        self, kin: Kinematics, contacts: Contacts
    ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(n^T J_c (P, nq), n^T Jdot_c dq (P,), (c, v_c, omega)) at the follower's axis
        points c (P, 3), with their material velocities v_c and their bodies' angular
        velocities omega (P, 3)."""
        n = contacts.normal
        if not self.whole_robot:  # the tool sphere: its centre is the tool point
            P = len(n)
            at_tool = (
                np.broadcast_to(kin.x, (P, 3)),
                np.broadcast_to(kin.v[:3], (P, 3)),
                np.broadcast_to(kin.v[3:], (P, 3)),
            )
            return n @ kin.J[:3], n @ kin.jdot_dq[:3], at_tool
        capsule = contacts.capsule
        c = contacts.point + self.radii[capsule][:, None] * n  # axis points
        pin.computeJointJacobiansTimeVariation(self.robot.model, self.data, kin.q, kin.dq)
        JdJ = self._JdJ
        JdJ[:6] = self.data.J
        JdJ[6:] = self.data.dJ
        if self._fast:
            radius = self.radii[capsule]
            row, bias, c, v_c, w = barrier_kernels.follower_rows(
                n, contacts.point, radius, capsule, JdJ, kin.dq, self._support
            )
            return row, bias, (c, v_c, w)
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
        return row, bias, (c, v_c, w)

    def _other_terms(
        self,
        t: float,
        kin: Kinematics,
        contacts: Contacts,
        column: np.ndarray,
        on_leader: np.ndarray,
        leader_motion: tuple[Kinematics, np.ndarray, np.ndarray] | None,
        follower: tuple[np.ndarray, np.ndarray, np.ndarray],
        self_pairs: tuple[np.ndarray, np.ndarray] | None,
    ) -> np.ndarray:
        """The compiled path's -n^T a_o + sliding (P,) [m/s^2]: what
        :meth:`_other_normal_accelerations` and :meth:`_sliding` give the biases, in one
        :func:`barrier_kernels.other_body_terms`."""
        K = barrier_kernels
        other_kind = np.where(on_leader, K.OTHER_LEADER, K.OTHER_OBSTACLE)
        other_index = np.where(on_leader, column - self.M, column)
        if self_pairs is not None:
            a, b = self_pairs
            other_kind[a], other_index[a] = K.OTHER_SELF_A, b
            other_kind[b] = K.OTHER_SELF_B
        on_obstacle = other_kind == K.OTHER_OBSTACLE
        if self.M and np.count_nonzero(on_obstacle):
            R, state = self._ob_R, self._ob_state
            for j in set(column[on_obstacle].tolist()):
                if self._read_state[j]:
                    st = self._state(t, j)
                    R[j] = st.R
                    state[j, 0], state[j, 1], state[j, 2] = st.x, st.v, st.omega
                    state[j, 3], state[j, 4] = st.a, st.domega
        if leader_motion is None:
            VL, AL, caps_l, radii_l = self._no_leader
        else:
            assert self.leader is not None
            kin_l, VL, AL = leader_motion
            caps_l, radii_l = kin_l.capsules, self.leader.capsule_radii
        c1, v1, w1 = follower
        if self.whole_robot:
            seg1 = np.ascontiguousarray(kin.capsules[contacts.capsule])
        else:  # the tool point: it does not slide
            seg1 = np.zeros((len(column), 2, 3))
            c1, v1, w1 = (np.ascontiguousarray(x) for x in follower)
        return K.other_body_terms(
            contacts.normal,
            contacts.distance,
            contacts.point,
            c1,
            v1,
            w1,
            seg1,
            self.whole_robot,
            self.witness_sliding,
            other_kind,
            other_index,
            self._ob_moving,
            self._ob_axis,
            self._ob_radius,
            self._ob_ends,
            self._ob_R,
            self._ob_state,
            np.ascontiguousarray(VL),
            np.ascontiguousarray(AL),
            np.ascontiguousarray(caps_l),
            radii_l,
        )

    def _state(self, t: float, j: int) -> MovingFrame:
        """Obstacle j's state at ``t``, evaluated once per time (both the witnesses'
        accelerations and their sliding read it)."""
        if self._states[0] != t:
            self._states = (t, {})
        states = self._states[1]
        if j not in states:
            states[j] = self.obstacles[j].state(t)
        return states[j]

    def _other_normal_accelerations(
        self,
        t: float,
        contacts: Contacts,
        column: np.ndarray,
        moving: np.ndarray,
        on_leader: np.ndarray,
        leader_motion: tuple[Kinematics, np.ndarray, np.ndarray] | None,
    ) -> np.ndarray:
        """n^T a_o (P,) [m/s^2]: the other bodies' witness accelerations along the normal,
        for the contacts ``moving`` (moving obstacles and leader capsules ``on_leader``, with
        the leader's (kin, V, A) of :func:`body_motion`; zero elsewhere)."""
        out = np.zeros(len(column))
        n = contacts.normal
        other = contacts.point - contacts.distance[:, None] * n  # the other body's witness
        for j in self._moving_obstacles:
            rows = (moving & (column == j)).nonzero()[0]
            if not len(rows):
                continue
            state = self._state(t, j)
            w, dw = state.omega, state.domega
            if np.count_nonzero(w) or np.count_nonzero(dw):  # a + dw x r + w x (w x r)
                r = other[rows] - state.x
                a = state.a + cross(dw, r) + cross(w, cross(w, r))
                out[rows] = (n[rows] * a).sum(axis=1)
            else:  # a translating obstacle: every point accelerates at a
                out[rows] = n[rows] @ state.a
        if leader_motion is not None:
            assert self.leader is not None
            rows = on_leader.nonzero()[0]
            lk = column[rows] - self.M
            radii = self.leader.capsule_radii[lk]
            c = other[rows] - radii[:, None] * n[rows]  # its axis points
            _, V, A = leader_motion
            out[rows] = (n[rows] * point_accelerations(V, A, lk, c)).sum(axis=1)
        return out

    def _sliding(
        self,
        t: float,
        kin: Kinematics,
        contacts: Contacts,
        column: np.ndarray,
        on_leader: np.ndarray,
        leader_motion: tuple[Kinematics, np.ndarray, np.ndarray] | None,
        follower: tuple[np.ndarray, np.ndarray, np.ndarray],
        is_self: np.ndarray | None = None,
        self_pairs: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """(P,) [m/s^2] added to the biases: the witnesses' sliding (:func:`sliding_terms`)
        where the other body is a sphere, a capsule obstacle, a leader capsule or the other
        capsule of a self pair (on its a side only: the two sides' biases are summed), and,
        for a turning sphere or capsule obstacle, the difference between the accelerations
        of its surface witness (what :meth:`_other_normal_accelerations` uses) and of its
        axis witness. Zero elsewhere (module docstring)."""
        P = len(column)
        out = np.zeros(P)
        if not self.witness_sliding:
            return out
        n, d = contacts.normal, contacts.distance
        other = contacts.point - d[:, None] * n  # the other body's surface witness
        c1, v1, w1 = follower
        c2, v2, w2 = np.zeros((P, 3)), np.zeros((P, 3)), np.zeros((P, 3))
        segments = np.zeros((P, 2, 3))  # the other bodies' axes (zero length: a point)
        known = np.zeros(P, dtype=bool)
        not_self = None if is_self is None else ~is_self
        for j, radius, axis in self._axis_obstacles:
            hit = column == j
            if not_self is not None:
                hit &= not_self
            rows = hit.nonzero()[0]
            if not len(rows):
                continue
            state = self._state(t, j)
            c = other[rows] - radius * n[rows]
            c2[rows] = c
            v2[rows] = state.v + cross(state.omega, c - state.x)
            w2[rows] = state.omega
            segments[rows] = axis @ state.R.T + state.x
            known[rows] = True
            if np.count_nonzero(state.omega):  # surface witness -> axis witness
                wn = n[rows] @ state.omega
                out[rows] += radius * (wn * wn - state.omega @ state.omega)
        if leader_motion is not None:
            assert self.leader is not None
            kin_l, V, _ = leader_motion
            rows = on_leader.nonzero()[0]
            lk = column[rows] - self.M
            c = other[rows] - self.leader.capsule_radii[lk][:, None] * n[rows]
            c2[rows] = c
            w2[rows] = V[3:, lk].T
            v2[rows] = V[:3, lk].T + cross(w2[rows], c)
            segments[rows] = kin_l.capsules[lk]
            known[rows] = True
        if self_pairs is not None:
            a, b = self_pairs
            c2[a], v2[a], w2[a] = c1[b], v1[b], w1[b]
            segments[a] = kin.capsules[contacts.capsule[b]]
            known[a] = True
        rows = known.nonzero()[0]
        if not len(rows):
            return out
        gap = c1[rows] - c2[rows]
        D = np.sqrt((gap * gap).sum(axis=1))
        rows, D = rows[D > AT_END], D[D > AT_END]
        if self.whole_robot:
            u1, _ = axis_witness(kin.capsules[contacts.capsule[rows]], c1[rows])
        else:
            u1 = np.zeros((len(rows), 3))
        u2, _ = axis_witness(segments[rows], c2[rows])
        out[rows] += sliding_terms(n[rows], D, v1[rows] - v2[rows], w1[rows], u1, w2[rows], u2)
        return out
