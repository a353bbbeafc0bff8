"""The follower law's compiled fast path against its reference (escort.compiled, issue 13).

The task-space law (escort.control._follower_kernels) is built on both paths and fed the
same random inputs: Jacobians with singular values down to zero (the KR16's wrist, the
planar arm stretched), states near and beyond the joint limits and above the rated
speeds (the envelope's clip, the (6.97) field), torque limits tight enough to scale the
tracking part and the avoidance part, avoidance terms with and without the orientation
term, and pushing contacts that make the contact fit run. Every output agrees to 1e-10
relative to max(1, |x|), but for one ill-posed decision of the reference, on the
envelope's bound (:func:`rounding_outcomes`).
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from compiled_helpers import agree

import escort.control.follower as follower_module
from escort import compiled
from escort.control.avoidance import AvoidanceOutput
from escort.control.follower import ControlOutput, TaskSpaceController
from escort.control.limits import JointEnvelope, JointLimits
from escort.control.repulsion import JointLimitField
from escort.control.tracking import tracking_error
from escort.robots import kr16, panda, planar_elbow
from escort.robots.model import Kinematics, Robot
from escort.spatial import MovingFrame, rpy_matrix

pytestmark = pytest.mark.skipif(not compiled.active(), reason="ESCORT_COMPILED=0")


def same_output(fast: ControlOutput, reference: ControlOutput) -> None:
    for name in ("tau", "ddq", "U", "tracking_scale", "avoidance_scale"):
        agree(getattr(fast, name), getattr(reference, name), name)
    assert type(fast.tracking_scale) is float
    assert type(fast.avoidance_scale) is float
    assert fast.limited == reference.limited
    assert fast.error is reference.error
    for name in ("tau", "ddq", "U"):
        assert getattr(fast, name).dtype == np.float64


ROBOTS = {"kr16": kr16, "panda": panda, "planar_elbow": planar_elbow}


@pytest.fixture(scope="module")
def robots() -> dict[str, Robot]:
    return {name: make() for name, make in ROBOTS.items()}


def random_state(rng: np.random.Generator, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """q within, near or just beyond the limits (and near the KR16's wrist singularity,
    the planar arm's stretched one); dq up to twice the rated speeds."""
    lower, upper = np.maximum(robot.lower, -3.0), np.minimum(robot.upper, 3.0)
    q = rng.uniform(lower, upper)
    near = rng.random(robot.nq) < 0.25
    side = rng.random(robot.nq) < 0.5
    offset = rng.uniform(-0.02, 0.1, robot.nq)
    q = np.where(near & side, lower + offset, np.where(near, upper - offset, q))
    if robot.name == "kr16" and rng.random() < 0.4:
        q[4] = rng.choice([0.0, 1e-5, 1e-3, 0.03, 0.06])
    if robot.nq == 2 and rng.random() < 0.4:
        q[1] = rng.choice([0.0, 1e-6, 1e-3, 0.05])
    speed = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, 2.0)
    return q, rng.uniform(-2.0, 2.0, robot.nq) * speed


def random_reference(
    rng: np.random.Generator, x: np.ndarray, R: np.ndarray, size: float = 1.0
) -> MovingFrame:
    """A reference around the pose (x, R), errors and rates up to ``size`` times 0.2 m,
    0.8 rad, 1 m/s, 1 rad/s, 5 m/s^2, 5 rad/s^2."""
    return MovingFrame(
        x + size * rng.uniform(-0.2, 0.2, 3),
        R @ rpy_matrix(size * rng.uniform(-0.8, 0.8, 3)),
        size * rng.uniform(-1.0, 1.0, 3),
        size * rng.uniform(-1.0, 1.0, 3),
        size * rng.uniform(-5.0, 5.0, 3),
        size * rng.uniform(-5.0, 5.0, 3),
    )


def random_avoidance(rng: np.random.Generator, nq: int) -> AvoidanceOutput | None:
    """None, or avoidance terms from gentle to violent, with or without the orientation
    term and pushing contacts."""
    if rng.random() < 0.2:
        return None
    scale = 10.0 ** rng.uniform(-2, 3)
    extra_o = None if rng.random() < 0.3 else rng.normal(scale=scale, size=3)
    rows = demand = None
    if rng.random() < 0.7:
        K = int(rng.integers(1, 4))
        rows, demand = rng.normal(size=(K, nq)), rng.uniform(0.0, 2.0 * scale, K)
    z3 = np.zeros(3)
    return AvoidanceOutput(
        rng.normal(scale=scale, size=3), extra_o, np.zeros(6), z3, z3, np.eye(3), z3,
        np.zeros(0), np.zeros(nq), rows, demand,
    )  # fmt: skip


def random_law(rng: np.random.Generator, robot: Robot, kin: Kinematics) -> dict[str, object]:
    """The keyword arguments of a TaskSpaceController: gains, damping (variable, constant,
    none), limits (none, the envelope, the field, both), torque limits (none, loose, tight,
    partly infinite).

    Near singular states only the variable damping: with a constant one the Gram matrix's
    condition number reaches sigma_max^2 / k^2 = 5e6 (1e16 without damping), the reference
    is itself that sensitive (a change of J in its last bit moves the torque by cond x 1e-16
    of it), and two implementations agree no better. The variable damping bounds it by
    sigma_max^2 / lambda_max^2 = 2e3."""
    kwargs: dict[str, object] = {"planar": robot.nq == 2, "contact_fit": rng.random() < 0.8}
    r = rng.random()
    rows = 2 if robot.nq == 2 else 6
    sigma_min = np.linalg.svd(kin.J[:rows], compute_uv=False)[-1]
    if r < 0.15 and sigma_min > 0.02:
        kwargs.update(singular_region=0.0)  # constant damping k = 1e-3
    elif r < 0.3 and sigma_min > 0.05:
        kwargs.update(damping=0.0, singular_region=0.0)
    if rng.random() < 0.2:
        kwargs.update(posture_kp=0.0, posture_kd=0.0)
    envelope = field = None
    if rng.random() < 0.7:
        envelope = JointEnvelope(
            robot.lower, robot.upper, robot.velocity_limit, speeds=bool(rng.random() < 0.8)
        )
    if rng.random() < 0.5:
        field = JointLimitField(
            robot.lower, robot.upper, 0.01, np.deg2rad(10.0),
            max_force=None if rng.random() < 0.3 else 50.0,
        )  # fmt: skip
    if envelope is not None or field is not None:
        kwargs["limits"] = JointLimits(envelope, field)
    r = rng.random()
    if r < 0.7:
        limits = np.abs(kin.h) * rng.uniform(0.3, 3.0, robot.nq) + rng.uniform(1.0, 50.0)
        if r < 0.15:
            limits[rng.integers(robot.nq)] = np.inf
        kwargs["torque_limits"] = limits
    return kwargs


def twin_laws(kwargs: dict[str, object]) -> tuple[TaskSpaceController, TaskSpaceController]:
    gains = (100.0, 20.0, 100.0, 20.0)
    fast = TaskSpaceController(*gains, **kwargs)  # type: ignore[arg-type]
    with compiled.reference_path():
        reference = TaskSpaceController(*gains, **kwargs)  # type: ignore[arg-type]
    assert fast._fast
    assert fast.inverse._fast
    assert not reference._fast
    assert not reference.inverse._fast
    return fast, reference


#: How far [relative] outside the envelope a scaled command may lie by rounding alone.
GATE = 1e-12


def record_gate(law: TaskSpaceController) -> list[tuple]:
    """Record the arguments of ``law``'s contact-fit gate (the reference's), call by call."""
    calls: list[tuple] = []
    gate = law._contact_fit

    def recorded(*args: object) -> tuple[np.ndarray, np.ndarray] | None:
        calls.append(args)
        return gate(*args)  # type: ignore[arg-type]

    law._contact_fit = recorded  # type: ignore[method-assign]
    return calls


def rounding_outcomes(law: TaskSpaceController, out: ControlOutput, gate: tuple) -> list:
    """The reference's outputs for the other roundings of a scaled command that lies on the
    envelope's bound within :data:`GATE` (none where it does not).

    When the envelope scales the tracking part, a = (hi_j - ddq_avoid,j) / ddq_track,j puts
    the scaled command a ddq_track + ddq_avoid on joint j's bound, and whether it rounds to
    inside or to outside is the last bit of either path's matrix products. Outside, the
    final clip moves it by that bit and says ``limited``, and with pushing contacts the
    contact fit runs: the reference's decisions are ill-posed there, each of these branches
    is its answer for a change of its input in the last bit."""
    kin, avoidance, effort, scaled, ddq_track, ddq_avoid, bounds = gate
    if bounds is None:
        return []
    lo, hi = bounds
    slack = GATE * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
    within = np.all((scaled >= lo - slack) & (scaled <= hi + slack))
    if not within or np.all((scaled >= lo + slack) & (scaled <= hi - slack)):
        return []
    M, h = kin.dynamics()
    clipped = np.clip(scaled, lo, hi)
    outcomes = [
        out._replace(tau=effort.tau, ddq=scaled, limited=False),
        out._replace(tau=M @ clipped + h, ddq=clipped, limited=True),
    ]
    if law.contact_fit and avoidance is not None and avoidance.contact_rows is not None:
        fitted = law._fit(
            kin, avoidance.contact_rows, avoidance.contact_demand, effort.tracking, ddq_track,
            ddq_avoid, bounds,
        )  # fmt: skip
        if fitted is not None:
            outcomes.append(out._replace(tau=fitted[0], ddq=fitted[1], limited=True))
    return outcomes


def agrees_with_one(fast: ControlOutput, outcomes: list) -> bool:
    for outcome in outcomes:
        try:
            same_output(fast, outcome)
        except AssertionError:
            continue
        return True
    return False


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_law_agrees_on_random_states(name, robots, monkeypatch):
    robot = robots[name]
    rng = np.random.default_rng(sum(map(ord, name)))
    fits = Counter()
    fit_command = follower_module.fit_command

    def counted(*args: object, **kwargs: object) -> np.ndarray | None:
        fitted = fit_command(*args, **kwargs)  # type: ignore[arg-type]
        fits["solved" if fitted is not None else "failed"] += 1
        return fitted

    monkeypatch.setattr(follower_module, "fit_command", counted)
    seen = Counter()
    for trial in range(400):
        q, dq = random_state(rng, robot)
        kin = robot.evaluate(q, dq)
        fast, reference = twin_laws(random_law(rng, robot, kin))
        gates = record_gate(reference)
        for step in range(2):  # the second step: the posture set, the factor cached
            if step:
                q, dq = q + 1e-3 * dq, dq * 0.99
                kin = robot.evaluate(q, dq)
            ref = random_reference(rng, kin.x, kin.R, 10.0 ** rng.uniform(-3, 0))
            error = tracking_error(kin, ref)
            avoidance = random_avoidance(rng, robot.nq)
            if trial % 7 == 0:  # another stage (the avoidance law) has factored this state
                fast.inverse.factor(kin)
            gates.clear()
            out_ref = reference.command(kin, ref, avoidance, error=error)
            out_fast = fast.command(kin, ref, avoidance, error=error)
            # on the envelope's bound the reference's branch is rounding's: any of them
            if (
                gates
                and not agrees_with_one(out_fast, [out_ref])
                and agrees_with_one(out_fast, rounding_outcomes(reference, out_ref, gates[0]))
            ):
                seen["rounding at the bound"] += 1
                continue
            same_output(out_fast, out_ref)
            agree(fast.posture, reference.posture, "posture")
            seen["limited"] += out_ref.limited
            seen["whole"] += out_ref.tracking_scale == out_ref.avoidance_scale == 1.0
            seen["tracking scaled"] += out_ref.tracking_scale < 1.0
            seen["tracking zero"] += out_ref.tracking_scale == 0.0
            seen["avoidance scaled"] += out_ref.avoidance_scale < 1.0
            seen["damped"] += reference.inverse.factor(kin).extra2 > 0.0
    # every branch of the law was taken, the contact fit solved on both paths
    branches = ("whole", "limited", "tracking scaled", "tracking zero", "avoidance scaled")
    for what in (*branches, "damped"):
        assert seen[what] >= 10, (what, seen)
    assert fits["solved"] >= 20, fits
    # rounding decides a few steps only
    assert seen["rounding at the bound"] <= 0.01 * 800, seen


def test_the_law_without_an_error_computes_it(robots):
    robot = robots["kr16"]
    rng = np.random.default_rng(2)
    fast, reference = twin_laws({})
    for _ in range(20):
        q, dq = random_state(rng, robot)
        kin = robot.evaluate(q, dq)
        ref = random_reference(rng, kin.x, kin.R)
        a, b = fast.command(kin, ref), reference.command(kin, ref)
        for name in ("tau", "ddq", "U"):
            agree(getattr(a, name), getattr(b, name), name)
        agree(a.error.e, b.error.e, "e")
        agree(a.error.orientation.Phi, b.error.orientation.Phi, "Phi")


def test_the_outputs_are_fresh_arrays(robots):
    """A step's outputs are logged: no later step may overwrite them."""
    robot = robots["panda"]
    rng = np.random.default_rng(3)
    fast, _ = twin_laws({"limits": JointLimits(
        JointEnvelope(robot.lower, robot.upper, robot.velocity_limit), None
    ), "torque_limits": np.full(robot.nq, 50.0)})  # fmt: skip
    outs, copies = [], []
    for _ in range(5):
        q, dq = random_state(rng, robot)
        kin = robot.evaluate(q, dq)
        out = fast.command(kin, random_reference(rng, kin.x, kin.R), random_avoidance(rng, 7))
        outs.append(out)
        copies.append([out.tau.copy(), out.ddq.copy(), out.U.copy()])
    for out, (tau, ddq, U) in zip(outs, copies, strict=True):
        assert np.array_equal(out.tau, tau)
        assert np.array_equal(out.ddq, ddq)
        assert np.array_equal(out.U, U)
