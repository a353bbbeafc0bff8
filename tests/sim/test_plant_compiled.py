"""The plant's fast path (RK4 stages and the torque saturation in kernels, escort.compiled)
against its reference: the same operations in the same order, so the same bits."""

from __future__ import annotations

import numpy as np
import pytest

from escort import compiled
from escort.robots import kr16, planar_elbow
from escort.sim.plant import Plant

OPTIONS = [
    {},
    {"friction": 2.0},
    {"substeps": 3},
    {"torque_limits": 50.0},
    {"integrator": "semi_implicit_euler", "friction": [0.5, 1.0]},
]


@pytest.mark.parametrize("make", [kr16, planar_elbow], ids=lambda f: f.__name__)
@pytest.mark.parametrize("options", OPTIONS, ids=str)
def test_both_paths_integrate_to_the_same_bits(make, options):
    robot = make()
    if isinstance(options.get("friction"), list):
        options = options | {"friction": np.resize(options["friction"], robot.nq)}
    fast = Plant(robot, **options)
    with compiled.reference_path():
        reference = Plant(robot, **options)
    rng = np.random.default_rng(3)
    zero = np.zeros(robot.nq)
    cases = [(zero, zero, zero)] + [
        (
            rng.uniform(-2, 2, robot.nq),
            rng.uniform(-3, 3, robot.nq),
            rng.uniform(-1e2, 1e2, robot.nq),
        )
        for _ in range(30)
    ]
    for q, dq, tau in cases:
        for ddq0 in (None, reference.acceleration(q, dq, tau)):
            a = fast.step(q, dq, tau, 1e-3, ddq0=ddq0)
            b = reference.step(q, dq, tau, 1e-3, ddq0=ddq0)
            assert np.array_equal(a[0], b[0])
            assert np.array_equal(a[1], b[1])
        (applied, saturated), (applied_ref, saturated_ref) = (
            fast.saturate(tau),
            reference.saturate(tau),
        )
        assert np.array_equal(applied, applied_ref)
        assert np.array_equal(saturated, saturated_ref)


def test_saturation_keeps_nan_and_infinities():
    robot = kr16()
    fast = Plant(robot, torque_limits=[10.0, 10.0, 10.0, np.inf, 10.0, 10.0])
    with compiled.reference_path():
        reference = Plant(robot, torque_limits=[10.0, 10.0, 10.0, np.inf, 10.0, 10.0])
    tau = np.array([np.nan, np.inf, -np.inf, np.inf, -0.0, 10.0])
    applied, saturated = fast.saturate(tau)
    expected_applied, expected_saturated = reference.saturate(tau)
    assert np.array_equal(applied, expected_applied, equal_nan=True)
    assert np.array_equal(saturated, expected_saturated)
    assert saturated.tolist() == [True, True, True, False, False, False]
