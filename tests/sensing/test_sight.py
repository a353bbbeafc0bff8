"""The camera's line of sight (escort.sensing.sight) against two independent oracles: coal
queried pair by pair with fresh objects, and dense sampling of the sight segment with
closed-form point distances; the frustum test against points at known angles; the rules
that leave out the camera's mount and the target's own end."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from escort.errors import EscortError, ScenarioError
from escort.geometry import Box, HalfSpace, Obstacle, Sphere, Static
from escort.geometry.exact import to_coal
from escort.geometry.motion import Circular
from escort.robots import kr16
from escort.sensing.judge import place_capsule
from escort.sensing.sight import Camera, SightLines, Target

LEADER_BASE = np.eye(4)
FOLLOWER_BASE = np.eye(4)
FOLLOWER_BASE[:3, 3] = (1.3, 0.8, 0.0)


def scene():
    leader, follower = kr16(base=LEADER_BASE), kr16(base=FOLLOWER_BASE)
    R = np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])
    obstacles = [
        Obstacle(Sphere((0.0, 0.0, 0.0), 0.15), Circular((0.65, 1.15, 1.3), 0.3, 0.6), "ball"),
        Obstacle(Box((0.6, 0.4, 0.9), (0.1, 0.2, 0.15), rotation=R), Static(), "box"),
        Obstacle(HalfSpace((0.0, 0.0, 1.0), 0.05), Static(), "floor"),
        Obstacle(HalfSpace((0.0, -1.0, 0.0), -2.4), Static(), "wall"),
    ]
    return leader, follower, obstacles


def configurations(leader, follower, n, seed=0):
    """Random configurations near each robot's home, and times."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q_l = leader.home + rng.uniform(-0.8, 0.8, 6)
        q_f = follower.home + rng.uniform(-0.8, 0.8, 6)
        yield q_f, q_l, float(rng.uniform(0.0, 10.0))


def trimmed(camera, c, p):
    u = (p - c) / np.linalg.norm(p - c)
    return c + camera.camera_margin * u, p - camera.target_margin * u


def fresh(a, b, geometry, R, p):
    """coal distance of the segment a-b (a new radius-0 capsule) to a placed geometry."""
    segment = coal.Capsule(0.0, float(np.linalg.norm(b - a)))
    tf = coal.Transform3s()
    place_capsule(tf, a.tolist(), b.tolist())
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    return coal.distance(segment, tf, geometry, coal.Transform3s(R, p), req, res)


def oracle_bodies(leader, follower, obstacles, q_f, q_l, t):
    """Every body as (column, point-distance function, coal pieces), in SightLines' order."""
    out = []
    for j, o in enumerate(obstacles):
        st = o.state(t)
        pieces = [(g, st.R @ R0, st.R @ p0 + st.x) for g, R0, p0 in to_coal(o.shape)]
        out.append((j, point_distance(o, t), pieces))
    M = len(obstacles)
    for offset, robot, q in ((M, leader, q_l), (M + leader.n_capsules, follower, q_f)):
        for k, (seg, r) in enumerate(zip(robot.capsules(q), robot.capsule_radii, strict=True)):
            axis = seg[1] - seg[0]
            R = np.linalg.svd(axis[None])[2].T[:, [1, 2, 0]]  # z along the axis
            if R[:, 2] @ axis < 0:
                R[:, 2] *= -1
                R[:, 0] *= -1
            cap = coal.Capsule(float(r), float(np.linalg.norm(axis)))
            out.append((offset + k, capsule_distance(seg, r), [(cap, R, 0.5 * (seg[0] + seg[1]))]))
    return out


def capsule_distance(seg, r):
    def f(x):
        u = seg[1] - seg[0]
        s = np.clip((x - seg[0]) @ u / (u @ u), 0.0, 1.0)
        return np.linalg.norm(x - (seg[0] + s[:, None] * u), axis=1) - r

    return f


def point_distance(obstacle, t):
    """Closed-form signed distance of points (N, 3) to a sphere, box or half-space."""
    shape, st = obstacle.shape, obstacle.state(t)
    if isinstance(shape, Sphere):
        center = st.R @ shape.center + st.x
        return lambda x: np.linalg.norm(x - center, axis=1) - shape.radius
    if isinstance(shape, HalfSpace):
        return lambda x: x @ shape.unit_normal - shape.offset
    assert isinstance(shape, Box)
    R, c = st.R @ shape.rotation, st.R @ shape.center + st.x

    def box(x):
        q = np.abs((x - c) @ R) - shape.half_extents
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)

    return box


def test_the_clearance_is_coal_pair_by_pair_and_dense_sampling_bounds_it():
    """Every (target segment, body) pair against a fresh coal query on the trimmed segment
    (1e-9 m) and, where it is clear, against the closest of 4001 points along the segment:
    d <= min_k d(x_k) <= d + h / 2, h the spacing (distances are 1-Lipschitz)."""
    leader, follower, obstacles = scene()
    camera = Camera(camera_margin=0.05, target_margin=0.03)
    lines = SightLines(camera, [Target()], follower, leader, obstacles)
    checked = sampled = 0
    for q_f, q_l, t in configurations(leader, follower, 12):
        T_tool = follower.fk(q_f)
        sight = lines.measure(t, T_tool, q_f, q_l)
        c, p = T_tool[:3, 3], leader.fk(q_l)[:3, 3]
        np.testing.assert_allclose(sight.targets[0], p, atol=1e-12)
        a, b = trimmed(camera, c, p)
        s = np.linspace(0.0, 1.0, 4001)[:, None]
        points = a + s * (b - a)
        h = np.linalg.norm(b - a) / 4000
        for column, f, pieces in oracle_bodies(leader, follower, obstacles, q_f, q_l, t):
            d = sight.clearance[0, column]
            if lines.left_out[0, column]:
                assert d == np.inf
                continue
            expected = min(fresh(a, b, g, R, x) for g, R, x in pieces)
            assert d == pytest.approx(expected, abs=1e-9), column
            checked += 1
            if d > 1e-6:
                dense = f(points).min()
                assert d - 1e-9 <= dense <= d + 0.5 * h + 1e-9, (column, d, dense)
                sampled += 1
        assert sight.clear[0] == bool((sight.clearance[0] > 0).all())
    assert checked == 12 * (lines.n_columns - 2)
    assert sampled > 0.9 * checked


def test_a_line_through_a_ball_reports_its_depth_and_is_blocked():
    """A ball of radius r whose center is h from the sight line: clearance h - r, negative
    when the line passes through it (coal's penetration depth of the segment), exactly as
    the closest sampled point's signed distance."""
    follower = kr16(base=FOLLOWER_BASE)
    T_tool = follower.fk(follower.home)
    c = T_tool[:3, 3]
    u = T_tool[:3, 2]  # straight ahead of the flange, away from the arm
    target = c + 0.8 * u
    side = np.cross(u, [0.3, 0.5, 0.8])
    side /= np.linalg.norm(side)
    for h in (0.2, 0.05, -0.03, 0.0):
        ball = Obstacle(Sphere(c + 0.4 * u + h * side, 0.1), Static(), "ball")
        lines = SightLines(Camera(), [Target("world", tuple(target))], follower, None, [ball])
        sight = lines.measure(0.0, T_tool, follower.home, None)
        assert sight.clearance[0, 0] == pytest.approx(abs(h) - 0.1, abs=1e-9), h
        assert sight.clear[0] == (abs(h) > 0.1)


def test_the_camera_mount_and_the_target_own_end_are_left_out():
    """The follower's flange capsule (on A6, which carries the tool frame) and, for a target
    on the leader's tool, the leader's flange capsule never occlude; a world target leaves
    every leader capsule in; margins longer than the segment leave nothing to occlude."""
    leader, follower, obstacles = scene()
    lines = SightLines(
        Camera(), [Target(), Target("world", (0.5, 1.0, 1.0))], follower, leader, obstacles
    )
    M, Kl = len(obstacles), leader.n_capsules
    flange = list(follower.capsule_names).index("flange")
    assert lines.left_out[:, M + Kl + flange].all()
    assert lines.left_out[0, M + flange]
    assert not lines.left_out[1, M : M + Kl].any()
    assert lines.left_out.sum() == 3
    sight = lines.measure(0.0, follower.fk(follower.home), follower.home, leader.home)
    assert np.isinf(sight.clearance[lines.left_out]).all()
    near = Camera(camera_margin=2.0, target_margin=2.0)
    lines = SightLines(near, [Target()], follower, leader, obstacles)
    sight = lines.measure(0.0, follower.fk(follower.home), follower.home, leader.home)
    assert np.isinf(sight.clearance).all()
    assert sight.all_clear


def test_view_angle_distance_and_frustum():
    """Points at known angles from a camera mounted turned on the tool: the angle to the
    optical axis, the distance, and in view exactly inside both half-angles and the range."""
    mount = np.eye(4)
    mount[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # z_cam = x_tool
    mount[:3, 3] = (0.0, 0.0, 0.1)
    camera = Camera(mount, horizontal_fov=np.deg2rad(60), vertical_fov=np.deg2rad(40), far=2.0)
    T_tool = np.eye(4)
    T_tool[:3, 3] = (1.0, 2.0, 3.0)
    T_camera = camera.pose(T_tool)
    R, c = T_camera[:3, :3], T_camera[:3, 3]

    def at(x_deg, y_deg, depth):
        local = depth * np.array([np.tan(np.deg2rad(x_deg)), np.tan(np.deg2rad(y_deg)), 1.0])
        return c + R @ local

    inside = [at(0, 0, 1.0), at(29, 0, 1.0), at(0, 19, 0.5), at(-29, 19, 1.5)]
    outside = [at(31, 0, 1.0), at(0, -21, 0.5), at(0, 0, 0.04), at(0, 0, 2.1), c - R[:, 2]]
    points = np.array([*inside, *outside])
    angle, distance, in_view = camera.view(T_camera, points)
    np.testing.assert_array_equal(in_view, [1, 1, 1, 1, 0, 0, 0, 0, 0])
    assert angle[0] == pytest.approx(0.0, abs=1e-7)
    assert angle[-1] == pytest.approx(np.pi)
    assert angle[1] == pytest.approx(np.deg2rad(29))
    np.testing.assert_allclose(distance, np.linalg.norm(points - c, axis=1))
    corners = (camera.frustum(T_camera, 1.0)[1:] - c) @ R  # camera axes
    np.testing.assert_allclose(
        np.abs(corners), [[np.tan(np.deg2rad(30)), np.tan(np.deg2rad(20)), 1.0]] * 4
    )
    _, _, inside = camera.view(T_camera, c + (corners * [0.99, 0.99, 1.0]) @ R.T)
    _, _, outside = camera.view(T_camera, c + (corners * [1.01, 0.99, 1.0]) @ R.T)
    assert inside.all()
    assert not outside.any()


def test_the_reference_viewpoint_is_feasible_only_with_a_clear_line_and_a_free_camera():
    leader, follower, _ = scene()
    q_l = leader.home
    target = leader.fk(q_l)[:3, 3]
    T_ref = follower.fk(follower.home)
    c = T_ref[:3, 3]
    cases = {
        "nothing near": (Sphere(c + np.array([0.0, 0.0, 1.0]), 0.1), True),
        "ball on the line": (Sphere(0.5 * (c + target), 0.1), False),
        "camera in a ball": (Sphere(c, 0.05), False),
    }
    for name, (shape, feasible) in cases.items():
        lines = SightLines(Camera(), [Target()], follower, leader, [Obstacle(shape, Static())])
        sight = lines.measure(0.0, T_ref, follower.home, q_l, T_reference=T_ref)
        assert sight.reference_feasible is feasible, name


def test_targets_on_leader_frames_and_in_the_world():
    leader, follower, obstacles = scene()
    q_l = leader.home + 0.3
    targets = [Target("A3", (0.1, 0.0, 0.0)), Target("world", (1.0, 2.0, 3.0))]
    lines = SightLines(Camera(), targets, follower, leader, obstacles)
    sight = lines.measure(0.0, follower.fk(follower.home), follower.home, q_l)
    np.testing.assert_allclose(sight.targets[0], leader.frame_pose(q_l, "A3")[:3, :3] @ [0.1, 0, 0]
                               + leader.frame_pose(q_l, "A3")[:3, 3], atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(sight.targets[1], [1.0, 2.0, 3.0])
    with pytest.raises(ScenarioError, match="no frame 'elbow'"):
        SightLines(Camera(), [Target("elbow")], follower, leader, obstacles)
    with pytest.raises(ScenarioError, match="needs a leader"):
        SightLines(Camera(), [Target()], follower, None, obstacles)
    with pytest.raises(EscortError, match="near < far"):
        Camera(near=2.0, far=1.0)


def test_witness_velocities_give_the_clearance_rate_of_moving_bodies():
    """With the camera and a world target held still, each pair's clearance changes only by
    its body's motion: d_dot = -n . v_body at the witness (n from the body to the segment).
    Checked against central differences in time, the leader moving along q_l + t dq_l and
    the balls along their motions."""
    leader, follower, obstacles = scene()
    fast = Obstacle(Sphere((0.0, 0.0, 0.0), 0.1), Circular((0.9, 0.9, 1.2), 0.2, 1.5), "fast")
    obstacles = [*obstacles[:2], fast]
    rng = np.random.default_rng(3)
    checked = 0
    for q_f, q_l, t in configurations(leader, follower, 10, seed=5):
        dq_l = rng.uniform(-1.0, 1.0, 6)
        T_tool = follower.fk(q_f)
        target = Target("world", tuple(leader.fk(q_l)[:3, 3]))
        lines = SightLines(Camera(), [target], follower, leader, obstacles)
        v_caps = leader.evaluate(q_l, dq_l, dynamics=False).capsule_velocities()
        sight = lines.measure(t, T_tool, q_f, q_l, reach=10.0, leader_velocities=v_caps)
        assert sight.contacts is not None
        h = 1e-6
        later, earlier = (
            lines.measure(t + s, T_tool, q_f, q_l + s * dq_l).clearance[0] for s in (h, -h)
        )
        measured = np.isfinite(sight.clearance[0])
        rate = np.zeros(lines.n_columns)
        rate[measured] = (later[measured] - earlier[measured]) / (2 * h)
        for i in range(len(sight.contacts.distance)):
            column = int(sight.contacts.column[i])
            if column >= lines.M + lines.Kl or sight.contacts.distance[i] < 1e-3:
                continue  # the follower's own links do not move here; contact is not smooth
            if column < lines.M and isinstance(obstacles[column].shape, Box):
                continue  # boxes: GJK's precision is below the difference's
            expected = -sight.contacts.normal[i] @ sight.contacts.other_velocity[i]
            assert rate[column] == pytest.approx(expected, abs=2e-5), column
            checked += 1
    assert checked > 20
