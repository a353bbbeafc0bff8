"""The compiled fast path against the readable reference (escort.compiled, issue 13).

Every shipped scenario is built twice, once on each path, and both twins compute the same
control steps from the same states: random perturbations of the scenario's start, then a
few steps of the reference's own motion (each step fed to both twins). Every number the
step outputs must agree to 1e-10, relative to the size of the quantity (at least 1, so that
quantities near zero are held to 1e-10 absolute).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from escort import compiled
from escort.sim.loop import Simulation, Step
from escort.sim.scenario import load_scenario, shipped_scenarios

TOL = 1e-10
SCENARIOS = sorted(shipped_scenarios())


def numeric_leaves(value: object, path: str = "step") -> Iterator[tuple[str, np.ndarray]]:
    """Every number in a step's output, by its attribute path (callables are skipped)."""
    if value is None or (callable(value) and not isinstance(value, np.ndarray)):
        return
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fiub":
            yield path, np.asarray(value, dtype=float)
        return
    if isinstance(value, bool | int | float | np.number):
        yield path, np.asarray(float(value))
        return
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # NamedTuple
        for name in value._fields:
            yield from numeric_leaves(getattr(value, name), f"{path}.{name}")
        return
    if isinstance(value, list | tuple):
        for i, item in enumerate(value):
            yield from numeric_leaves(item, f"{path}[{i}]")
        return
    if hasattr(value, "__dict__") or hasattr(value, "__slots__"):
        names = list(getattr(value, "__dict__", {})) or list(getattr(value, "__slots__", ()))
        for name in names:
            if not name.startswith("_"):
                yield from numeric_leaves(getattr(value, name, None), f"{path}.{name}")


def disagreements(fast: Step, reference: Step) -> list[str]:
    """The outputs where the two steps differ by more than :data:`TOL` (relative)."""
    out = []
    ref_leaves = dict(numeric_leaves(reference))
    fast_leaves = dict(numeric_leaves(fast))
    if ref_leaves.keys() != fast_leaves.keys():
        out.append(f"different outputs: {sorted(ref_leaves.keys() ^ fast_leaves.keys())}")
    for key in ref_leaves.keys() & fast_leaves.keys():
        a, b = ref_leaves[key], fast_leaves[key]
        if a.shape != b.shape:
            out.append(f"{key}: shape {b.shape} != {a.shape}")
            continue
        finite = np.isfinite(a)
        if not np.array_equal(finite, np.isfinite(b)) or not np.array_equal(
            a[~finite], b[~finite], equal_nan=True
        ):
            out.append(f"{key}: non-finite entries differ")
            continue
        if not finite.any():
            continue
        scale = max(1.0, float(np.max(np.abs(a[finite]))))
        err = float(np.max(np.abs(a[finite] - b[finite])))
        if err > TOL * scale:
            out.append(f"{key}: {err:.3g} > {TOL:g} x {scale:.3g}")
    return sorted(out)


def _twins(name: str) -> tuple[Simulation, Simulation]:
    scenario = load_scenario(name).with_overrides(duration=0.06)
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


@pytest.mark.parametrize("name", SCENARIOS)
def test_both_paths_compute_the_same_step(name: str) -> None:
    fast, reference = _twins(name)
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
            problems += [f"trial {trial} step {k}: {p}" for p in disagreements(step_fast, step_ref)]
            reference.advance(step_ref)
            _set_state(fast, {key: getattr(reference, key) for key in state})
    assert not problems, "\n".join(problems[:20])
    assert math.isfinite(reference.step(4).tau.sum())
