"""Closest points between two convex shapes by the coupled descent (4.32)-(4.35).

For robot links covered by ellipsoids (section 4.4.1): a point psi_a on shape a slides towards
psi_b along a's boundary and psi_b towards psi_a along b's,

    psi_a_dot =  S(n_a) (psi_b - psi_a) / |.| - K sign(beta_a) n_a                (4.32), (4.34)
    psi_b_dot = -S(n_b) (psi_b - psi_a) / |.| - K sign(beta_b) n_b                (4.33), (4.35)

(the boundary terms descend, as in (4.15); see docs/errata.md). The ``"newton"`` rule takes
the same directions with variable steps, as for a segment (:mod:`escort.geometry.descent`):
Newton projections onto both boundaries and one coupled Riemannian Newton step of
|psi_b - psi_a|^2 / 2 over both tangent planes (a 6x6 solve), capped. Each point is stored in
its own shape frame, so it follows its shape's motion.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.base import TINY_GRADIENT, Evaluation, Shape
from escort.geometry.checks import as_points, as_positive, as_rotation_matrix
from escort.geometry.estimator.params import DescentParams
from escort.geometry.rfunctions import r_combine
from escort.spatial import MovingFrame

__all__ = ["ClosestPair", "ConvexPairEstimator", "Pose", "closest_points_convex"]

#: A shape's pose: None (the identity), a 4x4 matrix, (R, p) or a MovingFrame.
Pose = ArrayLike | tuple[ArrayLike, ArrayLike] | MovingFrame | None


class ClosestPair(NamedTuple):
    """Closest points of two shapes (world frame)."""

    distance: float  # [m]; an estimate of minus the overlap when they penetrate
    point_a: np.ndarray  # (3,) on a's surface
    point_b: np.ndarray  # (3,) on b's surface
    normal: np.ndarray  # (3,) unit, from b towards a
    penetrating: bool


def _as_pose(pose: object, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of a pose given as None (the identity), a 4x4 matrix, (R, p) or a MovingFrame;
    R is checked orthonormal (:func:`~escort.geometry.checks.as_rotation_matrix`) and p a
    finite 3-vector."""
    if pose is None:
        return np.eye(3), np.zeros(3)
    if isinstance(pose, MovingFrame):
        R, p = pose.R, pose.x
    elif isinstance(pose, tuple) and len(pose) == 2:
        R, p = pose
    else:
        try:
            T = np.asarray(pose, dtype=float)
        except (TypeError, ValueError):
            T = None
        if T is None or T.shape != (4, 4):
            raise ShapeError(f"{name} must be None, a 4x4 matrix, (R, p) or a MovingFrame")
        R, p = T[:3, :3], T[:3, 3]
    owner = "ConvexPairEstimator"
    x = as_points(p, owner, f"{name} position", dims=(3,))
    if x.shape != (3,):
        raise ShapeError(f"{owner}: {name} position must be one point (3,) [m], got {x.shape}")
    return as_rotation_matrix(R, f"{owner}: {name} rotation"), x


def _combined(shape: Shape, x: np.ndarray, order: int) -> Evaluation:
    """beta, gradient and Hessian of a shape from its pieces (Z1 of them, (4.24)-(4.26))."""
    b, G, H = shape.evaluate_pieces(x, order)
    return r_combine(b, G, H)


def _unit(v: np.ndarray) -> tuple[np.ndarray, float]:
    n = float(np.linalg.norm(v))
    return (v / n, n) if n > TINY_GRADIENT else (np.array([1.0, 0.0, 0.0]), 0.0)


class ConvexPairEstimator:
    """Warm-started closest points between convex shapes a and b (4.32)-(4.35).

    ``step`` is ``"newton"`` (default) or ``"sliding"`` (the thesis's Euler steps with speeds
    ``k1`` (boundary) and ``k2`` (sliding) [m/s]); ``iterations`` per :meth:`update`.
    """

    def __init__(
        self,
        shape_a: Shape,
        shape_b: Shape,
        *,
        step: str = "newton",
        iterations: int = 1,
        k1: float = 2.0,
        k2: float = 2.0,
        step_cap: float = 0.5,
        damping: float = 1e-9,
    ):
        for name, s in (("shape_a", shape_a), ("shape_b", shape_b)):
            if not isinstance(s, Shape):
                raise ShapeError(f"ConvexPairEstimator: {name} must be a Shape, got {s!r}")
            if not s.convex:
                raise ShapeError(f"ConvexPairEstimator: {name} must be convex (split unions)")
        prm = DescentParams(step, iterations, k1, k2, True, step_cap, damping)
        prm = prm.checked("ConvexPairEstimator")
        self.a, self.b = shape_a, shape_b
        self.step, self.iterations = prm.step, prm.iterations
        self.k1, self.k2, self.mu = prm.k1, prm.k2, prm.damping
        ca, ra = shape_a.bounding_sphere()
        cb, rb = shape_b.bounding_sphere()
        self._bounds = ((ca, ra if np.isfinite(ra) else 1.0), (cb, rb if np.isfinite(rb) else 1.0))
        self._cap = prm.step_cap * min(self._bounds[0][1], self._bounds[1][1])
        self.reset()

    def reset(self) -> None:
        """Forget the warm start."""
        self.psi_a: np.ndarray | None = None  # in a's frame
        self.psi_b: np.ndarray | None = None  # in b's frame
        self._delta = [self._cap, self._cap]
        self._t_prev = [np.zeros(3), np.zeros(3)]
        self._t_len = [0.0, 0.0]

    def _start(self, Ra: np.ndarray, pa: np.ndarray, Rb: np.ndarray, pb: np.ndarray) -> None:
        (ca, ra), (cb, rb) = self._bounds
        wa, wb = Ra @ ca + pa, Rb @ cb + pb
        d, _ = _unit(wb - wa)
        self.psi_a = ca + ra * (Ra.T @ d)
        self.psi_b = cb - rb * (Rb.T @ d)
        for shape, attr in ((self.a, "psi_a"), (self.b, "psi_b")):
            if shape.dim == 2:
                getattr(self, attr)[2] = 0.0

    def update(self, pose_a: Pose = None, pose_b: Pose = None, dt: float = 1e-3) -> ClosestPair:
        """Iterate at the given poses (4x4, (R, p), MovingFrame or None; the rotations checked
        orthonormal) and report; ``dt`` [s] is the ``"sliding"`` rule's step."""
        dt = as_positive(dt, "ConvexPairEstimator.update: dt")
        Ra, pa = _as_pose(pose_a, "pose_a")
        Rb, pb = _as_pose(pose_b, "pose_b")
        if self.psi_a is None:
            self._start(Ra, pa, Rb, pb)
        for _ in range(self.iterations):
            if self.step == "newton":
                self._newton(Ra, pa, Rb, pb)
            else:
                self._sliding(Ra, pa, Rb, pb, dt / self.iterations)
        return self._report(Ra, pa, Rb, pb)

    # ------------------------------------------------------------------ steps
    def _world(
        self, shape: Shape, psi: np.ndarray | None, R: np.ndarray, p: np.ndarray, order: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        assert psi is not None  # (update starts it)
        z, g, h = _combined(shape, psi, order)
        g = R @ g
        h = None if h is None else R @ h @ R.T
        return R @ psi + p, z, g, h

    def _newton(self, Ra: np.ndarray, pa: np.ndarray, Rb: np.ndarray, pb: np.ndarray) -> None:
        xa, za, ga, ha = self._world(self.a, self.psi_a, Ra, pa, 2)
        xb, zb, gb, hb = self._world(self.b, self.psi_b, Rb, pb, 2)
        assert ha is not None  # (order 2)
        assert hb is not None
        na, gna = _unit(ga)
        nb, gnb = _unit(gb)
        cap = self._cap
        # Trust radii as in the segment estimator: halve when the last step left the surface
        # by more than a quarter of its length or reversed, double back otherwise.
        off = (abs(float(za)) / gna if gna > 0 else 0.0, abs(float(zb)) / gnb if gnb > 0 else 0.0)
        for k in range(2):
            tl = self._t_len[k]
            if tl <= 1e-12 or off[k] < 0.05 * tl:
                self._delta[k] = min(2.0 * self._delta[k], cap)
            elif off[k] > 0.25 * tl:
                self._delta[k] = min(self._delta[k], 0.5 * tl)
            self._delta[k] = max(self._delta[k], 1e-6 * cap)

        def proj(z: np.ndarray, g: np.ndarray, gn: float) -> np.ndarray:
            if gn == 0.0:
                return np.zeros(3)
            step = -z * g / gn**2
            ln = float(np.linalg.norm(step))
            return step * min(1.0, cap / ln) if ln > 0 else step

        xa = xa + proj(za, ga, gna)
        xb = xb + proj(zb, gb, gnb)
        D = xb - xa
        I3 = np.eye(3)
        Sa, Sb = I3 - np.outer(na, na), I3 - np.outer(nb, nb)
        la = abs(float(na @ D)) / gna if gna > 0 else 0.0
        lb = abs(float(nb @ D)) / gnb if gnb > 0 else 0.0
        J = np.zeros((6, 6))
        J[:3, :3] = Sa @ ((1.0 + self.mu) * I3 + la * ha) @ Sa + np.outer(na, na)
        J[3:, 3:] = Sb @ ((1.0 + self.mu) * I3 + lb * hb) @ Sb + np.outer(nb, nb)
        J[:3, 3:] = -Sa @ Sb
        J[3:, :3] = -Sb @ Sa
        rhs = np.concatenate([Sa @ D, -(Sb @ D)])
        try:
            t = np.linalg.solve(J, rhs)
        except np.linalg.LinAlgError:
            t = rhs
        if float(t @ rhs) <= 0.0:
            t = rhs
        for k, sl in enumerate((slice(0, 3), slice(3, 6))):
            ln = float(np.linalg.norm(t[sl]))
            if ln > self._delta[k]:
                t[sl] *= self._delta[k] / ln
            if float(t[sl] @ self._t_prev[k]) < 0.0:
                self._delta[k] *= 0.5
            self._t_prev[k] = t[sl].copy()
            self._t_len[k] = float(np.linalg.norm(t[sl]))
        self.psi_a = Ra.T @ (xa + t[:3] - pa)
        self.psi_b = Rb.T @ (xb + t[3:] - pb)

    def _sliding(
        self, Ra: np.ndarray, pa: np.ndarray, Rb: np.ndarray, pb: np.ndarray, h: float
    ) -> None:
        xa, za, ga, _ = self._world(self.a, self.psi_a, Ra, pa, 1)
        xb, zb, gb, _ = self._world(self.b, self.psi_b, Rb, pb, 1)
        na, _ = _unit(ga)
        nb, _ = _unit(gb)
        D = xb - xa
        fa, _ = _unit(D - (D @ na) * na)
        fb, _ = _unit(D - (D @ nb) * nb)
        fa = fa if np.linalg.norm(D - (D @ na) * na) > 0 else np.zeros(3)
        fb = fb if np.linalg.norm(D - (D @ nb) * nb) > 0 else np.zeros(3)
        xa = xa + h * (self.k2 * fa - self.k1 * np.sign(za) * na)  # (4.32)
        xb = xb + h * (-self.k2 * fb - self.k1 * np.sign(zb) * nb)  # (4.33)
        self.psi_a = Ra.T @ (xa - pa)
        self.psi_b = Rb.T @ (xb - pb)

    def _report(
        self, Ra: np.ndarray, pa: np.ndarray, Rb: np.ndarray, pb: np.ndarray
    ) -> ClosestPair:
        psi_a, psi_b = self.psi_a, self.psi_b
        assert psi_a is not None  # (update starts them)
        assert psi_b is not None
        xa = Ra @ psi_a + pa
        xb = Rb @ psi_b + pb
        diff = xa - xb
        n, d = _unit(diff)
        za, ga, _ = _combined(self.a, psi_a, 1)
        zb, gb, _ = _combined(self.b, psi_b, 1)
        (na, gna), (nb, gnb) = _unit(Ra @ ga), _unit(Rb @ gb)
        tol = 0.01 * self._cap  # (converging points, not a start off the surfaces)
        on_both = abs(float(za)) <= tol * gna and abs(float(zb)) <= tol * gnb
        # Overlap: a point of one inside the other; the two points met where the boundaries
        # cross (normals not opposite: not a mere touch); or a pair facing away from each
        # other, which separated convex shapes never settle in (a spurious equilibrium of
        # (4.32)-(4.33) when they overlap).
        zab = float(_combined(self.b, Rb.T @ (xa - pb), 1)[0])
        zba = float(_combined(self.a, Ra.T @ (xb - pa), 1)[0])
        facing_away = d > 1e-9 and (float(na @ diff) > 0.5 * d or float(nb @ diff) < -0.5 * d)
        touch_cross = d <= 1e-9 and float(na @ nb) > -1.0 + 1e-6
        # (Only meaningful once both points are on their boundaries.)
        pen = on_both and (zab < 0.0 or zba < 0.0 or touch_cross or facing_away)
        if pen:
            d = -self._overlap(Ra, pa, Rb, pb)
            n = nb
        elif d == 0.0:
            n = nb
        return ClosestPair(float(d), xa, xb, n, bool(pen))

    def _overlap(self, Ra: np.ndarray, pa: np.ndarray, Rb: np.ndarray, pb: np.ndarray) -> float:
        """A rough penetration depth: over samples of the segment between the bounding
        centres, the largest first-order depth into both shapes at once."""
        (ca, _), (cb, _) = self._bounds
        s = np.linspace(0.0, 1.0, 17)[:, None]
        x = (Ra @ ca + pa) * (1 - s) + (Rb @ cb + pb) * s
        za, ga, _ = _combined(self.a, (x - pa) @ Ra, 1)
        zb, gb, _ = _combined(self.b, (x - pb) @ Rb, 1)
        da = -za / np.maximum(np.linalg.norm(ga, axis=1), 1e-300)
        db = -zb / np.maximum(np.linalg.norm(gb, axis=1), 1e-300)
        return float(max(np.max(np.minimum(da, db)), 0.0))


def closest_points_convex(
    shape_a: Shape,
    shape_b: Shape,
    pose_a: Pose = None,
    pose_b: Pose = None,
    *,
    max_iterations: int = 200,
    tol: float = 1e-12,
    **options: Any,
) -> ClosestPair:
    """Closest points between convex ``shape_a`` and ``shape_b`` placed by ``pose_a``,
    ``pose_b``, by (4.32)-(4.35) run to convergence from the default start."""
    est = ConvexPairEstimator(shape_a, shape_b, **options)
    res = est.update(pose_a, pose_b)
    for _ in range(max_iterations - 1):
        new = est.update(pose_a, pose_b)
        change = max(
            float(np.max(np.abs(new.point_a - res.point_a))),
            float(np.max(np.abs(new.point_b - res.point_b))),
        )
        res = new
        if change <= tol:
            break
    return res
