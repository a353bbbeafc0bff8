"""Closed-form closest points: point-segment (4.12), segment-segment, segment-box."""

from __future__ import annotations

import numpy as np
import pytest

from escort.geometry.segment import (
    point_segment,
    segment_box,
    segment_segment,
    segment_segment_grid,
)

from ._helpers import golden as _golden


def _random_segments(rng, n):
    a0, a1 = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    b0, b1 = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    k = n // 8
    a1[:k] = a0[:k]  # points
    b1[k : 2 * k] = b0[k : 2 * k]
    d = a1[2 * k : 3 * k] - a0[2 * k : 3 * k]  # parallel
    b1[2 * k : 3 * k] = b0[2 * k : 3 * k] + d * rng.uniform(-2, 2, size=(k, 1))
    b0[3 * k : 4 * k] = a0[3 * k : 4 * k] + 0.3 * d  # collinear, overlapping
    b1[3 * k : 4 * k] = a0[3 * k : 4 * k] + 1.4 * d
    a1[4 * k : 5 * k] = a0[4 * k : 5 * k]  # both points
    b1[4 * k : 5 * k] = b0[4 * k : 5 * k]
    return a0, a1, b0, b1


def test_point_segment_is_412(rng):
    x, a0, a1 = rng.normal(size=(3, 500, 3))
    s, p, d = point_segment(x, a0, a1)
    # (4.12): p = Sat{(o_i - o_{i+1})^T (o_i - psi) / l^2}
    ref = np.clip(np.sum((a0 - a1) * (a0 - x), -1) / np.sum((a0 - a1) ** 2, -1), 0, 1)
    assert s == pytest.approx(ref)
    assert d == pytest.approx(np.linalg.norm(x - p, axis=-1))
    s0, _p0, d0 = point_segment(x[0], a0[0], a0[0])  # zero length: the point itself
    assert s0 == 0.0
    assert d0 == pytest.approx(np.linalg.norm(x[0] - a0[0]))


@pytest.mark.parametrize("fn", ["pairwise", "grid"])
def test_segment_segment_against_a_1d_minimization(rng, fn):
    a0, a1, b0, b1 = _random_segments(rng, 400)
    if fn == "pairwise":
        r = segment_segment(a0, a1, b0, b1)
    else:
        rs = [segment_segment_grid(a0[i : i + 1], a1[i : i + 1], b0[i : i + 1], b1[i : i + 1])
              for i in range(len(a0))]  # fmt: skip
        r = type(rs[0])(*[np.concatenate([getattr(x, f).reshape(-1, *getattr(x, f).shape[2:])
                                          for x in rs]) for f in rs[0]._fields])  # fmt: skip

    def g(s):
        return point_segment(a0 + np.asarray(s)[..., None] * (a1 - a0), b0, b1)[2]

    _, d_ref = _golden(g)
    assert np.all(np.isfinite(r.distance))
    assert r.distance == pytest.approx(d_ref, abs=1e-9)
    # Consistent witnesses, in range.
    assert np.all((r.s >= 0) & (r.s <= 1) & (r.t >= 0) & (r.t <= 1))
    assert r.p == pytest.approx(a0 + r.s[:, None] * (a1 - a0))
    assert r.q == pytest.approx(b0 + r.t[:, None] * (b1 - b0))
    assert r.distance == pytest.approx(np.linalg.norm(r.p - r.q, axis=-1))


def test_grid_matches_pairwise(rng):
    a0, a1 = rng.normal(size=(2, 6, 3))
    b0, b1 = rng.normal(size=(2, 9, 3))
    b1[:3] = b0[:3]
    g = segment_segment_grid(a0, a1, b0, b1)
    p = segment_segment(a0[:, None], a1[:, None], b0[None], b1[None])
    assert g.distance.shape == (6, 9)
    assert g.distance == pytest.approx(p.distance, abs=1e-12)


def test_segment_segment_touching_and_crossing():
    r = segment_segment([0, 0, 0], [1, 0, 0], [0.5, -1, 0], [0.5, 1, 0])
    assert r.distance == pytest.approx(0.0)
    assert r.s == pytest.approx(0.5)
    r = segment_segment([0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 0, 0])  # identical
    assert r.distance == pytest.approx(0.0)


def _box_distance_of_point(x, h):
    return np.linalg.norm(x - np.clip(x, -h, h), axis=-1)


def test_segment_box_against_a_1d_minimization(rng):
    n = 2000
    h = rng.uniform(0.1, 0.8, size=(n, 3))
    a0 = rng.uniform(-2, 2, size=(n, 3))
    a1 = a0 + rng.normal(size=(n, 3))
    k = n // 10
    a1[:k] = a0[:k]  # points
    a1[k : 2 * k, 2] = a0[k : 2 * k, 2]  # parallel to the z faces
    a0[2 * k : 3 * k, 0] = h[2 * k : 3 * k, 0] + 0.05  # parallel to an x face, sliding
    a1[2 * k : 3 * k, 0] = h[2 * k : 3 * k, 0] + 0.05

    def g(s):
        return _box_distance_of_point(a0 + np.asarray(s)[..., None] * (a1 - a0), h)

    _, d_ref = _golden(g)
    r = segment_box(a0, a1, h)
    out = d_ref > 1e-9
    assert np.all(np.isfinite(r.distance))
    assert np.all(np.isfinite(r.normal))
    assert r.distance[out] == pytest.approx(d_ref[out], abs=1e-9)
    assert np.all(r.inside == ~out)
    assert np.all(r.distance[~out] <= 0.0)
    d = r.p - r.q
    assert np.linalg.norm(d[out], axis=1) == pytest.approx(r.distance[out], abs=1e-12)
    assert np.allclose(np.linalg.norm(r.normal, axis=1), 1.0)
    # The box point is on the surface, the normal points from it to the segment point.
    assert _box_distance_of_point(r.q, h) == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.sum(r.normal[out] * d[out], axis=1) > 0)


def test_segment_box_penetration_depth():
    h = np.array([0.5, 0.5, 0.5])
    r = segment_box([-1.0, 0.0, 0.1], [1.0, 0.0, 0.1], h)  # through the middle
    assert r.inside
    assert r.distance == pytest.approx(-0.4)
    assert r.normal == pytest.approx([0, 0, 1])
    assert r.q == pytest.approx([0.0, 0.0, 0.5])
