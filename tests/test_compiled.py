"""The compiled fast path against the readable reference (escort.compiled, issue 13).

Every shipped scenario is built twice, once on each path, and both twins compute the same
control steps from the same states: random perturbations of the scenario's start, then a
few steps of the reference's own motion (each step fed to both twins). Every number the
step outputs must agree to 1e-10, relative to the size of the quantity (at least 1, so that
quantities near zero are held to 1e-10 absolute).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from agreement import conditioning, disagreements

from escort import compiled
from escort.experiments.compare import with_method
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario, shipped_scenarios

SCENARIOS = sorted(shipped_scenarios())
#: scenes run with the barrier QP too: whole robot with leader links and self pairs, the tool
#: sphere in a room, and a Panda follower
BARRIER_SCENES = [
    "7.5-moving-spheres-elbow-up",
    "7.2-room-distance",
    "panda-escape-at-rated-speed",
]


def _twins(name: str, method: str = "field") -> tuple[Simulation, Simulation]:
    scenario = load_scenario(name)
    if method != "field":
        changed = with_method(scenario, method)
        assert not isinstance(changed, str), changed
        scenario = changed
    scenario = scenario.with_overrides(duration=0.06)
    fast = Simulation(scenario)
    with compiled.reference_path():
        reference = Simulation(scenario)
    return fast, reference


def _set_state(sim: Simulation, state: dict[str, np.ndarray]) -> None:
    for key, value in state.items():
        setattr(sim, key, value.copy())


def test_the_switch_builds_reference_stages(monkeypatch: pytest.MonkeyPatch) -> None:
    assert compiled.active()
    with compiled.reference_path():
        assert not compiled.active()
        with compiled.reference_path():
            assert not compiled.active()
        assert not compiled.active()
    assert compiled.active()
    monkeypatch.setenv("ESCORT_COMPILED", "0")
    assert not compiled.active()
    monkeypatch.setenv("ESCORT_COMPILED", "1")
    assert compiled.active()


def test_a_difference_is_found() -> None:
    scenario = load_scenario("7.1-no-obstacles").with_overrides(duration=0.01)
    sim = Simulation(scenario)
    a = sim.step(0)
    b = a._replace(tau=a.tau * (1 + 1e-9))
    assert disagreements(a, a) == []
    assert [d.split(":")[0] for d in disagreements(b, a)] == ["step.tau"]


@pytest.mark.parametrize(
    ("name", "method"),
    [(name, "field") for name in SCENARIOS]
    + [(name, method) for name in BARRIER_SCENES for method in ("cbf_qp", "velocity_damper")],
)
def test_both_paths_compute_the_same_step(name: str, method: str) -> None:
    fast, reference = _twins(name, method)
    rng = np.random.default_rng(13)
    q0 = {
        key: getattr(reference, key).copy()
        for key in ("q_f", "dq_f", "q_l", "dq_l")
        if hasattr(reference, key)
    }
    problems = []
    for trial in range(3):
        state = {key: value.copy() for key, value in q0.items()}
        if trial:  # a perturbed start: moving, a little away from the scenario's pose
            for key, value in state.items():
                spread = 0.05 if key.startswith("q") else 0.3
                state[key] = value + rng.normal(0.0, spread, value.shape)
        for sim in (fast, reference):
            _set_state(sim, state)
        for k in range(4):
            step_ref = reference.step(k)
            step_fast = fast.step(k)
            found = disagreements(step_fast, step_ref, conditioning(step_ref))
            problems += [f"trial {trial} step {k}: {p}" for p in found]
            reference.advance(step_ref)
            _set_state(fast, {key: getattr(reference, key) for key in state})
    assert not problems, "\n".join(problems[:20])
    assert math.isfinite(reference.step(4).tau.sum())
