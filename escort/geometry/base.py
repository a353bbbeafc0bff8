"""The implicit-shape interface (thesis section 4.1) and the shape registry.

A shape is an implicit function beta(x) of a point x in the shape's own frame with (4.1):
beta < 0 inside, beta = 0 on the boundary, beta > 0 outside. Every shape evaluates beta, its
gradient and (for the estimator's variable step) its Hessian in closed form, vectorized over
points ``x`` of shape ``(..., 3)``.

Planar shapes (``dim == 2``: circle, ellipse, rectangle, superellipse, line half-plane...) are
prisms: extruded along the local z axis without end, so that the same 3-D machinery serves the
planar chapters. They accept ``(..., 2)`` points too, and then return 2-D gradients. Their
gradient never has a z component, so their normals stay in the plane.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from escort.errors import ShapeError

__all__ = ["SHAPES", "Shape", "as_positive", "register_shape"]

#: Shape classes by the name a scenario file uses ("sphere", "box", "union", ...).
SHAPES: dict[str, type[Shape]] = {}

#: Gradients shorter than this are treated as zero (centres of symmetric shapes).
TINY_GRADIENT = 1e-30


def register_shape(name: str):
    """Class decorator: record ``cls`` in :data:`SHAPES` under ``name``."""

    def deco(cls):
        cls.kind = name
        SHAPES[name] = cls
        return cls

    return deco


def as_positive(value, name: str) -> float:
    """A finite, strictly positive float (a length [m], an exponent...)."""
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a positive number, got {value!r}") from exc
    if not math.isfinite(out) or out <= 0.0:
        raise ShapeError(f"{name} must be a positive finite number, got {value!r}")
    return out


class Shape(ABC):
    """An implicit shape beta(x) in its local frame (4.1); subclasses implement :meth:`_eval`.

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
    def _eval(self, x: np.ndarray, order: int):
        """beta ``(...)``, gradient ``(..., 3)`` and, if ``order >= 2``, Hessian ``(..., 3, 3)``.

        ``x`` is ``(..., 3)`` in the shape frame. Returns ``(beta, grad, hess_or_None)``.
        """

    @abstractmethod
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre ``(3,)`` [m] and radius [m] of a sphere holding the shape (local frame).

        For planar shapes it is a circle in the local xy-plane (a cylinder along z). The
        radius is ``inf`` for unbounded shapes (half-spaces).
        """

    def _eval_pieces(self, x: np.ndarray, order: int):
        """The convex pieces of an intersection-like shape: beta_i ``(..., n)``, their
        gradients ``(..., n, 3)`` (the J_beta of (4.25)) and Hessians ``(..., n, 3, 3)``.

        beta is Z1 of the pieces (4.4)-(4.5); a smooth shape is its own single piece. The
        estimator's variable step keeps the pieces apart to handle edges and corners.
        """
        b, g, h = self._eval(x, order)
        return b[..., None], g[..., None, :], None if h is None else h[..., None, :, :]

    def pieces(self) -> tuple[Shape, ...]:
        """The convex pieces whose union is this shape (itself unless it is a union)."""
        return (self,)

    # ----------------------------------------------------------------- public API
    def value(self, x) -> np.ndarray:
        """beta(x) (4.1): negative inside, zero on the boundary, positive outside."""
        x3, _ = self._prepare(x)
        return self._eval(x3, 1)[0]

    def gradient(self, x) -> np.ndarray:
        """grad beta(x), same shape as ``x``."""
        return self.value_and_gradient(x)[1]

    def value_and_gradient(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(beta(x), grad beta(x)) in one evaluation."""
        x3, planar = self._prepare(x)
        b, g, _ = self._eval(x3, 1)
        return b, (g[..., :2] if planar else g)

    def hessian(self, x) -> np.ndarray:
        """The Hessian of beta, ``(..., n, n)``; zero where beta is piecewise linear."""
        x3, planar = self._prepare(x)
        h = self._eval(x3, 2)[2]
        return h[..., :2, :2] if planar else h

    def normal(self, x) -> np.ndarray:
        """Unit outward normal n = grad beta / |grad beta| (section 4.3), defined everywhere.

        Where the gradient vanishes (the centre of a sphere, ellipsoid or box) the normal is
        the direction from the bounding-sphere centre, or the local x axis at that centre. For
        planar shapes it is always in the xy-plane.
        """
        x3, planar = self._prepare(x)
        g = self._eval(x3, 1)[1]
        n = self._unit_or_fallback(x3, g)
        return n[..., :2] if planar else n

    def contains(self, x) -> np.ndarray:
        """True where x is inside or on the boundary (beta <= 0)."""
        return self.value(x) <= 0.0

    # ----------------------------------------------------------------- helpers
    def _prepare(self, x) -> tuple[np.ndarray, bool]:
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] not in (2, 3):
            raise ShapeError(
                f"{self.kind}: points must have shape (..., 3) or (..., 2), got {x.shape}"
            )
        if x.shape[-1] == 3:
            return x, False
        if self.dim != 2:
            raise ShapeError(
                f"{self.kind} is a 3-D shape: points must have shape (..., 3), got {x.shape}"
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
