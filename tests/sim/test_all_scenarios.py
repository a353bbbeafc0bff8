"""Every shipped scenario: it loads, runs a short horizon
deterministically, produces finite numbers and a documented summary."""

from __future__ import annotations

import numpy as np
import pytest

from escort.sim.runner import run
from escort.sim.scenario import SCENARIO_ROOT, load_scenario

SCENARIOS = sorted(SCENARIO_ROOT.glob("*/*.toml"))


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_scenario_runs_deterministically_with_finite_numbers(path):
    scenario = load_scenario(path)
    a = run(scenario, out_dir=False, duration=0.25)
    b = run(scenario, out_dir=False, duration=0.25)
    assert not a.interrupted, a.stop_reason
    assert a.summary["nan_steps"] == 0
    for key, value in a.log.items():
        if key == "control_step_us":
            continue
        np.testing.assert_array_equal(value, b.log[key], err_msg=key)
        finite = value[~np.isnan(value)] if value.dtype.kind == "f" else value
        if key not in ("estimated_distance", "clearance", "line_of_sight_clearance"):
            assert np.all(np.isfinite(finite)), key
    if a.scene["obstacles"] or "clearance" in a.log:
        assert a.summary["collision_steps"] == 0
        assert np.isfinite(a.summary["min_clearance_m"])
