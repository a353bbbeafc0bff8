"""Mutated shipped scenarios: the loader (reading, validating, building the objects and the
checks before the first step) raises nothing but ScenarioError, whatever the damage."""

from __future__ import annotations

import contextlib
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from escort.errors import ScenarioError
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario, shipped_scenarios

SHIPPED = {name: path.read_text() for name, path in shipped_scenarios().items()}
VALUE_LINE = re.compile(r"^(\s*[A-Za-z0-9_]+\s*=\s*)(.+)$")
#: what a value becomes: another type, NaN, inf, a sign flip, an empty array or table...
REPLACEMENTS = ["nan", "-inf", "1e308", "-1", "0", '"text"', "true", "[]", "[nan, 1.0]", "{}"]


@st.composite
def mutated(draw: st.DrawFn) -> str:
    lines = SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))].splitlines()
    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.sampled_from(["delete", "retype", "truncate"]))
        values = [i for i, line in enumerate(lines) if VALUE_LINE.match(line)]
        if how == "truncate" or not values:
            text = "\n".join(lines)
            lines = text[: draw(st.integers(0, len(text)))].splitlines()
            continue
        i = draw(st.sampled_from(values))
        if how == "delete":  # a key, or the first line of a multi-line value
            del lines[i]
        else:
            head = VALUE_LINE.match(lines[i])
            assert head is not None
            lines[i] = head.group(1) + draw(st.sampled_from(REPLACEMENTS))
    return "\n".join(lines) + "\n"


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(text=mutated())
def test_a_mutated_scenario_raises_only_scenario_errors(text, tmp_path_factory):
    path = tmp_path_factory.mktemp("mutated") / "mutated.toml"
    with contextlib.suppress(ScenarioError):  # anything else fails the test
        Simulation(load_scenario(path, text=text))


@pytest.mark.parametrize("duration", ["1e308", "1e12"])
def test_a_duration_beyond_any_memory_is_a_scenario_error(duration, tmp_path):
    text = SHIPPED["7.1-no-obstacles"].replace("duration = 20.0", f"duration = {duration}", 1)
    with pytest.raises(ScenarioError, match=r"scenario\.duration"):
        Simulation(load_scenario(tmp_path / "long.toml", text=text))
