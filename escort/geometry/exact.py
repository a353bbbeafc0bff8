"""Exact distances through coal (GJK/EPA): the tests' oracle, the runner's clearance measure
and an alternative distance backend where every obstacle is a coal primitive.

Shape to coal (all in the shape frame; coal's Capsule/Cylinder are centred on their local z):

====================================  ===========================================
escort                                coal
====================================  ===========================================
Sphere (3-D)                          Sphere(r)
Sphere (planar circle, a prism)       Capsule(r, 2 L) along z
Ellipsoid (3-D)                       Ellipsoid(radii)
Box (3-D / planar rectangle)          Box(2 h) / Box(2 h_x, 2 h_y, 2 L)
HalfSpace (3-D or planar)             Halfspace(n, d): the solid n . x <= d, as ours
Cylinder                              Cylinder(r, 2 half_length)
Capsule (3-D)                         Capsule(r, |p1 - p0|) on the p0-p1 axis
Union of the above                    the minimum over its pieces
Superellipsoid, Intersection (3-D)    Convex: a polytope holding the shape, within 1 mm
====================================  ===========================================

``L`` is :data:`~escort.geometry.base.PRISM_HALF_LENGTH` (planar prisms are long, not
infinite). Superellipsoids and R-function intersections (and intersections inside unions, or
unions inside intersections, split into convex pieces) have no coal primitive: they become
:mod:`escort.geometry.mesh`'s conservative polytopes, so their distances are lower bounds,
short of the true ones by at most the polytope's ``error_bound`` (1 mm by default). Planar
ellipses, stadiums and superellipses have no coal counterpart: :class:`ExactDistance` raises
:class:`~escort.errors.ShapeError` for them. The robot's segments are coal capsules. Coal
reports a negative distance (the EPA penetration depth) for overlapping shapes.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import coal
import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.base import PRISM_HALF_LENGTH, Shape
from escort.geometry.checks import as_positive, as_segments, as_time
from escort.geometry.mesh import convex_pieces, outer_polytope, polytope_to_coal
from escort.geometry.obstacle import Obstacle, as_obstacles
from escort.geometry.pair_grid import PairGrid
from escort.geometry.ranges import DEFAULT_RANGE
from escort.geometry.rfunctions import Intersection, Union
from escort.geometry.shapes import (
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    HalfSpace,
    Sphere,
    Superellipsoid,
)

__all__ = ["ExactDistance", "ExactResult", "to_coal"]


class ExactResult(NamedTuple):
    """Exact closest points of all (K segments x M obstacles) pairs."""

    distance: np.ndarray  # (K, M) [m] capsule to obstacle, negative on penetration
    robot_point: np.ndarray  # (K, M, 3) on the capsule *surface* (coal's witness)
    obstacle_point: np.ndarray  # (K, M, 3) on the obstacle surface
    normal: np.ndarray  # (K, M, 3) unit, from the obstacle towards the robot
    segment_param: np.ndarray  # (K, M) s of the axis point (robot_point + r normal)


def _frame_z(u: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit vector u (Duff et al. 2017, branch-free basis)."""
    x, y, z = float(u[0]), float(u[1]), float(u[2])
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    return np.array(
        [[1.0 + sign * x * x * a, b, x], [sign * b, sign + y * y * a, y], [-sign * x, -y, z]]
    )


#: A coal geometry and its placement (R, p) in the shape frame.
CoalPiece = tuple[coal.CollisionGeometry, np.ndarray, np.ndarray]


@functools.lru_cache(maxsize=64)
def _meshed(shape: Shape) -> list[CoalPiece]:
    """The conservative polytopes (escort.geometry.mesh) of ``shape``'s convex pieces, built
    once per shape object (a run's judge, pre-flight check and exact backend share them)."""
    return [
        (polytope_to_coal(outer_polytope(piece)), np.eye(3), np.zeros(3))
        for piece in convex_pieces(shape)
    ]


def _meshable(shape: Shape) -> bool:
    """3-D shapes coal has no primitive for: measured on conservative polytopes."""
    if shape.dim != 3:
        return False
    return isinstance(shape, Superellipsoid) or (
        isinstance(shape, Intersection) and len(shape.shapes) > 1
    )


def to_coal(shape: Shape) -> list[CoalPiece]:
    """coal geometries ``(geometry, R, p)`` (placement in the shape frame) whose union is
    ``shape``: coal primitives, or conservative polytopes for 3-D superellipsoids and
    intersections (module docstring); raises :class:`ShapeError` if coal cannot represent
    it (planar ellipses, stadiums and superellipses)."""
    if isinstance(shape, Union):
        return [part for piece in shape.pieces() for part in to_coal(piece)]
    if isinstance(shape, Intersection) and len(shape.shapes) == 1:
        return to_coal(shape.shapes[0])
    if _meshable(shape):
        return _meshed(shape)
    geometry = _primitive_to_coal(shape)
    if geometry is None:
        raise ShapeError(f"coal cannot represent {shape!r} exactly; use the distance estimator")
    return [geometry]


def _primitive_to_coal(shape: Shape) -> CoalPiece | None:
    """The coal geometry of a primitive (table of the module docstring), or None."""
    L = PRISM_HALF_LENGTH
    if isinstance(shape, Sphere):
        if shape.dim == 3:
            return coal.Sphere(shape.radius), np.eye(3), shape.center.copy()
        return coal.Capsule(shape.radius, 2.0 * L), np.eye(3), shape.center.copy()
    if isinstance(shape, Ellipsoid) and shape.dim == 3:
        return coal.Ellipsoid(shape.radii.copy()), shape.rotation, shape.center.copy()
    if isinstance(shape, Box):
        h = shape.half_extents
        full = (2 * h[0], 2 * h[1], 2 * h[2] if shape.dim == 3 else 2 * L)
        return coal.Box(*full), shape.rotation, shape.center.copy()
    if isinstance(shape, HalfSpace):
        return coal.Halfspace(shape.unit_normal.copy(), shape.offset), np.eye(3), np.zeros(3)
    if isinstance(shape, Cylinder):
        geometry = coal.Cylinder(shape.radius, 2.0 * shape.half_length)
        return geometry, shape.rotation, shape.center.copy()
    if isinstance(shape, Capsule) and shape.dim == 3:
        mid = 0.5 * (shape.p0 + shape.p1)
        if shape.length < 1e-12:
            return coal.Sphere(shape.radius), np.eye(3), mid
        R = _frame_z((shape.p1 - shape.p0) / shape.length)
        return coal.Capsule(shape.radius, shape.length), R, mid
    return None


class ExactDistance:
    """Exact capsule-obstacle distances by coal, for every (segment, obstacle) pair.

    ``obstacles`` as for :class:`~escort.geometry.estimator.DistanceEstimator`. One coal
    query per (segment, coal piece) pair, from Python: exact, and a drop-in backend
    (:meth:`update` returns the same :class:`~escort.geometry.pair_grid.PairGrid`), but its
    cost grows with the number of pairs. ``gjk_tolerance`` is coal's (its distance error on
    curved shapes is about that, relative).
    """

    def __init__(
        self,
        obstacles: Sequence[Obstacle | Shape],
        gjk_tolerance: float = 1e-9,
        sensing_range: float = DEFAULT_RANGE,
    ):
        obs = as_obstacles(obstacles, "ExactDistance")
        self.obstacles = obs
        self.M = len(obs)
        self.sensing_range = as_positive(sensing_range, "ExactDistance: sensing_range")
        self._pieces = []  # (owner, geometry, R0, p0)
        for m, o in enumerate(obs):
            try:
                parts = to_coal(o.shape)
            except ShapeError as exc:
                raise ShapeError(f"ExactDistance: obstacle {o.name!r}: {exc}") from exc
            for geom, R0, p0 in parts:
                self._pieces.append((m, geom, np.asarray(R0, float), np.asarray(p0, float)))
        self._req = coal.DistanceRequest()
        self._req.gjk_tolerance = float(gjk_tolerance)
        self._req.gjk_max_iterations = 1000
        self._req.enable_signed_distance = True
        self._res = coal.DistanceResult()
        self._caps: list[coal.Capsule] = []
        self._fns: list[list[coal.ComputeDistance]] = []

    def _ensure(self, K: int) -> None:
        while len(self._caps) < K:
            cap = coal.Capsule(0.0, 0.0)
            self._caps.append(cap)
            self._fns.append([coal.ComputeDistance(cap, g) for _, g, _, _ in self._pieces])

    def distances(self, t: float, segments: ArrayLike, radii: ArrayLike = 0.0) -> ExactResult:
        """Exact results at time ``t`` [s] for ``segments`` (K, 2, 3) (or (K, 2, 2)) [m] with
        capsule ``radii`` [m] (a float or (K,)); non-finite or wrong-shaped input raises
        :class:`ShapeError` naming the argument."""
        owner = "ExactDistance.distances"
        t = as_time(t, owner)
        seg = as_segments(segments, owner)
        if seg.shape[-1] == 2:
            seg = np.concatenate([seg, np.zeros((*seg.shape[:-1], 1))], axis=-1)
        K = seg.shape[0]
        r = _radii(radii, K, owner)
        self._ensure(K)
        # Placements of the coal pieces at t.
        states = [o.state(t) for o in self.obstacles]
        tf_obs = []
        for m, _, R0, p0 in self._pieces:
            st = states[m]
            tf_obs.append(coal.Transform3s(st.R @ R0, st.R @ p0 + st.x))
        tf_seg = []
        for k in range(K):
            a, b = seg[k]
            u = b - a
            L = float(np.linalg.norm(u))
            cap = self._caps[k]
            cap.radius = float(r[k])
            cap.halfLength = 0.5 * L
            R = _frame_z(u / L) if L > 1e-12 else np.eye(3)
            tf_seg.append(coal.Transform3s(R, 0.5 * (a + b)))
        M = self.M
        dist = np.full((K, M), np.inf)
        p_rob = np.zeros((K, M, 3))
        p_obs = np.zeros((K, M, 3))
        nrm = np.zeros((K, M, 3))
        res, req = self._res, self._req
        for k in range(K):
            fns = self._fns[k]
            for j, (m, _, _, _) in enumerate(self._pieces):
                res.clear()
                d = fns[j](tf_seg[k], tf_obs[j], req, res)
                if d < dist[k, m]:
                    dist[k, m] = d
                    p_rob[k, m] = res.getNearestPoint1()
                    p_obs[k, m] = res.getNearestPoint2()
                    nrm[k, m] = -np.asarray(res.normal)
        # Unit normals (coal's normal is already unit; guard coincident witnesses).
        nn = np.linalg.norm(nrm, axis=-1)
        ok = nn > 1e-12
        nrm = np.where(
            ok[..., None], nrm / np.where(ok, nn, 1.0)[..., None], np.array([0.0, 0.0, 1.0])
        )
        axis = p_rob + r[:, None, None] * nrm
        u = seg[:, 1] - seg[:, 0]
        uu = np.sum(u * u, axis=-1)
        inv = np.where(uu > 1e-24, 1.0 / np.where(uu > 1e-24, uu, 1.0), 0.0)
        s = np.clip(np.einsum("kmi,ki->km", axis - seg[:, None, 0], u) * inv[:, None], 0.0, 1.0)
        return ExactResult(dist, p_rob, p_obs, nrm, s)

    # The parameters repeat DistanceEstimator.update's on purpose: a drop-in backend.
    def update(
        self,
        t: float,
        segments: ArrayLike,
        segment_velocities: ArrayLike | None = None,
        dt: float | None = None,
        pair_mask: ArrayLike | None = None,
        radii: ArrayLike | None = None,
    ) -> PairGrid:
        """The same :class:`PairGrid` as the estimator's update (robot points on the axis).
        ``dt`` is accepted for the estimator's signature and not used."""
        owner = "ExactDistance.update"
        seg = as_segments(segments, owner)
        K = seg.shape[0]
        if segment_velocities is not None:
            segment_velocities = as_segments(
                segment_velocities, owner, K, "segment_velocities", "m/s"
            )
        rad = np.zeros(K) if radii is None else _radii(radii, K, owner)
        ex = self.distances(t, seg, rad)
        if seg.shape[-1] == 2:
            seg = np.concatenate([seg, np.zeros((*seg.shape[:-1], 1))], axis=-1)
        s = ex.segment_param
        P = seg[:, None, 0] + s[..., None] * (seg[:, None, 1] - seg[:, None, 0])
        rel = np.zeros((K, self.M, 3))
        if segment_velocities is not None:
            sv = segment_velocities
            if sv.shape[-1] == 2:  # planar: z = 0
                sv = np.concatenate([sv, np.zeros((K, 2, 1))], axis=-1)
            rel = sv[:, None, 0] + s[..., None] * (sv[:, None, 1] - sv[:, None, 0])
        for m, o in enumerate(self.obstacles):
            if o.motion.moving:
                rel[:, m] -= o.state(t).point_velocity(ex.obstacle_point[:, m])
        d_dot = np.sum(rel * ex.normal, axis=-1)
        mask = np.ones((K, self.M), bool) if pair_mask is None else np.asarray(pair_mask, bool)
        if mask.shape != (K, self.M):
            raise ShapeError(
                f"{owner}: pair_mask must have shape ({K}, {self.M}), got {mask.shape}"
            )
        return PairGrid(
            ex.distance,
            d_dot,
            s,
            P,
            ex.obstacle_point,
            ex.normal,
            mask & (ex.distance <= self.sensing_range),
            ex.distance < 0.0,
            rad.copy(),
        )


def _radii(radii: ArrayLike, K: int, owner: str) -> np.ndarray:
    """Capsule radii (K,) [m], finite and >= 0, from a float or (K,)."""
    try:
        r = np.broadcast_to(np.asarray(radii, dtype=float), (K,))
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{owner}: radii must be a float or ({K},) [m], got {radii!r}") from exc
    if not (np.all(np.isfinite(r)) and np.all(r >= 0.0)):
        raise ShapeError(f"{owner}: radii must be finite and >= 0 [m], got {radii!r}")
    return r
