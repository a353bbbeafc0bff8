"""The task-space follower controller (5.5)-(5.11), (6.20) on the robots' real dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from escort.control.follower import TaskSpaceController
from escort.errors import ControlError
from escort.robots import kr16, planar_elbow
from escort.sim.plant import Plant
from escort.spatial import MovingFrame, rpy_matrix


def random_state(rng, robot):
    q = rng.uniform(np.maximum(robot.lower, -2.0), np.minimum(robot.upper, 2.0))
    return q, rng.uniform(-1.0, 1.0, robot.nq)


def random_reference(rng, kin):
    R = kin.R @ rpy_matrix(rng.uniform(-0.3, 0.3, 3))
    return MovingFrame(
        kin.x + rng.uniform(-0.1, 0.1, 3),
        R,
        rng.uniform(-0.5, 0.5, 3),
        rng.uniform(-0.5, 0.5, 3),
        rng.uniform(-1, 1, 3),
        rng.uniform(-1, 1, 3),
    )


def test_zero_correction_when_the_task_is_met(rng):
    """Reference = current pose, twist and the natural (ddq = 0) acceleration: ddq = 0 and
    u = C dq + G, so the plant's acceleration is zero."""
    robot = kr16()
    controller = TaskSpaceController(100, 20, 100, 20, damping=0.0, singular_region=0.0)
    plant = Plant(robot)
    for _ in range(20):
        q, dq = random_state(rng, robot)
        kin = robot.kinematics(q, dq)
        ref = MovingFrame(kin.x, kin.R, kin.v[:3], kin.v[3:], kin.jdot_dq[:3], kin.jdot_dq[3:])
        out = controller.command(kin, ref)
        np.testing.assert_allclose(out.ddq, 0.0, atol=1e-9)
        np.testing.assert_allclose(out.tau, kin.h, atol=1e-7)
        np.testing.assert_allclose(plant.acceleration(q, dq, out.tau), 0.0, atol=1e-8)


def test_feedback_linearization_gives_the_commanded_task_acceleration(rng):
    """u = M J^-1 (U - Jdot dq) + C dq + G makes J ddq + Jdot dq = U exactly (no damping):
    the form of (5.5)/(5.9) with C dq and M, not the printed G dq (5.5) or M^-1 (6.20)."""
    robot = kr16()
    controller = TaskSpaceController(100, 20, 100, 20, damping=0.0, singular_region=0.0)
    plant = Plant(robot)
    for _ in range(30):
        q, dq = random_state(rng, robot)
        kin = robot.kinematics(q, dq)
        if abs(np.linalg.det(kin.J)) < 1e-2:
            continue
        out = controller.command(kin, random_reference(rng, kin))
        ddq = plant.acceleration(q, dq, out.tau)
        np.testing.assert_allclose(
            kin.J @ ddq + kin.jdot_dq, out.U, atol=1e-8 * np.abs(out.U).max()
        )
        # the printed erratum forms do not
        printed_620 = np.linalg.solve(kin.M, out.ddq) + kin.h
        ddq_620 = plant.acceleration(q, dq, printed_620)
        assert np.abs(kin.J @ ddq_620 + kin.jdot_dq - out.U).max() > 1e-3
        # (5.5) as printed has no Coriolis term (G(q, dq) dq for C(q, dq) dq)
        printed_55 = kin.M @ out.ddq + robot.gravity(q)
        ddq_55 = plant.acceleration(q, dq, printed_55)
        assert np.abs(kin.J @ ddq_55 + kin.jdot_dq - out.U).max() > 1e-6


def test_damped_inverse_only_matters_near_singularities(rng):
    robot = kr16()
    exact = TaskSpaceController(100, 20, 100, 20, damping=0.0, singular_region=0.0)
    damped = TaskSpaceController(100, 20, 100, 20)  # k = 1e-3, chapter 7
    q = np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1])
    kin = robot.kinematics(q, np.zeros(6))
    ref = random_reference(rng, kin)
    a, b = exact.command(kin, ref), damped.command(kin, ref)
    sigma_min = np.linalg.svd(kin.J, compute_uv=False).min()
    # J^T (J J^T + k^2)^-1 b = a - k^2 (J^T J + k^2)^-1 a with a = J^-1 b, so the change is
    # at most k^2 / (sigma_min^2 + k^2) of |a|
    bound = 1e-6 / (sigma_min**2 + 1e-6) * np.linalg.norm(a.ddq)
    assert np.linalg.norm(a.ddq - b.ddq) <= bound * (1 + 1e-9)
    singular = robot.kinematics(np.array([0.2, -0.9, 1.1, 0.3, 0.0, 0.1]), np.zeros(6))
    out = damped.command(singular, random_reference(rng, singular))
    assert np.all(np.isfinite(out.tau))


def test_variable_damping_leaves_regular_configurations_alone(rng):
    robot = kr16()
    plain = TaskSpaceController(100, 20, 100, 20, singular_region=0.0)
    variable = TaskSpaceController(100, 20, 100, 20)  # the default: variable damping
    regular = robot.kinematics(np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1]), np.zeros(6))
    assert np.linalg.svd(regular.J, compute_uv=False).min() > 0.05
    ref = random_reference(rng, regular)
    np.testing.assert_array_equal(
        plain.command(regular, ref).ddq, variable.command(regular, ref).ddq
    )


def simulate_static(robot, controller, q0, T_ref, dt, duration):
    plant = Plant(robot)
    ref = MovingFrame.static(T_ref)
    q, dq = q0.copy(), np.zeros(robot.nq)
    errors, angles = [], []
    for _ in range(round(duration / dt) + 1):
        kin = robot.kinematics(q, dq)
        out = controller.command(kin, ref)
        errors.append(out.error.e.copy())
        angles.append(0.0 if out.error.orientation is None else out.error.orientation.angle)
        q, dq = plant.step(q, dq, out.tau, dt)
    return np.array(errors), np.array(angles)


def linear_response(kp, kd, e0, t):
    """e'' = -kd e' - kp e from (e0, 0), critically damped when kd^2 = 4 kp."""
    w = np.sqrt(kp)
    assert kd == pytest.approx(2 * w)
    return e0[None] * ((1 + w * t) * np.exp(-w * t))[:, None]


@pytest.mark.parametrize("robot_factory", [kr16, planar_elbow])
def test_position_error_decays_as_the_linear_system_says(robot_factory):
    """With a static reference the closed loop is e'' = -kp e - kd e' (5.12). The torque is
    held over each control step, so the distance to the linear solution is O(dt): it must
    shrink in proportion to dt."""
    robot = robot_factory()
    kp, kd = 100.0, 20.0
    controller = TaskSpaceController(
        kp, kd, 100.0, 20.0, damping=0.0, singular_region=0.0, planar=robot.planar
    )
    q0 = robot.home + (0.1 if robot.planar else np.deg2rad([5, -5, 5, 0, 30, 0]))
    q_target = q0 + (0.15 if robot.planar else np.deg2rad([3, 4, -3, 2, 3, -2]))
    T_ref = robot.fk(q_target)
    T_ref[:3, :3] = robot.fk(q0)[:3, :3]  # position step only: the orientation is already met
    gaps = []
    for dt in (2e-3, 1e-3):
        e, _ = simulate_static(robot, controller, q0, T_ref, dt, 1.0)
        t = np.arange(len(e)) * dt
        expected = linear_response(kp, kd, e[0], t)
        gaps.append(np.abs(e - expected).max() / np.abs(e[0]).max())
    assert gaps[1] < 2e-2
    assert 1.6 < gaps[0] / gaps[1] < 2.4


def test_orientation_errors_up_to_80_degrees_converge():
    robot = kr16()
    controller = TaskSpaceController(100.0, 20.0, 100.0, 20.0)
    q0 = np.deg2rad([10, -80, 100, 20, 60, 10])
    T0 = robot.fk(q0)
    rng = np.random.default_rng(7)
    for _ in range(3):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.deg2rad(80)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        T_ref = T0.copy()
        T_ref[:3, :3] = T0[:3, :3] @ R
        e, angles = simulate_static(robot, controller, q0, T_ref, 1e-3, 2.0)
        assert angles[0] == pytest.approx(np.deg2rad(80))
        assert angles[-1] < 1e-4
        assert np.abs(e[-1]).max() < 1e-4


def test_gains_must_be_positive():
    with pytest.raises(ControlError, match="kp"):
        TaskSpaceController(-1.0, 20, 100, 20)
    with pytest.raises(ControlError, match="damping"):
        TaskSpaceController(1.0, 20, 100, 20, damping=-1.0)


def _panda_pushed_at_the_tool(dq_shoulder_elbow):
    """(robot, kinematics, avoidance terms, reference, normal n, demand): a Panda pushed at the
    tool along n, the direction its joints 2-4 move it, turning at ``dq_shoulder_elbow``."""
    from escort.control.avoidance import AvoidanceOutput
    from escort.robots import panda

    robot = panda()
    q = np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.5])
    dq = np.zeros(7)
    dq[1:4] = dq_shoulder_elbow
    kin = robot.kinematics(q, dq)
    e = np.zeros(7)
    e[1:4] = 1.0
    n = kin.J[:3] @ e
    n /= np.linalg.norm(n)
    demand = 30.0
    push = AvoidanceOutput(
        demand * n, None, np.concatenate([demand * n, np.zeros(3)]), np.zeros(3), np.zeros(3),
        np.eye(3) - np.outer(n, n), n, np.array([demand]), kin.J[:3].T @ (demand * n),
        contact_rows=(n @ kin.J[:3])[None, :], contact_demand=np.array([demand]),
    )  # fmt: skip
    ref = MovingFrame(kin.x, kin.R, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    return robot, kin, push, ref, n, demand


def _law(robot, fit):
    from escort.control.limits import JointEnvelope, JointLimits

    envelope = JointEnvelope(robot.lower, robot.upper, robot.velocity_limit)
    return TaskSpaceController(
        100.0, 20.0, 100.0, 20.0, limits=JointLimits(envelope, None),
        torque_limits=np.asarray(robot.effort_limit, float), contact_fit=fit,
    )  # fmt: skip


def test_the_contact_fit_changes_nothing_where_nothing_binds():
    """At rest the same push fits the envelope and the torques: the law is the thesis's,
    bit for bit, with the fit on or off."""
    robot, kin, push, ref, _, _ = _panda_pushed_at_the_tool(0.0)
    on, off = _law(robot, True).command(kin, ref, push), _law(robot, False).command(kin, ref, push)
    assert not on.limited
    np.testing.assert_array_equal(on.tau, off.tau)
    np.testing.assert_array_equal(on.ddq, off.ddq)


def test_the_contact_fit_keeps_an_escape_the_joint_clip_loses():
    """A Panda whose shoulder and elbow joints (2-4) turn at their rated speed, pushed at
    the tool along n, the direction those joints move it: the envelope allows them no more
    speed. Scaled and clipped joint by joint, the command accelerates the contact *into*
    the obstacle; the contact fit moves the other joints and gives it its field's demand,
    before the tracking (which would damp the tool's speed); both stay within the envelope
    and the torque limits."""
    from escort.robots import panda

    rated = panda().velocity_limit[1:4]
    robot, kin, push, ref, n, demand = _panda_pushed_at_the_tool(rated)
    law = _law(robot, True)
    lo, hi = law.limits.bounds(kin.q, kin.dq)
    limits = np.asarray(robot.effort_limit, float)
    normal = {}
    for fit in (False, True):
        out = _law(robot, fit).command(kin, ref, push)
        assert np.all(out.ddq >= lo - 1e-6)
        assert np.all(out.ddq <= hi + 1e-6)
        assert np.all(np.abs(out.tau) <= limits + 1e-9)
        normal[fit] = float(n @ (kin.J[:3] @ out.ddq))
    assert normal[False] < 0.0
    assert normal[True] == pytest.approx(demand, rel=0.01)
