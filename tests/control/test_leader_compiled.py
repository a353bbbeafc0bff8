"""The leader's fast path (its PD and its tool's acceleration in kernels, escort.compiled)
against the reference: the PD to the same bits, the acceleration to 1e-10."""

from __future__ import annotations

import numpy as np

from escort import compiled
from escort.control._leader_kernels import tool_acceleration
from escort.control.leader import Leader
from escort.control.trajectory import Circle, Orientation
from escort.robots import kr16


def test_both_paths_give_the_same_torque():
    robot = kr16()
    traj = Circle(
        [0, 1.3, 1.0], 0.2, 3.0, normal=[0, 1, 0], orientation=Orientation([0, 0, -90]), ramp=0.5
    )
    q0 = robot.ik_one(traj.sample(0.0), branch="right/up/noflip")
    options = {"duration": 0.5, "dt": 1e-3, "kp": [900, 800, 700, 60, 50, 40.0]}
    fast = Leader(robot, traj, q0, **options)
    with compiled.reference_path():
        reference = Leader(robot, traj, q0, **options)
    assert fast._fast
    assert not reference._fast
    rng = np.random.default_rng(2)
    n_steps = len(reference.q_desired)
    for k in [0, 1, n_steps - 1, n_steps, n_steps + 100, *rng.integers(0, n_steps, 20)]:
        q = q0 + rng.normal(0.0, 0.1, 6)
        dq = rng.normal(0.0, 1.0, 6) if k % 2 else np.zeros(6)
        kin = robot.kinematics(q, dq, gravity=True, dynamics=False)
        assert np.array_equal(fast.torque(kin, int(k)), reference.torque(kin, int(k)))


def test_the_tool_acceleration_kernel_is_j_ddq_plus_jdot_dq():
    rng = np.random.default_rng(4)
    cases = [(np.zeros((6, 6)), np.zeros(6), np.zeros(6))]
    cases += [
        (rng.normal(size=(6, n)), rng.normal(size=n) * 50, rng.normal(size=6)) for n in (2, 6, 7)
    ]
    J_singular = rng.normal(size=(6, 6))
    J_singular[:, 4] = J_singular[:, 3]  # a singular Jacobian changes nothing here
    cases.append((J_singular, rng.normal(size=6), rng.normal(size=6)))
    for J, ddq, jdot_dq in cases:
        a, domega = tool_acceleration(J, ddq, jdot_dq)
        expected = J @ ddq + jdot_dq
        scale = max(1.0, float(np.abs(expected).max()))
        assert np.abs(np.concatenate([a, domega]) - expected).max() <= 1e-10 * scale
