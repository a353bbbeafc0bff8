"""The follower's camera and its line of sight to the leader's tool, measured exactly (coal).

The thesis's camera platform must "ensure a clear view of the robot operation"; this module
measures whether it does. A :class:`Camera` is a frame fixed to the follower's tool frame
(``mount``), whose z axis is the optical axis and whose x axis is the image's horizontal
axis, with horizontal and vertical fields of view and a near and far range. A
:class:`Target` is a point the operator must see: the leader's tool point by default, a
point fixed to any frame of the leader, or a point fixed in the world (a workpiece).

**The sight segment** of a target runs from the camera's origin c to the target point p. Its
two ends are not part of it: the first ``camera_margin`` metres (the camera's own mount,
inside the follower's flange capsule) and the last ``target_margin`` metres (the target's
own end: the tool point sits on the leader's flange capsule) are left out, and what remains,
from c + camera_margin u to p - target_margin u with u = (p - c) / |p - c|, is a coal
capsule of radius 0. Every other body counts, whole: each environment obstacle, each leader
capsule (the flange capsule too, so that a tool seen from behind its own wrist is occluded)
and each follower capsule. A target closer to the camera than the two margins together
leaves nothing to occlude (clearance +inf).

:class:`SightLines` puts the sight segments, the obstacles' coal pieces and both robots'
capsules in one ``pinocchio.GeometryModel`` over a model of both robots (as
:class:`~escort.sensing.coal_pairs.CoalPairs`), so that one forward kinematics and one
``computeDistances`` measure every pair in C++ each step. Its :class:`Sight` holds, per
target: the clearance to every body [m] (negative where the segment passes through one,
coal's penetration depth), whether it is clear (every clearance > 0), whether the target
is in view (inside the field of view and the range), the view angle and distance; and,
with a ``reference`` camera pose, whether the nominal viewpoint was feasible (its own sight
segments clear of every obstacle and leader capsule, its camera point outside them). For
the control term (:mod:`escort.control.clear_view`) it reads back the witness points of
the pairs within ``reach`` (:class:`SightContacts`).

Sign conventions as :mod:`escort.sensing.contacts`: normals are unit vectors from the other
body to the sight segment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from escort.errors import EscortError, ScenarioError
from escort.geometry import Obstacle
from escort.geometry.exact import to_coal
from escort.robots.model import Robot
from escort.sensing.coal_pairs import prefixed_copy, segment_frame
from escort.spatial import MovingFrame, frame_with_z

__all__ = ["Camera", "Sight", "SightContacts", "SightLines", "Target"]


class Target(NamedTuple):
    """A point the camera must see: ``offset`` (3,) [m] in the axes of ``frame``: ``"tool"``
    (the leader's tool frame), ``"world"``, or the name of a frame of the leader's model
    (the KR16's are ``A1``...``A6``, ``flange``; an unknown name is refused with the list)."""

    frame: str = "tool"
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


class Camera:
    """A camera fixed to the follower's tool frame.

    ``mount`` (4, 4) the camera frame in the tool frame (z the optical axis, x the image's
    horizontal axis); ``horizontal_fov``, ``vertical_fov`` [rad] the full angles of the
    field of view; ``near``, ``far`` [m] the range of depths (along the optical axis) it
    sees; ``camera_margin``, ``target_margin`` [m] the ends of each sight segment left out
    (module docstring).
    """

    def __init__(
        self,
        mount: np.ndarray | None = None,
        *,
        horizontal_fov: float = np.deg2rad(60.0),
        vertical_fov: float = np.deg2rad(45.0),
        near: float = 0.05,
        far: float = 3.0,
        camera_margin: float = 0.02,
        target_margin: float = 0.02,
    ) -> None:
        self.mount = np.eye(4) if mount is None else np.asarray(mount, dtype=float)
        for name, value, hi in (
            ("horizontal_fov", horizontal_fov, np.pi),
            ("vertical_fov", vertical_fov, np.pi),
        ):
            if not 0.0 < value < hi:
                raise EscortError(f"camera: {name} must be in (0, 180) degrees, got {value}")
        if not 0.0 <= near < far:
            raise EscortError(f"camera: need 0 <= near < far, got near {near}, far {far}")
        if camera_margin < 0.0 or target_margin < 0.0:
            raise EscortError("camera: camera_margin and target_margin must be >= 0")
        self.horizontal_fov, self.vertical_fov = float(horizontal_fov), float(vertical_fov)
        self.near, self.far = float(near), float(far)
        self.camera_margin, self.target_margin = float(camera_margin), float(target_margin)
        self._tan_h = float(np.tan(0.5 * self.horizontal_fov))
        self._tan_v = float(np.tan(0.5 * self.vertical_fov))

    def pose(self, T_tool: np.ndarray) -> np.ndarray:
        """World pose (4, 4) of the camera frame for the follower's tool pose ``T_tool``."""
        return T_tool @ self.mount

    def view(
        self, T_camera: np.ndarray, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(view angle [rad], view distance [m], in view (bool)), each (N,), of world points
        (N, 3) seen from the camera pose (4, 4): the angle between the optical axis and the
        ray to the point, its length, and whether the point is inside the frustum (both
        half-angles within the field of view and its depth in [near, far])."""
        local = ((points - T_camera[:3, 3]) @ T_camera[:3, :3]).tolist()  # camera axes
        N = len(local)
        angle, distance = np.empty(N), np.empty(N)
        in_view = np.empty(N, dtype=bool)
        for i, (x, y, z) in enumerate(local):  # a few targets: plain floats
            r = math.sqrt(x * x + y * y + z * z)
            distance[i] = r
            angle[i] = math.acos(max(-1.0, min(1.0, z / r))) if r > 0.0 else 0.0
            in_view[i] = (
                self.near <= z <= self.far
                and abs(x) <= self._tan_h * z
                and abs(y) <= self._tan_v * z
            )
        return angle, distance, in_view

    def frustum(self, T_camera: np.ndarray, depth: float) -> np.ndarray:
        """(5, 3) world points: the camera origin and the four corners of the field of view
        at ``depth`` [m] along the optical axis (x right, y down order: ++, -+, --, +-)."""
        R, c = T_camera[:3, :3], T_camera[:3, 3]
        x, y = self._tan_h * depth, self._tan_v * depth
        corners = np.array([[x, y, depth], [-x, y, depth], [-x, -y, depth], [x, -y, depth]])
        return np.vstack([c, c + corners @ R.T])


class SightContacts(NamedTuple):
    """The sight pairs within reach (P of them), for the control term.

    ``target`` (P,) the target's index; ``column`` (P,) the body (obstacles, then leader
    capsules, then follower capsules); ``distance`` (P,) [m]; ``point`` (P, 3) [m] the
    witness on the sight segment; ``other_point`` (P, 3) [m] the witness on the body;
    ``normal`` (P, 3) unit, from the body to the segment; ``lam`` (P,) the witness's place
    on the whole camera-to-target segment (0 at the camera, 1 at the target);
    ``target_end`` (P,) bool: the witness is the segment's end at the target; ``capsule``
    (P,) the follower capsule of the column (-1 for obstacles and leader capsules);
    ``other_velocity`` (P, 3) [m/s] the velocity of the body's witness (zero for static
    obstacles and the follower's own capsules).
    """

    target: np.ndarray
    column: np.ndarray
    distance: np.ndarray
    point: np.ndarray
    other_point: np.ndarray
    normal: np.ndarray
    lam: np.ndarray
    target_end: np.ndarray
    capsule: np.ndarray
    other_velocity: np.ndarray


class Sight(NamedTuple):
    """What the camera saw at one instant (Nt targets, C = M + Kl + Kf bodies).

    ``camera`` (4, 4) the camera's world pose; ``targets`` (Nt, 3) [m]; ``clearance``
    (Nt, C) [m] from each sight segment to each body (+inf where nothing is left to
    occlude); ``clear`` (Nt,) bool; ``view_angle`` (Nt,) [rad]; ``view_distance`` (Nt,) [m];
    ``in_view`` (Nt,) bool; ``reference_feasible``: the nominal viewpoint saw every target
    clear and stood outside every obstacle and leader capsule (None: not measured);
    ``contacts`` the pairs within reach (None: not read back).
    """

    camera: np.ndarray
    targets: np.ndarray
    clearance: np.ndarray
    clear: np.ndarray
    view_angle: np.ndarray
    view_distance: np.ndarray
    in_view: np.ndarray
    reference_feasible: bool | None
    contacts: SightContacts | None

    @property
    def all_clear(self) -> bool:
        """Every target's sight line is clear."""
        return bool(self.clear.all())

    @property
    def all_in_view(self) -> bool:
        """Every target is in the field of view."""
        return bool(self.in_view.all())


class SightLines:
    """Exact line-of-sight measurement of the follower's camera (module docstring).

    ``camera`` the :class:`Camera`; ``targets`` the :class:`Target` list; ``follower`` and
    ``leader`` (None: no leader, then every target must be a world point) the robots;
    ``obstacles`` the environment (coal shapes only); ``reference`` also measure the
    nominal viewpoint's feasibility when :meth:`measure` gets a reference pose.

    Left out of every target's pairs: the follower capsules carried by the joint that
    carries the tool frame (the camera's mount: the KR16's flange capsule); left out of a
    target's pairs: the leader capsules carried by the joint that carries the target's
    frame (the target's own end: the leader's flange capsule for its tool point). Their
    clearances are +inf.
    """

    def __init__(
        self,
        camera: Camera,
        targets: Sequence[Target],
        follower: Robot,
        leader: Robot | None,
        obstacles: Sequence[Obstacle],
        *,
        reference: bool = True,
    ) -> None:
        if follower.planar:
            raise ScenarioError("camera: a line of sight needs a 3-D follower")
        if not targets:
            raise ScenarioError("camera: needs at least one target")
        self.camera = camera
        self.follower, self.leader = follower, leader
        self.nq_f = follower.nq
        model = follower.model
        leader_offset = self._leader_offset = model.njoints - 1
        if leader is not None:
            model = pin.appendModel(
                model, prefixed_copy(leader.model, "leader/"), 0, pin.SE3.Identity()
            )
        self.model, self.data = model, model.createData()
        self.q = np.zeros(model.nq)
        self.gm = pin.GeometryModel()
        self.Nt = len(targets)
        self._offsets = [tuple(float(v) for v in t.offset) for t in targets]
        self._frames = [self._target_frame(i, t) for i, t in enumerate(targets)]
        # columns: the M obstacles, the Kl leader capsules, the Kf follower capsules
        self.M = len(obstacles)
        self.Kl = 0 if leader is None else leader.n_capsules
        self.Kf = follower.n_capsules
        self.n_columns = self.M + self.Kl + self.Kf
        #: (Nt, C) bool: the pairs left out (the camera's mount, each target's own end)
        self.left_out = self._left_out(targets)
        bodies = self._add_bodies(obstacles, leader_offset)
        self.segments = [coal.Capsule(0.0, 0.0) for _ in range(self.Nt)]
        self.segment_ids = [
            self._add(f"sight.{i}", 0, pin.SE3.Identity(), s) for i, s in enumerate(self.segments)
        ]
        self._add_sight_pairs(bodies)
        self.reference = bool(reference)
        self.reference_segments: list[coal.Capsule] = []
        self.reference_ids: list[int] = []
        if self.reference:
            self._add_reference_pairs(bodies)
        self.gd = pin.GeometryData(self.gm)
        for request in self.gd.distanceRequests:
            request.enable_signed_distance = True
        self._results = list(self.gd.distanceResults)
        self._d = np.full(len(self._results) + 1, np.inf)  # the last: the +inf slot
        self._empty = [False] * self.Nt  # targets with nothing left to occlude
        self._ends = np.zeros((self.Nt, 2, 3))  # the measured segments' end points
        self._lengths = np.zeros(self.Nt)  # |p - c| [m]
        self._camera_point = np.zeros(3)

    # ---- construction -----------------------------------------------------------------------

    def _left_out(self, targets: Sequence[Target]) -> np.ndarray:
        """(Nt, C) bool: the follower capsules on the tool frame's joint (the camera's mount)
        and, per target, the leader capsules on its frame's joint (its own end)."""
        out = np.zeros((self.Nt, self.n_columns), dtype=bool)
        follower, leader = self.follower, self.leader
        tool_joint = follower.model.frames[follower.ee_frame].parentJoint
        out[:, self.M + self.Kl :] = follower.capsule_joints == tool_joint
        if leader is not None:
            for i, t in enumerate(targets):
                if t.frame != "world":
                    joint = leader.model.frames[self._leader_frame(t)].parentJoint
                    out[i, self.M : self.M + self.Kl] = leader.capsule_joints == joint
        return out

    def _add_bodies(
        self, obstacles: Sequence[Obstacle], leader_offset: int
    ) -> list[tuple[int, int]]:
        """Every body's geometry: (geometry id, column) of the obstacles' coal pieces, the
        leader's capsules (on its joints, after the follower's) and the follower's."""
        bodies: list[tuple[int, int]] = []
        self._moving: list[tuple[int, np.ndarray, np.ndarray, Obstacle]] = []
        self._moving_columns: dict[int, Obstacle] = {}
        self._states: dict[int, MovingFrame] = {}  # this instant's moving obstacle states
        for j, obstacle in enumerate(obstacles):
            bodies.extend((g, j) for g in self._add_obstacle(j, obstacle))
        robots = [] if self.leader is None else [("leader", self.leader, leader_offset, self.M)]
        robots.append(("follower", self.follower, 0, self.M + self.Kl))
        for name, robot, offset, first in robots:
            for k in range(robot.n_capsules):
                g = self._add_capsule(
                    f"{name}.{robot.capsule_names[k]}",
                    offset + int(robot.capsule_joints[k]),
                    robot.capsule_local_segments[k],
                    float(robot.capsule_radii[k]),
                )
                bodies.append((g, first + k))
        return bodies

    def _add_sight_pairs(self, bodies: list[tuple[int, int]]) -> None:
        """The pairs (sight segment, body) but those left out, and the gather table that
        takes their distances to the (Nt, C) clearance (the nearest piece per body)."""
        pair_target, pair_column = [], []
        for i, s in enumerate(self.segment_ids):
            for g, column in bodies:
                if not self.left_out[i, column]:
                    self.gm.addCollisionPair(pin.CollisionPair(s, g))
                    pair_target.append(i)
                    pair_column.append(column)
        self.n_sight_pairs = len(pair_target)
        self.pair_target = np.array(pair_target, dtype=int)
        self.pair_column = np.array(pair_column, dtype=int)
        # clearance[i, c] = min over d[gather[i * C + c]] (index -1: the +inf slot)
        slots: list[list[int]] = [[] for _ in range(self.Nt * self.n_columns)]
        for k, (i, column) in enumerate(zip(pair_target, pair_column, strict=True)):
            slots[i * self.n_columns + column].append(k)
        width = max(1, max(len(x) for x in slots))
        self._gather = np.full((len(slots), width), -1, dtype=int)
        for row, ks in enumerate(slots):
            self._gather[row, : len(ks)] = ks

    def _add_reference_pairs(self, bodies: list[tuple[int, int]]) -> None:
        """The reference viewpoint's segments (one per target) and camera point (a segment
        of length 0) against every obstacle and leader capsule."""
        others = [(g, c) for g, c in bodies if c < self.M + self.Kl]
        self.reference_segments = [coal.Capsule(0.0, 0.0) for _ in range(self.Nt + 1)]
        self.reference_ids = [
            self._add(f"reference.{i}", 0, pin.SE3.Identity(), s)
            for i, s in enumerate(self.reference_segments)
        ]
        for i, s in enumerate(self.reference_ids):
            for g, column in others:
                if i == self.Nt or not self.left_out[i, column]:
                    self.gm.addCollisionPair(pin.CollisionPair(s, g))

    def _leader_frame(self, target: Target) -> int:
        """The target's frame id in the leader's model (tool: its end-effector frame)."""
        assert self.leader is not None
        if target.frame == "tool":
            return int(self.leader.ee_frame)
        return int(self.leader.model.getFrameId(target.frame))

    def _target_frame(self, i: int, target: Target) -> int | None:
        """The target's frame id in the model of both robots (None: a world point)."""
        if target.frame == "world":
            return None
        if self.leader is None:
            raise ScenarioError(
                f"camera.targets[{i}]: frame {target.frame!r} needs a leader; a scenario "
                "without one can only look at world points (frame = 'world')"
            )
        if target.frame != "tool" and (
            target.frame == "universe" or not self.leader.model.existFrame(target.frame)
        ):
            known = ", ".join(f.name for f in self.leader.model.frames if f.name != "universe")
            raise ScenarioError(
                f"camera.targets[{i}]: the leader has no frame {target.frame!r} "
                f"('tool', 'world' or one of: {known})"
            )
        name = self.leader.model.frames[self._leader_frame(target)].name
        return int(self.model.getFrameId("leader/" + name))

    def _add(self, name: str, joint: int, placement: pin.SE3, geometry: object) -> int:
        return int(self.gm.addGeometryObject(pin.GeometryObject(name, joint, placement, geometry)))

    def _add_capsule(self, name: str, joint: int, local: np.ndarray, radius: float) -> int:
        frame, length = segment_frame(local[0], local[1])
        return self._add(name, joint, frame, coal.Capsule(radius, length))

    def _add_obstacle(self, j: int, obstacle: Obstacle) -> list[int]:
        try:
            parts = to_coal(obstacle.shape)
        except EscortError as exc:
            raise ScenarioError(
                f"obstacle {obstacle.name!r}: the line of sight needs coal shapes: {exc}"
            ) from exc
        state = obstacle.state(0.0)
        ids = []
        for geometry, R0, p0 in parts:
            R0, p0 = np.asarray(R0, float), np.asarray(p0, float)
            g = self._add(
                f"obstacle.{j}", 0, pin.SE3(state.R @ R0, state.R @ p0 + state.x), geometry
            )
            if obstacle.motion.moving:
                self._moving.append((g, R0, p0, obstacle))
                self._moving_columns[j] = obstacle
            ids.append(g)
        return ids

    # ---- one instant ------------------------------------------------------------------------

    def _place(self, g: int, capsule: coal.Capsule, a: list[float], b: list[float]) -> float:
        """Put the segment a -> b (plain floats) into geometry ``g``; its length [m]."""
        ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        length = math.sqrt(ux * ux + uy * uy + uz * uz)
        z = (ux / length, uy / length, uz / length) if length > 1e-12 else (0.0, 0.0, 1.0)
        capsule.halfLength = 0.5 * length
        middle = np.array([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])])
        self.gm.geometryObjects[g].placement = pin.SE3(frame_with_z(z), middle)
        return length

    def _trimmed(self, c: list[float], p: list[float]) -> tuple[list[float], list[float], float]:
        """The measured part of the segment c -> p (plain floats; module docstring) and
        |p - c| [m]; a point between them when the margins leave nothing."""
        gx, gy, gz = p[0] - c[0], p[1] - c[1], p[2] - c[2]
        length = math.sqrt(gx * gx + gy * gy + gz * gz)
        cm, tm = self.camera.camera_margin, self.camera.target_margin
        if length <= cm + tm:
            s = cm / (cm + tm) if cm + tm > 0.0 else 0.5
            mid = [c[0] + s * gx, c[1] + s * gy, c[2] + s * gz]
            return mid, mid, length
        a, b = cm / length, 1.0 - tm / length
        return (
            [c[0] + a * gx, c[1] + a * gy, c[2] + a * gz],
            [c[0] + b * gx, c[1] + b * gy, c[2] + b * gz],
            length,
        )

    def _targets(self) -> np.ndarray:
        """(Nt, 3) world target points from the last forward kinematics."""
        out = np.empty((self.Nt, 3))
        for i, frame in enumerate(self._frames):
            if frame is None:
                out[i] = self._offsets[i]
            else:
                M = self.data.oMf[frame]
                out[i] = M.act(np.array(self._offsets[i]))
        return out

    def measure(
        self,
        t: float,
        T_tool: np.ndarray,
        q_follower: np.ndarray,
        q_leader: np.ndarray | None,
        T_reference: np.ndarray | None = None,
        reach: float = 0.0,
        leader_velocities: np.ndarray | None = None,
    ) -> Sight:
        """The :class:`Sight` at time ``t`` [s] for the follower's tool pose ``T_tool`` (its
        configuration ``q_follower``) and the leader's ``q_leader``; ``T_reference`` the
        follower's reference tool pose (its viewpoint's feasibility is measured);
        ``reach`` [m]: pairs this close have their witnesses read back (0: none), with the
        velocities of the bodies' witnesses (the leader's from ``leader_velocities``
        (Kl, 2, 3) [m/s], its capsules' end-point velocities; zero if None)."""
        self.q[: self.nq_f] = q_follower
        if q_leader is not None:
            self.q[self.nq_f :] = q_leader
        pin.forwardKinematics(self.model, self.data, self.q)
        for frame in self._frames:
            if frame is not None:
                pin.updateFramePlacement(self.model, self.data, frame)
        targets = self._targets()
        target_list = targets.tolist()
        T_camera = T_tool @ self.camera.mount
        c = T_camera[:3, 3].tolist()
        self._camera_point = T_camera[:3, 3]
        gap = self.camera.camera_margin + self.camera.target_margin
        for i in range(self.Nt):
            a, b, length = self._trimmed(c, target_list[i])
            self._empty[i] = length <= gap
            self._ends[i] = (a, b)
            self._lengths[i] = length
            self._place(self.segment_ids[i], self.segments[i], a, b)
        measure_reference = self.reference and T_reference is not None
        if measure_reference:
            assert T_reference is not None
            c_ref = (T_reference @ self.camera.mount)[:3, 3].tolist()
            for i in range(self.Nt):
                a, b, _ = self._trimmed(c_ref, target_list[i])
                self._place(self.reference_ids[i], self.reference_segments[i], a, b)
            self._place(self.reference_ids[-1], self.reference_segments[-1], c_ref, c_ref)
        states = self._states
        states.clear()
        for g, R0, p0, obstacle in self._moving:
            state = states.get(id(obstacle))
            if state is None:
                state = states[id(obstacle)] = obstacle.state(t)
            self.gm.geometryObjects[g].placement = pin.SE3(state.R @ R0, state.R @ p0 + state.x)
        pin.updateGeometryPlacements(self.model, self.data, self.gm, self.gd)
        pin.computeDistances(self.gm, self.gd)
        n = len(self._results) if measure_reference else self.n_sight_pairs
        d = self._d
        d[:n] = [result.min_distance for result in self._results[:n]]
        clearance = d[self._gather].min(axis=1).reshape(self.Nt, self.n_columns)
        if any(self._empty):
            clearance[np.array(self._empty)] = np.inf
        clear = np.all(clearance > 0.0, axis=1)
        angle, distance, in_view = self.camera.view(T_camera, targets)
        feasible = bool(np.all(d[self.n_sight_pairs : n] > 0.0)) if measure_reference else None
        contacts = self._contacts(reach, leader_velocities) if reach > 0.0 else None
        return Sight(
            T_camera, targets, clearance, clear, angle, distance, in_view, feasible, contacts
        )

    def _contacts(self, reach: float, leader_velocities: np.ndarray | None) -> SightContacts:
        """The sight pairs within ``reach`` [m], the nearest piece per target and column,
        with the velocities of the bodies' witness points."""
        d = self._d
        best: dict[tuple[int, int], int] = {}
        for k in np.flatnonzero(d[: self.n_sight_pairs] <= reach).tolist():
            i, column = int(self.pair_target[k]), int(self.pair_column[k])
            if self._empty[i]:
                continue
            if (i, column) not in best or d[k] < d[best[(i, column)]]:
                best[(i, column)] = k
        keys = sorted(best)
        P = len(keys)
        out = SightContacts(
            np.array([i for i, _ in keys], dtype=int),
            np.array([c for _, c in keys], dtype=int),
            np.empty(P),
            np.empty((P, 3)),
            np.empty((P, 3)),
            np.empty((P, 3)),
            np.empty(P),
            np.zeros(P, dtype=bool),
            np.full(P, -1, dtype=int),
            np.zeros((P, 3)),
        )
        c = self._camera_point.tolist()
        first_follower = self.M + self.Kl
        for row, (i, column) in enumerate(keys):  # a handful of pairs: plain floats
            result = self._results[best[(i, column)]]
            dist = float(d[best[(i, column)]])
            p1, p2 = result.getNearestPoint1().tolist(), result.getNearestPoint2().tolist()
            g = [p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]]
            norm = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
            if dist > 1e-9 and norm > 1e-12:  # separated: the witness difference
                n = [g[0] / norm, g[1] / norm, g[2] / norm]
            else:  # touching or through: coal's normal, from the segment to the body
                n = (-result.normal).tolist()
            a, b = self._ends[i].tolist()
            L = float(self._lengths[i])
            u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]]
            ul = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
            along = sum((p1[j] - c[j]) * u[j] for j in range(3)) / max(ul, 1e-300)
            end = math.dist(p1, b)
            out.distance[row] = dist
            out.point[row] = p1
            out.other_point[row] = p2
            out.normal[row] = n
            out.lam[row] = min(1.0, max(0.0, along / L))
            out.target_end[row] = end <= 1e-7
            if column >= first_follower:
                out.capsule[row] = column - first_follower
            elif column >= self.M and leader_velocities is not None and self.leader is not None:
                k = column - self.M
                out.other_velocity[row] = _axis_velocity(
                    self._leader_segments(k), leader_velocities[k], p2, n, self.leader, k
                )
            elif column in self._moving_columns:
                state = self._states[id(self._moving_columns[column])]
                out.other_velocity[row] = state.v + np.cross(state.omega, np.array(p2) - state.x)
        return out

    def _leader_segments(self, k: int) -> np.ndarray:
        """(2, 3) [m] the leader capsule k's axis end points from the last kinematics."""
        leader = self.leader
        assert leader is not None
        M = self.data.oMi[self._leader_offset + int(leader.capsule_joints[k])]
        return leader.capsule_local_segments[k] @ M.rotation.T + M.translation


def _axis_velocity(
    segment: np.ndarray,
    velocities: np.ndarray,
    surface_point: list[float],
    normal_to_segment: list[float],
    robot: Robot,
    k: int,
) -> np.ndarray:
    """Velocity [m/s] of the point of capsule k's axis under its witness ``surface_point``
    (the surface point moved by the radius along the normal into the capsule), from the
    axis end-point velocities (2, 3)."""
    r = float(robot.capsule_radii[k])
    axis_point = np.array(surface_point) - r * np.array(normal_to_segment)
    a, u = segment[0], segment[1] - segment[0]
    uu = float(u @ u)
    s = 0.0 if uu <= 1e-24 else min(1.0, max(0.0, float((axis_point - a) @ u) / uu))
    return velocities[0] + s * (velocities[1] - velocities[0])
