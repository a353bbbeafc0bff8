"""Conservative polytopes of convex implicit shapes: the exact judge of shapes coal lacks.

coal has no superellipsoid and no R-function intersection. :func:`outer_polytope` builds,
for a bounded convex shape S (beta convex, thesis (4.1)), a convex polytope P that
*contains* S and is within a stated, computed distance ``error_bound`` of it:

- **Containment.** P is the intersection of supporting half-spaces {x : g . (x - p) <= 0}
  at points p with beta(p) >= 0 and g = grad beta(p). For a convex beta the gradient is a
  subgradient, beta(x) >= beta(p) + g . (x - p), so every x of S (beta(x) <= 0) satisfies
  g . (x - p) <= 0: S is inside P. This holds at edges and corners too, where the
  R-functions' gradient is a positive sum of the faces' (docs/geometry.md).
- **The bound.** The distance from a point of P to S is convex, so its largest value is at
  a vertex v of P. Along the ray from an interior point c through v, bisection finds a point
  q with beta(q) <= 0 (q in S), and |v - q| >= dist(v, S). So
  ``error_bound = max_v |v - q(v)|`` bounds the Hausdorff distance between P and S from
  above. The polytope is refined (supporting planes added at the radial projections of the
  worst vertices) until the bound is below the requested ``tolerance``.

Hence, for any body C outside P, dist(C, P) <= dist(C, S) <= dist(C, P) + error_bound: the
distance to P (exact through coal's GJK on a :class:`coal.Convex`) is a lower bound of the
true distance, too small by at most ``error_bound``; and an overlap with S is always an
overlap with P (the judge never misses a collision; it may report one within
``error_bound`` of contact). On overlap, coal's EPA depth on P is at least the depth on S.

Non-convex composites are first written as unions of convex intersections
(:func:`convex_pieces`, the distributive law of the R-functions' sets), each piece its own
polytope: the distance to a union is the smallest of its pieces'.

Lengths in metres, in the shape's own frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import coal
import numpy as np
from scipy.optimize import minimize
from scipy.spatial import HalfspaceIntersection

from escort.errors import ShapeError
from escort.geometry.base import Shape
from escort.geometry.rfunctions import Intersection, Union

__all__ = [
    "DEFAULT_TOLERANCE",
    "OuterPolytope",
    "convex_pieces",
    "outer_polytope",
    "polytope_to_coal",
]

#: Default bound [m] on how much the judged distance to a meshed shape may fall short of the
#: true one (the polytope's Hausdorff distance to the shape).
DEFAULT_TOLERANCE = 1e-3

#: Supporting planes of the first polytope (a Fibonacci sphere of directions).
INITIAL_PLANES = 400

#: Most supporting planes a polytope may have before :func:`outer_polytope` gives up.
MAX_PLANES = 20000

#: Bisection steps of a radial projection (relative precision 2^-60 of the ray's length).
BISECTION_STEPS = 60


@dataclass(frozen=True)
class OuterPolytope:
    """A convex polytope holding a shape: ``vertices`` (V, 3) [m], the supporting planes
    ``normals`` (F, 3) (unit) and ``offsets`` (F,) [m] (the polytope is normals @ x <=
    offsets), ``interior`` (3,) a point strictly inside the shape, and ``error_bound`` [m]:
    every point of the polytope is within it of the shape."""

    vertices: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    interior: np.ndarray
    error_bound: float


def convex_pieces(shape: Shape) -> list[Shape]:
    """Convex shapes whose union is ``shape``: unions are split, and an intersection with a
    non-convex member is distributed over its members' pieces, A & (B | C) = (A & B) |
    (A & C). Nested intersections are flattened."""
    if isinstance(shape, Union):
        return [piece for member in shape.shapes for piece in convex_pieces(member)]
    if isinstance(shape, Intersection):
        choices = [convex_pieces(member) for member in shape.shapes]
        out = []
        for combo in product(*choices):
            flat: list[Shape] = []
            for member in combo:
                flat.extend(member.shapes if isinstance(member, Intersection) else [member])
            out.append(flat[0] if len(flat) == 1 else Intersection(*flat))
        return out
    if not shape.convex:
        raise ShapeError(f"{shape!r} is not convex and not a union of convex pieces")
    return [shape]


def _fibonacci_directions(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = math.pi * (1.0 + math.sqrt(5.0)) * i
    rho = np.sqrt(1.0 - z * z)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=-1)


def _interior_point(shape: Shape) -> tuple[np.ndarray, float]:
    """A point c strictly inside ``shape`` (beta(c) < 0), the deepest one found by
    minimizing beta from the best of a few samples of its bounding sphere, and the radius
    of that sphere [m]."""
    center, radius = shape.bounding_sphere()
    if not math.isfinite(radius):
        raise ShapeError(f"{shape!r} is unbounded; only bounded shapes can be meshed")
    rng = np.random.default_rng(0)  # a fixed seed: the same shape gives the same polytope
    samples = center + radius * rng.uniform(-1.0, 1.0, size=(4096, 3))
    start = samples[np.argmin(shape.value(samples))]
    best = minimize(lambda x: float(shape.value(x)), start, method="Nelder-Mead")
    c = best.x if best.fun < shape.value(start) else start
    if not shape.value(c) < 0.0:
        raise ShapeError(f"{shape!r} has no interior point; it cannot be meshed")
    return np.asarray(c, float), float(radius + np.linalg.norm(c - center))


def _radial_projection(
    shape: Shape, c: np.ndarray, directions: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """Bisection along rays c + t u for the boundary: (inner, outer) points (N, 3) with
    beta(inner) <= 0 <= beta(outer), a relative 2^-60 of ``reach`` [m] apart."""
    lo = np.zeros(len(directions))
    hi = np.full(len(directions), 1.05 * reach)
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        inside = shape.value(c + mid[:, None] * directions) <= 0.0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    return c + lo[:, None] * directions, c + hi[:, None] * directions


def _supporting_planes(shape: Shape, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (N, 3) and offsets (N,) of the half-spaces g . (x - p) <= 0 at boundary
    points with beta(p) >= 0 (each holds the whole convex shape)."""
    g = shape.gradient(points)
    norm = np.linalg.norm(g, axis=-1)
    if not np.all(norm > 0.0):
        raise ShapeError(f"{shape!r}: zero gradient on the boundary; it cannot be meshed")
    n = g / norm[:, None]
    return n, np.einsum("ij,ij->i", n, points)


def _vertices(normals: np.ndarray, offsets: np.ndarray, interior: np.ndarray) -> np.ndarray:
    """The vertices (V, 3) of {x : normals @ x <= offsets} (qhull, through scipy)."""
    halfspaces = np.hstack([normals, -offsets[:, None]])
    return HalfspaceIntersection(halfspaces, interior).intersections


def _gaps(
    shape: Shape, c: np.ndarray, vertices: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """Upper bounds (V,) [m] of each vertex's distance to the shape, and the outer radial
    projections (V, 3) of the vertices (where refining planes go)."""
    offset = vertices - c
    length = np.linalg.norm(offset, axis=-1)
    directions = offset / np.maximum(length, 1e-300)[:, None]
    inner, outer = _radial_projection(shape, c, directions, reach)
    return np.linalg.norm(vertices - inner, axis=-1), outer


def outer_polytope(
    shape: Shape, tolerance: float = DEFAULT_TOLERANCE, max_planes: int = MAX_PLANES
) -> OuterPolytope:
    """The conservative polytope of a bounded convex 3-D ``shape`` (module docstring), with
    an ``error_bound`` [m] at most ``tolerance`` [m]; raises :class:`ShapeError` for planar,
    unbounded or non-convex shapes, or when ``max_planes`` planes do not reach the
    tolerance."""
    if shape.dim != 3:
        raise ShapeError(f"{shape!r} is planar (a prism without end); it cannot be meshed")
    if not shape.convex:
        raise ShapeError(f"{shape!r} is not convex; mesh its convex_pieces() one by one")
    if not (math.isfinite(tolerance) and tolerance > 0.0):
        raise ShapeError(f"tolerance must be a positive length [m], got {tolerance!r}")
    c, reach = _interior_point(shape)
    _, outer = _radial_projection(shape, c, _fibonacci_directions(INITIAL_PLANES), reach)
    normals, offsets = _supporting_planes(shape, outer)
    while True:
        vertices = _vertices(normals, offsets, c)
        gaps, projections = _gaps(shape, c, vertices, reach)
        bound = float(gaps.max())
        if bound <= tolerance:
            return OuterPolytope(vertices, normals, offsets, c, bound)
        worst = np.flatnonzero(gaps > 0.5 * tolerance)
        if len(normals) + len(worst) > max_planes:
            raise ShapeError(
                f"{shape!r}: {len(normals)} supporting planes bound the mesh error only to "
                f"{bound * 1e3:.3g} mm (asked {tolerance * 1e3:.3g} mm)"
            )
        n_new, b_new = _supporting_planes(shape, projections[worst])
        normals = np.vstack([normals, n_new])
        offsets = np.concatenate([offsets, b_new])


def polytope_to_coal(polytope: OuterPolytope) -> coal.Convex:
    """The polytope as a :class:`coal.Convex` (its vertices' convex hull, by qhull in coal),
    measured exactly by GJK, with EPA depths on overlap."""
    points = coal.StdVec_Vec3s()
    points.extend(list(polytope.vertices))
    return coal.Convex.convexHull(points, True, None)
