"""The steepest-descent kernel (4.10)-(4.18): directions, step rules, starts, safeguards."""

from __future__ import annotations

import numpy as np
import pytest

from escort.geometry import Box, Ellipsoid, Sphere, descent
from escort.geometry.segment import point_segment

SPHERE = Sphere([0, 0, 0], 0.5)


def _pieces(shape, x, order=2):
    return shape.evaluate_pieces(np.asarray(x, dtype=float), order)


def _segment(a, b):
    A, U = np.array([a], float), np.array([b], float) - np.array([a], float)
    return A, U, descent.inverse_length2(U)


def test_segment_point_is_412():
    A, U, inv = _segment([0, 0, 0], [2, 0, 0])
    s_raw, s, P = descent.segment_point(np.array([[3.0, 1.0, 0.0]]), A, U, inv)
    assert s_raw[0] == pytest.approx(1.5)
    assert s[0] == 1.0
    assert P[0] == pytest.approx([2, 0, 0])
    _, s0, _P0 = descent.segment_point(np.array([[3.0, 1.0, 0.0]]), A, 0 * U, np.zeros(1))
    assert s0[0] == 0.0  # a point segment


def test_the_boundary_term_descends():
    """Erratum (4.10) vs (4.15): -sign(Z) n moves psi towards the boundary from both sides."""
    A, U, inv = _segment([2, 0, 0], [2, 1, 0])
    for x in ([[0.9, 0.1, 0.0]], [[0.2, 0.1, 0.0]]):
        psi = np.array(x)
        new = descent.sliding_step(psi, _pieces(SPHERE, psi), A, U, inv, 1e-2, 1.0, 0.0)
        assert abs(np.linalg.norm(new) - 0.5) < abs(np.linalg.norm(psi) - 0.5)


def test_sliding_speed_is_the_gains():
    """(4.15): the two terms are orthogonal unit vectors times K1 and K2."""
    A, U, inv = _segment([2, -1, 0], [2, 1, 0])
    psi = np.array([[0.0, 0.7, 0.0]])  # outside, away from the segment's foot
    new = descent.sliding_step(psi, _pieces(SPHERE, psi), A, U, inv, 1e-3, 3.0, 4.0)
    assert np.linalg.norm(new - psi) == pytest.approx(5e-3)


def test_newton_converges_quadratically_to_the_closest_point():
    shape = Ellipsoid([0, 0, 0], [0.3, 0.2, 0.25], [0.2, 0.1, 0.3])
    A, U, inv = _segment([0.8, -0.4, 0.2], [0.6, 0.5, 0.4])
    psi = descent.default_start(A, U, inv, np.zeros((1, 3)), np.array([0.3]), np.ones((1, 3)))
    dists = []
    for _ in range(12):
        pieces = _pieces(shape, psi)
        m = descent.measure(psi, pieces, A, U, inv, np.array([0.15]))
        dists.append(np.linalg.norm(m.F))
        psi = m.psi_p + descent.newton_slide(m, pieces, psi, U, inv, np.array([0.15]))
    err = np.abs(np.array(dists) - dists[-1])
    assert err[-1] == 0.0
    k = np.nonzero(err > 1e-13)[0][-1]  # last step above rounding: superlinear before it
    assert err[k] < 1e-3 * err[k - 2] or err[k] < 1e-12
    # Equilibrium of (4.18): F is parallel to the normal, psi on the boundary, P from (4.12).
    pieces = _pieces(shape, psi)
    m = descent.measure(psi, pieces, A, U, inv, np.array([0.15]))
    assert np.cross(m.F[0], m.n[0]) == pytest.approx(np.zeros(3), abs=1e-10)
    assert float(shape.value(m.psi_p[0])) == pytest.approx(0.0, abs=1e-12)
    _s, P, _ = point_segment(m.psi_p[0], A[0], A[0] + U[0])
    assert m.P[0] == pytest.approx(P)


def test_box_corner_is_reached_by_the_piecewise_step():
    box = Box([0, 0, 0], [0.3, 0.2, 0.1])
    A, U, inv = _segment([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])  # a point: closest is a corner
    psi = np.array([[0.3, 0.0, 0.0]])
    for _ in range(10):
        pieces = _pieces(box, psi)
        m = descent.measure(psi, pieces, A, U, inv, np.array([0.2]))
        psi = m.psi_p + descent.newton_slide(m, pieces, psi, U, inv, np.array([0.2]))
    assert m.psi_p[0] == pytest.approx([0.3, 0.2, 0.1], abs=1e-9)


def test_default_start_faces_the_segment_and_keeps_planar_height():
    A, U, inv = _segment([2.0, -1.0, 0.0], [2.0, 1.0, 0.0])
    psi = descent.default_start(A, U, inv, np.zeros((1, 3)), np.array([0.5]), np.ones((1, 3)))
    assert psi[0] == pytest.approx([0.5, 0, 0])
    A2, U2, inv2 = _segment([2.0, -1.0, 0.3], [2.0, 1.0, 0.3])
    mask = np.array([[1.0, 1.0, 0.0]])
    psi2 = descent.default_start(A2, U2, inv2, np.zeros((1, 3)), np.array([0.5]), mask)
    assert psi2[0] == pytest.approx([0.5, 0, 0.3])
    # through the centre: any perpendicular direction, never NaN
    A3, U3, inv3 = _segment([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    psi3 = descent.default_start(A3, U3, inv3, np.zeros((1, 3)), np.array([0.5]), np.ones((1, 3)))
    assert np.linalg.norm(psi3) == pytest.approx(0.5)
    assert abs(psi3[0, 0]) < 1e-12


def test_zero_gradient_and_inside_are_handled():
    A, U, inv = _segment([2.0, 0.0, 0.0], [2.0, 0.1, 0.0])
    psi = np.zeros((1, 3))  # the sphere's centre: grad beta = 0
    for fn in (
        lambda p: descent.measure(p, _pieces(SPHERE, p), A, U, inv, np.array([0.2])).psi_p,
        lambda p: descent.newton_step(p, _pieces(SPHERE, p), A, U, inv, np.array([0.2])),
        lambda p: descent.sliding_step(p, _pieces(SPHERE, p), A, U, inv, 1e-3, 1.0, 1.0),
    ):
        assert np.all(np.isfinite(fn(psi)))
    inside, depth = descent.inside_depth(_pieces(SPHERE, np.array([[0.1, 0.0, 0.0]]), 1))
    assert inside[0]
    assert depth[0] == pytest.approx(0.24 / 0.2)  # first order: -beta / |grad beta|
    far = descent.far_side(_pieces(SPHERE, np.array([[-0.5, 0, 0]])), np.array([[2.5, 0, 0]]),
                           np.array([0.01]))  # fmt: skip
    assert far[0]
