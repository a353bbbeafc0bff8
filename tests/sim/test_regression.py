"""Scenes that once failed (escort/scenarios/regression/, each with its story in its header),
run past the time of their old failure: no stop by the watchdog and no collision.

The horizons are the old failure's time plus a margin, so that ``make test`` stays short;
``escort run NAME`` runs each whole.
"""

from __future__ import annotations

import pytest

from escort import load_scenario
from escort.sim.runner import simulate
from escort.sim.scenario import SCENARIO_ROOT

#: Scene -> horizon [s]: past the time the old escort lost it (see each file's header).
HORIZON_S = {
    "panda-self-motion-drift": 3.0,
    "panda-start-near-limit": 1.0,
    "kr16-fast-sphere": 5.0,
    "kr16-ttc-lost-control": 2.5,
    "ur5-saturated-ttc": 1.5,
    "panda-escape-at-rated-speed": 3.7,
    "panda-elbow-torque-bound": 1.0,
}
FOLDER = SCENARIO_ROOT / "regression"


def test_every_regression_scene_has_a_horizon():
    assert sorted(p.stem for p in FOLDER.glob("*.toml")) == sorted(HORIZON_S)


#: Scenes that still fail, with why (docs/safety.md); strict, so a fix is noticed.
STILL_FAILING = {
    "panda-elbow-torque-bound": "a speed-blind field acting late; two contacts, torque-bound",
}


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=STILL_FAILING[n]))
        if n in STILL_FAILING
        else n
        for n in sorted(HORIZON_S)
    ],
)
def test_a_scene_that_once_failed_runs_safely(name):
    scenario = load_scenario(FOLDER / f"{name}.toml")
    result = simulate(scenario.with_overrides(duration=HORIZON_S[name], seed=None))
    assert not result.interrupted, result.stop_reason
    assert result.summary["collision_steps"] == 0
    assert result.summary["min_clearance_m"] > 0.0
