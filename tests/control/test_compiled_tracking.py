"""The step's tracking error on the compiled fast path against its reference (issue 13).

Random states of a spatial robot against references from exactly on the pose (error angle
0, where acos is ill-conditioned) to large errors, and at the roll-pitch-yaw singularity
(a pitch error of 90 degrees), where both paths raise. Every field of the error, the
orientation error's included, agrees to 1e-10 relative to max(1, |x|).
"""

from __future__ import annotations

import numpy as np
import pytest
from compiled_helpers import agree

from escort import compiled
from escort.control.orientation import OrientationError
from escort.control.tracking import tracking_error, tracking_error_function
from escort.errors import SimulationError
from escort.robots import kr16, planar_elbow
from escort.spatial import MovingFrame, rpy_matrix

pytestmark = pytest.mark.skipif(not compiled.active(), reason="ESCORT_COMPILED=0")


def same_error(fast, reference) -> None:
    agree(fast.e, reference.e, "e")
    agree(fast.e_dot, reference.e_dot, "e_dot")
    a, b = fast.orientation, reference.orientation
    if b is None:
        assert a is None
        return
    assert type(a) is OrientationError
    for name in ("Phi", "Phi_dot", "omega_e", "omega", "R", "angle"):
        agree(getattr(a, name), getattr(b, name), name)
    for name in ("_B", "_Bdot_Phidot"):
        assert type(getattr(a, name)) is tuple
        assert all(type(x) is float for x in getattr(a, name))
        agree(np.array(getattr(a, name)), np.array(getattr(b, name)), name)
    assert a.R is not None
    assert a.B_times((1.0, 2.0, 3.0)) == pytest.approx(b.B_times((1.0, 2.0, 3.0)), rel=1e-12)


def test_the_function_follows_the_switch():
    assert tracking_error_function() is not tracking_error
    with compiled.reference_path():
        assert tracking_error_function() is tracking_error


@pytest.mark.parametrize("size", [0.0, 1e-9, 1e-5, 1e-2, 0.5, 2.5])
def test_the_error_agrees(size):
    robot = kr16()
    fast = tracking_error_function()
    rng = np.random.default_rng(int(size * 1e9) % 2**32)
    for _ in range(200):
        q = rng.uniform(np.maximum(robot.lower, -3), np.minimum(robot.upper, 3))
        kin = robot.evaluate(q, rng.uniform(-2, 2, 6))
        if size == 0.0:  # on the pose and its twist: zero error
            ref = MovingFrame(kin.x, kin.R, kin.v[:3], kin.v[3:], np.zeros(3), np.zeros(3))
        else:
            ref = MovingFrame(
                kin.x + size * rng.normal(size=3),
                kin.R @ rpy_matrix(size * rng.uniform(-1, 1, 3)),
                kin.v[:3] + size * rng.normal(size=3),
                kin.v[3:] + size * rng.normal(size=3),
                rng.normal(size=3),
                rng.normal(size=3),
            )
        try:
            b = tracking_error(kin, ref)
        except SimulationError:
            with pytest.raises(SimulationError):
                fast(kin, ref)
            continue
        same_error(fast(kin, ref), b)


def test_both_raise_at_the_pitch_singularity():
    robot = kr16()
    kin = robot.evaluate(np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1]), np.zeros(6))
    ref = MovingFrame(kin.x, kin.R @ rpy_matrix(np.array([0.3, np.pi / 2, 0.1])), *np.zeros((4, 3)))
    for error in (tracking_error, tracking_error_function()):
        with pytest.raises(SimulationError, match="singularity"):
            error(kin, ref)


def test_the_planar_error_has_no_orientation():
    robot = planar_elbow()
    kin = robot.evaluate(np.array([0.3, 0.7]), np.array([0.1, -0.2]))
    ref = MovingFrame(kin.x + 0.1, kin.R, kin.v[:3], kin.v[3:], np.zeros(3), np.zeros(3))
    same_error(tracking_error_function()(kin, ref), tracking_error(kin, ref))


def test_the_outputs_are_fresh_arrays():
    robot = kr16()
    fast = tracking_error_function()
    kin = robot.evaluate(np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1]), np.ones(6))
    ref = MovingFrame(kin.x + 0.1, kin.R, kin.v[:3], kin.v[3:], np.zeros(3), np.zeros(3))
    a = fast(kin, ref)
    kept = a.e.copy(), a.orientation.Phi.copy()
    fast(kin, MovingFrame(kin.x - 0.3, kin.R.T, *np.ones((4, 3))))
    assert np.array_equal(a.e, kept[0])
    assert np.array_equal(a.orientation.Phi, kept[1])
