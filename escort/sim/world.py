"""The obstacles of a run and how the follower measures them each control step.

:class:`World` owns the scene: the environment's obstacles (shapes and motions from the
scenario), the leader's capsules as moving obstacles (when ``leader_links``), the distance
estimator the controller reads (or coal, ``backend = "exact"``), the follower's
self-collision pairs, and the exact clearance judge.

Each step, :meth:`World.sense` turns the follower's (and leader's) :class:`Kinematics` into
the avoidance layer's :class:`~escort.control.avoidance.Contacts`:

- **end effector only**: one body, a sphere of radius ``ee_radius`` at the tool point
  (default: the radius of the follower's last capsule), against every obstacle;
- **whole robot**: every follower capsule against every obstacle; plus, with
  ``self_collision``, the robot's non-adjacent capsule pairs (closed-form segment distances,
  two contacts per pair with opposite normals, 6.11).

:class:`ClearanceJudge` measures, with coal and independently of the estimator, the exact
distance between every follower capsule and every obstacle and leader capsule: the
``clearance`` of the log and the ``min_clearance_m`` / ``collision_steps`` of the summary.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import coal
import numpy as np

from escort.control.avoidance import Contacts
from escort.errors import EscortError, ScenarioError
from escort.geometry import MOTIONS, SHAPES, DistanceEstimator, Obstacle
from escort.geometry.exact import to_coal
from escort.geometry.motion import LinkMotion
from escort.geometry.shapes import Capsule
from escort.robot.model import Kinematics, Robot

# ---- building obstacles from scenario tables --------------------------------------------------


def _degrees_to_radians(params: dict) -> dict:
    """``*_deg`` keys become their radian counterparts (DESIGN.md: the ``_deg`` suffix)."""
    out = {}
    for key, value in params.items():
        if key.endswith("_deg"):
            out[key[: -len("_deg")]] = np.deg2rad(np.asarray(value, dtype=float)).tolist()
        else:
            out[key] = value
    return out


def build_shape(spec: dict, where: str):
    """A geometry shape from a scenario table ``{kind = ..., ...parameters}``."""
    if "kind" not in spec:
        raise ScenarioError(f"{where}: missing 'kind'")
    params = dict(spec)
    kind = params.pop("kind")
    if kind not in SHAPES:
        raise ScenarioError(
            f"{where}.kind: unknown shape {kind!r} (known: {', '.join(sorted(SHAPES))})"
        )
    if kind in ("union", "intersection"):
        children = params.pop("shapes", None)
        if not isinstance(children, list) or not children or params:
            raise ScenarioError(f"{where}: a {kind} takes only 'shapes', a list of shape tables")
        return SHAPES[kind](
            *(build_shape(c, f"{where}.shapes[{i}]") for i, c in enumerate(children))
        )
    try:
        return SHAPES[kind](**_degrees_to_radians(params))
    except TypeError as exc:
        raise ScenarioError(f"{where}: {exc}") from exc
    except EscortError as exc:
        raise ScenarioError(f"{where}: {exc}") from exc


def build_motion(spec: dict, where: str):
    params = dict(spec)
    kind = params.pop("kind", "static")
    if kind not in MOTIONS or kind == "link":
        known = ", ".join(sorted(k for k in MOTIONS if k != "link"))
        raise ScenarioError(f"{where}.kind: unknown motion {kind!r} (known: {known})")
    try:
        return MOTIONS[kind](**_degrees_to_radians(params))
    except TypeError as exc:
        raise ScenarioError(f"{where}: {exc}") from exc
    except EscortError as exc:
        raise ScenarioError(f"{where}: {exc}") from exc


def build_obstacles(specs: list[Any], fail) -> list[Obstacle]:
    """Obstacles from the scenario's ``[[obstacles]]`` list; ``fail(path, msg)`` makes errors."""
    out = []
    for i, spec in enumerate(specs):
        name = spec.name or f"obstacle{i}"
        try:
            shape = build_shape(spec.shape, f"obstacles[{i}].shape")
            motion = build_motion(spec.motion, f"obstacles[{i}].motion")
        except ScenarioError as exc:
            field = "shape" if ".shape" in str(exc).split(":")[0] else "motion"
            raise fail(["obstacles", i, field], str(exc).split(": ", 1)[-1]) from exc
        out.append(Obstacle(shape, motion, name=name))
    return out


# ---- the leader's links as obstacles ------------------------------------------------------------


def _frame_along(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A pose (4, 4) centered between a and b with its z axis along b - a."""
    u = b - a
    L = float(np.linalg.norm(u))
    z = u / L if L > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - (helper @ z) * z
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = 0.5 * (a + b)
    return T


class LeaderLinks:
    """The leader's capsules as :class:`Obstacle` s whose pose follows the leader each step.

    Each is a :class:`Capsule` of the link's radius and length along the z axis of a frame
    centered on the segment, carried by a :class:`LinkMotion`. :meth:`update` sets the frames
    from the leader's snapshot: pose from the segment end points, twist from their velocities
    (the spin about the segment's own axis does not move a capsule and is left out).
    """

    def __init__(self, robot: Robot, q0: np.ndarray) -> None:
        caps = robot.capsules(q0)
        self.lengths = np.linalg.norm(caps[:, 1] - caps[:, 0], axis=1)
        self.radii = robot.capsule_radii.copy()
        self.motions = [LinkMotion() for _ in caps]
        self.obstacles = []
        for k, (L, r, motion) in enumerate(
            zip(self.lengths, self.radii, self.motions, strict=True)
        ):
            motion.set_state(_frame_along(caps[k, 0], caps[k, 1]))
            shape = Capsule((0.0, 0.0, -0.5 * L), (0.0, 0.0, 0.5 * L), float(r))
            self.obstacles.append(Obstacle(shape, motion, name=f"leader.{robot.capsule_names[k]}"))

    def update(self, kin: Kinematics) -> None:
        caps = kin.capsules
        vel = kin.capsule_velocities()
        for k, motion in enumerate(self.motions):
            a, b = caps[k]
            va, vb = vel[k]
            T = _frame_along(a, b)
            L = self.lengths[k]
            z = T[:3, 2]
            omega = np.cross(z, vb - va) / L if L > 1e-12 else np.zeros(3)
            motion.set_state(T, np.concatenate([0.5 * (va + vb), omega]))


# ---- the exact judge ---------------------------------------------------------------------


def _place_capsule(tf: coal.Transform3s, a: list[float], b: list[float]) -> None:
    """Set a coal transform centered between a and b with its z axis along b - a.

    The rotation is Duff et al.'s branch-free orthonormal basis around the unit axis (any
    frame with that z axis will do: a capsule is symmetric about it). Plain floats: a handful
    of capsules per step makes numpy's per-call cost dominate.
    """
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    L = math.sqrt(ux * ux + uy * uy + uz * uz)
    if L > 1e-12:
        zx, zy, zz = ux / L, uy / L, uz / L
    else:
        zx, zy, zz = 0.0, 0.0, 1.0
    sign = 1.0 if zz >= 0.0 else -1.0
    s = -1.0 / (sign + zz)
    m = zx * zy * s
    tf.setRotation(
        np.array(
            [
                [1.0 + sign * zx * zx * s, m, zx],
                [sign * m, sign + zy * zy * s, zy],
                [-sign * zx, -zy, zz],
            ]
        )
    )
    tf.setTranslation(np.array([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]))


class ClearanceJudge:
    """Exact capsule distances (coal) from the follower to every obstacle and leader capsule.

    Built once with the follower's capsule lengths and radii (rigid), the environment's
    obstacles and, optionally, the leader's capsules; each call places the coal objects and
    returns the (Kf, M + Kl) surface distances [m], negative on penetration. Shapes coal
    cannot represent exactly make construction fail with a clear message.
    """

    def __init__(
        self,
        follower: Robot,
        q0: np.ndarray,
        obstacles: list[Obstacle],
        leader: Robot | None,
        ee_radius: float | None = None,
        ignore: dict[int, list[int]] | None = None,
    ):
        caps = follower.capsules(q0)
        self.caps = [
            coal.Capsule(float(r), float(np.linalg.norm(c[1] - c[0])))
            for c, r in zip(caps, follower.capsule_radii, strict=True)
        ]
        # the end-effector sphere (a capsule of zero length) as an extra last row
        self.ee_row = ee_radius is not None
        if self.ee_row:
            self.caps.append(coal.Capsule(float(ee_radius), 0.0))
        self.cap_tf = [coal.Transform3s() for _ in self.caps]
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
        self.piece_tf = [coal.Transform3s() for _ in self.pieces]
        self.static = [type(o.motion).__name__ == "Static" for *_, o in self.pieces]
        for i, (_, _, R0, p0, o) in enumerate(self.pieces):
            if self.static[i]:
                st = o.state(0.0)
                self.piece_tf[i].setRotation(st.R @ R0)
                self.piece_tf[i].setTranslation(st.R @ p0 + st.p)
        self.M = len(obstacles)
        self.leader_caps = []
        if leader is not None:
            lcaps = leader.capsules(leader.home)
            self.leader_caps = [
                coal.Capsule(float(r), float(np.linalg.norm(c[1] - c[0])))
                for c, r in zip(lcaps, leader.capsule_radii, strict=True)
            ]
        self.leader_tf = [coal.Transform3s() for _ in self.leader_caps]
        self.fns = [
            [coal.ComputeDistance(cap, g) for _, g, *_ in self.pieces]
            + [coal.ComputeDistance(cap, lc) for lc in self.leader_caps]
            for cap in self.caps
        ]
        self.columns = [j for j, *_ in self.pieces] + [
            self.M + k for k in range(len(self.leader_caps))
        ]
        self.n_columns = self.M + len(self.leader_caps)
        # pairs that are not judged (capsule k may touch obstacle j): reported as +inf
        self.skip = {(k, j) for j, caps_ in (ignore or {}).items() for k in caps_}
        self.req = coal.DistanceRequest()
        self.req.enable_signed_distance = True
        self.res = coal.DistanceResult()

    @staticmethod
    def _place(tfs, segments):
        for tf, (a, b) in zip(tfs, segments.tolist(), strict=True):
            _place_capsule(tf, a, b)

    def __call__(
        self,
        t: float,
        segments: np.ndarray,
        leader_segments: np.ndarray | None = None,
        ee_point: np.ndarray | None = None,
    ):
        """(K [+1], M + Kl) exact distances; the last row is the end-effector sphere's."""
        if self.ee_row:
            segments = np.concatenate([segments, np.stack([ee_point, ee_point])[None]])
        self._place(self.cap_tf, segments)
        for i, (_, _, R0, p0, o) in enumerate(self.pieces):
            if not self.static[i]:
                st = o.state(t)
                self.piece_tf[i].setRotation(st.R @ R0)
                self.piece_tf[i].setTranslation(st.R @ p0 + st.p)
        if self.leader_caps:
            self._place(self.leader_tf, leader_segments)
        others = self.piece_tf + self.leader_tf
        out = np.full((len(self.caps), self.n_columns), math.inf)
        req, res = self.req, self.res
        cols = self.columns
        skip = self.skip
        for k, tf in enumerate(self.cap_tf):
            row = out[k]
            for fn, col, other in zip(self.fns[k], cols, others, strict=True):
                if skip and (k, col) in skip:
                    continue
                d = fn(tf, other, req, res)
                if d < row[col]:
                    row[col] = d
        return out


# ---- the world -------------------------------------------------------------------------------


class CoalMeasure:
    """The controller's distances through coal (``backend = "exact"``): every robot body
    against every environment obstacle and leader capsule, exact, with witness points and
    rates for the pairs within rho0 only (the per-pair cost of coal itself is a fraction of
    a microsecond; reading witnesses back into Python is what costs, so only near pairs pay
    it).
    """

    def __init__(self, world: World, follower: Robot, q0: np.ndarray, leader: Robot | None):
        self.world = world
        if world.whole_robot:
            caps = follower.capsules(q0)
            lengths = np.linalg.norm(caps[:, 1] - caps[:, 0], axis=1)
        else:
            lengths = np.zeros(1)
        self.bodies = [
            coal.Capsule(float(r), float(L)) for r, L in zip(world.radii, lengths, strict=True)
        ]
        self.body_tf = [coal.Transform3s() for _ in self.bodies]
        self.pieces = []  # (column, geometry, R0, p0, obstacle, static)
        for j, o in enumerate(world.environment):
            try:
                parts = to_coal(o.shape)
            except EscortError as exc:
                raise ScenarioError(
                    f"obstacle {o.name!r}: backend 'exact' needs coal shapes: {exc}"
                ) from exc
            static = type(o.motion).__name__ == "Static"
            for geom, R0, p0 in parts:
                self.pieces.append(
                    (j, geom, np.asarray(R0, float), np.asarray(p0, float), o, static)
                )
        self.piece_tf = [coal.Transform3s() for _ in self.pieces]
        for tf, (_, _, R0, p0, o, static) in zip(self.piece_tf, self.pieces, strict=True):
            if static:
                st = o.state(0.0)
                tf.setRotation(st.R @ R0)
                tf.setTranslation(st.R @ p0 + st.p)
        self.leader_geoms = []
        if world.Kl:
            lcaps = leader.capsules(leader.home)
            self.leader_geoms = [
                coal.Capsule(float(r), float(np.linalg.norm(c[1] - c[0])))
                for c, r in zip(lcaps, world.leader_radii, strict=True)
            ]
        self.leader_tf = [coal.Transform3s() for _ in self.leader_geoms]
        M = len(world.environment)
        self.columns = [j for j, *_ in self.pieces] + [M + k for k in range(world.Kl)]
        others = [g for _, g, *_ in self.pieces] + self.leader_geoms
        mask = world._mask
        self.fns = []
        for k, body in enumerate(self.bodies):
            row = []
            for col, other in zip(self.columns, others, strict=True):
                skip = mask is not None and col < M and not mask[k, col]
                row.append(None if skip else coal.ComputeDistance(body, other))
            self.fns.append(row)
        self.req = coal.DistanceRequest()
        self.req.enable_signed_distance = True
        self.res = coal.DistanceResult()

    def __call__(
        self, t, seg, vel, kin_leader, distance, rate, normal, robot_point, obstacle_point
    ):
        """Fill the (K, M + Kl) arrays for the pairs within rho0 (others stay inf / zero)."""
        world = self.world
        rho0 = world.rho0
        segs = seg.tolist()
        for tf, (a, b) in zip(self.body_tf, segs, strict=True):
            _place_capsule(tf, a, b)
        states = {}
        for tf, (j, _, R0, p0, o, static) in zip(self.piece_tf, self.pieces, strict=True):
            if not static:
                st = states[j] = o.state(t)
                tf.setRotation(st.R @ R0)
                tf.setTranslation(st.R @ p0 + st.p)
        lsegs = lvel = None
        if self.leader_geoms:
            lsegs = kin_leader.capsules
            lvel = kin_leader.capsule_velocities()
            for tf, (a, b) in zip(self.leader_tf, lsegs.tolist(), strict=True):
                _place_capsule(tf, a, b)
        others_tf = self.piece_tf + self.leader_tf
        M = len(world.environment)
        req, res = self.req, self.res
        near = []
        for k, body_tf in enumerate(self.body_tf):
            row = distance[k]
            for fn, col, other in zip(self.fns[k], self.columns, others_tf, strict=True):
                if fn is None:
                    continue
                d = fn(body_tf, other, req, res)
                if d < row[col] and d <= rho0:
                    row[col] = d
                    p1, p2 = res.getNearestPoint1(), res.getNearestPoint2()
                    near.append((k, col, p1, p2, -np.asarray(res.normal)))
        for k, col, p1, p2, n in near:
            gap = p1 - p2
            length = float(np.linalg.norm(gap))
            if distance[k, col] > 1e-9 and length > 1e-12:
                n = gap / length
            robot_point[k, col], obstacle_point[k, col], normal[k, col] = p1, p2, n
            # rates: the robot point moves with its segment, the obstacle point with its body
            a, b = seg[k]
            u = b - a
            uu = float(u @ u)
            axis = p1 + world.radii[k] * n
            s = min(1.0, max(0.0, float((axis - a) @ u) / uu)) if uu > 1e-24 else 0.0
            v_robot = vel[k, 0] + s * (vel[k, 1] - vel[k, 0])
            if col < M:
                st = states.get(col)
                v_obs = np.zeros(3) if st is None else st.v + np.cross(st.omega, p2 - st.p)
            else:
                c0, c1 = lsegs[col - M]
                w = c1 - c0
                ww = float(w @ w)
                tt = min(1.0, max(0.0, float((p2 - c0) @ w) / ww)) if ww > 1e-24 else 0.0
                lv = lvel[col - M]
                v_obs = lv[0] + tt * (lv[1] - lv[0])
            rate[k, col] = float((v_robot - v_obs) @ n)


class MeasuredPairs(NamedTuple):
    """What the controller measured this step, for the log: robot bodies (Ke) x obstacles
    (M environment obstacles, then the Kl leader capsules when they are obstacles)."""

    distance: np.ndarray  # (Ke, P) [m]
    robot_point: np.ndarray  # (Ke, P, 3) on the robot body's surface
    obstacle_point: np.ndarray  # (Ke, P, 3)
    active: np.ndarray  # (Ke, P) within rho0


class World:
    """Obstacles, leader links and the distance measurement of a run (module docstring).

    The environment's obstacles go through the distance estimator (or coal); the leader's
    capsules and the follower's own non-adjacent capsule pairs are capsules, so their
    closest points are the exact closed-form segment-segment solution, computed for all of
    them in one vectorized call.
    """

    def __init__(
        self,
        follower: Robot,
        q0_follower: np.ndarray,
        obstacles: list[Obstacle],
        *,
        leader: Robot | None,
        q0_leader: np.ndarray | None,
        whole_robot: bool,
        leader_links: bool,
        self_collision: bool,
        rho0: float,
        ee_radius: float | None = None,
        backend: str = "estimator",
        estimator: dict | None = None,
        judge_leader: bool = True,
        ignore: dict[int, list[int]] | None = None,
    ) -> None:
        """``ignore`` maps an environment obstacle's index to the follower capsules that may
        touch it (neither measured nor judged: a robot's base standing on its floor)."""
        self.follower = follower
        self.environment = list(obstacles)
        self.leader_links = (
            LeaderLinks(leader, q0_leader) if (leader is not None and leader_links) else None
        )
        self.obstacles = self.environment + (
            self.leader_links.obstacles if self.leader_links else []
        )
        self.whole_robot = whole_robot
        self.ee_radius = float(follower.capsule_radii[-1] if ee_radius is None else ee_radius)
        K = follower.n_capsules if whole_robot else 1
        self.radii = follower.capsule_radii.copy() if whole_robot else np.array([self.ee_radius])
        self.K = K
        self.rho0 = float(rho0)
        self._point_segment = np.zeros((1, 2, 3))
        self._point_velocity = np.zeros((1, 2, 3))
        self.ignore = {int(j): list(caps) for j, caps in (ignore or {}).items()}
        M = len(self.environment)
        mask = None
        if self.ignore and whole_robot:
            mask = np.ones((K, M), dtype=bool)
            for j, caps in self.ignore.items():
                mask[caps, j] = False
        self._mask = mask
        self.backend = backend
        self.measure = None
        if self.environment and backend != "exact":
            self.measure = DistanceEstimator(
                self.environment, K, self.radii, rho0=rho0, pair_mask=mask, **(estimator or {})
            )
        self.self_pairs = np.array(
            follower.self_collision_pairs if (self_collision and whole_robot) else [], dtype=int
        ).reshape(-1, 2)
        self.Kl = len(self.leader_links.lengths) if self.leader_links is not None else 0
        self.leader_radii = self.leader_links.radii if self.leader_links is not None else None
        self._broad_phase_reaches(follower, q0_follower, leader)
        self.coal = (
            CoalMeasure(self, follower, q0_follower, leader)
            if backend == "exact" and (self.environment or self.Kl)
            else None
        )
        leader_for_judge = leader if (leader is not None and judge_leader) else None
        self.judge = ClearanceJudge(
            follower,
            q0_follower,
            self.environment,
            leader_for_judge,
            ee_radius=None if whole_robot else self.ee_radius,
            ignore=self.ignore,
        )
        self.last: MeasuredPairs | None = None

    @property
    def n_obstacles(self) -> int:
        return len(self.environment)

    @property
    def n_measured(self) -> int:
        """Columns of :class:`MeasuredPairs`: environment obstacles, then leader capsules."""
        return len(self.environment) + self.Kl

    def segments(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """The bodies measured: capsules, or the tool point (a point segment)."""
        if self.whole_robot:
            return kin.capsules, kin.capsule_velocities()
        seg, vel = self._point_segment, self._point_velocity
        seg[0, 0] = seg[0, 1] = kin.x
        vel[0, 0] = vel[0, 1] = kin.v[:3]
        return seg, vel

    def sense(self, t: float, kin: Kinematics, kin_leader: Kinematics | None) -> Contacts:
        """This step's contacts for the avoidance layer (pairs within rho0 only)."""
        seg, vel = self.segments(kin)
        K, M = self.K, len(self.environment)
        P = M + self.Kl
        distance = np.full((K, P), np.inf)
        rate = np.zeros((K, P))
        normal = np.zeros((K, P, 3))
        robot_point = np.zeros((K, P, 3))
        obstacle_point = np.zeros((K, P, 3))
        if self.coal is not None:
            self.coal(t, seg, vel, kin_leader, distance, rate, normal, robot_point, obstacle_point)
        elif self.measure is not None:
            g = self.measure.update(t, seg, vel)
            distance[:, :M] = np.where(g.active | (g.distance <= self.rho0), g.distance, np.inf)
            if self._mask is not None:
                distance[:, :M][~self._mask] = np.inf
            rate[:, :M] = g.d_dot
            normal[:, :M] = g.normal
            robot_point[:, :M] = g.robot_surface_point()
            obstacle_point[:, :M] = g.obstacle_point
        self_parts = None
        leader_here = self.Kl and self.coal is None  # coal measured the leader already
        if leader_here or len(self.self_pairs):
            self_parts = self._capsule_pairs(
                seg,
                vel,
                kin,
                kin_leader,
                distance,
                rate,
                normal,
                robot_point,
                obstacle_point,
                leader=bool(leader_here),
            )
        active = distance <= self.rho0
        self.last = MeasuredPairs(distance, robot_point, obstacle_point, active)
        k_idx, m_idx = np.nonzero(active)
        capsule = k_idx if self.whole_robot else np.full(len(k_idx), -1)
        contacts = Contacts(
            distance[k_idx, m_idx],
            rate[k_idx, m_idx],
            normal[k_idx, m_idx],
            robot_point[k_idx, m_idx],
            capsule,
            k_idx * (P + 1) + m_idx,
        )
        if self_parts is None:
            return contacts
        return Contacts(*(np.concatenate(p) for p in zip(contacts, self_parts, strict=True)))

    def _capsule_pairs(
        self,
        seg,
        vel,
        kin,
        kin_leader,
        distance,
        rate,
        normal,
        robot_point,
        obstacle_point,
        leader: bool = True,
    ):
        """Leader capsules (into the measured columns) and self pairs (returned as contacts).

        A bounding-sphere broad phase picks the pairs that can be within rho0; those get the
        exact closed-form segment-segment solution, all in one vectorized call.
        """
        M, Kl = len(self.environment), (self.Kl if leader else 0)
        pairs_a, pairs_b = [], []  # robot body index, column among the "other" segments
        centers = seg.sum(axis=1)  # twice the centers: the reaches below are doubled too
        if Kl:
            lc = kin_leader.capsules
            d = centers[:, None, :] - lc.sum(axis=1)[None, :, :]
            ka, kb = np.nonzero(np.einsum("kli,kli->kl", d, d) <= self._leader_reach2)
            pairs_a.append(ka)
            pairs_b.append(kb)
        own = len(self.self_pairs) > 0
        if own:
            sa, sb = self.self_pairs[:, 0], self.self_pairs[:, 1]
            d = centers[sa] - centers[sb]
            near = np.einsum("pi,pi->p", d, d) <= self._self_reach2
            pairs_a.append(sa[near])
            pairs_b.append(Kl + sb[near])
        a = np.concatenate(pairs_a)
        b = np.concatenate(pairs_b)
        if len(a) == 0:
            return None
        # the other segments: leader capsules first, then the robot's own
        if Kl and own:
            others = np.concatenate([lc, seg])
            others_v = np.concatenate([kin_leader.capsule_velocities(), vel])
            others_r = np.concatenate([self.leader_radii, self.radii])
        elif Kl:
            others, others_v, others_r = lc, kin_leader.capsule_velocities(), self.leader_radii
        else:
            others, others_v, others_r = seg, vel, self.radii
        c = closest_segment_points(seg[a, 0], seg[a, 1], others[b, 0], others[b, 1])
        gap = c.distance - self.radii[a] - others_r[b]
        unit = c.distance[:, None] > 1e-12
        n = np.where(unit, (c.p - c.q) / np.maximum(c.distance, 1e-12)[:, None], _Z_AXIS)
        va = vel[a, 0] + c.s[:, None] * (vel[a, 1] - vel[a, 0])
        vb = others_v[b, 0] + c.t[:, None] * (others_v[b, 1] - others_v[b, 0])
        d_dot = np.einsum("pi,pi->p", va - vb, n)
        pa = c.p - self.radii[a, None] * n
        pb = c.q + others_r[b, None] * n
        leader = b < Kl
        if leader.any():
            la, lb = a[leader], M + b[leader]
            distance[la, lb] = gap[leader]
            rate[la, lb] = d_dot[leader]
            normal[la, lb] = n[leader]
            robot_point[la, lb] = pa[leader]
            obstacle_point[la, lb] = pb[leader]
        mine = ~leader & (gap <= self.rho0)
        if not mine.any():
            return None
        g, rate_s, nn = gap[mine], d_dot[mine], n[mine]
        # one key per (capsule, capsule) pair and side, stable while the pair stays near
        keys = 10**6 + a[mine] * 100 + (b[mine] - Kl)
        return (
            np.concatenate([g, g]),
            np.concatenate([rate_s, rate_s]),
            np.concatenate([nn, -nn]),
            np.concatenate([pa[mine], pb[mine]]),
            np.concatenate([a[mine], b[mine] - Kl]),
            np.concatenate([keys, keys + 10**5]),
        )

    def _broad_phase_reaches(self, follower: Robot, q0: np.ndarray, leader: Robot | None):
        """Squared (doubled) bounding-sphere reaches: capsules are rigid, so a segment's
        half length plus radius bounds it around its center; two bodies can be within rho0
        only if their centers are within the sum of their bounds plus rho0."""

        def bounds(robot, q, radii, whole):
            if not whole:
                return radii.copy()
            caps = robot.capsules(q)
            return 0.5 * np.linalg.norm(caps[:, 1] - caps[:, 0], axis=1) + radii

        own = bounds(follower, q0, self.radii, self.whole_robot)
        if self.Kl:
            other = bounds(leader, leader.home, self.leader_radii, True)
            self._leader_reach2 = (2.0 * (own[:, None] + other[None, :] + self.rho0)) ** 2
        if len(self.self_pairs):
            a, b = self.self_pairs[:, 0], self.self_pairs[:, 1]
            self._self_reach2 = (2.0 * (own[a] + own[b] + self.rho0)) ** 2


_Z_AXIS = np.array([0.0, 0.0, 1.0])


class _Closest(NamedTuple):
    s: np.ndarray
    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    distance: np.ndarray


def closest_segment_points(a0, a1, b0, b1) -> _Closest:
    """Closest points of paired segments (P, 3) by three clamped solves (few numpy calls).

    With u = a1 - a0, v = b1 - b0, w = a0 - b0: s on the infinite lines, clamped; t for that
    s, clamped; s again for that t, clamped. This is the exact solution for segments,
    parallel and zero-length ones included (the same scheme as
    :func:`escort.geometry.segment.segment_segment_grid`; tests compare with
    :func:`~escort.geometry.segment.segment_segment`).
    """
    X = np.stack([a1 - a0, b1 - b0, a0 - b0], axis=1)  # (P, 3 vectors, 3)
    G = np.einsum("pik,pjk->pij", X, X)  # every dot product at once
    uu, uv, vv, uw, vw = G[:, 0, 0], G[:, 0, 1], G[:, 1, 1], G[:, 0, 2], G[:, 1, 2]
    s = np.clip((uv * vw - vv * uw) / (uu * vv - uv * uv + 1e-300), 0.0, 1.0)
    t = np.clip((uv * s + vw) / (vv + 1e-300), 0.0, 1.0)
    s = np.clip((uv * t - uw) / (uu + 1e-300), 0.0, 1.0)
    p = a0 + s[:, None] * X[:, 0]
    q = b0 + t[:, None] * X[:, 1]
    d = p - q
    return _Closest(s, t, p, q, np.sqrt(np.einsum("pi,pi->p", d, d)))
