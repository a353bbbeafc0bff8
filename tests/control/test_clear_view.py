"""The line-of-sight term (escort.control.clear_view): the sight clearance's gradient by
finite differences, the cone projection against an enumeration of active sets, the priority
(the push never closes a pushing collision pair or drives a joint into its limit), the
aimed orientation's rates by finite differences, and the push's shape."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from finite_difference import derivative, jacobian

from escort.control.avoidance import Avoidance
from escort.control.clear_view import ClearView, combine, project_to_cone, sight_jacobians
from escort.control.objective import LookAt
from escort.control.repulsion import DistanceField, JointLimitField
from escort.control.tracking import tracking_error
from escort.errors import ControlError
from escort.geometry import Obstacle, Sphere, Static
from escort.robots import kr16
from escort.sensing.contacts import Contacts
from escort.sensing.sight import Camera, Sight, SightContacts, SightLines, Target
from escort.spatial import MovingFrame, rpy_matrix

LEADER_BASE = np.eye(4)
FOLLOWER_BASE = np.eye(4)
FOLLOWER_BASE[:3, 3] = (1.3, 0.8, 0.0)


def mount() -> np.ndarray:
    """A camera 8 cm in front of the flange, turned a little: the offsets count."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(np.deg2rad([5.0, -8.0, 3.0]))
    T[:3, 3] = (0.02, -0.01, 0.08)
    return T


def occluded_scene(seed: int):
    """A follower configuration near home, the leader's, and balls on its sight line (one
    cutting through it), so that every kind of witness occurs: obstacles across the
    segment, the leader's capsules, the follower's own links."""
    rng = np.random.default_rng(seed)
    leader, follower = kr16(base=LEADER_BASE), kr16(base=FOLLOWER_BASE)
    q_f = follower.home + rng.uniform(-0.6, 0.6, 6)
    q_l = leader.home + rng.uniform(-0.6, 0.6, 6)
    camera = Camera(mount(), camera_margin=0.03, target_margin=0.03)
    c = camera.pose(follower.fk(q_f))[:3, 3]
    p = leader.fk(q_l)[:3, 3]
    u = (p - c) / np.linalg.norm(p - c)
    side = np.cross(u, rng.normal(size=3))
    side /= np.linalg.norm(side)
    balls = [
        Obstacle(Sphere(c + s * (p - c) + h * side, r), Static(), f"ball {i}")
        for i, (s, h, r) in enumerate([(0.3, 0.09, 0.06), (0.6, 0.02, 0.05), (0.8, -0.12, 0.08)])
    ]
    return leader, follower, camera, balls, q_f, q_l


@pytest.mark.parametrize("seed", range(6))
def test_the_sight_clearance_gradient_is_n_transpose_J_w(seed):
    """d(clearance)/dq of every sight pair within reach (obstacles, leader capsules and the
    follower's own capsules; clear and cut through) equals n^T J_w of sight_jacobians, the
    target held still, against fourth-order central differences of the exact measurement."""
    leader, follower, camera, balls, q_f, q_l = occluded_scene(seed)
    lines = SightLines(camera, [Target()], follower, leader, balls)
    kin = follower.evaluate(q_f, np.zeros(6))
    sight = lines.measure(0.0, kin.T, q_f, q_l, reach=10.0)
    sc = sight.contacts
    assert sc is not None
    Jw = sight_jacobians(kin, sight.camera[:3, 3], sight, sc)
    checked = 0
    for i in range(len(sc.distance)):
        column = int(sc.column[i])

        def clearance(q, column=column):
            return lines.measure(0.0, follower.fk(q), q, q_l).clearance[0, column]

        expected = sc.normal[i] @ Jw[i]
        measured = jacobian(clearance, q_f, h=1e-5)
        scale = max(1.0, float(np.abs(measured).max()))
        np.testing.assert_allclose(expected, measured, atol=2e-6 * scale, err_msg=str(column))
        checked += 1
    assert checked >= 3
    assert (sc.distance < 0.0).any() or seed > 0  # the scene of seed 0 cuts through a ball
    assert (sc.capsule >= 0).any()  # and some of the follower's own links are within reach


def test_the_cut_through_case_is_covered():
    leader, follower, camera, balls, q_f, q_l = occluded_scene(0)
    sight = SightLines(camera, [Target()], follower, leader, balls).measure(
        0.0, follower.fk(q_f), q_f, q_l, reach=10.0
    )
    assert sight.clearance[0, 1] < 0.0 < sight.clearance[0, 0]
    assert not sight.all_clear


def brute_force_projection(w: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The projection of w onto {x : C x >= 0} by trying every active set: for each subset
    A of rows, the projection onto {C_A x = 0}; the nearest of those feasible."""
    best, best_d = None, np.inf
    for k in range(len(C) + 1):
        for A in itertools.combinations(range(len(C)), k):
            if A:
                CA = C[list(A)]
                lam = np.linalg.lstsq(CA @ CA.T, CA @ w, rcond=None)[0]
                x = w - CA.T @ lam
            else:
                x = w.copy()
            if np.all(C @ x >= -1e-10) and np.linalg.norm(x - w) < best_d:
                best, best_d = x, float(np.linalg.norm(x - w))
    assert best is not None
    return best


@pytest.mark.parametrize("seed", range(40))
def test_project_to_cone_is_the_euclidean_projection(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 6))
    C = rng.normal(size=(m, 6))
    w = rng.normal(size=6) * 10.0
    x = project_to_cone(w, C)
    np.testing.assert_allclose(x, brute_force_projection(w, C), atol=1e-8)
    assert np.all(C @ x >= -1e-9)


def test_project_to_cone_keeps_a_feasible_push():
    C = np.array([[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0]])
    w = np.array([1.0, 2.0, -3.0, 0.0, 0.5, 0.0])
    np.testing.assert_array_equal(project_to_cone(w, C), w)
    np.testing.assert_array_equal(project_to_cone(w, np.zeros((0, 6))), w)


def law(**kwargs) -> ClearView:
    return ClearView(
        DistanceField(0.005, 0.15, max_force=100.0), camera_offset=np.zeros(3), **kwargs
    )


def test_the_push_never_closes_a_pushing_collision_pair_nor_drives_a_joint_to_its_limit():
    """A collision contact placed so that the free sight push would drive it closer, and a
    joint near its limit that the push would drive further: after the priority projection
    the push's joint acceleration J^# W opens (or keeps) every pushing pair and moves the
    joint away from its limit; without the priority it does not."""
    leader, follower, _, balls, q_f, q_l = occluded_scene(2)
    camera = Camera()
    lines = SightLines(camera, [Target()], follower, leader, balls)
    kin = follower.evaluate(q_f, np.zeros(6))
    sight = lines.measure(0.0, kin.T, q_f, q_l, reach=0.15)
    free = law(priority=False)
    ref = MovingFrame.at_rest(kin.R, kin.x)
    error = tracking_error(kin, ref)
    nothing = Avoidance(DistanceField(0.02, 0.25), whole_robot=True, kd=16, kdo=16, dt=1e-3)
    none = nothing.compute(kin, Contacts.empty(), error)
    W_free = free.compute(kin, sight, none, None, error.orientation).W
    assert np.linalg.norm(W_free) > 1.0

    J = kin.J
    pinv = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(6))  # the damped inverse (k = 1e-3)
    ddq = pinv @ W_free
    # a contact on the upper arm whose normal opposes the point's acceleration under W_free
    capsule = list(follower.capsule_names).index("upper_arm")
    point = kin.capsules[capsule].mean(axis=0)
    Jp = kin.point_jacobians(np.array([capsule]), point[None])[0]
    n = -(Jp @ ddq) / np.linalg.norm(Jp @ ddq)
    contact = Contacts(
        np.array([0.05]), np.zeros(1), n[None], point[None], np.array([capsule]), np.array([7])
    )
    collision = nothing.compute(kin, contact, error)
    assert collision.force[0] > 0.0
    # and joint 3 (A4) near the limit the push drives it towards
    j = 3
    direction = np.sign(ddq[j])
    q_lim = q_f.copy()
    bound = follower.upper[j] if direction > 0 else follower.lower[j]
    limits = JointLimitField(follower.lower, follower.upper, eta=1.0, rho0=0.2)
    q_lim[j] = bound - direction * 0.05
    assert limits(q_lim)[j] * direction < 0.0  # the field pushes away from that limit
    kin_lim = follower.evaluate(q_lim, np.zeros(6))
    for kin_, limits_ in ((kin, None), (kin_lim, limits)):
        sight_ = lines.measure(0.0, kin_.T, kin_.q, q_l, reach=0.15)
        error_ = tracking_error(kin_, ref)
        collision_ = nothing.compute(kin_, contact, error_)
        out = law(joint_limits=limits_).compute(kin_, sight_, collision_, contact, None)
        pinv_ = kin_.J.T @ np.linalg.inv(kin_.J @ kin_.J.T + 1e-6 * np.eye(6))
        ddq_s = pinv_ @ out.W
        Jp_ = kin_.point_jacobians(np.array([capsule]), point[None])[0]
        assert n @ Jp_ @ ddq_s >= -1e-9
        if limits_ is not None:
            assert direction * ddq_s[j] <= 1e-9
        assert out.constraints >= 1
        assert not np.allclose(out.W, out.W_free)
        assert np.linalg.norm(out.W) > 0.0  # something of the push is left


def test_the_push_magnitude_fades_through_an_occluder():
    cv = law(max_depth=0.1)
    d = np.array([0.3, 0.15, 0.1, 0.01, 0.0, -0.02, -0.05, -0.1, -0.2])
    F = cv.magnitude(d)
    field = cv.field(d[:4], np.zeros(4))
    np.testing.assert_allclose(F[:4], field)
    np.testing.assert_allclose(F[4:], [100.0, 80.0, 50.0, 0.0, 0.0])
    assert F[0] == F[1] == 0.0
    assert F[3] == 100.0
    with pytest.raises(ControlError, match="cap"):
        ClearView(DistanceField(0.005, 0.15))
    with pytest.raises(ControlError, match="max_depth"):
        law(max_depth=0.0)


def test_give_way_turns_the_push_across_the_occluder_motion_never_against_it():
    """A ball moving across the line of sight: the push loses most of its component along
    the motion (the line steps aside and lets it pass), never points against n; a ball at
    rest and a ball moving along the line keep n."""
    camera = np.eye(4)
    target = np.array([[1.0, 0.0, 0.0]])  # the line of sight along x
    normal = np.array([[0.0, 0.6, 0.8]] * 3)
    velocity = np.array([[0.0, -0.5, 0.0], [0.0, 0.0, 0.0], [0.7, 0.0, 0.0]])
    sc = SightContacts(
        np.zeros(3, dtype=int), np.arange(3), np.full(3, 0.05), np.zeros((3, 3)),
        np.zeros((3, 3)), normal, np.full(3, 0.5), np.zeros(3, dtype=bool),
        np.full(3, -1), velocity,
    )  # fmt: skip
    sight = Sight(camera, target, np.zeros((1, 3)), np.ones(1, bool), np.zeros(1), np.ones(1),
                  np.ones(1, bool), None, sc)  # fmt: skip
    n = ClearView.directions(sight, sc)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.all(np.einsum("pi,pi->p", n, normal) >= 0.0)
    np.testing.assert_allclose(n[1:], normal[1:])
    weight = 0.5 / (0.5 + 0.05)
    expected = np.array([0.0, 0.6 * (1 - weight), 0.8])
    np.testing.assert_allclose(n[0], expected / np.linalg.norm(expected))


def test_the_aim_looks_at_the_target_and_its_rates_are_the_derivatives():
    """The aimed orientation puts the optical axis on the target from the camera's actual
    position (x horizontal); its omega is d/dt of that frame along q + s dq with the target
    moving at v (central differences), and its domega the second derivative when the
    reference's acceleration is the tool's actual one (its stand-in in the step)."""
    follower = kr16(base=FOLLOWER_BASE)
    m = mount()
    cv = law(camera_rotation=m[:3, :3])
    cv.offset = m[:3, 3]
    rng = np.random.default_rng(7)
    q0 = follower.home + rng.uniform(-0.4, 0.4, 6)
    dq = rng.uniform(-0.5, 0.5, 6)
    ddq = rng.uniform(-1.0, 1.0, 6)
    p0, v, a = np.array([0.2, 1.1, 0.9]), np.array([0.1, -0.2, 0.05]), np.array([0.3, 0.1, -0.2])

    def aimed(s: float) -> MovingFrame:
        q, qd = q0 + s * dq + 0.5 * s * s * ddq, dq + s * ddq
        kin = follower.evaluate(q, qd)
        acc = kin.J @ ddq + kin.jdot_dq
        ref = MovingFrame(kin.x, np.eye(3), kin.v[:3], kin.v[3:], acc[:3], acc[3:])
        target = (p0 + s * v + 0.5 * s * s * a, v + s * a, a)
        return cv.aim(ref, follower.evaluate(q, qd), target)

    out = aimed(0.0)
    kin = follower.evaluate(q0, dq)
    camera = kin.T @ m
    R_cam = out.R @ m[:3, :3]
    z = (p0 - camera[:3, 3]) / np.linalg.norm(p0 - camera[:3, 3])
    np.testing.assert_allclose(R_cam[:, 2], z, atol=1e-12)
    assert abs(R_cam[2, 0]) < 1e-12  # x horizontal
    np.testing.assert_allclose(R_cam.T @ R_cam, np.eye(3), atol=1e-12)
    dR = derivative(lambda s: aimed(s).R, 0.0, h=1e-5)
    W = dR @ out.R.T
    np.testing.assert_allclose(0.5 * (W - W.T), W, atol=1e-7)  # skew
    np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], out.omega, atol=1e-7)
    domega = derivative(lambda s: aimed(s).omega, 0.0, h=1e-5)
    np.testing.assert_allclose(out.domega, domega, atol=1e-6)


def test_the_aim_at_the_nominal_viewpoint_is_the_look_at_orientation():
    follower, leader = kr16(base=FOLLOWER_BASE), kr16(base=LEADER_BASE)
    objective = LookAt(0.7, np.array([0.8, 0.2, 0.55]), "world")
    T_l = leader.fk(leader.home)
    tool = MovingFrame.static(T_l)
    ref = objective.reference(tool)
    q = follower.ik_one(ref.T, q_near=follower.home)
    kin = follower.evaluate(q, np.zeros(6))
    out = law().aim(ref, kin, (tool.x, np.zeros(3), np.zeros(3)))
    np.testing.assert_allclose(out.R, ref.R, atol=1e-9)
    np.testing.assert_allclose(out.omega, 0.0, atol=1e-12)
    np.testing.assert_array_equal(out.x, ref.x)


def test_combine_adds_the_push_to_both_loops():
    follower = kr16(base=FOLLOWER_BASE)
    kin = follower.evaluate(follower.home + 0.1, np.zeros(6))
    ref = MovingFrame.at_rest(rpy_matrix(np.array([0.1, 0.0, 0.0])) @ kin.R, kin.x + 0.01)
    error = tracking_error(kin, ref)
    base = Avoidance(DistanceField(0.02, 0.25), whole_robot=True, kd=16, kdo=16, dt=1e-3)
    none = base.compute(kin, Contacts.empty(), error)
    W = np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3])
    out = combine(none, W, error.orientation)
    np.testing.assert_allclose(out.extra_position, W[:3])
    np.testing.assert_allclose(out.W, W)
    orientation = error.orientation
    assert orientation is not None
    np.testing.assert_allclose(
        orientation.R @ orientation.B_times(out.extra_orientation.tolist()), W[3:], atol=1e-12
    )
    np.testing.assert_allclose(out.projector @ W[:3], 0.0, atol=1e-12)
    assert combine(none, np.zeros(6), orientation) is none


def test_letting_go_beyond_the_viewing_freedom_and_holding_again():
    """The let-go state over a sequence of instants: held within max_angle; let go beyond
    it (no push even with an occluder near the line); still let go while the camera heads
    back with the line clear; held again once the line has been blocked and is clear (it
    crossed the shadow), or once the camera is back within a tenth of max_angle."""
    follower = kr16(base=FOLLOWER_BASE)
    kin = follower.evaluate(follower.home, np.zeros(6))
    error = tracking_error(kin, MovingFrame.at_rest(kin.R, kin.x))
    base = Avoidance(DistanceField(0.02, 0.25), whole_robot=True, kd=16, kdo=16, dt=1e-3)
    collision = base.compute(kin, Contacts.empty(), error)
    cv = law(max_angle=np.deg2rad(40.0))
    target = kin.x + 0.7 * kin.R[:, 2]

    def step(angle_deg: float, clear: bool) -> bool:
        camera = kin.T.copy()
        sight = Sight(camera, target[None], np.zeros((1, 1)), np.array([clear]), np.zeros(1),
                      np.ones(1), np.ones(1, bool), None, None)  # fmt: skip
        a = np.deg2rad(angle_deg)
        axis = kin.R[:, 0]
        r = kin.x - target
        turned = np.cos(a) * r + np.sin(a) * np.cross(axis, r) + (1 - np.cos(a)) * (axis @ r) * axis
        out = cv.compute(kin, sight, collision, None, None, target + turned)
        assert out.view_angle == pytest.approx(a, abs=1e-9)
        return out.holding

    assert [step(a, True) for a in (0.0, 20.0, 39.0)] == [True, True, True]
    assert step(41.0, True) is False  # let go
    assert [step(a, True) for a in (35.0, 20.0, 10.0)] == [False, False, False]
    assert step(8.0, False) is False  # crossing the shadow
    assert step(6.0, True) is True  # crossed: held again
    assert step(45.0, True) is False
    assert step(30.0, True) is False
    assert step(3.9, True) is True  # back within a tenth of max_angle, the line clear
    cv.reset()
    assert cv.holding
    never = law()  # no viewing freedom given: never lets go
    sight = Sight(kin.T, target[None], np.zeros((1, 1)), np.ones(1, bool), np.zeros(1),
                  np.ones(1), np.ones(1, bool), None, None)  # fmt: skip
    assert never.compute(kin, sight, collision, None, None, kin.x - 2.0 * (target - kin.x)).holding


def test_the_aim_keeps_the_nominal_frame_where_the_look_at_frame_is_undefined():
    """A camera straight above (or on) its target: no roll is defined; the reference is
    kept instead of stopping the run."""
    follower = kr16(base=FOLLOWER_BASE)
    kin = follower.evaluate(follower.home, np.zeros(6))
    ref = MovingFrame.at_rest(kin.R, kin.x)
    zero = np.zeros(3)
    below = kin.x - np.array([0.0, 0.0, 0.5])
    assert law().aim(ref, kin, (below, zero, zero)) is ref
    assert law().aim(ref, kin, (kin.x.copy(), zero, zero)) is ref
