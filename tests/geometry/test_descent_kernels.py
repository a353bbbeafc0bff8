"""The descent's compiled update (escort/geometry/estimator/descent_kernels.py) against the
readable DescentBatch: the same obstacles and robot trajectories through both, many steps,
every output within 1e-10 (relative to max(1, |x|)) and the same state (psi, its trust
radius, the fresh pairs: the warm starts stay in step).

The scenes hold every kind the kernel evaluates (spheres, ellipsoids, boxes, planar boxes,
cylinders, capsules through the descent, ``closed_form=False``), moving and turning, near and
far (the broad phase's lower bounds, the restarts when they come back), with degenerate
segments (zero length, through a centre, along an axis), segments entering the shapes (the
penetration samples, left to the reference) and a thin ellipsoid (the curved projection,
left to the reference).
"""

from __future__ import annotations

import collections

import numpy as np
import pytest

from escort import compiled
from escort.geometry import (
    Box,
    Capsule,
    Circular,
    Cylinder,
    DistanceEstimator,
    Ellipsoid,
    Intersection,
    Linear,
    Obstacle,
    Oscillating,
    Sphere,
    Static,
    Superellipsoid,
)
from escort.geometry.estimator import box_kernels, boxes, descent_batch, descent_kernels
from escort.geometry.estimator.descent_batch import DescentBatch
from escort.spatial import exp_so3

TOL = 1e-10
FIELDS = ("distance", "d_dot", "segment_param", "robot_point", "obstacle_point", "normal")

pytestmark = pytest.mark.skipif(
    not compiled.active(), reason="the fast path is off (ESCORT_COMPILED=0)"
)


def _scene(rng: np.random.Generator, thin: bool) -> list[Obstacle]:
    def centre() -> np.ndarray:
        return rng.uniform([-0.5, -0.5, 0.1], [0.5, 0.5, 0.7])

    def rot() -> np.ndarray:
        return exp_so3(rng.normal(size=3))

    obs = [
        Obstacle(Sphere([0, 0, 0], 0.08), Circular(centre(), 0.3, 1.5)),
        Obstacle(Ellipsoid([0, 0, 0], [0.1, 0.06, 0.08]),
                 Oscillating(centre(), [0.3, 0.2, 0.1], 2.0)),
        Obstacle(
            Box([0, 0, 0], [0.06, 0.1, 0.08]),
            Linear(centre(), rng.uniform(-0.3, 0.3, 3), rot(), rng.normal(size=3)),
        ),
        Obstacle(Box([0.2, -0.3], [0.05, 0.08], rotation=0.4), Static()),  # a planar prism
        Obstacle(Cylinder([0, 0, 0], 0.05, 0.1), Circular(centre(), 0.4, 1.1, rotation=rot())),
        Obstacle(Cylinder([0.1, 0.2, 0.3], 0.04, 0.08, rotation=rot()), Static()),
        Obstacle(Capsule([0, 0, -0.1], [0.05, 0.1, 0.1], 0.05),
                 Oscillating(centre(), [0.2, 0, 0], 1.0)),
        Obstacle(Sphere([3.0, 3.0, 0.5], 0.1), Static()),  # always far
        Obstacle(Ellipsoid([0, 0, 0], [0.08, 0.05, 0.06]),
                 Oscillating([0.0, 0.0, 0.4], [2.0, 0, 0], 0.8)),
    ]  # fmt: skip
    if thin:
        obs.append(Obstacle(Ellipsoid([0.1, 0.1, 0.4], [0.2, 0.004, 0.15], rotation=rot())))
    return obs


def _segments(t: float, rng: np.random.Generator, phase: np.ndarray) -> np.ndarray:
    """A 4-capsule chain sweeping through the scene (edge cases every few steps)."""
    pts = [np.array([0.0, 0.0, 0.05])]
    for i, L in enumerate((0.5, 0.4, 0.3, 0.2)):
        q = 1.2 * np.sin(0.9 * t + phase[i]) + i
        pts.append(pts[-1] + L * np.array([np.cos(q), np.sin(q), 0.4 * np.sin(q + t)]))
    p = np.array(pts)
    seg = np.stack([p[:-1], p[1:]], axis=1)
    case = int(t * 1000) % 9
    if case == 1:  # zero length
        seg[2, 1] = seg[2, 0]
    elif case == 2:  # along the static cylinder's axis, through its centre
        seg[3] = [[0.1, 0.2, 0.0], [0.1, 0.2, 0.6]]
    elif case == 3:  # a random jump
        seg = seg + rng.normal(scale=0.05, size=seg.shape)
    elif case == 4:  # parallel to the planar prism's axis
        seg[1] = [[0.3, -0.3, 0.0], [0.3, -0.3, 0.5]]
    return seg


def _agree(a, b, what: str) -> None:
    for f in FIELDS:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        fin = np.isfinite(x)
        assert np.array_equal(fin, np.isfinite(y)), f"{what}.{f}: non-finite entries"
        assert np.array_equal(x[~fin], y[~fin], equal_nan=True), f"{what}.{f}: non-finite"
        assert np.all(np.abs(x[fin] - y[fin]) <= TOL * np.maximum(1.0, np.abs(x[fin]))), (
            f"{what}.{f}"
        )


def _state_agrees(ref: DistanceEstimator, fast: DistanceEstimator, what: str) -> None:
    for a, b in zip(ref.batches, fast.batches, strict=True):
        if not isinstance(a, DescentBatch):
            continue
        assert isinstance(b, DescentBatch)
        assert (a.psi is None) == (b.psi is None), what
        if a.psi is None:
            continue
        for x, y in ((a.psi, b.psi), (a._radius, b._radius), (a._last_len, b._last_len)):
            fin = np.isfinite(x)
            assert np.array_equal(fin, np.isfinite(y)), what
            assert np.all(np.abs(x[fin] - y[fin]) <= TOL * np.maximum(1.0, np.abs(x[fin]))), what
        assert np.array_equal(a.fresh, b.fresh), what
        assert a._near_prev == b._near_prev, what


@pytest.fixture
def statuses(monkeypatch):
    """What the kernel returned, counted."""
    seen: collections.Counter = collections.Counter()
    update = descent_kernels.update

    def counted(*args):
        out = update(*args)
        seen[int(out[0])] += 1
        return out

    monkeypatch.setattr(descent_batch.dk, "update", counted)
    return seen


def _run(obs: list[Obstacle], rng: np.random.Generator, steps: int, **kw) -> None:
    radii = [0.06, 0.05, 0.04, 0.03]
    with compiled.reference_path():
        ref = DistanceEstimator(obs, 4, radii, 0.2, closed_form=False, **kw)
    fast = DistanceEstimator(obs, 4, radii, 0.2, closed_form=False, **kw)
    assert any(isinstance(b, DescentBatch) and b._fast for b in fast.batches)
    assert not any(isinstance(b, DescentBatch) and b._fast for b in ref.batches)
    phase = rng.uniform(0, 6, 4)
    for k in range(steps):
        t = k * 1e-3
        seg = _segments(t, rng, phase)
        vel = rng.normal(size=seg.shape)
        if k == 2 * steps // 3:
            ref.reset()
            fast.reset()
        _agree(ref.update(t, seg, vel), fast.update(t, seg, vel), f"step {k}")
        _state_agrees(ref, fast, f"step {k}")


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("broad_phase", [False, True], ids=["dense", "broad-phase"])
@pytest.mark.parametrize("thin", [False, True], ids=["plain", "thin"])
def test_fast_and_reference_descents_agree(seed, broad_phase, thin, statuses):
    rng = np.random.default_rng(seed)
    _run(_scene(rng, thin), rng, 600, broad_phase=broad_phase)
    assert statuses[descent_kernels.OK] > 0
    assert statuses[descent_kernels.FALLBACK] > 0  # (the chain passes through the shapes)


def test_far_and_back(statuses):
    """A batch beyond the sensing range (its bounding-sphere lower bounds) that comes back
    (a restart from the bounding sphere), the planar prism's bounding cylinder among them."""
    rng = np.random.default_rng(3)
    obs = [
        Obstacle(Ellipsoid([0, 0, 0], [0.08, 0.05, 0.06]),
                 Oscillating([0.5, 0, 0.4], [1.5, 0, 0], 3.0)),
        Obstacle(Box([0, 0], [0.05, 0.08]), Oscillating([0.5, 0.5, 0], [0, 1.5, 0], 2.0)),
    ]  # fmt: skip
    _run(obs, rng, 1500)
    assert statuses[descent_kernels.FAR] > 0
    assert statuses[descent_kernels.OK] > 0


def test_the_reference_keeps_what_the_kernel_does_not_compute():
    """Superellipsoids, R-function intersections and the ``"sliding"`` rule stay on the
    reference path."""
    shapes = [
        Superellipsoid([0.3, 0, 0.3], [0.1, 0.08, 0.06], 4.0),
        Intersection(Sphere([0, 0.3, 0.3], 0.1), Box([0, 0.3, 0.3], [0.08, 0.08, 0.08])),
    ]
    est = DistanceEstimator(shapes, 2, 0.05, 0.3, closed_form=False)
    assert not any(isinstance(b, DescentBatch) and b._fast for b in est.batches)
    est = DistanceEstimator([Sphere([0.3, 0, 0.3], 0.1)], 2, 0.05, 0.3, closed_form=False,
                            step="sliding")  # fmt: skip
    assert not any(isinstance(b, DescentBatch) and b._fast for b in est.batches)


def test_shape_evaluations_agree():
    """The kernel's pieces (beta, gradient, Hessian) against the shapes' canonical
    evaluations, inside, outside, on axes and at centres."""
    rng = np.random.default_rng(7)
    shapes = [
        Sphere([0, 0, 0], 0.1),
        Ellipsoid([0, 0, 0], [0.1, 0.05, 0.2]),
        Box([0, 0, 0], [0.1, 0.05, 0.2]),
        Box([0, 0], [0.1, 0.05]),
        Cylinder([0, 0, 0], 0.05, 0.1),
        Capsule([0, 0, -0.1], [0.05, 0.1, 0.1], 0.05),
    ]
    Z = rng.normal(scale=0.15, size=(40, 1, 3))
    Z[:4] = [[[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.3]], [[0.05, 0.0, 0.0]], [[0.0, 0.0, 0.1]]]
    for shape in shapes:
        batch = DescentBatch(slice(0, 1), [shape], False, DistanceEstimator([shape], 1).params)
        assert batch._fast
        for pts in (Z, np.abs(Z) + 0.3):  # mixed, and all outside (the cylinder's fast branch)
            n, z = pts.shape[0], np.ascontiguousarray(pts)
            b, G, H = np.empty((n, 1)), np.empty((n, 1, 3)), np.empty((n, 1, 3, 3))
            descent_kernels._evaluate_all(batch._prm, z, z[:0], b, G, H, b, G, H)
            rb, rG, rH = batch.evaluator.evaluate(pts, 2)
            for x, y in ((b, rb[..., 0]), (G, rG[..., 0, :]), (H, rH[..., 0, :, :])):
                assert np.all(np.abs(x - y) <= TOL * np.maximum(1.0, np.abs(y))), repr(shape)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closed_form_boxes_agree(seed, monkeypatch):
    """``closed_form="all"``: the compiled segment-box (box_kernels) against the reference's,
    rotated and planar boxes, segments parallel to faces, of zero length, entering a box (the
    reference's depth estimate)."""
    rng = np.random.default_rng(seed)
    R = exp_so3(rng.normal(size=3))
    obs = [
        Obstacle(
            Box([0, 0, 0], rng.uniform(0.03, 0.15, 3)),
            Linear(rng.uniform(-0.4, 0.4, 3), rng.uniform(-0.2, 0.2, 3), R, rng.normal(size=3)),
        ),
        Obstacle(Box([0.3, 0.2, 0.4], [0.1, 0.05, 0.08]), Static()),  # axis-aligned
        Obstacle(Box([-0.2, 0.3], [0.05, 0.1], rotation=0.3), Static()),  # a planar prism
    ]  # fmt: skip
    seen: collections.Counter = collections.Counter()

    def counted(*args):
        seen[bool(out := box_kernels.segment_boxes(*args))] += 1
        return out

    monkeypatch.setattr(boxes, "segment_boxes", counted)
    radii = [0.05, 0.04, 0.03, 0.02]
    with compiled.reference_path():
        ref = DistanceEstimator(obs, 4, radii, 0.3, closed_form="all")
    fast = DistanceEstimator(obs, 4, radii, 0.3, closed_form="all")
    for k in range(300):
        seg = rng.uniform(-0.6, 0.6, (4, 2, 3))
        if k % 4 == 1:  # parallel to the static box's faces, beside it
            seg[0] = [[0.45, 0.2, 0.2], [0.45, 0.2, 0.6]]
            seg[1] = [[0.1, 0.3, 0.5], [0.5, 0.3, 0.5]]
        elif k % 4 == 2:  # zero length, and through the static box
            seg[2, 1] = seg[2, 0]
            seg[3] = [[0.3, 0.2, 0.0], [0.3, 0.2, 0.8]]
        _agree(ref.update(k * 1e-3, seg), fast.update(k * 1e-3, seg), f"step {k}")
    assert seen[True] > 0
    assert seen[False] > 0  # (through the static box: the reference's depth estimate)
