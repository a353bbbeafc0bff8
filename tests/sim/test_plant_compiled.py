"""The plant's fast path (escort.compiled) against its reference.

RK4 runs in one kernel with its own articulated-body algorithm (escort.sim._plant_kernels):
the same state as the reference's pinocchio ABA to 1e-10 relative, on every shipped robot
and on a tree of revolute and prismatic joints about any axis with armature. Models the
kernel does not cover keep pinocchio's ABA with the stages' arithmetic in kernels, and the
semi-implicit Euler and the torque saturation are the reference's operations: the same bits.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from escort import compiled
from escort.robots import ROBOTS, kr16, planar_elbow
from escort.robots.model import Robot
from escort.sim import _plant_kernels as kernels
from escort.sim.plant import Plant, _aba_model

TOL = 1e-10


def tree_model() -> pin.Model:
    """Seven joints of every kind the kernel covers, branching at joint 2, with armature."""
    rng = np.random.default_rng(21)
    model = pin.Model()

    def placement() -> pin.SE3:
        return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(0.0, 0.3, 3))

    def inertia() -> pin.Inertia:
        return pin.Inertia(
            float(rng.uniform(0.5, 3.0)),
            rng.normal(0.0, 0.1, 3),
            np.diag(rng.uniform(0.01, 0.1, 3)),
        )

    axis = rng.normal(size=3)
    joints = [
        (0, pin.JointModelRX()),
        (1, pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis))),
        (2, pin.JointModelPY()),
        (3, pin.JointModelRZ()),
        (2, pin.JointModelPrismaticUnaligned(np.array([0.6, 0.0, 0.8]))),
        (5, pin.JointModelRY()),
        (6, pin.JointModelPZ()),
    ]
    for k, (parent, joint) in enumerate(joints):
        j = model.addJoint(parent, joint, placement(), f"j{k}")
        model.appendBodyToJoint(j, inertia(), pin.SE3.Identity())
    model.armature = rng.uniform(0.0, 0.2, model.nv)
    return model


def states(n: int, rng: np.random.Generator) -> list[tuple[np.ndarray, ...]]:
    zero = np.zeros(n)
    out = [(zero, zero, zero)]
    out += [
        (rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-1e2, 1e2, n)) for _ in range(30)
    ]
    out.append((rng.uniform(-3, 3, n), rng.uniform(-30, 30, n), rng.uniform(-1e3, 1e3, n)))
    return out


def assert_close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    assert np.abs(a - b).max() <= TOL * max(1.0, float(np.abs(b).max()))


@pytest.mark.parametrize("name", [*sorted(ROBOTS), "tree"])
def test_the_aba_kernel_is_pinocchios(name: str) -> None:
    model = tree_model() if name == "tree" else ROBOTS[name]().model
    arrays = _aba_model(model)
    assert arrays is not None
    data = model.createData()
    for q, dq, tau in states(model.nv, np.random.default_rng(1)):
        assert_close(kernels.aba(*arrays, q, dq, tau), pin.aba(model, data, q, dq, tau))


def _twins(robot: Robot, options: dict) -> tuple[Plant, Plant]:
    fast = Plant(robot, **options)
    with compiled.reference_path():
        reference = Plant(robot, **options)
    return fast, reference


OPTIONS = [{}, {"friction": 2.0}, {"substeps": 3}, {"torque_limits": 50.0}]


@pytest.mark.parametrize("make", [kr16, planar_elbow], ids=lambda f: f.__name__)
@pytest.mark.parametrize("options", OPTIONS, ids=str)
def test_both_paths_integrate_to_the_same_state(make, options: dict) -> None:
    robot = make()
    fast, reference = _twins(robot, options)
    assert fast._aba_model is not None
    for q, dq, tau in states(robot.nq, np.random.default_rng(3)):
        for ddq0 in (None, reference.acceleration(q, dq, tau)):
            a = fast.step(q, dq, tau, 1e-3, ddq0=ddq0)
            b = reference.step(q, dq, tau, 1e-3, ddq0=ddq0)
            assert_close(a[0], b[0])
            assert_close(a[1], b[1])
        (applied, saturated), (applied_ref, saturated_ref) = (
            fast.saturate(tau),
            reference.saturate(tau),
        )
        assert np.array_equal(applied, applied_ref)
        assert np.array_equal(saturated, saturated_ref)


@pytest.mark.parametrize(
    "options",
    [{"integrator": "semi_implicit_euler", "friction": 0.5}, {"uncovered": True}],
    ids=["semi-implicit-euler", "model-not-covered"],
)
def test_the_other_fast_paths_give_the_same_bits(options: dict) -> None:
    robot = kr16()
    fast, reference = _twins(robot, {k: v for k, v in options.items() if k != "uncovered"})
    if options.get("uncovered"):  # as for a model with a joint the kernel does not know
        fast._aba_model = None
    for q, dq, tau in states(robot.nq, np.random.default_rng(4)):
        for ddq0 in (None, reference.acceleration(q, dq, tau)):
            a = fast.step(q, dq, tau, 1e-3, ddq0=ddq0)
            b = reference.step(q, dq, tau, 1e-3, ddq0=ddq0)
            assert np.array_equal(a[0], b[0])
            assert np.array_equal(a[1], b[1])


def test_a_model_the_kernel_does_not_cover_keeps_pinocchio() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    assert _aba_model(model) is None


def test_saturation_keeps_nan_and_infinities() -> None:
    robot = kr16()
    fast, reference = _twins(robot, {"torque_limits": [10.0, 10.0, 10.0, np.inf, 10.0, 10.0]})
    tau = np.array([np.nan, np.inf, -np.inf, np.inf, -0.0, 10.0])
    applied, saturated = fast.saturate(tau)
    expected_applied, expected_saturated = reference.saturate(tau)
    assert np.array_equal(applied, expected_applied, equal_nan=True)
    assert np.array_equal(saturated, expected_saturated)
    assert saturated.tolist() == [True, True, True, False, False, False]
