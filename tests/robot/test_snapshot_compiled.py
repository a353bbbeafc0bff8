"""The per-step snapshot's fast path (Robot.evaluate, escort.compiled) against its reference.

Every shipped robot is built twice, once on each path; both evaluate the same states (random
ones within the limits, the zero state, joints at their limits, the KR16's wrist
singularity, fast motion) with every combination of ``gravity`` and ``dynamics``, and every
field of the snapshot, its capsule velocities and point Jacobians must agree to 1e-10
relative (to max(1, |x|)). The fast path's views onto pinocchio's memory must follow the
data, and an unpickled robot must rebuild them.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from escort import compiled
from escort.robots import ROBOTS
from escort.robots.model import Kinematics, Robot

TOL = 1e-10
FIELDS = ("q", "dq", "T", "J", "v", "jdot_dq", "M", "h", "G", "capsules", "joint_jacobians")
OPTIONS = [{"gravity": g, "dynamics": d} for g in (False, True) for d in (False, True)]


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def twins(request: pytest.FixtureRequest) -> tuple[Robot, Robot]:
    fast = ROBOTS[request.param]()
    with compiled.reference_path():
        reference = ROBOTS[request.param]()
    assert fast._fast
    assert not reference._fast
    return fast, reference


def states(robot: Robot) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(7)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    zero = np.zeros(robot.nq)
    out = [(zero, zero), (robot.home, zero), (lo, rng.uniform(-1, 1, robot.nq)), (hi, -hi)]
    if robot.name == "kr16":  # the wrist singularity (A5 = 0), moving
        out.append((np.array([0.3, -1.2, 1.0, 0.7, 0.0, -0.4]), rng.uniform(-2, 2, 6)))
    out += [(rng.uniform(lo, hi), rng.uniform(-3.0, 3.0, robot.nq)) for _ in range(20)]
    out.append((rng.uniform(lo, hi), rng.uniform(-30.0, 30.0, robot.nq)))  # far beyond rated
    return out


def assert_close(name: str, a: np.ndarray | None, b: np.ndarray | None) -> None:
    if b is None:
        assert a is None, name
        return
    assert a is not None, name
    assert (a.shape, a.dtype) == (b.shape, b.dtype), name
    scale = max(1.0, float(np.max(np.abs(b))))
    err = float(np.max(np.abs(a - b)))
    assert err <= TOL * scale, f"{name}: {err:.3g} > {TOL:g} x {scale:.3g}"


def assert_same_snapshot(fast: Kinematics, reference: Kinematics) -> None:
    for name in FIELDS:
        assert_close(name, getattr(fast, name), getattr(reference, name))
    assert_close("x", fast.x, reference.x)
    assert_close("R", fast.R, reference.R)
    assert_close("capsule_velocities", fast.capsule_velocities(), reference.capsule_velocities())
    robot = reference.robot
    if robot.n_capsules:
        caps = np.arange(robot.n_capsules)
        points = reference.capsules.mean(axis=1)
        assert_close(
            "point_jacobians",
            fast.point_jacobians(caps, points),
            reference.point_jacobians(caps, points),
        )


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: f"g{o['gravity']:d}d{o['dynamics']:d}")
def test_both_paths_evaluate_the_same_snapshot(twins: tuple[Robot, Robot], options: dict) -> None:
    fast, reference = twins
    for q, dq in states(reference):
        assert_same_snapshot(fast.evaluate(q, dq, **options), reference.evaluate(q, dq, **options))
        assert_same_snapshot(
            fast.kinematics(q, dq, **options), reference.kinematics(q, dq, **options)
        )


def test_a_snapshot_keeps_its_numbers(twins: tuple[Robot, Robot]) -> None:
    """The fast path hands out copies: a later evaluation (or any other query on the robot's
    data) leaves an earlier snapshot as it was."""
    fast, reference = twins
    (q1, dq1), (q2, dq2) = states(reference)[5:7]
    first = fast.evaluate(q1, dq1, gravity=True)
    kept = {name: np.copy(getattr(first, name)) for name in FIELDS}
    velocities = first.capsule_velocities()
    fast.evaluate(q2, dq2, gravity=True)
    fast.mass_matrix(q2), fast.capsules(q2), fast.jacobian(q2)
    for name in FIELDS:
        assert np.array_equal(getattr(first, name), kept[name]), name
    assert np.array_equal(first.capsule_velocities(), velocities)
    assert_same_snapshot(first, reference.evaluate(q1, dq1, gravity=True))


def test_an_unpickled_robot_reads_its_own_data(twins: tuple[Robot, Robot]) -> None:
    fast, reference = twins
    try:
        blob = pickle.dumps(fast)
    except (AttributeError, pickle.PicklingError):
        pytest.skip(f"{fast.name} does not pickle (a local closure as its inverse kinematics)")
    copy = pickle.loads(blob)
    assert copy._fast
    assert copy._oMi is not None
    for q, dq in states(reference)[:4]:
        assert_same_snapshot(
            copy.evaluate(q, dq, gravity=True), reference.evaluate(q, dq, gravity=True)
        )
        fast.evaluate(-q, dq)  # the original's data moves; the copy's must not follow it
        assert_same_snapshot(copy.evaluate(q, dq), reference.evaluate(q, dq))


def test_a_robot_given_new_data_or_frame_stays_correct() -> None:
    """The views belong to the data they were built on: a robot whose ``data`` or
    end-effector frame is replaced evaluates on the reference path, with the new ones."""
    fast, reference = ROBOTS["kr16"](), ROBOTS["kr16"]()
    q, dq = states(reference)[6]
    fast.data = fast.model.createData()
    assert_same_snapshot(fast.evaluate(q, dq), reference.evaluate(q, dq))
    fast = ROBOTS["kr16"]()
    other = fast.model.frames[fast.ee_frame - 1].name
    fast.ee_frame = fast.model.getFrameId(other)
    kin = fast.evaluate(q, dq, gravity=True)
    assert_close("T", kin.T, fast.frame_pose(q, other))
