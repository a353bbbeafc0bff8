"""Conservative polytopes of implicit shapes, against dense sampling of the shapes: uniform
samples of the solid, and fine local grids of it where the bound is to hold."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from escort.errors import ShapeError
from escort.geometry import (
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    HalfSpace,
    Intersection,
    Sphere,
    Superellipse,
    Superellipsoid,
    Union,
)
from escort.geometry.exact import to_coal
from escort.geometry.mesh import (
    DEFAULT_TOLERANCE,
    convex_pieces,
    outer_polytope,
    polytope_to_coal,
)
from escort.spatial import frame_with_z

SHAPES = {
    "superellipsoid e=4": Superellipsoid([0.0, 0.0, 0.0], [0.2, 0.1, 0.15], 4.0),
    "superellipsoid e=100, rotated": Superellipsoid(
        [0.1, 0.0, 0.0], [0.2, 0.1, 0.15], 100.0, rotation=[0.3, 0.2, 0.1]
    ),
    "thin superellipsoid": Superellipsoid([0.0, 0.0, 0.0], [0.3, 0.03, 0.05], 2.5),
    "sphere & box": Intersection(Sphere([0, 0, 0], 0.2), Box([0, 0, 0], [0.15, 0.15, 0.15])),
    "cylinder & box": Intersection(
        Cylinder([0, 0, 0], 0.1, 0.2, rotation=[0.5, 0, 0]), Box([0.05, 0, 0], [0.1, 0.2, 0.2])
    ),
    "capsule & half-space": Intersection(
        Capsule([0, 0, 0], [0.3, 0, 0], 0.08), HalfSpace([0, 0, 1], 0.02)
    ),
}


@pytest.fixture(scope="module")
def polytopes():
    return {name: outer_polytope(shape) for name, shape in SHAPES.items()}


def _volume_samples(shape, n, rng):
    """Points of the shape: uniform samples of its bounding cube that beta says are inside."""
    c, r = shape.bounding_sphere()
    x = c + rng.uniform(-r, r, size=(n, 3))
    return x[shape.value(x) <= 0.0]


@pytest.mark.parametrize("name", list(SHAPES))
def test_the_polytope_holds_every_sample_of_the_shape(name, polytopes):
    """Containment, the source of the lower bound: 100k samples of the polytope's bounding
    box (which holds the shape if the polytope does, and is tight enough to give thousands of
    points of a thin shape), each point of the shape inside the polytope."""
    p, shape = polytopes[name], SHAPES[name]
    lo, hi = p.vertices.min(axis=0), p.vertices.max(axis=0)
    x = np.random.default_rng(0).uniform(lo, hi, size=(100_000, 3))
    inside = x[shape.value(x) <= 0.0]
    assert len(inside) > 10_000
    assert (inside @ p.normals.T - p.offsets).max() <= 1e-12
    c, r = shape.bounding_sphere()  # and nothing of the shape outside that box
    wide = c + np.random.default_rng(1).uniform(-r, r, size=(100_000, 3))
    wide = wide[shape.value(wide) <= 0.0]
    assert np.all((wide >= lo - 1e-12) & (wide <= hi + 1e-12))
    assert 0.0 < p.error_bound <= DEFAULT_TOLERANCE


def _local_inside_samples(shape, center, half_width, spacing):
    """The points of a regular grid (``spacing`` [m]) in the cube of ``half_width`` [m]
    about ``center`` that are inside the shape: any point of the shape in the cube has one
    within sqrt(3) ``spacing`` (the grid's covering radius, generously) at these scales."""
    ticks = np.arange(-half_width, half_width + 0.5 * spacing, spacing)
    grid = center + np.stack(np.meshgrid(ticks, ticks, ticks, indexing="ij"), -1).reshape(-1, 3)
    return grid[shape.value(grid) <= 0.0]


@pytest.mark.parametrize("name", list(SHAPES))
def test_vertices_are_within_the_bound_of_the_shape(name, polytopes):
    """The bound is the polytope's Hausdorff distance to the shape, largest at its vertices:
    a fine grid about each of the farthest vertices has a point of the shape within it."""
    shape, p = SHAPES[name], polytopes[name]
    far = np.argsort(-np.linalg.norm(p.vertices - p.interior, axis=1))[:6]
    rng = np.random.default_rng(1)
    sample = np.concatenate([far, rng.choice(len(p.vertices), 6, replace=False)])
    spacing = p.error_bound / 12
    for v in p.vertices[sample]:
        near = _local_inside_samples(shape, v, 1.2 * p.error_bound, spacing)
        assert len(near), "no point of the shape within the bound"
        assert np.linalg.norm(near - v, axis=1).min() <= p.error_bound + np.sqrt(3) * spacing


def _coal_distance(geometry, a, b, radius):
    """coal's distance and the witness point on ``geometry`` for the capsule a-b."""
    cap = coal.Capsule(radius, float(np.linalg.norm(b - a)))
    tf = coal.Transform3s(frame_with_z((b - a) / np.linalg.norm(b - a)), 0.5 * (a + b))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    d = coal.distance(cap, tf, geometry, coal.Transform3s(), req, res)
    return d, np.array(res.getNearestPoint2())


def _capsule_distance(points, a, b, radius):
    u = b - a
    s = np.clip((points - a) @ u / (u @ u), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * u), axis=1).min() - radius


@pytest.mark.parametrize("name", list(SHAPES))
def test_judged_distance_is_a_lower_bound_within_the_bound(name, polytopes):
    """Random capsules: the judged distance (coal on the polytope) is at most the distance to
    any sample of the shape (300k in its bounding cube), and a fine grid of the shape about
    the judged witness point has a point no farther than the judged distance plus the
    bound (and the grid's covering radius)."""
    shape, p = SHAPES[name], polytopes[name]
    geometry = polytope_to_coal(p)
    rng = np.random.default_rng(2)
    inside = _volume_samples(shape, 300_000, rng)
    c, r = shape.bounding_sphere()
    radius, spacing = 0.03, p.error_bound / 10
    for _ in range(25):
        a = c + rng.normal(size=3) * 1.5 * r
        b = a + rng.normal(size=3) * 0.2
        judged, witness = _coal_distance(geometry, a, b, radius)
        if judged <= 0.0:
            continue  # overlaps: test_overlaps_are_never_missed
        assert judged <= _capsule_distance(inside, a, b, radius) + 1e-9
        near = _local_inside_samples(shape, witness, 1.2 * p.error_bound, spacing)
        assert len(near), "no point of the shape near the witness"
        local = _capsule_distance(near, a, b, radius)
        assert local <= judged + p.error_bound + np.sqrt(3) * spacing


@pytest.mark.parametrize("name", list(SHAPES))
def test_overlaps_are_never_missed(name, polytopes):
    """Capsules through points of the shape: the judged distance is negative."""
    shape, p = SHAPES[name], polytopes[name]
    geometry = polytope_to_coal(p)
    rng = np.random.default_rng(3)
    inside = _volume_samples(shape, 100_000, rng)[:30]
    for x in inside:
        u = rng.normal(size=3)
        u *= 0.1 / np.linalg.norm(u)
        assert _coal_distance(geometry, x - u, x + u, 0.01)[0] < 0.0


def test_convex_pieces_distribute_intersections_over_unions():
    a = Box([0, 0, 0], [0.3, 0.3, 0.3])
    b, c = Sphere([0.3, 0, 0], 0.1), Sphere([-0.3, 0, 0], 0.1)
    pieces = convex_pieces(Intersection(a, Union(b, c)))
    assert len(pieces) == 2
    assert all(isinstance(p, Intersection) and p.convex for p in pieces)
    x = np.random.default_rng(4).uniform(-0.5, 0.5, size=(20000, 3))
    union_of_pieces = np.min([p.value(x) for p in pieces], axis=0) <= 0
    assert np.array_equal(union_of_pieces, Intersection(a, Union(b, c)).value(x) <= 0)


def test_to_coal_meshes_superellipsoids_and_intersections_of_unions():
    shape = Intersection(
        Box([0, 0, 0], [0.3, 0.3, 0.3]),
        Union(Sphere([0.3, 0, 0], 0.1), Ellipsoid([-0.3, 0, 0], [0.1, 0.2, 0.1])),
    )
    parts = to_coal(shape)
    assert len(parts) == 2
    assert all(isinstance(g, coal.Convex) for g, _, _ in parts)
    assert isinstance(to_coal(Superellipsoid([0, 0, 0], [0.1, 0.1, 0.1]))[0][0], coal.Convex)


@pytest.mark.parametrize(
    ("shape", "match"),
    [
        (Superellipse([0, 0], [0.1, 0.2]), "planar"),
        (Intersection(HalfSpace([0, 0, 1], 0.0), HalfSpace([1, 0, 0], 0.0)), "unbounded"),
        (Intersection(Sphere([0, 0, 0], 0.1), Sphere([1, 0, 0], 0.1)), "no interior"),
    ],
)
def test_what_cannot_be_meshed_says_why(shape, match):
    with pytest.raises(ShapeError, match=match):
        outer_polytope(shape)
