"""The compiled link sensing (escort.sensing._link_kernels) against the reference: coal's
capsule-capsule and sphere-capsule distances, CoalPairs.measure, FollowerBodies.segments
and World.sense, on random states and on the degenerate configurations (parallel and
colinear segments, crossing axes, points, a sphere centred on an axis), to 1e-10."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from escort import compiled
from escort.robots import kr16
from escort.sensing import _link_kernels as lk
from escort.sensing.bodies import FollowerBodies
from escort.sensing.coal_pairs import CoalPairs, segment_frame
from escort.sensing.contacts import Contacts, PairBlock
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario

TOL = 1e-10
LEADER_BASE = np.eye(4)
LEADER_BASE[:3, 3] = [1.2, 0.4, 0.0]


def assert_close(fast, ref, what: str) -> None:
    a, b = np.asarray(ref, dtype=float), np.asarray(fast, dtype=float)
    assert a.shape == b.shape, f"{what}: {b.shape} != {a.shape}"
    assert np.asarray(fast).dtype == np.asarray(ref).dtype, what
    finite = np.isfinite(a)
    assert np.array_equal(finite, np.isfinite(b)), what
    assert np.array_equal(a[~finite], b[~finite], equal_nan=True), what
    if finite.any():
        scale = max(1.0, float(np.max(np.abs(a[finite]))))
        err = float(np.max(np.abs(a[finite] - b[finite])))
        assert err <= TOL * scale, f"{what}: {err:.3g} > {TOL:g} x {scale:.3g}"


def assert_same_tuple(fast, ref, what: str) -> None:
    if ref is None:
        assert fast is None, what
        return
    assert fast is not None, what
    for name in ref._fields:
        assert_close(getattr(fast, name), getattr(ref, name), f"{what}.{name}")


def coal_capsule(seg: np.ndarray, radius: float) -> tuple[coal.Capsule, coal.Transform3s]:
    placement, length = segment_frame(seg[0], seg[1])
    return coal.Capsule(radius, length), coal.Transform3s(placement.rotation, placement.translation)


def coal_pair(g1, tf1, g2, tf2):
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.enable_signed_distance = True
    coal.distance(g1, tf1, g2, tf2, request, result)
    p1, p2 = result.getNearestPoint1(), result.getNearestPoint2()
    return result.min_distance, np.array(p1), np.array(p2), np.array(result.normal)


def degenerate_segments(rng) -> list[tuple[np.ndarray, np.ndarray]]:
    """Pairs of segments (2, 3) where the closest points are not unique or branch."""
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    o = rng.normal(size=3)
    side = np.cross(u, rng.normal(size=3))
    side /= np.linalg.norm(side)
    seg = lambda a, b: np.array([a, b], dtype=float)  # noqa: E731
    return [
        (seg(o, o + u), seg(o + 0.2 * side, o + 0.2 * side + u)),  # parallel, side by side
        (seg(o, o + u), seg(o + 0.2 * side + 0.5 * u, o + 0.2 * side + 2 * u)),  # overlapping
        (seg(o, o + u), seg(o + 1.5 * u, o + 2.5 * u)),  # colinear, apart
        (seg(o, o + u), seg(o + 0.3 * u, o + 0.6 * u)),  # colinear, inside
        (seg(o, o + u), seg(o + u, o)),  # the same segment reversed
        (seg(o, o + u), seg(o + 0.5 * u - side, o + 0.5 * u + side)),  # crossing axes
        (seg(o, o), seg(o + 0.3 * side, o + 0.3 * side + u)),  # a point and a segment
        (seg(o, o + u), seg(o + 2 * u, o + 2 * u)),  # a segment and a point beyond its end
        (seg(o, o), seg(o + 0.1 * side, o + 0.1 * side)),  # two points
        (seg(o, o), seg(o, o)),  # one point twice
        (seg(o, o + u), seg(o + u + 0.1 * side, o + u + 0.1 * side + side)),  # end to end
    ]


def test_capsule_pairs_equal_coal(rng):
    w1, w2 = np.empty(3), np.empty(3)
    cases = []
    for _ in range(300):
        cases.append((rng.normal(size=(2, 3)), rng.normal(size=(2, 3))))
    for _ in range(20):
        cases += degenerate_segments(rng)
    for s1, s2 in cases:
        r1, r2 = rng.uniform(0.01, 0.2, 2)
        g1, tf1 = coal_capsule(s1, r1)
        g2, tf2 = coal_capsule(s2, r2)
        d, p1, p2, normal = coal_pair(g1, tf1, g2, tf2)
        got = lk.capsule_pair(s1, r1, s2, r2, w1, w2)
        assert_close(got[0], d, "distance")
        if d + r1 + r2 < 1e-9:
            # The axes meet (colinear overlapping segments, crossing axes): the closest
            # points coincide and their difference, coal's normal, is rounding noise of
            # the segments' end points (coal's come from the capsule frames), in both.
            continue
        assert_close(np.array(got[1:]), normal, "normal")
        assert_close(w1, p1, "witness 1")
        assert_close(w2, p2, "witness 2")


def test_the_tool_sphere_as_a_point_capsule_equals_coals_sphere(rng):
    w1, w2 = np.empty(3), np.empty(3)
    for k in range(400):
        s2 = rng.normal(size=(2, 3))
        centre = rng.normal(size=3)
        if k % 5 == 0:
            centre = s2[0] + rng.uniform(-0.5, 1.5) * (s2[1] - s2[0])  # on the axis (line)
        if k % 17 == 0:
            s2[1] = s2[0]
        r1, r2 = rng.uniform(0.01, 0.3, 2)
        g2, tf2 = coal_capsule(s2, r2)
        d, p1, p2, normal = coal_pair(coal.Sphere(r1), coal.Transform3s(np.eye(3), centre), g2, tf2)
        got = lk.capsule_pair(np.array([centre, centre]), r1, s2, r2, w1, w2)
        assert_close(got[0], d, "distance")
        if d + r1 + r2 < 1e-9:  # the centre on the axis: the normal is rounding noise
            continue
        assert_close(np.array(got[1:]), normal, "normal")
        assert_close(w1, p1, "witness 1")
        assert_close(w2, p2, "witness 2")


def random_q(rng, robot):
    return rng.uniform(np.maximum(robot.lower, -2.5), np.minimum(robot.upper, 2.5))


@pytest.mark.parametrize("whole_robot", [True, False])
@pytest.mark.parametrize("sensing_range", [10.0, 0.3])
def test_coal_pairs_measure_agrees(rng, whole_robot, sensing_range):
    follower, leader = kr16(), kr16(base=LEADER_BASE)
    bodies = FollowerBodies(follower, whole_robot, None if whole_robot else 0.08)
    self_pairs = np.array(follower.self_collision_pairs) if whole_robot else None
    args = dict(leader=leader, self_pairs=self_pairs, sensing_range=sensing_range)
    fast = CoalPairs(bodies, **args)
    with compiled.reference_path():
        ref = CoalPairs(bodies, **args)
        ref_bodies = FollowerBodies(follower, whole_robot, None if whole_robot else 0.08)
    assert fast.fast
    assert not ref.fast
    for trial in range(150):
        qf, ql = random_q(rng, follower), random_q(rng, leader)
        if trial % 10 == 0:  # folded onto itself: self pairs near and in contact
            qf = np.deg2rad([0, -20, 150, 0, 120, 0]) + rng.normal(0, 0.2, 6)
        kf = follower.kinematics(qf, rng.normal(0, 1, 6))
        kl = leader.kinematics(ql, rng.normal(0, 1, 6))
        seg, vel = bodies.segments(kf)
        seg_r, vel_r = ref_bodies.segments(kf)
        assert_close(seg, seg_r, "segments")
        assert_close(vel, vel_r, "velocities")
        block_f, own_f = fast.measure(0.0, seg, vel, kf.q, kl)
        block_r, own_r = ref.measure(0.0, seg_r, vel_r, kf.q, kl)
        assert_same_tuple(block_f, block_r, f"trial {trial} block")
        assert_same_tuple(own_f, own_r, f"trial {trial} self")


def test_capsule_velocities_equal_the_kinematics(rng):
    robot = kr16()
    support = robot.capsule_support
    for _ in range(50):
        kin = robot.kinematics(random_q(rng, robot), rng.normal(0, 2, 6))
        got = lk.capsule_velocities(kin.joint_jacobians, kin.dq, support, kin.capsules, 5)
        assert_close(got, kin.capsule_velocities(), "capsule velocities")


@pytest.mark.parametrize("name", ["7.5-moving-spheres-elbow-up", "kr16-fast-sphere"])
def test_world_sense_agrees(rng, name):
    """World.sense of twin simulations (estimator, leader links, self pairs) on random
    states: the block, its mask and the contacts."""
    scenario = load_scenario(name).with_overrides(duration=0.01)
    fast = Simulation(scenario)
    with compiled.reference_path():
        ref = Simulation(scenario)
    world_f, world_r = fast.world, ref.world
    assert world_f._fast
    assert not world_r._fast
    follower = fast.follower
    leader = fast.leader.robot if fast.leader is not None else None
    for trial in range(60):
        q = fast.q_f + rng.normal(0.0, 0.4 if trial % 2 else 0.05, 6)
        kin = follower.evaluate(q, rng.normal(0.0, 1.0, 6))
        kin_l = None
        if leader is not None:
            kin_l = leader.evaluate(fast.q_l + rng.normal(0.0, 0.4, 6), rng.normal(0, 1, 6))
        t = 0.01 * trial
        a, b = world_f.sense(t, kin, kin_l), world_r.sense(t, kin, kin_l)
        assert_close(a.active, b.active, "active")
        assert_same_tuple(a.pairs, b.pairs, f"trial {trial} pairs")
        assert_same_tuple(a.contacts, b.contacts, f"trial {trial} contacts")
        assert isinstance(a.pairs, PairBlock)
        assert isinstance(a.contacts, Contacts)
