"""Implicit primitives beta(x) (thesis 4.1): sphere, ellipsoid, box, half-space, cylinder,
capsule and superellipsoid, each in 3-D or (where it makes sense) as a planar prism.

Every primitive is placed in its shape frame by ``center`` [m] and ``rotation`` (see
:func:`escort.spatial.as_rotation`; planar shapes take an angle [rad] about z) and is
evaluated in a *canonical* frame (centred, axis-aligned) by a class-level function that works
on stacked parameters, so that the distance estimator evaluates all primitives of one kind in
one vectorized call. Lengths are in metres.

The dimension of a primitive follows its parameters: a 2-element ``center`` makes a planar
shape (circle, ellipse, rectangle, superellipse, stadium, line), a prism along z.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.base import Evaluation, Shape, register_shape
from escort.geometry.checks import as_finite, as_positive
from escort.geometry.fast_ops import dot
from escort.geometry.rfunctions import r_combine
from escort.spatial import as_point, as_rotation

__all__ = [
    "Box",
    "Capsule",
    "Cylinder",
    "Ellipsoid",
    "HalfSpace",
    "Primitive",
    "Sphere",
    "Superellipse",
    "Superellipsoid",
]

#: A rotation parameter: None, an angle [rad] about z, a rotation vector, a quaternion
#: (x, y, z, w) or a 3x3 matrix (:func:`escort.spatial.as_rotation`).
Rotation = ArrayLike | float | None

_PLANE_MASK = np.array([1.0, 1.0, 0.0])
_SOLID_MASK = np.ones(3)


def _embed(v: np.ndarray) -> np.ndarray:
    """A 2- or 3-vector as a 3-vector (z = 0 for planar data)."""
    return v if v.shape[0] == 3 else np.array([v[0], v[1], 0.0])


def _diag(d: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
    """Diagonal matrices ``(*lead, 3, 3)`` from diagonals broadcastable to ``(*lead, 3)``."""
    d = np.broadcast_to(d, (*lead, 3))
    out = np.zeros((*lead, 3, 3))
    out[..., 0, 0], out[..., 1, 1], out[..., 2, 2] = d[..., 0], d[..., 1], d[..., 2]
    return out


def _quadric(
    scale: np.ndarray, level: Any, hessian: np.ndarray, z: np.ndarray, order: int
) -> Evaluation:
    """beta = sum scale_i z_i^2 - level, its gradient 2 scale z and (constant) Hessian: the
    canonical sphere (scale 1, level r^2) and ellipsoid (scale 1 / a^2, level 1)."""
    g = 2.0 * scale * z
    b = 0.5 * dot(g, z) - level
    h = np.broadcast_to(hessian, (*z.shape, 3)) if order >= 2 else None
    return b, g, h


class Primitive(Shape):
    """A shape with closed-form canonical evaluation, placed by ``center`` and ``rotation``.

    A primitive is evaluated in its canonical frame z = R^T (x - c) by a class-level function
    of stacked parameter arrays, so that the distance estimator evaluates all primitives of one
    :attr:`batch_key` in one vectorized call: :meth:`stack_parameters` stacks their
    parameters, :meth:`canonical_pieces` (and, where :attr:`has_canonical_sdf`,
    :meth:`canonical_sdf`) evaluates them. Subclasses fill ``self._arr`` (their parameter
    arrays) and implement :meth:`_canonical`.
    """

    center: np.ndarray  # (3,) [m] in the shape frame
    rotation: np.ndarray  # (3, 3)
    #: Whether :meth:`canonical_sdf` gives the exact signed distance as one smooth piece.
    has_canonical_sdf: ClassVar[bool] = False
    _arr: dict[str, Any]  # the canonical parameters, arrays or numpy scalars (stack_parameters)
    _radius: float  # [m] the canonical bounding radius

    def _place(self, center: ArrayLike, rotation: Rotation, dims: tuple[int, ...] = (2, 3)) -> None:
        c = as_point(center, f"{type(self).__name__}: center", dims)
        self.dim = int(c.shape[0])
        self.center = _embed(c)
        R = as_rotation(rotation, f"{type(self).__name__}: rotation")
        if self.dim == 2 and not (abs(R[2, 2] - 1.0) < 1e-9):
            raise ShapeError(
                f"{type(self).__name__}: rotation of a planar shape must be a "
                "rotation about z (give an angle [rad])"
            )
        self.rotation = R
        self._mask = _PLANE_MASK if self.dim == 2 else _SOLID_MASK

    # ----------------------------------------------------------------- batched evaluation
    @property
    def batch_key(self) -> tuple:
        """Primitives with equal keys share one vectorized evaluation in the estimator; the key
        is the first argument of :meth:`canonical_pieces` (its class first)."""
        return (type(self), self.dim)

    @staticmethod
    def stack_parameters(primitives: Sequence[Primitive]) -> dict[str, np.ndarray]:
        """The canonical parameters of ``primitives`` (all of one :attr:`batch_key`), each
        stacked along a new first axis: the ``params`` of :meth:`canonical_pieces` for points
        ``z`` ``(..., len(primitives), 3)``."""
        first = primitives[0]
        return {k: np.stack([np.asarray(p._arr[k]) for p in primitives]) for k in first._arr}

    @classmethod
    @abstractmethod
    def _canonical(
        cls, key: tuple, arr: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        """beta, gradient, Hessian in the canonical frame for stacked parameters ``arr``."""

    @classmethod
    def canonical_pieces(
        cls, key: tuple, params: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        """Pieces (see :meth:`Shape.evaluate_pieces`) at canonical points ``z`` ``(..., 3)``
        for the parameters ``params`` of :meth:`stack_parameters` (or of one primitive); one
        piece unless the shape is an R-function intersection (a box). Unchecked."""
        b, g, h = cls._canonical(key, params, z, order)
        return b[..., None], g[..., None, :], None if h is None else h[..., None, :, :]

    @classmethod
    def canonical_sdf(
        cls, key: tuple, params: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        """The exact signed distance (same boundary as beta, one smooth piece) in the canonical
        frame, as :meth:`Shape.evaluate`; only where :attr:`has_canonical_sdf`."""
        raise NotImplementedError(f"{cls.__name__} has no canonical signed distance")

    def canonical_bound(self) -> tuple[np.ndarray, float]:
        """Bounding sphere (centre (3,), radius) in the canonical frame."""
        return np.zeros(3), self._radius

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        c, r = self.canonical_bound()
        return self.center + self.rotation @ c, r

    def evaluate(self, x: np.ndarray, order: int) -> Evaluation:
        return self._placed(self._canonical, x, order)

    def evaluate_pieces(self, x: np.ndarray, order: int) -> Evaluation:
        return self._placed(self.canonical_pieces, x, order)

    def _placed(
        self, canonical: Callable[..., Evaluation], x: np.ndarray, order: int
    ) -> Evaluation:
        """A canonical evaluation at shape-frame points: z = R^T (x - c), gradients R g."""
        R = self.rotation
        z = (x - self.center) @ R
        b, g, h = canonical(self.batch_key, self._arr, z, order)
        g = g @ R.T
        if h is not None:
            h = R @ h @ R.T
        return b, g, h


# ---------------------------------------------------------------------------------- sphere
@register_shape("sphere")
class Sphere(Primitive):
    """Ball (or disc, planar) of ``radius`` [m] at ``center``: beta = |x - c|^2 - r^2 (4.1).

    The squared form is the thesis's; beta is zero only on the boundary and the gradient
    2 (x - c) points out of the ball. The estimator measures spheres in closed form.
    """

    def __init__(self, center: ArrayLike = (0.0, 0.0, 0.0), radius: float = 1.0):
        self._place(center, None)
        self.radius = as_positive(radius, "Sphere: radius")
        self._radius = self.radius
        self._arr = {
            "w": self._mask,
            "r2": np.float64(self.radius**2),
            "H": np.diag(2.0 * self._mask),
        }

    @classmethod
    def _canonical(
        cls, key: tuple, arr: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        return _quadric(arr["w"], arr["r2"], arr["H"], z, order)

    def __repr__(self) -> str:
        return f"Sphere(center={self.center[: self.dim].tolist()}, radius={self.radius})"


# ---------------------------------------------------------------------------------- ellipsoid
@register_shape("ellipsoid")
class Ellipsoid(Primitive):
    """Ellipsoid (or ellipse) with semi-axes ``radii`` [m]: beta = sum (z_i / a_i)^2 - 1.

    ``z = R^T (x - c)`` are the coordinates along the principal axes, the columns of
    ``rotation``.
    """

    def __init__(
        self,
        center: ArrayLike = (0.0, 0.0, 0.0),
        radii: ArrayLike = (1.0, 1.0, 1.0),
        rotation: Rotation = None,
    ):
        self._place(center, rotation)
        a = as_point(radii, "Ellipsoid: radii", (self.dim,))
        if np.any(a <= 0.0):
            raise ShapeError(f"Ellipsoid: radii must be positive, got {a.tolist()}")
        self.radii = a
        a3 = _embed(a) + (0.0 if self.dim == 3 else np.array([0.0, 0.0, 1.0]))
        self._radius = float(a.max())
        self._arr = {"inv_a2": self._mask / a3**2, "H": np.diag(2.0 * self._mask / a3**2)}

    @classmethod
    def _canonical(
        cls, key: tuple, arr: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        return _quadric(arr["inv_a2"], 1.0, arr["H"], z, order)

    def __repr__(self) -> str:
        return f"Ellipsoid(center={self.center[: self.dim].tolist()}, radii={self.radii.tolist()})"


# ---------------------------------------------------------------------------------- box
@register_shape("box")
class Box(Primitive):
    """Box (or rectangle) with ``half_extents`` [m]: the R-function intersection of slabs.

    ``form="abs"`` (default) uses the slabs of example 1, beta_i = |z_i| - h_i; ``"squared"``
    those of (4.27)-(4.28), beta_i = z_i^2 - h_i^2. Either way beta = Z1(beta_1, Z1(beta_2,
    beta_3)) by (4.4)-(4.5) with the gradient (4.24)-(4.26); the boundary is the same box.
    (The thesis's w and h in (4.27)-(4.28) are half extents, see docs/errata.md.)
    """

    def __init__(
        self,
        center: ArrayLike = (0.0, 0.0, 0.0),
        half_extents: ArrayLike = (0.5, 0.5, 0.5),
        rotation: Rotation = None,
        form: str = "abs",
    ):
        self._place(center, rotation)
        h = as_point(half_extents, "Box: half_extents", (self.dim,))
        if np.any(h <= 0.0):
            raise ShapeError(f"Box: half_extents must be positive, got {h.tolist()}")
        if form not in ("abs", "squared"):
            raise ShapeError(f"Box: form must be 'abs' or 'squared', got {form!r}")
        self.half_extents = h
        self.form = form
        self._radius = float(np.linalg.norm(h))
        self._arr = {"h": _embed(h)}

    has_canonical_sdf = True

    @property
    def batch_key(self) -> tuple:
        return (type(self), self.dim, self.form)

    @classmethod
    def canonical_pieces(
        cls, key: tuple, params: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        _, dim, form = key
        h = params["h"]
        if form == "abs":
            slabs = np.abs(z[..., :dim]) - h[..., :dim]
            dslab = np.sign(z[..., :dim])
        else:
            slabs = z[..., :dim] ** 2 - h[..., :dim] ** 2
            dslab = 2.0 * z[..., :dim]
        G = np.zeros((*slabs.shape, 3))
        H = np.zeros((*slabs.shape, 3, 3)) if order >= 2 else None
        for i in range(dim):
            G[..., i, i] = dslab[..., i]
            if H is not None and form == "squared":
                H[..., i, i, i] = 2.0
        return slabs, G, H

    @classmethod
    def _canonical(
        cls, key: tuple, arr: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        return r_combine(*cls.canonical_pieces(key, arr, z, order))

    @classmethod
    def canonical_sdf(
        cls, key: tuple, params: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        """The box's exact signed distance (same boundary; C1 outside, one smooth piece): the
        estimator's variable step measures boxes with it. Outside, its Hessian is that of the
        distance to the nearest face, edge or corner: (D_A - u u^T) / d over the axes A the
        point is beyond."""
        dim = key[1]
        q = np.abs(z) - params["h"]
        if dim == 2:
            q[..., 2] = -np.inf  # z never binds (a prism)
        qp = np.maximum(q, 0.0)
        out = np.sqrt(dot(qp, qp))
        qmax = np.maximum(np.maximum(q[..., 0], q[..., 1]), q[..., 2])
        b = out + np.minimum(qmax, 0.0)
        sgn = np.where(z >= 0.0, 1.0, -1.0)
        if out.min() > 0.0:  # all outside
            inv_out = 1.0 / out
            g = qp * (sgn * inv_out[..., None])
            H = None
            if order >= 2:
                H = _diag((q > 0.0) * inv_out[..., None], z.shape[:-1])
                H -= g[..., :, None] * (g * inv_out[..., None])[..., None, :]
            return b, g, H
        outside = out > 0.0
        inv_out = 1.0 / np.where(outside, out, 1.0)
        face = q >= qmax[..., None]  # inside: the nearest face
        g = np.where(outside[..., None], qp * inv_out[..., None], face) * sgn
        H = None
        if order >= 2:
            u = g * outside[..., None]
            H = _diag((q > 0.0) * inv_out[..., None], z.shape[:-1])
            H -= u[..., :, None] * (u * inv_out[..., None])[..., None, :]
            H *= outside[..., None, None]
        return b, g, H

    def __repr__(self) -> str:
        return (
            f"Box(center={self.center[: self.dim].tolist()}, "
            f"half_extents={self.half_extents.tolist()}, form={self.form!r})"
        )


# ---------------------------------------------------------------------------------- half-space
@register_shape("halfspace")
class HalfSpace(Primitive):
    """The solid {x : normal . x < offset} (a floor, a wall): beta = (n . x - offset) / |n|.

    ``normal`` (2 or 3 numbers) points out of the obstacle, into free space; with a unit
    normal, ``offset`` [m] is the signed distance of the boundary plane from the origin along
    it. Both are divided by |normal| (attributes ``unit_normal`` and ``offset``), so beta is the
    exact signed distance. This is coal's ``Halfspace(n, d)`` convention.
    """

    def __init__(self, normal: ArrayLike = (0.0, 0.0, 1.0), offset: float = 0.0):
        n = as_point(normal, "HalfSpace: normal")
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise ShapeError("HalfSpace: normal must be non-zero")
        off = as_finite(offset, "HalfSpace: offset")
        self.dim = int(n.shape[0])
        self.unit_normal = _embed(n / norm)
        self.offset = off / norm
        self.center = np.zeros(3)
        self.rotation = np.eye(3)
        self._mask = _PLANE_MASK if self.dim == 2 else _SOLID_MASK
        self._radius = math.inf
        self._arr = {"n": self.unit_normal, "d": np.float64(self.offset)}

    def canonical_bound(self) -> tuple[np.ndarray, float]:
        return self.unit_normal * self.offset, math.inf

    @classmethod
    def _canonical(
        cls, key: tuple, arr: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        n = arr["n"]
        b = np.sum(n * z, axis=-1) - arr["d"]
        g = np.broadcast_to(n, z.shape).copy()
        h = np.zeros((*z.shape, 3)) if order >= 2 else None
        return b, g, h

    def evaluate(self, x: np.ndarray, order: int) -> Evaluation:  # identity frame
        return self._canonical(self.batch_key, self._arr, x, order)

    def __repr__(self) -> str:
        return f"HalfSpace(normal={self.unit_normal[: self.dim].tolist()}, offset={self.offset})"


# ---------------------------------------------------------------------------------- cylinder
@register_shape("cylinder")
class Cylinder(Primitive):
    """Solid circular cylinder along the local z axis: ``radius``, ``half_length`` [m].

    beta is the exact signed distance: with d_r = rho - r, d_z = |z| - h,
    beta = |(max(d_r, 0), max(d_z, 0))| + min(max(d_r, d_z), 0). Its zero set is that of the
    R-function Z1(rho - r, |z| - h) (4.5) of a round bar and a slab, but outside it is
    continuously differentiable (near the rims it is the distance to the rim circle), so the
    estimator treats a cylinder as one smooth piece. 3-D only (a planar cylinder is a Box).
    """

    def __init__(
        self,
        center: ArrayLike = (0.0, 0.0, 0.0),
        radius: float = 0.5,
        half_length: float = 0.5,
        rotation: Rotation = None,
    ):
        self._place(center, rotation, dims=(3,))
        self.radius = as_positive(radius, "Cylinder: radius")
        self.half_length = as_positive(half_length, "Cylinder: half_length")
        self._radius = math.hypot(self.radius, self.half_length)
        self._arr = {"r": np.float64(self.radius), "h": np.float64(self.half_length)}

    @classmethod
    def _canonical(
        cls, key: tuple, arr: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        r, hl = arr["r"], arr["h"]
        x, y, zz = z[..., 0], z[..., 1], z[..., 2]
        rho = np.sqrt(x * x + y * y)
        dr, dz = rho - r, np.abs(zz) - hl
        orr, ozz = np.maximum(dr, 0.0), np.maximum(dz, 0.0)
        out = np.sqrt(orr * orr + ozz * ozz)
        b = out + np.minimum(np.maximum(dr, dz), 0.0)
        sz = np.where(zz >= 0.0, 1.0, -1.0)
        if rho.min() > 0.0 and out.min() > 0.0:  # all outside, off the axis: no special cases
            outside, side_in = True, False
            inv_rho = 1.0 / rho
            ex, ey = x * inv_rho, y * inv_rho
            inv_out = 1.0 / out
            wr, wz = orr * inv_out, ozz * inv_out
        else:
            ok = rho > 0.0
            rho_s = np.where(ok, rho, 1.0)
            ex, ey = np.where(ok, x / rho_s, 1.0), np.where(ok, y / rho_s, 0.0)  # radial unit
            outside = out > 0.0
            inv_out = 1.0 / np.where(outside, out, 1.0)
            side_in = dr >= dz
            wr = np.where(outside, orr * inv_out, side_in * 1.0)  # radial weight of the gradient
            wz = np.where(outside, ozz * inv_out, ~side_in * 1.0)  # axial weight
        g = np.empty(z.shape)
        g[..., 0] = wr * ex
        g[..., 1] = wr * ey
        g[..., 2] = wz * sz
        H = None
        if order >= 2:
            # In the (radial, azimuthal, axial) frame: the rim's distance-to-a-circle terms and
            # the azimuthal curvature 1/rho of the side (and of the rim, weighted by wr).
            rim = (orr > 0.0) & (ozz > 0.0)
            side = ((orr > 0.0) & (ozz == 0.0)) | (~np.asarray(outside) & side_in)
            rim_inv = rim * inv_out
            c_rr = rim_inv * wz * wz
            c_rz = -(rim_inv * wr * wz * sz)
            c_tt = (rim * wr + side) / np.maximum(rho, 1e-6 * r)
            exx, eyy, exy = ex * ex, ey * ey, ex * ey
            H = np.zeros((*z.shape, 3))
            H[..., 0, 0] = c_rr * exx + c_tt * eyy
            H[..., 1, 1] = c_rr * eyy + c_tt * exx
            H[..., 0, 1] = H[..., 1, 0] = (c_rr - c_tt) * exy
            H[..., 2, 2] = rim_inv * wr * wr
            H[..., 0, 2] = H[..., 2, 0] = c_rz * ex
            H[..., 1, 2] = H[..., 2, 1] = c_rz * ey
        return b, g, H

    def __repr__(self) -> str:
        return (
            f"Cylinder(center={self.center.tolist()}, radius={self.radius}, "
            f"half_length={self.half_length})"
        )


# ---------------------------------------------------------------------------------- capsule
@register_shape("capsule")
class Capsule(Primitive):
    """Capsule: the points within ``radius`` [m] of the segment ``p0``-``p1`` (shape frame).

    beta = dist(x, segment) - radius, the exact signed distance. Planar capsules (2-D points)
    are stadium prisms. The robot's links and the leader's links are capsules; the estimator
    measures capsule obstacles in closed form (segment-segment).
    """

    def __init__(
        self, p0: ArrayLike = (0.0, 0.0, 0.0), p1: ArrayLike = (0.0, 0.0, 1.0), radius: float = 0.05
    ):
        a = as_point(p0, "Capsule: p0")
        b = as_point(p1, "Capsule: p1", (a.shape[0],))
        self.dim = int(a.shape[0])
        self.p0, self.p1 = _embed(a), _embed(b)
        self.radius = as_positive(radius, "Capsule: radius")
        self.center = np.zeros(3)
        self.rotation = np.eye(3)
        self._mask = _PLANE_MASK if self.dim == 2 else _SOLID_MASK
        u = self.p1 - self.p0
        uu = float(u @ u)
        self.length = math.sqrt(uu)
        if self.length > 1e-12:
            helper = (
                np.array([1.0, 0.0, 0.0])
                if abs(u[0]) < 0.9 * self.length
                else np.array([0.0, 1.0, 0.0])
            )
            perp = np.cross(u, helper) if self.dim == 3 else np.array([-u[1], u[0], 0.0])
        else:
            perp = np.array([1.0, 0.0, 0.0])
        perp = perp / np.linalg.norm(perp)
        self._radius = 0.5 * self.length + self.radius
        self._arr = {
            "p0": self.p0,
            "u": u,
            "uu": np.float64(uu),
            "r": np.float64(self.radius),
            "perp": perp,
            "w": self._mask,
        }

    def canonical_bound(self) -> tuple[np.ndarray, float]:
        return 0.5 * (self.p0 + self.p1), self._radius

    @classmethod
    def _canonical(
        cls, key: tuple, arr: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        p0, u, uu, w = arr["p0"], arr["u"], arr["uu"], arr["w"]
        uu_ok = uu > 1e-24
        s_raw = np.sum((z - p0) * u, axis=-1) / np.where(uu_ok, uu, 1.0)
        s = np.where(uu_ok, np.clip(s_raw, 0.0, 1.0), 0.0)
        d = (z - p0 - s[..., None] * u) * w
        rho = np.sqrt(np.sum(d * d, axis=-1))
        ok = rho > 1e-15
        g = np.where(
            ok[..., None],
            d / np.where(ok, rho, 1.0)[..., None],
            np.broadcast_to(arr["perp"], z.shape),
        )
        b = rho - arr["r"]
        hess = None
        if order >= 2:
            rho_c = np.maximum(rho, 1e-6 * arr["r"])
            lead = z.shape[:-1]
            eye = _diag(w, lead)
            interior = (s_raw > 0.0) & (s_raw < 1.0) & uu_ok
            uh = u / np.sqrt(np.where(uu_ok, uu, 1.0))[..., None] * interior[..., None]
            hess = eye - g[..., :, None] * g[..., None, :] - uh[..., :, None] * uh[..., None, :]
            hess = hess / rho_c[..., None, None]
        return b, g, hess

    def evaluate(self, x: np.ndarray, order: int) -> Evaluation:  # identity frame
        return self._canonical(self.batch_key, self._arr, x, order)

    def __repr__(self) -> str:
        return (
            f"Capsule(p0={self.p0[: self.dim].tolist()}, p1={self.p1[: self.dim].tolist()}, "
            f"radius={self.radius})"
        )


# ---------------------------------------------------------------------------------- superellipsoid
@register_shape("superellipsoid")
class Superellipsoid(Primitive):
    """Superellipsoid (superellipse when planar) of semi-axes ``radii`` and ``exponent`` e.

    beta = (sum |z_i / a_i|^e)^(1/e) - 1, the e-norm form of |x/a|^e + |y/b|^e (+ |z/c|^e) = 1
    (figure 4.10): same boundary, but homogeneous of degree one, so beta grows like a distance
    and the estimator's Newton projection converges fast. ``exponent >= 2`` (2 is the
    ellipsoid; large exponents approach the box) keeps beta convex and twice differentiable.
    The Hessian's curvature, which grows as 1 / N towards the centre, is capped within 1e-6 of
    the size from it.
    """

    def __init__(
        self,
        center: ArrayLike = (0.0, 0.0, 0.0),
        radii: ArrayLike = (1.0, 1.0, 1.0),
        exponent: float = 4.0,
        rotation: Rotation = None,
    ):
        self._place(center, rotation)
        a = as_point(radii, f"{type(self).__name__}: radii", (self.dim,))
        if np.any(a <= 0.0):
            raise ShapeError(f"{type(self).__name__}: radii must be positive, got {a.tolist()}")
        e = as_positive(exponent, f"{type(self).__name__}: exponent")
        if e < 2.0 or e > 100.0:
            raise ShapeError(f"{type(self).__name__}: exponent must be in [2, 100], got {e}")
        self.radii = a
        self.exponent = e
        a3 = _embed(a) + (0.0 if self.dim == 3 else np.array([0.0, 0.0, 1.0]))
        self._radius = float(np.linalg.norm(a))
        self._arr = {"inv_a": self._mask / a3, "e": np.float64(e)}

    @classmethod
    def _canonical(
        cls, key: tuple, arr: Mapping[str, Any], z: np.ndarray, order: int
    ) -> Evaluation:
        inv_a, e = arr["inv_a"], arr["e"]
        y = np.abs(z * inv_a)
        m = np.max(y, axis=-1)
        m_ok = m > 0.0
        m_s = np.where(m_ok, m, 1.0)
        e_ = np.asarray(e)[..., None]
        ratio = y / m_s[..., None]
        N = m * np.sum(ratio**e_, axis=-1) ** (1.0 / np.asarray(e))
        N_s = np.where(m_ok, N, 1.0)
        t = y / N_s[..., None]  # in [0, 1]
        q = t ** (e_ - 1.0) * np.sign(z)
        b = N - 1.0
        g = np.where(m_ok[..., None], q * inv_a, 0.0)
        hess = None
        if order >= 2:
            qa = g
            # The curvature of the e-norm grows as 1 / N at the centre: capped at 1e-6 of the
            # size, as the capsule's and the cylinder's (a subnormal point overflowed).
            coef = ((np.asarray(e) - 1.0) / np.maximum(N_s, 1e-6))[..., None, None]
            d = t ** (e_ - 2.0) * inv_a * inv_a
            hess = coef * (_diag(d, z.shape[:-1]) - qa[..., :, None] * qa[..., None, :])
            hess = np.where(m_ok[..., None, None], hess, 0.0)
        return b, g, hess

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(center={self.center[: self.dim].tolist()}, "
            f"radii={self.radii.tolist()}, exponent={self.exponent})"
        )


@register_shape("superellipse")
class Superellipse(Superellipsoid):
    """The planar superellipse |x/a|^e + |y/b|^e = 1 of figure 4.10 (a prism along z)."""

    def __init__(
        self,
        center: ArrayLike = (0.0, 0.0),
        radii: ArrayLike = (1.0, 0.2),
        exponent: float = 4.0,
        rotation: Rotation = None,
    ):
        if np.asarray(center).shape != (2,):
            raise ShapeError(f"Superellipse: center must be 2 numbers, got {center!r}")
        super().__init__(center, radii, exponent, rotation)

    @property
    def batch_key(self) -> tuple:
        return (Superellipsoid, self.dim)
