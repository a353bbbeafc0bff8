"""The batched judge (one pinocchio.computeDistances over its own geometry model) against coal
queried pair by pair, as the judge did before: a fresh request and result per pair, the
capsule placed by place_capsule, every piece of an obstacle placed from its state and the
minimum taken over them, ignored pairs +inf.

On the KR16, the Panda and the UR5 as followers (a second robot as the leader, the tool
sphere's row on one of them), against spheres, boxes, capsules, cylinders, ellipsoids, a
union (several pieces), a superellipsoid and an intersection (polytope pieces), moving
(circular, oscillating, spinning) and static, at random configurations and times; several
obstacles sit where the follower reaches, so that some pairs penetrate (signed distance).
"""

from __future__ import annotations

import coal
import numpy as np
import pytest

from escort.geometry import (
    Box,
    Capsule,
    Circular,
    Cylinder,
    Ellipsoid,
    HalfSpace,
    Intersection,
    Linear,
    Obstacle,
    Oscillating,
    Sphere,
    Static,
    Superellipsoid,
    Union,
)
from escort.geometry.exact import to_coal
from escort.robots import kr16, panda, ur5
from escort.robots.model import Robot
from escort.sensing import judge as judge_module
from escort.sensing.judge import ClearanceJudge, place_capsule

TOLERANCE = 1e-9  # m


def _coal_capsules(robot: Robot, q0: np.ndarray) -> list[coal.Capsule]:
    return [
        coal.Capsule(float(r), float(np.linalg.norm(c[1] - c[0])))
        for c, r in zip(robot.capsules(q0), robot.capsule_radii, strict=True)
    ]


def reference(
    follower_caps: list[coal.Capsule],
    leader_caps: list[coal.Capsule],
    obstacles: list[Obstacle],
    ignore: dict[int, list[int]],
    t: float,
    segments: np.ndarray,
    leader_segments: np.ndarray | None,
    tool: tuple[float, np.ndarray] | None,
) -> np.ndarray:
    """The (K [+1], M + Kl) clearances, one coal.distance per (capsule, piece) pair."""
    rows = [(cap, seg) for cap, seg in zip(follower_caps, segments, strict=True)]
    if tool is not None:
        radius, point = tool
        rows.append((coal.Capsule(radius, 0.0), np.stack([point, point])))
    columns: list[list[tuple[coal.CollisionGeometry, coal.Transform3s]]] = []
    for o in obstacles:
        st = o.state(t)
        columns.append(
            [(g, coal.Transform3s(st.R @ R0, st.R @ p0 + st.x)) for g, R0, p0 in to_coal(o.shape)]
        )
    placed = [] if leader_segments is None else list(leader_segments)
    for cap, seg in zip(leader_caps, placed, strict=True):
        tf = coal.Transform3s()
        place_capsule(tf, seg[0].tolist(), seg[1].tolist())
        columns.append([(cap, tf)])
    skip = {(k, j) for j, ks in ignore.items() for k in ks}
    out = np.full((len(rows), len(columns)), np.inf)
    for k, (cap, seg) in enumerate(rows):
        tf = coal.Transform3s()
        place_capsule(tf, seg[0].tolist(), seg[1].tolist())
        for j, pieces in enumerate(columns):
            if (k, j) in skip:
                continue
            for geometry, other in pieces:
                request, result = coal.DistanceRequest(), coal.DistanceResult()
                request.enable_signed_distance = True
                d = coal.distance(cap, tf, geometry, other, request, result)
                out[k, j] = min(out[k, j], d)
    return out


def _obstacles(reach: np.ndarray) -> list[Obstacle]:
    """Obstacles of every kind the judge handles, several of them around ``reach`` (points
    the follower's capsules pass through), so that some pairs penetrate."""
    a, b, c = reach
    return [
        Obstacle(HalfSpace((0.0, 0.0, 1.0), 0.02), Static(), name="floor"),
        Obstacle(Sphere((0, 0, 0), 0.2), Circular(a, 0.15, 0.8, axis=(0.3, 0.2, 1.0)), "ball"),
        Obstacle(Box((0, 0, 0), (0.15, 0.1, 0.2), rotation=[0.3, -0.2, 0.5]), Static(b), "box"),
        Obstacle(
            Capsule((-0.2, 0, 0), (0.2, 0, 0.1), 0.08),
            Linear(c, (0.05, -0.1, 0.02), angular_velocity=(0.4, 0.9, -0.3)),
            "spinning capsule",
        ),
        Obstacle(Cylinder((0, 0, 0), 0.1, 0.25, rotation=[1.0, 0, 0]), Static(a + 0.3), "can"),
        Obstacle(Ellipsoid(b + 0.2, (0.15, 0.1, 0.08), rotation=[0, 0.4, 0.2]), Static(), "egg"),
        Obstacle(
            Union(Sphere((0.1, 0, 0), 0.1), Box((-0.1, 0, 0), (0.1, 0.05, 0.05))),
            Oscillating(c - 0.2, (0.1, 0.2, 0.0), 0.5),
            "union",
        ),
        Obstacle(
            Superellipsoid((0, 0, 0), (0.15, 0.1, 0.12), 5.0, rotation=[0.2, 0.4, 0.0]),
            Oscillating(b, (0.0, 0.15, 0.1), 0.3),
            "superellipsoid",
        ),
        Obstacle(
            Intersection(Sphere((0, 0, 0), 0.18), Box((0, 0, 0), (0.12, 0.12, 0.12))),
            Static(a - 0.25),
            "rounded box",
        ),
    ]


def _random_q(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    return rng.uniform(lo, hi)


CASES = [
    # (follower, leader, leader base, tool radius)
    pytest.param(kr16, kr16, (1.4, 0.6, 0.0), None, id="kr16-leader-kr16"),
    pytest.param(panda, ur5, (0.9, 0.0, 0.0), 0.05, id="panda-leader-ur5-tool"),
    pytest.param(ur5, panda, (0.0, 0.8, 0.0), None, id="ur5-leader-panda"),
]


@pytest.mark.parametrize(("make_follower", "make_leader", "leader_base", "tool_radius"), CASES)
def test_the_batched_judge_equals_coal_pair_by_pair(
    make_follower, make_leader, leader_base, tool_radius
):
    rng = np.random.default_rng(13)
    follower = make_follower()
    base = np.eye(4)
    base[:3, 3] = leader_base
    leader = make_leader(base)
    q0 = follower.home
    reach = follower.capsules(q0)[[1, -1, len(follower.capsule_radii) // 2], 1]
    obstacles = _obstacles(reach)
    ignore = {0: [0], 5: [1]}  # the floor and the base capsule, the egg and the next one
    judge = ClearanceJudge(follower, q0, obstacles, leader, tool_radius=tool_radius, ignore=ignore)
    assert judge.fast_readout  # the view onto coal's results, not the fallback
    follower_caps = _coal_capsules(follower, q0)
    leader_caps = _coal_capsules(leader, leader.home)
    penetrating = 0
    for _ in range(12):
        q = _random_q(follower, rng)
        segments = follower.capsules(q)
        leader_segments = leader.capsules(_random_q(leader, rng))
        t = float(rng.uniform(0.0, 10.0))
        tool_point = follower.fk(q)[:3, 3]
        tool = None if tool_radius is None else (tool_radius, tool_point)
        got = judge(t, segments, leader_segments, tool_point)
        want = reference(
            follower_caps, leader_caps, obstacles, ignore, t, segments, leader_segments, tool
        )
        assert got.shape == (len(segments) + (tool is not None), len(obstacles) + len(leader_caps))
        np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
        finite = np.isfinite(want)
        np.testing.assert_allclose(got[finite], want[finite], rtol=0.0, atol=TOLERANCE)
        penetrating += int((want[finite] < 0.0).sum())
    assert penetrating > 0  # signed distances were compared, not only clear pairs
    assert np.isinf(judge(0.0, follower.capsules(q0), None, follower.fk(q0)[:3, 3])[0, 0])


def test_static_pairs_are_measured_once_and_stay_exact():
    """The KR16's column (fixed on A1) against static obstacles: measured at construction,
    switched off afterwards, and still equal to coal's distance at any configuration."""
    robot = kr16()
    obstacles = [
        Obstacle(Box((0.0, 0.0, 0.0), (0.1, 0.1, 0.5)), Static((0.45, 0.0, 0.5)), "post"),
        Obstacle(Sphere((0, 0, 0), 0.15), Circular((0.8, 0.0, 1.0), 0.2), "ball"),
    ]
    judge = ClearanceJudge(robot, robot.home, obstacles, None)
    assert judge.static[0, 0]
    assert not judge.static[0, 1]
    assert not judge.static[1:].any()
    active = list(judge._geometry_data.activeCollisionPairs)
    assert active[0] is False  # only (column, post) is left out
    assert all(active[1:])
    caps = _coal_capsules(robot, robot.home)
    rng = np.random.default_rng(1)
    for _ in range(4):
        segments = robot.capsules(_random_q(robot, rng))
        t = float(rng.uniform(0.0, 5.0))
        got = judge(t, segments)
        want = reference(caps, [], obstacles, {}, t, segments, None, None)
        np.testing.assert_allclose(got, want, rtol=0.0, atol=TOLERANCE)


def test_the_leader_stays_where_it_was_last_placed():
    follower, leader = (
        kr16(),
        kr16(np.array([[1, 0, 0, 1.3], [0, 1, 0, 0.5], [0, 0, 1, 0], [0, 0, 0, 1.0]])),
    )
    judge = ClearanceJudge(follower, follower.home, [], leader)
    segments = follower.capsules(follower.home)
    leader_segments = leader.capsules(leader.home + 0.3)
    placed = judge(0.0, segments, leader_segments)
    np.testing.assert_array_equal(judge(0.0, segments), placed)
    caps, leader_caps = _coal_capsules(follower, follower.home), _coal_capsules(leader, leader.home)
    want = reference(caps, leader_caps, [], {}, 0.0, segments, leader_segments, None)
    np.testing.assert_allclose(placed, want, rtol=0.0, atol=TOLERANCE)


def test_a_tool_row_needs_the_tool_point():
    robot = kr16()
    judge = ClearanceJudge(robot, robot.home, [Obstacle(Sphere((2, 0, 1), 0.1))], None, 0.05)
    with pytest.raises(ValueError, match="tool_point"):
        judge(0.0, robot.capsules(robot.home))


def test_without_views_onto_the_bindings_memory_the_judge_gives_the_same_distances(
    monkeypatch,
):
    """Without the views onto pinocchio's joint placements and coal's results (a binding
    that does not map them) the judge writes and reads them one by one: the same numbers."""
    robot, leader = (
        kr16(),
        kr16(np.array([[1, 0, 0, 1.4], [0, 1, 0, 0.6], [0, 0, 1, 0], [0, 0, 0, 1.0]])),
    )
    obstacles = _obstacles(robot.capsules(robot.home)[[1, -1, 2], 1])
    fast = ClearanceJudge(robot, robot.home, obstacles, leader, tool_radius=0.05)
    monkeypatch.setattr(judge_module, "_distance_view", lambda results, n: None)
    monkeypatch.setattr(judge_module, "_placement_view", lambda placements, n: None)
    slow = ClearanceJudge(robot, robot.home, obstacles, leader, tool_radius=0.05)
    assert fast.fast_readout
    assert fast._placements_in_place
    assert not slow.fast_readout
    assert not slow._placements_in_place
    rng = np.random.default_rng(2)
    for _ in range(3):
        q = _random_q(robot, rng)
        leader_segments = leader.capsules(_random_q(leader, rng))
        args = (float(rng.uniform(0, 5)), robot.capsules(q), leader_segments, robot.fk(q)[:3, 3])
        np.testing.assert_array_equal(fast(*args), slow(*args))


@pytest.mark.parametrize(("make_follower", "make_leader", "leader_base", "tool_radius"), CASES)
def test_the_compiled_placement_gives_the_reference_distances(
    make_follower, make_leader, leader_base, tool_radius
):
    """The bodies placed by the kernel (escort.compiled) or by the reference's numpy: the
    same distances to 1e-10 m, with boxes and polytopes (the capsules' roll matters), zero
    length axes (the tool sphere) and segments pointing straight up and down."""
    from escort import compiled

    follower = make_follower()
    base = np.eye(4)
    base[:3, 3] = leader_base
    leader = make_leader(base)
    q0 = follower.home
    obstacles = _obstacles(follower.capsules(q0)[[1, -1, len(follower.capsule_radii) // 2], 1])
    fast = ClearanceJudge(follower, q0, obstacles, leader, tool_radius=tool_radius)
    with compiled.reference_path():
        slow = ClearanceJudge(follower, q0, obstacles, leader, tool_radius=tool_radius)
    assert fast._fast
    assert not slow._fast
    rng = np.random.default_rng(8)
    for trial in range(12):
        segments = follower.capsules(_random_q(follower, rng))
        leader_segments = leader.capsules(_random_q(leader, rng))
        if trial % 3 == 1:  # axes along +z and -z: the frame's two branches, and no azimuth
            segments[1, 1] = segments[1, 0] + (0.0, 0.0, 0.4)
            segments[2, 1] = segments[2, 0] - (0.0, 0.0, 0.4)
        tool_point = rng.uniform(-1.0, 1.0, 3)
        t = float(rng.uniform(0.0, 10.0))
        got = fast(t, segments, leader_segments, tool_point)
        want = slow(t, segments, leader_segments, tool_point)
        np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
        finite = np.isfinite(want)
        np.testing.assert_allclose(got[finite], want[finite], rtol=0.0, atol=1e-10)
        np.testing.assert_allclose(fast._q, slow._q, rtol=0.0, atol=1e-12)
