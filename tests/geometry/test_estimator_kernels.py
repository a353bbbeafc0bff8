"""The estimator's compiled fast path (escort/geometry/estimator/kernels.py) against its
readable reference: the same obstacles and robot trajectories through both, many steps, every
output within 1e-10 (relative to max(1, |x|)) and the same state (the broad phase's sleep and
wake, the descent's warm start: the sequences stay identical).

The scenes mix every kind the kernels compute (half-spaces, spheres, capsules, planar
circles, unions of them) with those left to the reference batches (the descent's boxes and
ellipsoids, closed-form boxes), moving, turning and static, near and far; the robot's
segments include degenerate ones: zero length, parallel to a capsule's axis, through a
sphere's centre (the fallback normal), level above the floor (the half-space's midpoint).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from escort import compiled
from escort.geometry import (
    Box,
    Capsule,
    Circular,
    DistanceEstimator,
    Ellipsoid,
    HalfSpace,
    Linear,
    Obstacle,
    Oscillating,
    Sphere,
    Static,
    Union,
)
from escort.sensing.environment import EstimatorSensor
from escort.spatial import exp_so3

TOL = 1e-10

pytestmark = pytest.mark.skipif(
    not compiled.active(), reason="the fast path is off (ESCORT_COMPILED=0)"
)
FIELDS = ("distance", "d_dot", "segment_param", "robot_point", "obstacle_point", "normal")


def _scene(rng: np.random.Generator, descent: bool) -> list[Obstacle]:
    """Closed-form obstacles (and, with ``descent``, a box and an ellipsoid) that come near
    the robot and go far (some beyond the broad phase's wake distance)."""

    def centre() -> np.ndarray:
        return rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 0.9])

    obs = [
        Obstacle(HalfSpace([0, 0, 1], 0.0), name="floor"),
        Obstacle(HalfSpace(rng.normal(size=3), -0.9)),
        Obstacle(Sphere([0, 0, 0], rng.uniform(0.05, 0.15)), Circular(centre(), 0.9, 2.0)),
        Obstacle(
            Capsule([0, 0, -0.1], [0.05, 0.1, 0.1], 0.05),
            Linear(centre(), rng.uniform(-0.5, 0.5, 3), angular_velocity=rng.normal(size=3)),
        ),
        Obstacle(Sphere([0, 0, 0], 0.08), Oscillating([2.0, 0.0, 0.3], [1.9, 0.2, 0.1], 0.7)),
        Obstacle(
            Union(Sphere([0.1, 0, 0], 0.06), Capsule([-0.1, 0, 0], [-0.1, 0, 0.2], 0.04)),
            Circular(centre(), 0.5, 1.3, axis=[0.2, 0.1, 1.0], spin=True),
        ),
        Obstacle(Capsule([0.3, -0.2, 0.2], [0.3, 0.2, 0.5], 0.05), Static()),
        Obstacle(Sphere([5.0, 5.0, 0.5], 0.1), Static()),
        Obstacle(Sphere([0.2, -0.6], 0.07), Static()),  # a planar circle: a vertical capsule
    ]
    if descent:
        R = exp_so3(rng.normal(size=3))
        obs += [
            Obstacle(
                Box([0, 0, 0], [0.06, 0.1, 0.08], rotation=R),
                Oscillating(centre(), [0.6, 0.3, 0.1], 0.5),
            ),
            Obstacle(Ellipsoid([0, 0, 0], [0.1, 0.06, 0.08]), Circular(centre(), 0.4, 1.1)),
            Obstacle(
                Union(Sphere([0, 0, 0.1], 0.05), Box([0, 0, 0], [0.05, 0.05, 0.05])),
                Linear(centre(), [0.1, 0.0, 0.0]),
            ),
        ]
    return obs


def _segments(t: float, rng: np.random.Generator, phase: np.ndarray) -> np.ndarray:
    """A 4-capsule chain sweeping about (edge cases every few steps)."""
    pts = [np.array([0.0, 0.0, 0.05])]
    for i, L in enumerate((0.5, 0.4, 0.3, 0.2)):
        q = 1.2 * np.sin(0.9 * t + phase[i]) + i
        pts.append(pts[-1] + L * np.array([np.cos(q), np.sin(q), 0.4 * np.sin(q + t)]))
    p = np.array(pts)
    seg = np.stack([p[:-1], p[1:]], axis=1)
    case = int(t * 1000) % 7
    if case == 1:  # zero length
        seg[2, 1] = seg[2, 0]
    elif case == 2:  # level above the floor
        seg[1, 1, 2] = seg[1, 0, 2]
    elif case == 3:  # through the static capsule's axis, parallel to it
        seg[3] = [[0.3, -0.3, 0.1], [0.3, 0.3, 0.6]]
        seg[2] = [[0.3, -0.1, 0.3], [0.3, 0.1, 0.4]]
    elif case == 4:  # through the centre of the planar circle and of the static sphere
        seg[3] = [[0.2, -0.6, 0.0], [0.2, -0.6, 0.3]]
        seg[0] = [[5.0, 5.0, 0.5], [5.0, 5.0, 0.5]]
    elif case == 5:  # a random jump
        seg = seg + rng.normal(scale=0.05, size=seg.shape)
    return seg


def _agree(a, b, what: str) -> None:
    for f in FIELDS:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        assert x.shape == y.shape, f"{what}.{f}: shapes"
        fin = np.isfinite(x)
        assert np.array_equal(fin, np.isfinite(y)), f"{what}.{f}: non-finite entries"
        assert np.array_equal(x[~fin], y[~fin], equal_nan=True), f"{what}.{f}: non-finite"
        scale = np.maximum(1.0, np.abs(x[fin]))
        assert np.all(np.abs(x[fin] - y[fin]) <= TOL * scale), f"{what}.{f}"
    for f in ("active", "penetrating"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f"{what}.{f}"


def _twins(obs, **options):
    with compiled.reference_path():
        ref = DistanceEstimator(obs, 4, [0.06, 0.05, 0.04, 0.03], 0.2, **options)
    fast = DistanceEstimator(obs, 4, [0.06, 0.05, 0.04, 0.03], 0.2, **options)
    assert fast._fast
    assert not ref._fast
    return ref, fast


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("descent", [False, True], ids=["closed", "mixed"])
@pytest.mark.parametrize("broad_phase", [False, True], ids=["dense", "broad-phase"])
@pytest.mark.parametrize("closed_form", [True, "all", False])
def test_fast_and_reference_updates_agree(seed, descent, broad_phase, closed_form):
    rng = np.random.default_rng(seed)
    obs = _scene(rng, descent)
    mask = rng.random((4, len(obs))) < 0.85
    ref, fast = _twins(obs, broad_phase=broad_phase, closed_form=closed_form, pair_mask=mask)
    phase = rng.uniform(0, 6, 4)
    woke = slept = 0
    was = None
    for k in range(700):
        t = k * 1e-3
        seg = _segments(t, rng, phase)
        vel = None if k % 5 == 0 else rng.normal(size=seg.shape)
        a = ref.update_awake(t, seg, vel, checked=False)
        b = fast.update_awake(t, seg, vel, checked=False)
        if (a.measured is None) != (b.measured is None) or (
            a.measured is not None and not np.array_equal(a.measured, b.measured)
        ):
            raise AssertionError(f"step {k}: awake sets differ")
        assert np.array_equal(a.fell_asleep, b.fell_asleep)
        _agree(a.grid, b.grid, f"step {k}")
        if ref.broad_phase is not None:
            awake = ref.broad_phase.awake.copy()
            assert np.array_equal(awake, fast.broad_phase.awake)
            if was is not None:
                slept += int(np.sum(was & ~awake))
                woke += int(np.sum(~was & awake))
            was = awake
    if broad_phase:
        assert slept >= 1  # the broad phase really switched
        assert woke >= 1


@pytest.mark.parametrize("seed", [2, 3])
def test_dense_update_with_the_broad_phase_and_a_reset(seed):
    """:meth:`update` (the dense grid kept across the broad phase's sleeps) and a reset."""
    rng = np.random.default_rng(seed)
    obs = _scene(rng, True)
    ref, fast = _twins(obs, broad_phase=True)
    phase = rng.uniform(0, 6, 4)
    for k in range(800):
        t = k * 1e-3 if k < 500 else (k - 500) * 1e-3  # time going back: everything wakes
        seg = _segments(t, rng, phase)
        vel = rng.normal(size=seg.shape)
        if k == 300:
            ref.reset()
            fast.reset()
        _agree(ref.update(t, seg, vel), fast.update(t, seg, vel), f"step {k}")


def test_planar_robot_and_no_velocities():
    rng = np.random.default_rng(4)
    obs = [
        Obstacle(Sphere([0.3, 0.1], 0.1), Circular([0.3, 0.1], 0.2, 1.0)),
        Obstacle(Capsule([0.0, 0.0, 0.0], [0.0, 0.0, 0.2], 0.05), Static([0.5, 0.5, 0.0])),
        Obstacle(HalfSpace([1.0, 0.0, 0.0], -0.8)),
    ]
    ref, fast = _twins(obs)
    for k in range(200):
        seg = rng.uniform(-0.6, 0.6, (4, 2, 2))
        vel = None if k % 2 else rng.normal(size=(4, 2, 2))
        _agree(ref.update(k * 1e-3, seg, vel), fast.update(k * 1e-3, seg, vel), f"step {k}")


@pytest.mark.parametrize("broad_phase", [False, True])
def test_estimator_sensor_blocks_agree(broad_phase):
    """EstimatorSensor.measure's block (the kernel writing it) on both paths."""
    rng = np.random.default_rng(5)
    obs = _scene(rng, True)
    bodies = SimpleNamespace(K=4, radii=np.array([0.06, 0.05, 0.04, 0.03]))
    mask = rng.random((4, len(obs))) < 0.8
    kw = {"sensing_range": 0.2, "mask": mask, "options": {"broad_phase": broad_phase}}
    with compiled.reference_path():
        ref = EstimatorSensor(bodies, obs, **kw)
    fast = EstimatorSensor(bodies, obs, **kw)
    phase = rng.uniform(0, 6, 4)
    for k in range(1500):
        t = k * 1e-3
        seg = _segments(t, rng, phase)
        vel = rng.normal(size=seg.shape)
        a, b = ref.measure(t, None, seg, vel), fast.measure(t, None, seg, vel)
        for f in a._fields:
            x, y = getattr(a, f), getattr(b, f)
            fin = np.isfinite(x)
            assert np.array_equal(fin, np.isfinite(y)), f"step {k}: {f} non-finite entries"
            assert np.array_equal(x[~fin], y[~fin], equal_nan=True), f"step {k}: {f}"
            assert np.all(np.abs(x[fin] - y[fin]) <= TOL * np.maximum(1.0, np.abs(x[fin])))
