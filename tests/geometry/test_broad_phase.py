"""The estimator's broad phase (escort/geometry/estimator/broad_phase.py): obstacles far beyond
the sensing range sleep, and nothing within range changes.

With and without it the pairs within the sensing range agree on random robot trajectories
with obstacles crossing into and out of range (closed forms bit for bit, the warm-started
descent within a stated tolerance), a fast obstacle that starts far away is woken in time,
asleep obstacles are not read (their motion's ``state`` is not called), and the motions'
speed bounds, on which the sleep rests, are conservative."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from escort.geometry import (
    Box,
    Capsule,
    Circular,
    DistanceEstimator,
    Ellipsoid,
    ExactDistance,
    HalfSpace,
    Linear,
    Obstacle,
    Oscillating,
    Sphere,
    Static,
    Swing,
    Union,
    Waypoints,
)
from escort.geometry.estimator.broad_phase import BroadPhase
from escort.geometry.motion import LinkMotion, Motion
from escort.spatial import exp_so3

RANGE = 0.2
#: Descent pairs (warm-started, one iteration per update) within range: how far a pair that
#: slept (and started again from its bounding sphere when it woke, at twice the range) may
#: be from the same pair tracked all along, where that one has converged (within 1e-6 m of
#: coal). Measured: 0 (both reach the same fixed point of the Newton descent).
DESCENT_TOLERANCE = 1e-6

CLOSED = ("distance", "segment_param", "robot_point", "obstacle_point", "normal", "d_dot")


class Spy(Motion):
    """A motion that counts its ``state`` calls."""

    def __init__(self, inner: Motion):
        self.inner, self.calls = inner, 0
        self.moving = inner.moving

    def state(self, t):
        self.calls += 1
        return self.inner.state(t)

    def speed_bound(self, reach):
        return self.inner.speed_bound(reach)


def _robot(t: float, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A 4-capsule arm-like chain sweeping about the origin, and its endpoint velocities
    (by central differences of the analytic path)."""

    def joints(tt):
        a = 1.3 * np.sin(0.9 * tt + phase[0]) + 0.4 * np.sin(2.3 * tt + phase[1])
        b = 0.8 * np.sin(1.7 * tt + phase[2])
        c = 0.6 * np.sin(2.9 * tt + phase[3])
        pts = [np.zeros(3)]
        lengths, angles = (0.5, 0.45, 0.35, 0.2), (a, a + b, a + b + c, a + b + 2 * c)
        for L, q in zip(lengths, angles, strict=True):
            pts.append(pts[-1] + L * np.array([np.cos(q), np.sin(q), 0.3 * np.sin(q + tt)]))
        p = np.array(pts)
        return np.stack([p[:-1], p[1:]], axis=1)

    h = 1e-6
    return joints(t), (joints(t + h) - joints(t - h)) / (2 * h)


def _scene(rng: np.random.Generator) -> list[Obstacle]:
    """Obstacles of every kind and motion crossing in and out of the robot's range."""

    def r() -> np.ndarray:
        return exp_so3(rng.normal(size=3))

    shapes = [
        Sphere([0, 0, 0], 0.1),
        Capsule([0, 0, -0.1], [0, 0.1, 0.1], 0.05),
        Box([0, 0, 0], [0.08, 0.05, 0.12], rotation=r()),
        Ellipsoid([0, 0, 0], [0.1, 0.06, 0.08], rotation=r()),
        Union(Sphere([0.1, 0, 0], 0.06), Box([-0.05, 0, 0], [0.05, 0.05, 0.05])),
        Sphere([0, 0, 0], 0.15),
        Box([0, 0, 0], [0.1, 0.1, 0.1]),
    ]
    motions = [
        Oscillating(rng.uniform(-0.3, 0.3, 3) + np.array([1.6, 0, 0]), [1.4, 0.3, 0.2], 0.4),
        Circular([0, 0, 0.2], 1.5, 1.1, phase=rng.uniform(0, 6)),
        Linear([3.0, 0.5, 0.1], [-1.2, -0.2, 0.0], angular_velocity=[0.0, 0.5, 1.0]),
        Swing([0.0, 1.2, 1.5], [0.0, 0.0, -1.2], [1.0, 0.0, 0.0], 1.2, 0.35),
        Waypoints([[2.5, 2.5, 0.2], [0.5, 0.3, 0.1], [-2.0, 2.0, 0.3]], [0.0, 1.0, 2.0]),
        Static([0.6, -0.5, 0.2]),
        Static([6.0, 6.0, 0.0]),
    ]
    # In and out of range every second or so: a box and an ellipsoid (descent), a ball.
    shapes += [
        Box([0, 0, 0], [0.06, 0.1, 0.08], rotation=r()),
        Ellipsoid([0, 0, 0], [0.12, 0.05, 0.07], rotation=r()),
        Sphere([0, 0, 0], 0.07),
    ]
    motions += [
        Oscillating([1.9, 0.4, 0.1], [1.5, 0.2, 0.1], 0.25, phase=rng.uniform(0, 6)),
        Circular([0.3, 0.0, 0.1], 1.4, 1.2, axis=[0.1, 0.2, 1.0], spin=True),
        Oscillating([0.2, 1.8, 0.0], [0.2, 1.4, 0.2], 0.3, phase=rng.uniform(0, 6)),
    ]
    obstacles = [
        Obstacle(s, m, name=f"o{i}") for i, (s, m) in enumerate(zip(shapes, motions, strict=True))
    ]
    # A fast one that starts 8 m away and flies through the workspace at 6 m/s.
    obstacles.append(Obstacle(Sphere([0, 0, 0], 0.08), Linear([8.0, 0.2, 0.1], [-6.0, 0, 0])))
    obstacles.append(Obstacle(HalfSpace([0, 0, 1], -0.4)))
    return obstacles


def _run(seed: int, closed_form, steps: int = 2500, dt: float = 1e-3):
    """Both estimators along one trajectory: yields (t, segments, on, off, estimator on)."""
    rng = np.random.default_rng(seed)
    obstacles = _scene(rng)
    phase = rng.uniform(0, 6, 4)
    radii = np.array([0.06, 0.05, 0.04, 0.03])
    on = DistanceEstimator(obstacles, 4, radii, RANGE, closed_form=closed_form, broad_phase=True)
    off = DistanceEstimator(obstacles, 4, radii, RANGE, closed_form=closed_form)
    for k in range(steps):
        t = k * dt
        seg, vel = _robot(t, phase)
        yield t, seg, on.update(t, seg, vel, dt), off.update(t, seg, vel, dt), on


def _closed_columns(est: DistanceEstimator) -> np.ndarray:
    return np.array([m for m in range(est.M) if "descent" not in est.method(m)])


@pytest.mark.parametrize("seed", [1, 5])
@pytest.mark.parametrize("closed_form", [True, "all"], ids=["boxes-descent", "all-closed"])
def test_closed_form_pairs_within_range_are_the_same_bits(closed_form, seed):
    slept = woke = 0
    was = None
    for _, _seg, a, b, est in _run(seed, closed_form):
        np.testing.assert_array_equal(a.active, b.active)
        closed = _closed_columns(est)
        act = b.active[:, closed]
        for f in CLOSED:  # closed forms: the same bits
            x, y = getattr(a, f)[:, closed], getattr(b, f)[:, closed]
            np.testing.assert_array_equal(x[act], y[act], err_msg=f)
        awake = est.broad_phase.awake.copy()
        if was is not None:
            slept += int(np.sum(was & ~awake))
            woke += int(np.sum(~was & awake))
        was = awake
    assert slept >= 4
    assert woke >= 4  # obstacles really crossed in and out


@pytest.mark.parametrize("seed", [3, 4, 7])
def test_descent_pairs_agree_where_the_descent_has_converged(seed):
    """closed_form=False: every bounded obstacle through the descent, started again from its
    bounding sphere when it wakes. Where the descent tracking all along has converged (within
    1e-6 m of coal), the woken one has too: the same distance within DESCENT_TOLERANCE; where
    it has not (a fast box), the two differ by no more than its own error."""
    exact = None
    converged = 0
    gap = error = 0.0
    for t, seg, a, b, est in _run(seed, False, steps=2500):
        np.testing.assert_array_equal(a.active, b.active)
        act = b.active
        if not act.any():
            continue
        if exact is None:
            exact = ExactDistance(est.obstacles, gjk_tolerance=1e-11)
        e = exact.distances(t, seg, est.radii).distance
        ok = act & (e > 0.0)  # separated (in penetration the descent's depth is first order)
        off_err = np.abs(b.distance - e)
        diff = np.abs(a.distance - b.distance)
        good = ok & (off_err <= 1e-6)
        converged += int(good.sum())
        assert np.all(diff[good] <= DESCENT_TOLERANCE)
        gap = max(gap, float(diff[ok].max(initial=0.0)))
        error = max(error, float(off_err[ok].max(initial=0.0)))
    assert converged > 300
    assert gap <= error + DESCENT_TOLERANCE


def test_asleep_obstacles_are_far_and_reported_as_not_measured():
    for _, _seg, a, _b, est in _run(3, True, steps=1500):
        bp = est.broad_phase
        asleep = np.flatnonzero(~bp.awake)
        for m in asleep:
            # beyond the wake distance by its bounding sphere, from every capsule
            assert np.all(a.distance[:, m] == np.inf)
            assert np.all(np.isnan(a.robot_point[:, m]))
            assert not a.active[:, m].any()
        if len(asleep):
            assert bp.wake_distance == pytest.approx(2 * RANGE)


def test_the_sleep_is_conservative_every_asleep_obstacle_is_beyond_the_wake_distance():
    """At every update, an asleep obstacle's true bounding-sphere distance (measured here,
    independently) exceeds the wake distance: the odometer and speed bounds never let one
    sleep through its approach."""
    checked = 0
    for t, seg, _a, _b, est in _run(4, True, steps=2500):
        bp = est.broad_phase
        for i, m in enumerate(bp.sleepers):
            if bp.awake[m]:
                continue
            st = est.obstacles[m].state(t)
            c = st.R @ bp.centre[i] + st.x
            d = min(_point_segment(c, s) - est.radii[k] for k, s in enumerate(seg))
            assert d - bp.radius[i] > bp.wake_distance
            checked += 1
    assert checked > 1000


def _point_segment(c, s):
    a, b = s
    u = b - a
    x = np.clip(np.dot(c - a, u) / max(np.dot(u, u), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(c - a - x * u))


def test_a_fast_obstacle_from_far_away_is_woken_in_time():
    """A ball 8 m away at 6 m/s: asleep at first (not read), awake before it is in range,
    measured exactly as without the broad phase while it passes."""
    spy = Spy(Linear([8.0, 0.1, 0.0], [-6.0, 0.0, 0.0]))
    ball = Obstacle(Sphere([0, 0, 0], 0.1), spy)
    seg = np.array([[[0.0, -0.5, 0.0], [0.0, 0.5, 0.0]]])
    on = DistanceEstimator([ball], 1, 0.05, RANGE, broad_phase=True)
    off = DistanceEstimator([Obstacle(ball.shape, spy.inner)], 1, 0.05, RANGE)
    within = 0
    calls = []
    for k in range(2500):
        t = k * 1e-3
        a, b = on.update(t, seg, dt=1e-3), off.update(t, seg, dt=1e-3)
        np.testing.assert_array_equal(a.active, b.active)
        if b.active.any():
            within += 1
            for f in CLOSED:
                np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        calls.append(spy.calls)
    assert within > 50
    # asleep over the first second (read only when its budget ran out: a few times)
    assert calls[900] < 20
    # read at every update while it passes
    assert calls[1400] - calls[1300] == 100


def test_asleep_obstacles_are_not_read():
    far = [Spy(Static([8.0 + i, 0.0, 0.0])) for i in range(3)]
    slow = [Spy(Oscillating([0.0, 9.0 + i, 0.0], [0.2, 0.0, 0.0], 0.1)) for i in range(3)]
    near = Spy(Circular([0.0, 0.0, 0.0], 0.5, 1.0))
    obstacles = [Obstacle(Sphere([0, 0, 0], 0.1), m) for m in (*far, *slow, near)]
    obstacles.append(Obstacle(Box([0, 0, 0], [0.1, 0.1, 0.1]), slow[0].inner))
    est = DistanceEstimator(obstacles, 1, 0.05, RANGE, broad_phase=True)
    seg = np.array([[[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]])
    for k in range(1000):
        est.update(k * 1e-3, seg, dt=1e-3)
    assert near.calls == 1000  # read at every update
    for s in slow:
        assert s.calls <= 2  # read once, at the first update, then asleep
    assert np.array_equal(np.flatnonzero(est.broad_phase.awake), [6])


def test_obstacles_without_a_speed_bound_never_sleep():
    link = LinkMotion(pose=np.eye(4))
    far = Obstacle(Sphere([50.0, 0, 0], 0.1), link)
    plane = Obstacle(HalfSpace([0, 0, 1], -30.0))
    est = DistanceEstimator([far, plane], 1, 0.0, RANGE, broad_phase=True)
    assert est.broad_phase is None  # nothing may sleep: no broad phase at all
    seg = np.array([[[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]])
    g = est.update(0.0, seg)
    assert np.all(np.isfinite(g.distance))


def test_a_wrong_speed_bound_is_caught():
    """The agreement check can fail: a motion claiming to stand still while it moves at
    6 m/s sleeps through its approach and the broad phase misses pairs within range."""

    class Liar(Linear):
        def speed_bound(self, reach):
            return 0.0

    ball = Obstacle(Sphere([0, 0, 0], 0.1), Liar([8.0, 0.1, 0.0], [-6.0, 0.0, 0.0]))
    seg = np.array([[[0.0, -0.5, 0.0], [0.0, 0.5, 0.0]]])
    on = DistanceEstimator([ball], 1, 0.05, RANGE, broad_phase=True)
    off = DistanceEstimator([ball], 1, 0.05, RANGE)

    def agree() -> None:
        for k in range(2500):
            t = k * 1e-3
            np.testing.assert_array_equal(
                on.update(t, seg, dt=1e-3).active, off.update(t, seg, dt=1e-3).active
            )

    with pytest.raises(AssertionError):
        agree()


def test_reset_and_time_going_back_wake_everything():
    ball = Obstacle(Sphere([0, 0, 0], 0.1), Static([5.0, 0.0, 0.0]))
    est = DistanceEstimator([ball, ball], 1, 0.0, RANGE, broad_phase=True)
    seg = np.array([[[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]])
    est.update(1.0, seg)
    assert not est.broad_phase.awake.any()
    est.update(0.5, seg)  # back in time: everything checked again (and asleep again)
    assert not est.broad_phase.awake.any()
    est.reset()
    assert est.broad_phase.awake.all()
    assert est.measured is None


# ---------------------------------------------------------------------------- speed bounds
def _speeds(motion: Motion, reach: float, rng: np.random.Generator, n: int = 200) -> float:
    """The largest speed seen of material points within ``reach`` of the frame origin."""
    worst = 0.0
    for _ in range(n):
        t = rng.uniform(-1.0, 10.0)
        x = rng.normal(size=3)
        x *= reach * rng.uniform(0, 1) ** (1 / 3) / np.linalg.norm(x)
        h = 1e-6

        def p(tt, x=x):
            s = motion.state(tt)
            return s.R @ x + s.x

        worst = max(worst, float(np.linalg.norm(p(t + h) - p(t - h)) / (2 * h)))
    return worst


finite = st.floats(-3.0, 3.0)
vec = st.lists(finite, min_size=3, max_size=3)


@settings(max_examples=40, deadline=None)
@given(
    data=st.data(),
    kind=st.sampled_from(["linear", "circular", "spin", "oscillating", "swing", "waypoints"]),
    reach=st.floats(0.0, 2.0),
    seed=st.integers(0, 2**31),
)
def test_speed_bounds_are_conservative(data, kind, reach, seed):
    rng = np.random.default_rng(seed)
    if kind == "linear":
        m = Linear(data.draw(vec), data.draw(vec), angular_velocity=data.draw(vec))
    elif kind in ("circular", "spin"):
        m = Circular(
            data.draw(vec),
            data.draw(st.floats(0, 2)),
            data.draw(finite),
            axis=rng.normal(size=3),
            spin=kind == "spin",
        )
    elif kind == "oscillating":
        m = Oscillating(data.draw(vec), data.draw(vec), data.draw(st.floats(0, 2)))
    elif kind == "swing":
        m = Swing(
            data.draw(vec),
            data.draw(vec),
            rng.normal(size=3),
            data.draw(st.floats(-1.5, 1.5)),
            data.draw(st.floats(0, 2)),
        )
    else:
        n = data.draw(st.integers(2, 5))
        times = np.cumsum(rng.uniform(0.2, 2.0, n))
        m = Waypoints(rng.uniform(-2, 2, (n, 3)), times)
    bound = m.speed_bound(reach)
    assert math.isfinite(bound)
    assert _speeds(m, reach, rng) <= bound * (1 + 1e-6) + 1e-6


def test_speed_bounds_of_static_and_unbounded_motions():
    assert Static([1.0, 2.0, 3.0]).speed_bound(5.0) == 0.0
    assert LinkMotion(pose=np.eye(4)).speed_bound(1.0) == math.inf
    # the waypoint bound is tight where the spline is fastest (a single interval)
    w = Waypoints([[0, 0, 0], [1, 0, 0]], [0.0, 1.0])
    assert w.speed_bound(0.0) == pytest.approx(1.5)  # a clamped cubic: 3/2 the mean speed


def test_broad_phase_bookkeeping_on_its_own():
    obstacles = [Obstacle(Sphere([0, 0, 0], 0.1), Static([x, 0.0, 0.0])) for x in (0.3, 3.0)]
    bp = BroadPhase(obstacles, 1, np.zeros(1), 0.4, 0.45)
    seg = np.array([[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]])
    rot, pos = np.tile(np.eye(3), (2, 1, 1)), np.array([[0.3, 0, 0], [3.0, 0, 0]])
    checked = bp.due(0.0, seg)
    assert list(checked) == [0, 1]  # everything at the first update
    _, slept = bp.settle(0.0, checked, seg, rot, pos, 1e-3)
    assert list(slept) == [1]
    assert bp.awake.tolist() == [True, False]
    # the robot moves 2 m towards the far one: its budget (2.9 - 0.4 = 2.5 m) is not spent
    for k, x in enumerate(np.linspace(0.0, 2.0, 21)[1:], start=1):
        c = bp.due(k * 1e-3, seg + np.array([x, 0, 0]))
        assert 1 not in c.tolist()
    # 0.6 m more and it is
    assert 1 in bp.due(0.1, seg + np.array([2.6, 0, 0])).tolist()
