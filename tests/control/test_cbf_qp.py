"""The barrier QP (escort.control.cbf_qp): the thesis's law when nothing binds, every
constraint at the solver's tolerance when something does, safety against a driven sphere,
and the counted fallback when the solver fails."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from escort.control.cbf_qp import (
    FALLBACK,
    SOLVED,
    UNCONSTRAINED,
    BarrierSettings,
    CbfQpController,
)
from escort.control.follower import TaskSpaceController
from escort.errors import ControlError, ScenarioError
from escort.experiments.reproduce import no_collision
from escort.robots import kr16, panda
from escort.sim.loop import Simulation
from escort.sim.runner import simulate
from escort.sim.scenario import SCENARIO_ROOT, load_scenario
from escort.spatial import MovingFrame, rpy_matrix

THESIS = SCENARIO_ROOT / "thesis"

#: DAQP's primal feasibility tolerance (its default, which qpsolvers passes on).
PRIMAL_TOL = 1e-6


def cbf_text(name: str, extra: str = "") -> str:
    """A thesis scenario's text with ``[avoidance] method = "cbf_qp"`` (and ``extra``)."""
    text = (THESIS / f"{name}.toml").read_text()
    if "[avoidance]" in text:
        return text.replace("[avoidance]", f'[avoidance]\nmethod = "cbf_qp"\n{extra}', 1)
    return text + f'\n[avoidance]\nmethod = "cbf_qp"\n{extra}'


def cbf_scenario(name: str, extra: str = "", duration: float | None = None):
    scenario = load_scenario(THESIS / f"{name}.toml", text=cbf_text(name, extra))
    return scenario if duration is None else scenario.with_overrides(duration=duration)


def nearby_reference(rng, kin):
    """A reference a few cm and degrees off, moving: a command within every limit."""
    R = kin.R @ rpy_matrix(rng.uniform(-0.05, 0.05, 3))
    return MovingFrame(
        kin.x + rng.uniform(-0.02, 0.02, 3),
        R,
        rng.uniform(-0.1, 0.1, 3),
        rng.uniform(-0.1, 0.1, 3),
        rng.uniform(-1, 1, 3),
        rng.uniform(-1, 1, 3),
    )


def free_law(robot) -> CbfQpController:
    """The QP without barriers, limits that do not bind (a mid-range state, no torque limit)."""
    task = TaskSpaceController(100.0, 20.0, 100.0, 20.0)
    return CbfQpController(task, robot, torque_limits=np.full(robot.nq, np.inf), dt=1e-3)


#: Configurations well inside the joint ranges and away from singularities [deg].
POSES = {"kr16": [10, -80, 100, 20, 30, 10], "panda": [0, -30, 0, -120, 0, 90, 45]}


@pytest.mark.parametrize("make", [kr16, panda])
def test_without_an_active_constraint_it_is_the_thesis_controller(rng, make):
    """Nothing near: the QP's solution is the thesis controller's ddq and torque (6.20), to
    1e-9 relative. Checked twice: the step's output, and the solver itself on the same QP
    (so the objective, not a shortcut, carries the result; panda is redundant, 7 DOF)."""
    robot = make()
    law = free_law(robot)
    for _ in range(5):
        q = np.deg2rad(POSES[robot.name]) + rng.uniform(-0.2, 0.2, robot.nq)
        kin = robot.kinematics(q, rng.uniform(-0.2, 0.2, robot.nq))
        ref = nearby_reference(rng, kin)
        thesis = law.task.command(kin, ref)
        control, terms, account = law.filter(kin, ref, None)
        assert account.status == UNCONSTRAINED
        np.testing.assert_array_equal(control.tau, thesis.tau)
        np.testing.assert_array_equal(terms.W, np.zeros(6))
        # the same QP handed to the solver (every constraint inactive)
        empty = np.zeros((0, robot.nq)), np.zeros(0)
        problem = law.problem(kin, thesis.U, *empty, law._joint_bounds(kin))
        z, _ = law._solve(problem)
        scale = np.abs(thesis.ddq).max()
        np.testing.assert_allclose(z[: robot.nq], thesis.ddq, rtol=0, atol=1e-9 * scale)
        np.testing.assert_array_equal(z[robot.nq :], 0.0)


def solved_steps(sim: Simulation, n: int):
    """(step, problem, z) of the steps whose QP was solved in the first n steps."""
    law = sim.avoidance.filter
    captured = []
    solve = law._solve

    def spy(problem):
        z, duals = solve(problem)
        # the law reuses the problem's arrays from step to step: keep this step's
        frozen = problem._replace(**{k: getattr(problem, k).copy() for k in "PqGh"})
        captured.append((frozen, None if z is None else z.copy()))
        return z, duals

    law._solve = spy
    out = []
    for k in range(n):
        before = len(captured)
        step = sim.step(k)
        if len(captured) > before:
            out.append((step, *captured[-1]))
        sim.advance(step)
    return out


@pytest.mark.parametrize(
    ("name", "extra"),
    [
        ("7.2-room-distance", ""),
        ("7.2-room-distance", 'constraint = "velocity_damper"'),
        ("5.9-elbow-wall-task-space", ""),
    ],
)
def test_the_solution_meets_every_constraint_to_the_solver_tolerance(name, extra):
    """Against walls the QP is solved at most steps: every solution satisfies G z <= h
    (barriers with their slacks, joint limits, torques) and the slacks are >= 0 to DAQP's
    primal tolerance, and the step's torque is M ddq + C dq + G of it."""
    duration = 1.5 if name.startswith("7.2") else 2.0
    sim = Simulation(cbf_scenario(name, extra, duration))
    steps = solved_steps(sim, sim.n_steps)
    assert len(steps) > 100
    for step, problem, z in steps:
        assert z is not None
        residual = problem.G @ z - problem.h
        assert residual.max() <= PRIMAL_TOL, residual.max()
        assert z[problem.nq :].min() >= 0.0
        assert step.barrier.status == SOLVED
        np.testing.assert_allclose(step.control.ddq, z[: problem.nq])
        np.testing.assert_allclose(
            step.control.tau, step.kin.M @ z[: problem.nq] + step.kin.h, rtol=1e-12, atol=1e-9
        )


SPHERE = """
[scenario]
duration = 2.0
dt = 0.001

[reference]
kind = "static"
pose = { position = [1.0, 1.0, 0.0] }

[follower]
robot = "planar_elbow"
initial = { q_deg = [90.0, -90.0] }     # the tool at (1, 1), on its reference
torque_limits = %(limit)s               # N m; gravity alone takes 4.9 N m at the start

[follower.controller]
kind = "task_space"
kp = 25.0
kd = 10.0

[[obstacles]]
name = "ball"
shape = { kind = "sphere", radius = 0.1 }
# driven at the tool along -x, 0.5 m in 1 s (up to 0.75 m/s), then at rest 0.05 m short of
# where the tool's capsule started
motion = { kind = "waypoints", points = [[1.6, 1.0], [1.1, 1.0]], times = [0.2, 1.2] }

[avoidance]
method = "cbf_qp"
whole_robot = true
rho0 = 0.3
"""


def sphere_scenario(limit: float):
    """The planar elbow and the driven ball of :data:`SPHERE`, torque limits ``limit``."""
    return load_scenario(THESIS / "5.9-elbow-wall-task-space.toml", text=SPHERE % {"limit": limit})


def test_a_sphere_driven_at_the_follower_never_crosses_the_barrier():
    """h = d - d_safe stays >= 0 (to the discretization's mm fraction) for a sphere driven at
    the tool at up to 0.75 m/s, with torque limits that bind (6 N m) but suffice: no slack,
    no fallback, and the applied torque never clipped by the plant."""
    scenario = sphere_scenario(6.0)
    result = simulate(scenario)
    s, log = result.summary, result.log
    d_safe = scenario.spec.avoidance.safety_distance
    assert s["collision_steps"] == 0
    assert s["barrier_slack_steps"] == 0
    assert s["qp_fallback_steps"] == 0
    assert s["qp_solved_steps"] > 100
    h = log["barrier_min_h"][np.isfinite(log["barrier_min_h"])]
    assert h.min() > -1e-4, h.min()  # the measured h (controller's)
    assert s["min_clearance_m"] > d_safe - 1e-4  # the judge's exact clearance
    assert np.abs(log["follower_tau"]).max() <= 6.0 + 1e-6
    assert np.abs(log["follower_tau"]).max() > 6.0 - 1e-6  # the torque limits were in play
    assert not log["follower_tau_saturated"].any()
    assert np.abs(log["position_error"]).max() > 0.05  # it had to get out of the way


def test_a_failed_solve_brakes_within_the_torque_limits_and_is_counted(monkeypatch):
    """The solver fails (it raises, or reports no solution): the step applies the braking
    action tau = clip(M (-kd dq) + C dq + G), the run goes on and the summary counts it."""
    scenario = sphere_scenario(6.0)
    calls = {"n": 0}
    real = qpsolvers.solve_problem

    def flaky(problem, solver, **kwargs):
        calls["n"] += 1
        if calls["n"] % 2:
            raise RuntimeError("solver crashed")
        solution = real(problem, solver, **kwargs)
        solution.found = False
        return solution

    monkeypatch.setattr(qpsolvers, "solve_problem", flaky)
    sim = Simulation(scenario.with_overrides(duration=1.0))
    law = sim.avoidance.filter
    fallbacks = 0
    for k in range(sim.n_steps):
        step = sim.step(k)
        if step.barrier.status == FALLBACK:
            fallbacks += 1
            kin = step.kin
            expected = np.clip(kin.M @ (-law.task.kd * kin.dq) + kin.h, -6.0, 6.0)
            np.testing.assert_allclose(step.tau, expected)
        sim.advance(step)
    assert fallbacks == calls["n"] > 0


def test_fallbacks_are_counted_in_the_summary(monkeypatch):
    """With a solver that always fails, every step that needed the solver is a fallback."""

    def broken(problem, solver, **kwargs):
        raise RuntimeError("solver crashed")

    scenario = sphere_scenario(6.0)
    monkeypatch.setattr(qpsolvers, "solve_problem", broken)
    s = simulate(scenario.with_overrides(duration=1.5)).summary
    assert s["qp_fallback_steps"] > 0
    assert s["qp_solved_steps"] == 0
    assert not s["interrupted"]


def test_settings_and_scenarios_are_checked():
    with pytest.raises(ControlError, match="constraint"):
        BarrierSettings(constraint="third_order")
    with pytest.raises(ControlError, match="rates"):
        BarrierSettings(rates=(0.0, 1.0))
    with pytest.raises(ControlError, match="influence"):
        BarrierSettings(damper_influence=0.05, damper_stop=0.1)
    text = (THESIS / "5.9-elbow-wall-joint-space.toml").read_text()
    text = text.replace("[avoidance]", '[avoidance]\nmethod = "cbf_qp"')
    with pytest.raises(ScenarioError, match="task_space"):
        Simulation(load_scenario(THESIS / "5.9-elbow-wall-joint-space.toml", text=text))
    bad = cbf_text("5.9-elbow-wall-task-space", "damper_influence = 0.04\n")
    with pytest.raises(ScenarioError, match=r"avoidance\.damper_stop.*below damper_influence"):
        Simulation(load_scenario(THESIS / "5.9-elbow-wall-task-space.toml", text=bad))


def test_the_projected_error_claim_of_5_9_holds_for_the_barrier_qp():
    """Section 5.9's claim, judged by reproduce's own finding: the infeasible target beyond
    the wall leaves zero error projected on the wall (< 1 mm), with the QP as with the
    field: the QP changes the task acceleration only along the wall's normal."""
    result = simulate(cbf_scenario("5.9-elbow-wall-task-space"))
    assert no_collision(result).holds
    assert result.summary["final_projected_position_error_m"] < 1e-3
    d = result.log["estimated_distance"][:, 0, 0]
    assert abs(d[-1] - 0.02) < 1e-4  # it rests on the barrier, d = d_safe
