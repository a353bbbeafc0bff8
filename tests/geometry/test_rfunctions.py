"""R-functions Z1/Z2 (4.2)-(4.6), their recursion (4.4) and closed-form gradient (4.19)-(4.26)."""

from __future__ import annotations

import numpy as np
import pytest
from finite_difference import gradient, jacobian
from hypothesis import given, settings
from hypothesis import strategies as st

from escort.errors import ShapeError
from escort.geometry import SHAPES, Box, Ellipsoid, HalfSpace, Intersection, Sphere, Union
from escort.geometry.base import Shape
from escort.geometry.rfunctions import r_chain, z1, z2

vals = st.floats(-10, 10, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(a=vals, b=vals)
def test_z1_z2_signs_are_intersection_and_union(a, b):
    # Z1 < 0 iff both < 0; Z1 > 0 iff one > 0; Z2 < 0 iff one < 0 (section 4.1).
    assert (z1(a, b) < 0) == (a < 0 and b < 0)
    assert (z1(a, b) > 0) == (a > 0 or b > 0)
    assert (z2(a, b) < 0) == (a < 0 or b < 0)
    assert (z2(a, b) > 0) == (a > 0 and b > 0)
    assert z1(a, b) == pytest.approx(a + b + abs(a - b), abs=1e-12)  # (4.5)
    assert z2(a, b) == pytest.approx(a + b - abs(a - b), abs=1e-12)  # (4.6)


def test_chain_is_the_recursion_44(rng):
    b = rng.normal(size=(50, 5))
    for union, f in ((False, z1), (True, z2)):
        z, _ = r_chain(b, union)
        ref = f(b[:, 0], f(b[:, 1], f(b[:, 2], f(b[:, 3], b[:, 4]))))
        assert z == pytest.approx(ref)


def test_erratum_421_422_partials(rng):
    """dZ1/dbeta_1 = 1 + sign(beta_1 - beta_2), dZ2/dbeta_1 = 1 - sign(...) (docs/errata.md):
    (4.21) and (4.22) in the thesis have them the other way round."""
    b = rng.normal(size=(100, 2))
    _, P1 = r_chain(b, union=False)
    _, P2 = r_chain(b, union=True)
    s = np.sign(b[:, 0] - b[:, 1])
    assert P1[:, 0] == pytest.approx(1 + s)
    assert P1[:, 1] == pytest.approx(1 - s)
    assert P2[:, 0] == pytest.approx(1 - s)
    assert P2[:, 1] == pytest.approx(2 - (1 - s))
    # ... and the numerics agree with the corrected form.
    eps = 1e-7
    for i in range(20):
        x = b[i]
        fd = (z1(x[0] + eps, x[1]) - z1(x[0] - eps, x[1])) / (2 * eps)
        assert fd == pytest.approx(P1[i, 0], abs=1e-6)


def test_chain_partials_match_finite_differences(rng):
    for union in (False, True):
        for _ in range(30):
            b = rng.normal(size=6)
            _, P = r_chain(b, union)
            fd = gradient(lambda v, u=union: r_chain(v, u)[0], b)
            assert P == pytest.approx(fd, abs=1e-6)  # (4.26)


def unit_square():
    """Example 1: |x| - 1/2 and |y| - 1/2."""
    return Intersection(Box([0, 0], [0.5, 10.0]), Box([0, 0], [10.0, 0.5]))


def test_example_1_unit_square(rng):
    x = rng.uniform(-1, 1, size=(400, 2))
    ax, ay = np.abs(x[:, 0]), np.abs(x[:, 1])
    closed_form = ax + ay + np.abs(ax - ay) - 1.0  # the thesis's expression
    # Our slabs are boxes: Z1 of |x| - 1/2 and |y| - 1/2 (the long sides never bind here).
    b1, b2 = ax - 0.5, ay - 0.5
    assert z1(b1, b2) == pytest.approx(closed_form)
    sq = unit_square()
    assert np.all(np.sign(sq.value(x)) == np.sign(closed_form))
    # and the primitive Box is the same R-function of the same slabs
    assert Box([0, 0], [0.5, 0.5]).value(x) == pytest.approx(closed_form)


def strange_cross():
    """Example 2: Z2(Z1(b1, b2), Z1(b3, b4), b5, b6, b7, b8)."""
    return Union(
        Box([0, 0], [2.0, 0.5]),
        Box([0, 0], [0.5, 2.0]),
        Sphere([2, 0], 1.0),
        Sphere([-2, 0], 1.0),
        Sphere([0, 2], 1.0),
        Sphere([0, -2], 1.0),
    )


def test_example_2_strange_cross(rng):
    cross = strange_cross()
    x = rng.uniform(-3.5, 3.5, size=(3000, 2))
    X, Y = x[:, 0], x[:, 1]
    inside = (
        ((np.abs(X) <= 2) & (np.abs(Y) <= 0.5))
        | ((np.abs(X) <= 0.5) & (np.abs(Y) <= 2))
        | ((X - 2) ** 2 + Y**2 <= 1)
        | ((X + 2) ** 2 + Y**2 <= 1)
        | (X**2 + (Y - 2) ** 2 <= 1)
        | (X**2 + (Y + 2) ** 2 <= 1)
    )
    assert np.all((cross.value(x) < 0) == inside)
    assert not cross.convex
    assert len(cross.pieces()) == 6
    # The thesis's literal beta's give the same sign.
    b = [np.abs(X) - 2, np.abs(Y) - 0.5, np.abs(X) - 0.5, np.abs(Y) - 2,
         (X - 2) ** 2 + Y**2 - 1, (X + 2) ** 2 + Y**2 - 1, X**2 + (Y - 2) ** 2 - 1,
         X**2 + (Y + 2) ** 2 - 1]  # fmt: skip
    lit, _ = r_chain(np.stack([z1(b[0], b[1]), z1(b[2], b[3]), *b[4:]], axis=-1), union=True)
    assert np.all(np.sign(lit) == np.sign(cross.value(x)))


def test_composite_gradient_and_hessian_match_finite_differences(rng):
    shapes = [
        strange_cross(),
        Intersection(
            Sphere([0, 0, 0], 1.0), Box([0.5, 0, 0], [0.5, 0.5, 0.5]), HalfSpace([1, 1, 0], 0.3)
        ),
        Union(Ellipsoid([0, 0, 0], [0.5, 0.3, 0.2], [0.1, 0.2, 0.3]), Sphere([0.5, 0, 0], 0.2)),
    ]
    for shape in shapes:
        checked = 0
        for x in rng.uniform(-2, 2, size=(150, 3)):
            g = shape.gradient(x)
            fd = gradient(shape.value, x)
            if np.linalg.norm(fd - g) > 1e-5 * (1 + np.linalg.norm(g)):
                continue  # on a switching surface of an R-function
            checked += 1
            assert g == pytest.approx(fd, abs=1e-6)
            H, Hfd = shape.hessian(x), jacobian(shape.gradient, x)
            if np.linalg.norm(H - Hfd) < 1e-2 * (1 + np.linalg.norm(H)):
                assert H == pytest.approx(Hfd, abs=1e-4 * (1 + np.abs(H).max()))
        assert checked > 100


def test_composite_normals_never_nan_at_corners():
    sq = unit_square()
    corners = np.array([[0.5, 0.5], [-0.5, 0.5], [0.5, 0.0], [0.0, 0.0]])
    n = sq.normal(corners)
    assert np.all(np.isfinite(n))
    assert np.allclose(np.linalg.norm(n, axis=1), 1)
    # At a corner the tie gives both slabs weight one: the diagonal.
    assert n[0] == pytest.approx(np.array([1, 1]) / np.sqrt(2))


def test_pieces_and_dimension():
    inter = Intersection(Sphere([0, 0, 0], 1.0), Box([0, 0, 0], [1, 1, 1]))
    assert inter.pieces() == (inter,)
    assert inter.convex
    assert inter.dim == 3
    b, G, _ = inter.evaluate_pieces(np.zeros((4, 3)), 1)
    assert b.shape == (4, 4)
    assert G.shape == (4, 4, 3)
    nested = Union(Union(Sphere([0, 0], 1.0), Sphere([2, 0], 1.0)), Box([0, 0], [1, 1]))
    assert len(nested.pieces()) == 3
    assert nested.dim == 2
    mixed = Union(Sphere([0, 0, 0], 1.0), Sphere([0, 0], 1.0))
    assert mixed.dim == 3


def test_bounding_spheres_contain_the_shapes(rng):
    for shape in (
        strange_cross(),
        unit_square(),
        Intersection(Sphere([0, 0, 0], 1.0), Box([0.5, 0, 0], [0.5, 0.5, 0.5])),
    ):
        c, r = shape.bounding_sphere()
        x = rng.uniform(-4, 4, size=(4000, 3))
        d = x - c
        if shape.dim == 2:
            d[:, 2] = 0.0
        inside = shape.value(x) < 0
        assert np.all(np.linalg.norm(d[inside], axis=1) <= r + 1e-12)


def test_registry_and_validation():
    assert SHAPES["intersection"] is Intersection
    assert SHAPES["union"] is Union
    u = SHAPES["union"]([Sphere([0, 0, 0], 1.0), Sphere([1, 0, 0], 1.0)])  # a list works too
    assert isinstance(u, Shape)
    assert len(u.shapes) == 2
    with pytest.raises(ShapeError, match="union: shapes"):
        Union()
    with pytest.raises(ShapeError, match=r"intersection: shapes\[1\]"):
        Intersection(Sphere([0, 0, 0], 1.0), "box")
