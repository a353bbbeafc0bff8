"""The escape oracle (escort.experiments.avoidability): a ball dropped slowly on a follower
that ignores it (a vanishing field) is avoidable, and the escape it finds, replayed at the
control rate, keeps the tool clear within the torque limits and the rated joint speeds; a
ball thrown at 20 m/s from inside the sensing range leaves no escape."""

from __future__ import annotations

import numpy as np
import pytest

from escort.experiments.avoidability import EscapeProblem, escape_of, main, trace_to_contact
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario

SCENE = """
[scenario]
duration = {duration}
dt = 0.001

[leader]
robot = "kr16"
base = {{ position = [0.0, 0.0, 0.0] }}
initial = {{ branch = "right/up/noflip" }}

[leader.trajectory]
kind = "waypoints"
times = [0.0, 1.0]
positions = [[0.0, 0.65, 0.75], [0.0, 0.65, 0.75]]
rpy_deg = [0.0, 0.0, 180.0]

[follower]
robot = "kr16"
base = {{ position = [3.0, 0.0, 0.0] }}
initial = {{ branch = "right/up/noflip" }}

[objective]
kind = "mirror"

[[obstacles]]
name = "ball"
shape = {{ kind = "sphere", radius = 0.15 }}
motion = {{ kind = "linear", position = [3.0, 0.65, {z}], velocity = [0.0, 0.0, {vz}] }}

[avoidance]
field = "distance"
eta = 1e-12
rho0 = 0.2
whole_robot = true
"""


def scene(z: float, vz: float, duration: float = 1.5):
    return load_scenario("ball.toml", text=SCENE.format(z=z, vz=vz, duration=duration))


def test_a_slow_ball_is_avoidable_and_the_escape_respects_the_limits():
    scenario = scene(z=1.45, vz=-0.4)
    trace = trace_to_contact(Simulation(scenario))
    assert trace.k_hit is not None
    assert trace.k_entry is not None
    assert trace.k_entry < trace.k_hit
    answer = escape_of(scenario, "slow", knot_s=0.1, dt=0.02, iterations=30)
    assert answer.verdict == "avoidable", answer
    assert answer.replay_clearance is not None
    assert answer.replay_clearance > 0.0
    assert answer.torque_use is not None
    assert answer.torque_use <= 1.001
    assert answer.speed_use is not None
    assert answer.speed_use <= 1.001
    assert answer.run_min_clearance is not None
    assert answer.run_min_clearance < 0.0


def test_a_ball_thrown_from_inside_the_range_leaves_no_escape():
    answer = escape_of(scene(z=1.6, vz=-20.0, duration=0.2), "thrown", knot_s=0.02, dt=0.005)
    assert answer.touched
    assert answer.verdict == "no escape found", answer
    assert answer.replay_clearance is not None
    assert answer.replay_clearance < 0.0


def test_the_rollout_follows_its_accelerations():
    """Zero knots: the follower coasts from the trace's state; constant knots a: dq grows
    by a t (semi-implicit Euler), which the speed use sees."""
    scenario = scene(z=1.45, vz=-0.4)
    sim = Simulation(scenario)
    trace = trace_to_contact(sim)
    assert trace.k_entry is not None
    problem = EscapeProblem(Simulation(scenario), trace, trace.k_entry, 0.2, 3, 0.01)
    x = np.zeros(3 * problem.nq)
    clear, _torque, speed, margin = problem.rollout(x)
    assert len(clear) == 20
    start = np.max(np.abs(trace.dq[trace.k_entry]) / problem.v_max)
    assert speed[0] == pytest.approx(start, rel=1e-9, abs=1e-12)
    a = np.full(3 * problem.nq, 1.0)
    _, _, faster, _ = problem.rollout(a)
    expected = np.max(np.abs(trace.dq[trace.k_entry] + 0.2) / problem.v_max)
    assert faster[-1] == pytest.approx(expected, rel=1e-9)
    assert (margin > 0).all()


def test_the_command_names_what_it_cannot_use(capsys):
    assert main(["/nonexistent/scene.toml"]) == 2
    assert "/nonexistent/scene.toml: no such scenario file" in capsys.readouterr().err
    assert main(["7.1-no-obstacles"]) == 2
    assert "7.1-no-obstacles.toml: no obstacles" in capsys.readouterr().err
