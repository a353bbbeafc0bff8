"""R-functions: intersection Z1 (4.5) and union Z2 (4.6) of implicit shapes, n-ary by (4.4).

    Z1(b1, b2) = b1 + b2 + |b1 - b2|   (= 2 max(b1, b2): inside iff inside both)
    Z2(b1, b2) = b1 + b2 - |b1 - b2|   (= 2 min(b1, b2): inside iff inside either)
    Z(b1, ..., bn) = Z(b1, Z(b2, ..., bn))                                          (4.4)

The gradient is the closed form (4.19)-(4.26): grad Z = J_beta^T P with
P_i = phi_i * prod_{j<i} (2 - phi_j) and P_n = prod_{j<n} (2 - phi_j), where, correcting the
erratum of (4.21)/(4.22) (the two are swapped in the thesis; see docs/errata.md),

    phi_i = dZ1/dbeta_i = 1 + sign(beta_i - Z^{i+1})    (intersection)
    phi_i = dZ2/dbeta_i = 1 - sign(beta_i - Z^{i+1})    (union).

Because Z is piecewise linear in the betas, its Hessian is sum_i P_i Hess(beta_i) away from the
switching surfaces. At a tie (beta_i = Z^{i+1}) sign(0) = 0 and both sides get weight one: the
gradient is then the sum of the two one-sided gradients, never zero on a boundary corner.

Z1 and Z2 are evaluated as 2 max(b1, b2) and 2 min(b1, b2), which equal (4.5) and (4.6) in
exact arithmetic. The literal sums cancel in floating point when |b2| << |b1| (Z2(1, 1e-24)
evaluates to 0, not 2e-24) and would lose the sign property (4.1) there.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.base import Evaluation, Shape, register_shape

__all__ = ["Intersection", "Union", "r_chain", "r_combine", "z1", "z2"]


def z1(b1: ArrayLike, b2: ArrayLike) -> np.ndarray:
    """Intersection R-function (4.5) of two implicit values: b1 + b2 + |b1 - b2|."""
    return 2.0 * np.maximum(b1, b2)


def z2(b1: ArrayLike, b2: ArrayLike) -> np.ndarray:
    """Union R-function (4.6) of two implicit values: b1 + b2 - |b1 - b2|."""
    return 2.0 * np.minimum(b1, b2)


def r_chain(values: ArrayLike, union: bool) -> tuple[np.ndarray, np.ndarray]:
    """The recursive R-function (4.4) of ``values`` ``(..., n)`` and its partials P (4.26).

    Returns ``(Z (...), P (..., n))`` with ``P[..., i] = dZ / dbeta_i`` (erratum-corrected).
    """
    values = np.asarray(values, dtype=float)
    n = values.shape[-1]
    z = values[..., n - 1]
    phis: list[Any] = [None] * (n - 1)
    for i in range(n - 2, -1, -1):
        b = values[..., i]
        sgn = np.sign(b - z)
        if union:
            z = 2.0 * np.minimum(b, z)
            phis[i] = 1.0 - sgn
        else:
            z = 2.0 * np.maximum(b, z)
            phis[i] = 1.0 + sgn
    P = np.empty(values.shape)
    prod = np.ones(values.shape[:-1])
    for i in range(n - 1):
        P[..., i] = phis[i] * prod
        prod = prod * (2.0 - phis[i])
    P[..., n - 1] = prod
    return z, P


def r_combine(
    b: np.ndarray, G: np.ndarray, H: np.ndarray | None = None, union: bool = False
) -> Evaluation:
    """Z of pieces ``b`` (..., n) with its gradient J_beta^T P (4.24) from the piece gradients
    ``G`` (..., n, 3), and its Hessian sum_i P_i H_i from ``H`` (..., n, 3, 3) if given."""
    z, P = r_chain(b, union)
    g = np.sum(P[..., None] * G, axis=-2)
    h = None if H is None else np.sum(P[..., None, None] * H, axis=-3)
    return z, g, h


class _Composite(Shape):
    union: bool = False

    def __init__(self, *shapes: Shape | Sequence[Shape]):
        items: tuple[object, ...] = shapes
        if len(shapes) == 1 and isinstance(shapes[0], (list, tuple)):
            items = tuple(shapes[0])
        if len(items) == 0:
            raise ShapeError(f"{self.kind}: shapes must hold at least one shape")
        members = []
        for i, s in enumerate(items):
            if not isinstance(s, Shape):
                raise ShapeError(f"{self.kind}: shapes[{i}] must be a Shape, got {s!r}")
            members.append(s)
        self.shapes: tuple[Shape, ...] = tuple(members)
        self.dim = 2 if all(s.dim == 2 for s in self.shapes) else 3

    def evaluate(self, x: np.ndarray, order: int) -> Evaluation:
        parts = [s.evaluate(x, order) for s in self.shapes]
        values = np.stack([p[0] for p in parts], axis=-1)
        z, P = r_chain(values, self.union)
        g = cast(np.ndarray, sum(P[..., i, None] * parts[i][1] for i in range(len(parts))))
        h = None
        if order >= 2:
            h = cast(
                np.ndarray, sum(P[..., i, None, None] * parts[i][2] for i in range(len(parts)))
            )
        return z, g, h

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(map(repr, self.shapes))})"


@register_shape("intersection")
class Intersection(_Composite):
    """The intersection of shapes by the R-function Z1 (4.2), (4.4), (4.5); convex if all are.

    ``Intersection(a, b, c)`` (or a list) evaluates Z1(a, Z1(b, c)) with the exact gradient
    (4.24)-(4.26). Inside iff inside every shape.
    """

    union = False

    def __init__(self, *shapes: Shape | Sequence[Shape]):
        super().__init__(*shapes)
        self.convex = all(s.convex for s in self.shapes)

    def evaluate_pieces(self, x: np.ndarray, order: int) -> Evaluation:
        parts = [s.evaluate_pieces(x, order) for s in self.shapes]
        b = np.concatenate([p[0] for p in parts], axis=-1)
        G = np.concatenate([p[1] for p in parts], axis=-2)
        H = None if order < 2 else np.concatenate([p[2] for p in parts], axis=-3)
        return b, G, H

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        # Any member's bound holds the intersection; take the tightest finite one, preferring
        # true spheres (3-D) over planar cylinders when the composite is 3-D.
        best = None
        for s in self.shapes:
            c, r = s.bounding_sphere()
            if self.dim == 3 and s.dim == 2:
                continue
            if best is None or r < best[1]:
                best = (c, r)
        return best if best is not None else (np.zeros(3), np.inf)


@register_shape("union")
class Union(_Composite):
    """The union of shapes by the R-function Z2 (4.3), (4.4), (4.6); e.g. the strange cross.

    Inside iff inside any shape. In general not convex: the estimator measures each convex
    piece (:meth:`pieces`) on its own and keeps the closest, which is exact for a union.
    """

    union = True

    def __init__(self, *shapes: Shape | Sequence[Shape]):
        super().__init__(*shapes)
        self.convex = len(self.shapes) == 1 and self.shapes[0].convex

    def pieces(self) -> tuple[Shape, ...]:
        out: list[Shape] = []
        for s in self.shapes:
            out.extend(s.pieces())
        return tuple(out)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        spheres = [s.bounding_sphere() for s in self.shapes]
        if any(not np.isfinite(r) for _, r in spheres) or (
            self.dim == 3 and any(s.dim == 2 for s in self.shapes)
        ):
            return np.zeros(3), np.inf
        centers = np.array([c for c, _ in spheres])
        c = centers.mean(axis=0)
        r = max(float(np.linalg.norm(ci - c)) + ri for ci, ri in spheres)
        return c, r
