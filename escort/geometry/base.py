"""The implicit-shape interface (thesis section 4.1) and the shape registry.

A shape is an implicit function beta(x) of a point x in the shape's own frame with (4.1):
beta < 0 inside, beta = 0 on the boundary, beta > 0 outside. Every shape evaluates beta, its
gradient and (for the estimator's variable step) its Hessian in closed form, vectorized over
points ``x`` of shape ``(..., 3)``.

Planar shapes (``dim == 2``: circle, ellipse, rectangle, superellipse, line half-plane...) are
prisms: extruded along the local z axis without end, so that the same 3-D machinery serves the
planar chapters. They accept ``(..., 2)`` points too, and then return 2-D gradients. Their
gradient never has a z component, so their normals stay in the plane. Where a finite solid is
needed (closed forms, coal) a prism is :data:`PRISM_HALF_LENGTH` long each way.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.checks import as_points, as_positive
from escort.geometry.registry import register

__all__ = [
    "PRISM_HALF_LENGTH",
    "SHAPES",
    "TINY_GRADIENT",
    "Evaluation",
    "Shape",
    "as_positive",
    "register_shape",
]

#: Shape classes by the name a scenario file uses ("sphere", "box", "union", ...).
SHAPES: dict[str, type[Shape]] = {}

#: Gradients shorter than this are treated as zero (centres of symmetric shapes).
TINY_GRADIENT = 1e-30

#: Half-length [m] standing in for "without end" along the axis of planar prisms where a
#: finite solid is needed (the estimator's closed forms, coal's shapes).
PRISM_HALF_LENGTH = 1.0e3

#: beta, gradient and Hessian (or None) of a shape: ``(b (...), g (..., 3), H (..., 3, 3))``;
#: as pieces (:meth:`Shape.evaluate_pieces`) each gets a piece axis n before the point axes.
Evaluation = tuple[np.ndarray, np.ndarray, np.ndarray | None]


def register_shape(name: str) -> Callable[[type[Shape]], type[Shape]]:
    """Class decorator: record ``cls`` in :data:`SHAPES` under ``name``."""
    return register(SHAPES, name)


class Shape(ABC):
    """An implicit shape beta(x) in its local frame (4.1); subclasses implement :meth:`evaluate`
    and :meth:`bounding_sphere`.

    Attributes:
        kind: registry name.
        dim: 3 for solids, 2 for planar shapes (prisms along the local z axis).
        convex: whether the inside is convex (the estimator's convergence needs it).
    """

    kind: ClassVar[str] = "shape"
    dim: int = 3
    convex: bool = True

    # ----------------------------------------------------------------- to implement
    @abstractmethod
    def evaluate(self, x: np.ndarray, order: int) -> Evaluation:
        """beta ``(...)``, gradient ``(..., 3)`` and, if ``order >= 2``, Hessian ``(..., 3, 3)``
        (else None) at points ``x`` ``(..., 3)`` of the shape frame.

        The unchecked kernel behind :meth:`value` and its siblings: ``x`` must be a finite
        float array ``(..., 3)``. The estimators call it on inputs they have checked once.
        """

    @abstractmethod
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre ``(3,)`` [m] and radius [m] of a sphere holding the shape (local frame).

        For planar shapes it is a circle in the local xy-plane (a cylinder along z). The
        radius is ``inf`` for unbounded shapes (half-spaces).
        """

    def evaluate_pieces(self, x: np.ndarray, order: int) -> Evaluation:
        """The convex pieces of an intersection-like shape: beta_i ``(..., n)``, their
        gradients ``(..., n, 3)`` (the J_beta of (4.25)) and Hessians ``(..., n, 3, 3)``.

        beta is Z1 of the pieces (4.4)-(4.5); a smooth shape is its own single piece. The
        estimator's variable step keeps the pieces apart to handle edges and corners.
        Unchecked, as :meth:`evaluate`.
        """
        b, g, h = self.evaluate(x, order)
        return b[..., None], g[..., None, :], None if h is None else h[..., None, :, :]

    def pieces(self) -> tuple[Shape, ...]:
        """The convex pieces whose union is this shape (itself unless it is a union)."""
        return (self,)

    # ----------------------------------------------------------------- public API
    # Points ``x`` are ``(..., 3)`` (or ``(..., 2)`` for planar shapes) [m], finite: anything
    # else raises ShapeError naming the method and the shape expected.
    def value(self, x: ArrayLike) -> np.ndarray:
        """beta(x) (4.1), ``(...)``: negative inside, zero on the boundary, positive outside."""
        x3, _ = self._prepare(x, "value")
        return self.evaluate(x3, 1)[0]

    def gradient(self, x: ArrayLike) -> np.ndarray:
        """grad beta(x), same shape as ``x``."""
        x3, planar = self._prepare(x, "gradient")
        g = self.evaluate(x3, 1)[1]
        return g[..., :2] if planar else g

    def value_and_gradient(self, x: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(beta(x), grad beta(x)) in one evaluation."""
        x3, planar = self._prepare(x, "value_and_gradient")
        b, g, _ = self.evaluate(x3, 1)
        return b, (g[..., :2] if planar else g)

    def hessian(self, x: ArrayLike) -> np.ndarray:
        """The Hessian of beta, ``(..., n, n)``; zero where beta is piecewise linear."""
        x3, planar = self._prepare(x, "hessian")
        h = self.evaluate(x3, 2)[2]
        assert h is not None  # order 2 always returns one
        return h[..., :2, :2] if planar else h

    def normal(self, x: ArrayLike) -> np.ndarray:
        """Unit outward normal n = grad beta / |grad beta| (section 4.3), defined everywhere.

        Where the gradient vanishes (the centre of a sphere, ellipsoid or box) the normal is
        the direction from the bounding-sphere centre, or the local x axis at that centre. For
        planar shapes it is always in the xy-plane.
        """
        x3, planar = self._prepare(x, "normal")
        n = self._unit_or_fallback(x3, self.evaluate(x3, 1)[1])
        return n[..., :2] if planar else n

    def contains(self, x: ArrayLike) -> np.ndarray:
        """True where x is inside or on the boundary (beta <= 0)."""
        x3, _ = self._prepare(x, "contains")
        return self.evaluate(x3, 1)[0] <= 0.0

    # ----------------------------------------------------------------- helpers
    def _prepare(self, x: ArrayLike, method: str) -> tuple[np.ndarray, bool]:
        """Checked points as ``(..., 3)`` and whether they were given as ``(..., 2)``."""
        x = as_points(x, f"{type(self).__name__}.{method}")
        if x.shape[-1] == 3:
            return x, False
        if self.dim != 2:
            raise ShapeError(
                f"{type(self).__name__}.{method}: x must be points of shape (..., 3) [m] "
                f"({self.kind} is a 3-D shape), got shape {x.shape}"
            )
        return np.concatenate([x, np.zeros((*x.shape[:-1], 1))], axis=-1), True

    def _unit_or_fallback(self, x3: np.ndarray, g: np.ndarray) -> np.ndarray:
        gn = np.sqrt(np.sum(g * g, axis=-1))
        ok = gn > TINY_GRADIENT
        n = g / np.where(ok, gn, 1.0)[..., None]
        if np.all(ok):
            return n
        c, _ = self.bounding_sphere()
        r = x3 - c
        if self.dim == 2:
            r = r * np.array([1.0, 1.0, 0.0])
        rn = np.sqrt(np.sum(r * r, axis=-1))
        rok = rn > 1e-12
        fallback = np.where(
            rok[..., None], r / np.where(rok, rn, 1.0)[..., None], np.array([1.0, 0.0, 0.0])
        )
        return np.where(ok[..., None], n, fallback)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dim={self.dim})"
