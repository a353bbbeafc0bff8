"""The summary's per-step record on the fast path (kernels, escort.compiled) against its
reference: two RunStats fed the same steps keep the same numbers, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from escort import compiled
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario
from escort.sim.summary import RunStats

ARRAYS = (
    "position_error",
    "orientation_error",
    "step_us",
    "tau",
    "saturated",
    "min_clearance",
    "static_clearance",
    "min_any",
    "projected_error",
    "repulsion",
    "qp_status",
    "barrier_slack",
)


def twins(sim: Simulation, n: int) -> tuple[RunStats, RunStats]:
    fast = RunStats(n, sim.follower.nq, sim.world is not None)
    with compiled.reference_path():
        reference = RunStats(n, sim.follower.nq, sim.world is not None)
    assert fast._fast
    assert not reference._fast
    return fast, reference


def assert_same(fast: RunStats, reference: RunStats) -> None:
    for name in ARRAYS:
        if hasattr(reference, name):  # the avoidance arrays only with obstacles
            a, b = getattr(fast, name), getattr(reference, name)
            assert np.array_equal(a, b, equal_nan=True), name
    if not reference.avoidance:
        return
    assert len(fast.estimator_errors) == len(reference.estimator_errors)
    for a, b in zip(fast.estimator_errors, reference.estimator_errors, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


SCENARIOS = {  # name: whether its first steps have pairs within the sensing range
    "7.5-moving-spheres-elbow-up": True,  # whole robot, the leader's capsules as obstacles
    "7.2-room-distance": False,  # the tool sphere; the judge has leader columns, the world not
    "5.9-elbow-wall-task-space": False,  # planar, no leader
    "panda-self-motion-drift": False,
    "7.1-no-obstacles": False,
}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_both_paths_record_the_same_steps(name: str) -> None:
    sim = Simulation(load_scenario(name).with_overrides(duration=0.2))
    n = 60
    fast, reference = twins(sim, n)
    rng = np.random.default_rng(5)
    for k in range(n):
        step = sim.step(k)
        clearance = sim.judge(step)
        if clearance is not None and k % 7 == 3:  # edge cases the judge may hand back
            clearance = clearance.copy()
            clearance.flat[rng.integers(clearance.size)] = rng.choice([np.nan, np.inf, -0.0])
        for stats in (fast, reference):
            stats.add(k, sim, step, clearance, 10.0 + k)
        sim.advance(step)
    assert_same(fast, reference)
    if SCENARIOS[name]:
        assert fast.estimator_errors, "no step had an active pair: the test needs closer scenes"
