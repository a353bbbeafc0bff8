"""CoalPairs (one pinocchio/coal call per step) against closed-form segment distances, and
its rates against finite differences of the distances."""

from __future__ import annotations

import numpy as np
import pytest

from escort.geometry.segment import point_segment, segment_segment
from escort.robots import kr16
from escort.sensing.bodies import FollowerBodies
from escort.sensing.coal_pairs import CoalPairs

LEADER_BASE = np.eye(4)
LEADER_BASE[:3, 3] = [1.2, 0.4, 0.0]
RANGE = 10.0  # every pair is "near": all of them are read back and checked


def random_q(rng, robot):
    return rng.uniform(np.maximum(robot.lower, -2.5), np.minimum(robot.upper, 2.5))


def fill(pairs, t, seg, vel, q, kin_l):
    block, own = pairs.measure(t, seg, vel, q, kin_l)
    return (*block, own)


@pytest.fixture(scope="module")
def robots():
    follower, leader = kr16(), kr16(base=LEADER_BASE)
    pairs = CoalPairs(
        FollowerBodies(follower, whole_robot=True),
        leader=leader,
        self_pairs=np.array(follower.self_collision_pairs),
        sensing_range=RANGE,
    )
    return follower, leader, pairs


def test_leader_and_self_pairs_equal_the_closed_form_segment_distances(rng, robots):
    follower, leader, pairs = robots
    S = len(follower.self_collision_pairs)
    assert pairs.n_pairs == follower.n_capsules * leader.n_capsules + S
    for _ in range(200):
        kin_f = follower.kinematics(random_q(rng, follower), np.zeros(6), dynamics=False)
        kin_l = leader.kinematics(random_q(rng, leader), np.zeros(6), dynamics=False)
        seg, segl = kin_f.capsules, kin_l.capsules
        d, _, n, p_robot, p_other, own = fill(
            pairs, 0.0, seg, kin_f.capsule_velocities(), kin_f.q, kin_l
        )
        oracle = segment_segment(
            seg[:, None, 0], seg[:, None, 1], segl[None, :, 0], segl[None, :, 1]
        )
        gap = oracle.distance - follower.capsule_radii[:, None] - leader.capsule_radii[None, :]
        np.testing.assert_allclose(d, gap, atol=1e-9)
        # witnesses: on the two surfaces, d apart along the normal (from the leader to us)
        separated = gap > 1e-6
        np.testing.assert_allclose(
            (p_robot - p_other)[separated], (d[..., None] * n)[separated], atol=1e-9
        )
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)
        a, b = np.array(follower.self_collision_pairs).T
        self_gap = (
            segment_segment(seg[a, 0], seg[a, 1], seg[b, 0], seg[b, 1]).distance
            - follower.capsule_radii[a]
            - follower.capsule_radii[b]
        )
        assert own is not None
        np.testing.assert_allclose(own.distance[:S], self_gap, atol=1e-9)
        np.testing.assert_allclose(own.distance[S:], self_gap, atol=1e-9)
        np.testing.assert_allclose(own.normal[:S], -own.normal[S:])
        np.testing.assert_array_equal(own.capsule, np.concatenate([a, b]))


def test_rates_are_the_time_derivatives_of_the_distances(rng, robots):
    """d_dot of every pair against a central difference along q(t) = q + dq t, for both
    robots moving (leader capsule velocities enter through the other side's point)."""
    follower, leader, pairs = robots
    h = 1e-6
    for _ in range(40):
        qf, ql = random_q(rng, follower), random_q(rng, leader)
        dqf, dql = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)

        def at(t, qf=qf, ql=ql, dqf=dqf, dql=dql):
            kf = follower.kinematics(qf + t * dqf, dqf, dynamics=False)
            kl = leader.kinematics(ql + t * dql, dql, dynamics=False)
            return fill(pairs, 0.0, kf.capsules, kf.capsule_velocities(), kf.q, kl)

        d0, rate, *_, own = at(0.0)
        d_plus, *_, own_plus = at(h)
        d_minus, *_, own_minus = at(-h)
        fd = (d_plus - d_minus) / (2 * h)
        clear = d0 > 1e-3  # away from contact the distance is smooth
        # central difference error ~ h^2 |d'''| plus rounding ~ 1e-16 / h: about 1e-10
        np.testing.assert_allclose(rate[clear], fd[clear], atol=1e-6)
        fd_own = (own_plus.distance - own_minus.distance) / (2 * h)
        np.testing.assert_allclose(
            own.d_dot[own.distance > 1e-3], fd_own[own.distance > 1e-3], atol=1e-6
        )


def test_only_pairs_within_the_sensing_range_are_reported(rng):
    follower, leader = kr16(), kr16(base=LEADER_BASE)
    rho0 = 0.3
    bodies = FollowerBodies(follower, whole_robot=True)
    pairs = CoalPairs(bodies, leader=leader, sensing_range=rho0)
    everything = CoalPairs(bodies, leader=leader, sensing_range=RANGE)
    for _ in range(50):
        kf = follower.kinematics(random_q(rng, follower), np.zeros(6), dynamics=False)
        kl = leader.kinematics(random_q(rng, leader), np.zeros(6), dynamics=False)
        args = (0.0, kf.capsules, kf.capsule_velocities(), kf.q, kl)
        d_near, d_all = fill(pairs, *args)[0], fill(everything, *args)[0]
        near = d_all <= rho0
        np.testing.assert_array_equal(np.isfinite(d_near), near)
        np.testing.assert_allclose(d_near[near], d_all[near], atol=1e-12)


def test_the_tool_sphere_against_leader_capsules(rng):
    """End-effector-only avoidance: one sphere at the tool point."""
    follower, leader = kr16(), kr16(base=LEADER_BASE)
    radius = 0.08
    pairs = CoalPairs(FollowerBodies(follower, False, radius), leader=leader, sensing_range=RANGE)
    assert pairs.K == 1
    for _ in range(100):
        kf = follower.kinematics(random_q(rng, follower), np.zeros(6), dynamics=False)
        kl = leader.kinematics(random_q(rng, leader), np.zeros(6), dynamics=False)
        seg = np.stack([kf.x, kf.x])[None]
        d = fill(pairs, 0.0, seg, np.zeros((1, 2, 3)), kf.q, kl)[0]
        caps = kl.capsules
        _, _, dist = point_segment(kf.x[None], caps[:, 0], caps[:, 1])
        np.testing.assert_allclose(d[0], dist - radius - leader.capsule_radii, atol=1e-9)


def test_moving_and_static_obstacles_rates_and_distances(rng):
    """backend = "exact": a box spinning on a circle and a floor; distances against the
    exact oracle (ExactDistance, coal used directly) and rates against a central difference
    in time, with the robot moving too."""
    from escort.geometry import Box, Circular, ExactDistance, HalfSpace, Obstacle, Static

    follower = kr16()
    obstacles = [
        Obstacle(
            Box((0.0, 0.0, 0.0), (0.15, 0.1, 0.2)),
            Circular(center=(0.9, 0.0, 1.0), radius=0.3, angular_speed=1.3, spin=True),
            name="box",
        ),
        Obstacle(HalfSpace((0.0, 0.0, 1.0), 0.3), Static(), name="floor"),
    ]
    pairs = CoalPairs(
        FollowerBodies(follower, whole_robot=True), obstacles=obstacles, sensing_range=RANGE
    )
    oracle = ExactDistance(obstacles, sensing_range=RANGE)
    h = 1e-6
    for _ in range(40):
        t0 = rng.uniform(0, 5)
        q, dq = random_q(rng, follower), rng.uniform(-1, 1, 6)

        def at(t, q=q, dq=dq, t0=t0):
            k = follower.kinematics(q + (t - t0) * dq, dq, dynamics=False)
            return k, fill(pairs, t, k.capsules, k.capsule_velocities(), k.q, None)

        kin, (d0, rate, *_) = at(t0)
        d_plus = at(t0 + h)[1][0]
        d_minus = at(t0 - h)[1][0]
        exact = oracle.distances(t0, kin.capsules, follower.capsule_radii).distance
        np.testing.assert_allclose(d0, exact, atol=1e-9)
        clear = d0 > 1e-3
        fd = (d_plus - d_minus) / (2 * h)
        np.testing.assert_allclose(rate[clear], fd[clear], atol=1e-6)
