"""The coal backend: conversions, sign conventions, unions, errors, PairGrid."""

from __future__ import annotations

import numpy as np
import pytest

from escort.errors import ShapeError
from escort.geometry import (
    Box,
    Capsule,
    Circular,
    Cylinder,
    DistanceEstimator,
    Ellipsoid,
    ExactDistance,
    HalfSpace,
    Obstacle,
    Sphere,
    Union,
    to_coal,
)

POINT = np.array([[[1.0, 0.2, 0.9], [1.0, 0.2, 0.9]]])  # a zero-length segment


def test_sphere_and_halfspace_closed_forms():
    ex = ExactDistance([Sphere([0, 0, 0], 0.5), HalfSpace([0, 0, 1], 0.4)])
    r = ex.distances(0.0, POINT, 0.1)
    assert r.distance[0, 0] == pytest.approx(np.linalg.norm(POINT[0, 0]) - 0.6, abs=1e-9)
    # coal's Halfspace(n, d) is the solid n.x <= d, like ours: 0.9 - 0.4 - 0.1 above it
    assert r.distance[0, 1] == pytest.approx(0.4, abs=1e-9)
    assert r.normal[0, 1] == pytest.approx([0, 0, 1])  # from the obstacle to the robot
    below = ExactDistance([HalfSpace([0, 0, 1], 1.0)]).distances(0.0, POINT, 0.0)
    assert below.distance[0, 0] == pytest.approx(-0.1, abs=1e-9)


@pytest.mark.parametrize(
    "shape",
    [
        Box([0.1, 0.0, 0.2], [0.3, 0.2, 0.1], [0.3, 0.2, 0.1]),
        Ellipsoid([0.1, 0.0, 0.2], [0.3, 0.2, 0.1], [0.3, 0.2, 0.1]),
        Cylinder([0.1, 0.0, 0.2], 0.3, 0.2, [0.3, 0.2, 0.1]),
        Capsule([0.1, 0.0, 0.2], [0.3, -0.2, 0.5], 0.1),
        Box([0.1, 0.2], [0.3, 0.2], 0.4),
        Sphere([0.1, 0.2], 0.3),
        HalfSpace([1.0, 1.0], 0.3),
    ],
    ids=["box", "ellipsoid", "cylinder", "capsule", "rectangle", "circle", "line"],
)
def test_coal_agrees_with_the_estimator(shape, rng):
    a = rng.uniform(-1.5, 1.5, size=(60, 3))
    a[:, 2] *= 0.3
    seg = np.stack([a, a + rng.normal(size=(60, 3)) * 0.3], axis=1)
    ex = ExactDistance([shape], gjk_tolerance=1e-11).distances(0.0, seg, 0.02)
    est = DistanceEstimator([shape], 60, 0.02, sensing_range=10.0).converge(0.0, seg)
    clear = ex.distance > 1e-6
    assert ex.distance[clear] == pytest.approx(est.distance[clear], abs=1e-6)
    assert np.all(np.isfinite(ex.normal))
    # robot witness on the capsule surface: axis point = witness + r n lies on the segment
    axis = ex.robot_point + 0.02 * ex.normal
    P = seg[:, None, 0] + ex.segment_param[..., None] * (seg[:, None, 1] - seg[:, None, 0])
    assert axis[clear] == pytest.approx(P[clear], abs=1e-6)


def test_unions_are_the_minimum_over_pieces(rng):
    pieces = [Sphere([0, 0, 0], 0.2), Box([0.5, 0, 0], [0.1, 0.2, 0.1])]
    u = Union(*pieces)
    seg = rng.uniform(-1, 1, size=(20, 2, 3))
    du = ExactDistance([u]).distances(0.0, seg, 0.0).distance[:, 0]
    dp = ExactDistance(pieces).distances(0.0, seg, 0.0).distance.min(axis=1)
    assert du == pytest.approx(dp)
    assert len(to_coal(u)) == 2


@pytest.mark.parametrize(
    "shape",
    [
        Ellipsoid([0, 0], [1.0, 0.5]),
        Capsule([0, 0], [1, 0], 0.1),
    ],
    ids=["ellipse", "stadium"],
)
def test_shapes_coal_cannot_represent_raise(shape):
    """Planar ellipses and stadiums (prisms without end) have no coal counterpart; 3-D
    superellipsoids and intersections are meshed (tests/geometry/test_mesh.py)."""
    with pytest.raises(ShapeError, match=r"cannot represent|intersection"):
        ExactDistance([Obstacle(shape, name="weird")])
    with pytest.raises(ShapeError, match="weird"):
        ExactDistance([Obstacle(shape, name="weird")])


def test_update_returns_contacts_like_the_estimator():
    ob = Obstacle(Ellipsoid([0, 0, 0], [0.2, 0.1, 0.15]), Circular([0.6, 0, 0.3], 0.2, 1.5))
    seg = np.array([[[0.0, -0.3, 0.2], [0.1, 0.3, 0.4]], [[0.0, 0.0, 0.0], [0.0, 0.0, 0.3]]])
    vel = np.array([[[0.1, 0, 0], [0.0, 0.2, 0]], [[0, 0, 0], [0, 0, 0.1]]])
    radii = [0.03, 0.05]
    ex = ExactDistance([ob], gjk_tolerance=1e-11, sensing_range=5.0)
    est = DistanceEstimator([ob], 2, radii, sensing_range=5.0)
    est.converge(0.7, seg)
    a = ex.update(0.7, seg, vel, radii=radii)
    b = est.update(0.7, seg, vel)
    assert a.distance == pytest.approx(b.distance, abs=1e-6)
    assert a.d_dot == pytest.approx(b.d_dot, abs=1e-5)
    assert a.robot_point == pytest.approx(b.robot_point, abs=1e-4)
    assert a.active.all()
    assert not a.penetrating.any()


def test_bad_inputs():
    with pytest.raises(ShapeError, match="obstacles"):
        ExactDistance(["ball"])
    with pytest.raises(ShapeError, match="segments"):
        ExactDistance([Sphere([0, 0, 0], 1.0)]).distances(0.0, np.zeros((2, 3)))
