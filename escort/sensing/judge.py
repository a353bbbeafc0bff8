"""The exact clearance judge: what a run is judged on, independent of what the controller used.

:class:`ClearanceJudge` measures, with coal and independently of the distance backend the
controller reads, the exact distance between every follower capsule and every obstacle and
leader capsule at every control step: the ``clearance`` of the log and the
``min_clearance_m`` / ``collision_steps`` of the summary.

How one step is measured (about 8-10 us for the flagship's 59 pairs against 70-80 us pair
by pair: docs/performance.md, benchmarks/judge_bench.py). The judge owns a small pinocchio
model of free bodies, one per capsule (a spherical ZYX joint whose placement a call moves
to the capsule's midpoint; the capsule sits on it turned by Ry(pi / 2)) and one per moving
obstacle (a translation joint), and a ``pinocchio.GeometryModel`` over it that holds the
coal capsules and every coal piece of every obstacle, with one collision pair per (row,
piece column). A call turns the segments into the bodies' midpoints and joint angles with
a handful of vectorized numpy operations (midpoints and axes in one product, then hypot
and two arctan2, three more for the capsule's roll when an obstacle needs it), writes the
midpoints straight into ``Model.jointPlacements`` and the obstacles' positions into the
configuration, and one ``pinocchio.computeDistances`` places every geometry and runs coal
on every active pair in C++. The distances come back as one strided numpy view onto the
``DistanceResult`` vector. Both views onto pinocchio's and coal's memory are checked
against the bindings' own values when the judge is built; without them the judge writes
and reads element by element (the same numbers, slower). Static pairs
(:attr:`ClearanceJudge.static`) are measured once, when the judge is built, and are then
switched off (their distance cannot change); ignored pairs are never measured. Every pair
has coal's own request (GJK from its default guess, not pinocchio's warm start), and every
capsule the roll about its axis that :func:`place_capsule` gives it: the judge reproduces
the pair-by-pair coal queries it replaced to 1e-9 m (tests/sensing/test_judge_batched.py).

Independence: nothing here reads the controller's distances or shares its objects. The
controller measures through :mod:`escort.sensing.coal_pairs` (its own geometry model over
the robots' joint models, placed from the joint configurations) or through the estimator
(:mod:`escort.geometry.estimator`); the judge is built from the capsules as the log records
them (segment end points, radii and lengths) and the obstacles' coal shapes
(:func:`escort.geometry.exact.to_coal`), and places them only from the segments it is given.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from escort import compiled
from escort.errors import EscortError, ScenarioError
from escort.geometry import Obstacle
from escort.geometry.checks import as_time
from escort.geometry.exact import to_coal
from escort.robots.memory import se3_vector_view as _placement_view
from escort.robots.model import Robot
from escort.sensing import _judge_kernels as kernels
from escort.spatial import frame_with_z

__all__ = ["ClearanceJudge", "place_capsule"]

#: (6, 6): a segment's end points (a, b) to its midpoint 0.5 (a + b) and its axis with the
#: last component negated, (ux, uy, -uz) = (b - a) * (1, 1, -1), as the row (a, b) @
#: _MID_AXIS: exactly those floats (halving is exact).
_MID_AXIS = np.zeros((6, 6))
_MID_AXIS[:3, :3] = _MID_AXIS[3:, :3] = 0.5 * np.eye(3)
_MID_AXIS[:3, 3:] = -np.diag([1.0, 1.0, -1.0])
_MID_AXIS[3:, 3:] = np.diag([1.0, 1.0, -1.0])

#: A capsule's placement on its body's joint, Ry(pi / 2): the spherical ZYX joint's
#: Rz(azimuth) Ry(tilt - pi / 2) Rx(spin) followed by it is Rz(azimuth) Ry(tilt) Rz(spin),
#: tilt the axis's angle from z (pitch = tilt - pi / 2 = atan2(-uz, |(ux, uy)|)).
_ON_JOINT = pin.SE3(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), np.zeros(3))

#: Joint angles of a body whose axis is z (a point): the identity, with _ON_JOINT.
_ALONG_Z = (0.0, -0.5 * math.pi, 0.0)

#: The coal shapes a capsule is measured against in closed form (its roll about its own axis
#: changes nothing); boxes, cylinders, ellipsoids and polytopes go through GJK/EPA, whose
#: result (to their 1e-6 tolerance) depends on the path, hence on the capsule's roll.
_ROLL_FREE = (coal.Sphere, coal.Capsule, coal.Halfspace, coal.Plane)


def place_capsule(tf: coal.Transform3s, a: list[float], b: list[float]) -> None:
    """Set a coal transform centered between a and b with its z axis along b - a (plain
    floats: a handful of capsules per step makes numpy's per-call cost dominate)."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    L = math.sqrt(ux * ux + uy * uy + uz * uz)
    z = (ux / L, uy / L, uz / L) if L > 1e-12 else (0.0, 0.0, 1.0)
    tf.setRotation(frame_with_z(z))
    tf.setTranslation(np.array([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]))


def fixed_capsules(robot: Robot, samples: int = 8, tol: float = 1e-9) -> np.ndarray:
    """(K,) bool: the capsules whose place in the world does not depend on the joints (on the
    base, or on the axis of every joint that carries them, as the KR16's column on A1).

    Found numerically: their end points stay put (to ``tol`` [m]) over ``samples`` random
    configurations within the limits (a fixed seed, so the answer is deterministic)."""
    rng = np.random.default_rng(0)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    reference = robot.capsules(robot.home)
    fixed = np.ones(robot.n_capsules, dtype=bool)
    for _ in range(samples):
        moved = np.abs(robot.capsules(rng.uniform(lo, hi)) - reference).max(axis=(1, 2))
        fixed &= moved <= tol
    return fixed


def _capsules(robot: Robot, q: np.ndarray) -> list[coal.Capsule]:
    """coal capsules of a robot's collision capsules (their lengths are rigid)."""
    caps = robot.capsules(q)
    return [
        coal.Capsule(float(r), float(np.linalg.norm(c[1] - c[0])))
        for c, r in zip(caps, robot.capsule_radii, strict=True)
    ]


def _distance_view(results: Any, n: int) -> np.ndarray | None:
    """A read-only (n,) view of ``min_distance`` in a coal ``StdVec_DistanceResult``, or None
    when the binding does not hand out the addresses it needs.

    The vector is contiguous and coal's ``DistanceResult`` holds ``min_distance`` just before
    ``normal``, whose numpy array the binding maps onto the element: the view starts 8 bytes
    before the first ``normal`` with the elements' stride. The caller checks it against the
    binding's own values before using it."""
    if n == 0:
        return None
    try:
        addresses = [results[i].normal.__array_interface__["data"][0] for i in range(n)]
    except (AttributeError, KeyError, TypeError):
        return None
    stride = addresses[1] - addresses[0] if n > 1 else 8
    if stride < 8 or any(a != addresses[0] + i * stride for i, a in enumerate(addresses)):
        return None
    memory = (ctypes.c_char * (stride * (n - 1) + 8)).from_address(addresses[0] - 8)
    view = np.ndarray((n,), dtype=np.float64, buffer=memoryview(memory), strides=(stride,))
    view.flags.writeable = False
    return view


class ClearanceJudge:
    """Exact capsule distances (coal) from the follower to every obstacle and leader capsule.

    Built once with the follower's capsule lengths and radii (rigid), the environment's
    obstacles and, optionally, the leader's capsules; each call places the coal objects and
    returns the (Kf [+1], M + Kl) surface distances [m], negative on penetration. With
    ``tool_radius`` the tool sphere (a capsule of zero length at the tool point) is an extra
    last row. Pairs in ``ignore`` ({obstacle: [capsule, ...]}) are not judged (+inf).
    ``static`` (Kf [+1], M + Kl) marks the pairs whose distance cannot change (a capsule
    fixed to the base and a static obstacle: a base column standing on its floor); they are
    measured once, when the judge is built (the follower at ``q0``).
    Superellipsoids and intersections are judged on conservative polytopes (lower bounds,
    within 1 mm: escort.geometry.mesh); an obstacle of several pieces is as near as its
    nearest piece. Planar shapes coal cannot represent make construction fail with a clear
    message. How a call measures, and why apart from the controller: the module docstring.
    """

    def __init__(
        self,
        follower: Robot,
        q0: np.ndarray,
        obstacles: list[Obstacle],
        leader: Robot | None,
        tool_radius: float | None = None,
        ignore: dict[int, list[int]] | None = None,
    ):
        self.caps = _capsules(follower, q0)
        self.tool_row = tool_radius is not None
        if tool_radius is not None:
            self.caps.append(coal.Capsule(float(tool_radius), 0.0))
        self.obstacles = obstacles
        self.pieces = []  # (column, geometry, R0, p0, obstacle)
        for j, o in enumerate(obstacles):
            try:
                parts = to_coal(o.shape)
            except EscortError as exc:
                raise ScenarioError(
                    f"obstacle {o.name!r}: the exact clearance needs coal shapes: {exc}"
                ) from exc
            for geom, R0, p0 in parts:
                self.pieces.append((j, geom, np.asarray(R0, float), np.asarray(p0, float), o))
        self.moving = [o.motion.moving for *_, o in self.pieces]
        self.M = len(obstacles)
        self.leader_caps = [] if leader is None else _capsules(leader, leader.home)
        self.columns = [j for j, *_ in self.pieces] + [
            self.M + k for k in range(len(self.leader_caps))
        ]
        self.n_columns = self.M + len(self.leader_caps)
        self.skip = {(k, j) for j, caps_ in (ignore or {}).items() for k in caps_}
        # pairs whose distance cannot change: a fixed capsule and a static obstacle
        self.static = np.zeros((len(self.caps), self.n_columns), dtype=bool)
        static_obstacles = [not o.motion.moving for o in obstacles]
        self.static[: follower.n_capsules, : self.M] = np.outer(
            fixed_capsules(follower), static_obstacles
        )
        self._Kf = follower.n_capsules
        self._fast = compiled.active()  # the bodies placed by one kernel (_judge_kernels)
        # coal measures a capsule against these in closed form, from its axis alone
        self._roll_free = all(isinstance(g, _ROLL_FREE) for _, g, *_ in self.pieces)
        self._build_model()
        self._build_geometry()
        self._build_buffers()
        self._measure_once(follower, q0)

    # ---- construction ----------------------------------------------------------------------

    def _build_model(self) -> None:
        """The judge's own kinematics: one free body per follower capsule, leader capsule and
        tool sphere (a spherical ZYX joint whose placement's translation a call writes: the
        capsule's midpoint), then one translation joint per moving obstacle (those that only
        translate first). Three degrees of freedom a body: pinocchio's Data grows as the
        cube of their number (1.5 MB for the flagship's 36)."""
        model = pin.Model()
        identity = pin.SE3.Identity()
        n_bodies = self._Kf + len(self.leader_caps) + self.tool_row
        self._body_joints = [
            model.addJoint(0, pin.JointModelSphericalZYX(), identity, f"body {i}")
            for i in range(n_bodies)
        ]
        moving = [j for j, o in enumerate(self.obstacles) if o.motion.moving]
        moving.sort(key=lambda j: self.obstacles[j].motion.turns)
        self._obstacle_joint = {
            j: model.addJoint(0, pin.JointModelTranslation(), identity, f"obstacle {j}")
            for j in moving
        }
        self._model, self._data = model, model.createData()
        self._q = np.zeros(model.nq)
        self._q[: 3 * n_bodies] = np.tile(_ALONG_Z, n_bodies)

    def _build_geometry(self) -> None:
        """Every capsule and piece as a geometry object: the follower's capsules, the
        leader's, the tool sphere on their bodies, the pieces of static obstacles in the
        world and those of moving ones on their translations. One collision pair per (row,
        piece column), rows major, each with coal's own request; the ignored pairs switched
        off, their distance +inf."""
        gm = pin.GeometryModel()
        body = iter(self._body_joints)

        def add(name: str, joint: int, placement: pin.SE3, geometry: object) -> int:
            return int(gm.addGeometryObject(pin.GeometryObject(name, joint, placement, geometry)))

        rows = [
            add(f"follower {k}", next(body), _ON_JOINT, c)
            for k, c in enumerate(self.caps[: self._Kf])
        ]
        leader = [
            add(f"leader {k}", next(body), _ON_JOINT, c) for k, c in enumerate(self.leader_caps)
        ]
        if self.tool_row:
            rows.append(add("tool", next(body), _ON_JOINT, self.caps[-1]))
        self._moving_pieces: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}
        pieces = []
        for i, (j, geometry, R0, p0, o) in enumerate(self.pieces):
            st = o.state(0.0)
            if self.moving[i]:  # on its obstacle's translation
                placement = pin.SE3(st.R @ R0, st.R @ p0)
                gid = add(f"piece {i}", self._obstacle_joint[j], placement, geometry)
                self._moving_pieces.setdefault(j, []).append((gid, R0, p0))
            else:
                gid = add(f"piece {i}", 0, pin.SE3(st.R @ R0, st.R @ p0 + st.x), geometry)
            pieces.append(gid)
        others = pieces + leader
        for row in rows:
            for other in others:
                gm.addCollisionPair(pin.CollisionPair(row, other))
        gd = gm.createData()
        # coal's default request, as a single query has it (pinocchio's starts GJK from the
        # pair's previous result, which moves curved shapes' distances by up to 1e-6 m)
        request = coal.DistanceRequest()
        request.enable_signed_distance = True
        requests = gd.distanceRequests
        for index in range(len(requests)):
            requests[index] = request
        self._geometry_model, self._geometry_data = gm, gd
        judged = np.ones((len(rows), len(others)), dtype=bool)
        for c, column in enumerate(self.columns):
            for k in range(len(rows)):
                judged[k, c] = (k, column) not in self.skip
        self._judged = judged
        results = gd.distanceResults
        for pair in np.flatnonzero(~judged.ravel()).tolist():
            gd.deactivateCollisionPair(pair)
            results[pair].min_distance = math.inf
        # an obstacle of several pieces: the nearest, over its run of piece columns
        self._starts = None
        if len(others) != self.n_columns:
            self._starts = np.array([self.columns.index(c) for c in range(self.n_columns)])

    def _build_buffers(self) -> None:
        """What a call writes: the segments of the bodies whose axes it turns (a row stays as
        it was last written: the leader's at the origin along z before the first), their
        joint angles in the configuration and their midpoints in the joints' placements,
        straight into ``Model.jointPlacements``; the moving obstacles' positions."""
        Kf, Kl = self._Kf, len(self.leader_caps)
        n_axes = Kf + Kl  # the tool sphere's body, last, keeps its angles
        placements = _placement_view(self._model.jointPlacements, self._model.njoints)
        self._placements_in_place = placements is not None
        # without a view onto jointPlacements: a buffer of the same layout, copied joint by joint
        self._placements = (
            placements if placements is not None else np.zeros((self._model.njoints, 12))
        )
        first = self._body_joints[0] if self._body_joints else 0
        self._midpoints = self._placements[first : first + n_axes, 9:12]
        self._tool_translation = self._placements[first + n_axes, 9:12] if self.tool_row else None
        self._segments = np.zeros((n_axes, 2, 3))
        self._segments[:, :, 2] = (-0.5, 0.5)
        self._segments_flat = self._segments.reshape(n_axes, 6)
        self._follower_rows = self._segments[:Kf]
        self._leader_rows = self._segments[Kf:] if Kl else None
        self._mid_axis = np.zeros((n_axes, 6))  # midpoint, ux, uy, -uz
        self._ux, self._uy, self._minus_uz = (self._mid_axis[:, i] for i in (3, 4, 5))
        # the joint angles (azimuth, pitch = tilt - pi / 2, spin), in place in q
        angles = self._q[: 3 * n_axes].reshape(n_axes, 3)
        self._azimuth, self._pitch, self._spin = angles[:, 0], angles[:, 1], angles[:, 2]
        self._horizontal = np.zeros(n_axes)
        self._down = np.zeros(n_axes, dtype=bool)
        lengths = np.array([c.halfLength for c in self.caps[:Kf] + self.leader_caps])
        points = np.flatnonzero(lengths < 1e-12)  # no axis to turn onto: along z
        self._points = points if points.size else None
        self._point_mask = lengths < 1e-12
        self._angles = angles
        # moving obstacles: those that only translate by their position alone, in one slice
        # of q; those that turn by their state, their pieces placed again when they turn
        self._positions: list[Callable[[float], tuple[float, float, float]]] = []
        self._turning: list[list] = []  # [motion, position in q, its pieces, last rotation]
        start = 3 * len(self._body_joints)
        for j in self._obstacle_joint:
            motion = self.obstacles[j].motion
            st = motion.state(0.0)
            position = self._q[start : start + 3]
            position[:] = st.x
            if motion.turns:
                self._turning.append([motion, position, self._moving_pieces[j], st.R])
            else:
                self._positions.append(motion.position)
            start += 3
        first_obstacle = 3 * len(self._body_joints)
        self._translating = self._q[first_obstacle : first_obstacle + 3 * len(self._positions)]
        self._moving_obstacles = bool(self._obstacle_joint)

    def _measure_once(self, follower: Robot, q0: np.ndarray) -> None:
        """Measure every judged pair with the follower at ``q0`` (the static pairs for good),
        check the view onto coal's results against the binding's values, then switch the
        static pairs off."""
        self._follower_rows[...] = follower.capsules(q0)
        self._place_bodies()
        self._flush_placements()
        gm, gd = self._geometry_model, self._geometry_data
        pin.computeDistances(self._model, self._data, gm, gd, self._q)
        n_rows, n_cols = self._judged.shape
        self._results = gd.distanceResults
        expected = self._read_one_by_one()
        self._view = None
        view = _distance_view(self._results, n_rows * n_cols)
        if view is not None:
            stride = view.strides[0]
            grid = np.lib.stride_tricks.as_strided(
                view, shape=(n_rows, n_cols), strides=(n_cols * stride, stride), writeable=False
            )
            if np.array_equal(grid, expected, equal_nan=True):
                self._view = grid
        static = self.static[:, self.columns] & self._judged
        for pair in np.flatnonzero(static.ravel()).tolist():
            gd.deactivateCollisionPair(pair)

    @property
    def fast_readout(self) -> bool:
        """Whether the distances are read as one numpy view onto coal's results (else one by
        one through the binding)."""
        return self._view is not None

    # ---- a step ----------------------------------------------------------------------------

    def _place_bodies(self) -> None:
        """The bodies' midpoints and joint angles from their segments: midpoints and axes in
        one product, then the angles, in place. The frame is :func:`place_capsule`'s
        (:func:`~escort.spatial.frame_with_z`, Duff et al.'s basis: Rz(az) Ry(tilt) Rz(-az)
        for an axis up, Rz(az) Ry(tilt) Rz(az - pi) down): the same roll of the capsule
        about its axis, so that coal's iterative pairs (GJK/EPA, converged to 1e-6) take
        the path they took pair by pair. Against the shapes coal measures in closed form
        the roll changes nothing, and is left as it was."""
        if self._fast:
            kernels.place_bodies(
                self._segments, self._point_mask, self._roll_free, self._midpoints, self._angles
            )
            return
        mid_axis = self._mid_axis
        np.dot(self._segments_flat, _MID_AXIS, out=mid_axis)
        if self._points is not None:
            mid_axis[self._points, 3:] = (0.0, 0.0, -1.0)
        self._midpoints[...] = mid_axis[:, :3]
        np.hypot(self._ux, self._uy, out=self._horizontal)
        np.arctan2(self._uy, self._ux, out=self._azimuth)
        np.arctan2(self._minus_uz, self._horizontal, out=self._pitch)  # tilt - pi / 2
        if self._roll_free:
            return
        np.negative(self._azimuth, out=self._spin)
        np.greater(self._minus_uz, 0.0, out=self._down)
        np.subtract(self._azimuth, math.pi, out=self._spin, where=self._down)

    def _flush_placements(self) -> None:
        """Without a view onto ``Model.jointPlacements``: the bodies' midpoints, joint by
        joint."""
        if self._placements_in_place:
            return
        placements = self._model.jointPlacements
        for joint in self._body_joints:
            placements[joint] = pin.SE3(np.eye(3), self._placements[joint, 9:12].copy())

    def _read_one_by_one(self) -> np.ndarray:
        """The pairs' distances through the binding, element by element (about 0.3 us each)."""
        values = np.array([r.min_distance for r in self._results], dtype=float)
        return values.reshape(self._judged.shape)

    def __call__(
        self,
        t: float,
        segments: np.ndarray,
        leader_segments: np.ndarray | None = None,
        tool_point: np.ndarray | None = None,
    ) -> np.ndarray:
        """(K [+1], M + Kl) exact distances [m] at time ``t`` [s] for the follower's capsule
        ``segments`` (K, 2, 3), the leader's (Kl, 2, 3) and the ``tool_point`` (3,).
        Without ``leader_segments`` the leader's capsules stay where they were last placed
        (at the world origin, along z, before the first)."""
        self._follower_rows[...] = segments
        if self._tool_translation is not None:
            if tool_point is None:
                raise ValueError("ClearanceJudge: this judge has a tool row; pass tool_point")
            self._tool_translation[...] = tool_point
        if leader_segments is not None and self._leader_rows is not None:
            self._leader_rows[...] = leader_segments
        self._place_bodies()
        if self._moving_obstacles:
            t = as_time(t, "ClearanceJudge: t")
            if self._positions:
                positions: tuple[float, ...] = ()
                for position in self._positions:
                    positions += position(t)
                self._translating[:] = positions
            for entry in self._turning:
                st = entry[0].state(t)
                entry[1][:] = st.x
                if st.R is not entry[3]:  # a motion hands back the same rotation while it stays
                    entry[3] = st.R
                    objects = self._geometry_model.geometryObjects
                    for gid, R0, p0 in entry[2]:
                        objects[gid].placement = pin.SE3(st.R @ R0, st.R @ p0)
        if not self._placements_in_place:
            self._flush_placements()
        pin.computeDistances(
            self._model, self._data, self._geometry_model, self._geometry_data, self._q
        )
        values = self._view if self._view is not None else self._read_one_by_one()
        if self._starts is None:
            return values.copy()
        return np.minimum.reduceat(values, self._starts, axis=1)
