"""The estimator's broad phase as the controller senses it (escort/sensing/environment.py,
world.py): the same contacts with and without it, a block per step that later steps never
change, and asleep obstacles that cost nothing to read."""

from __future__ import annotations

import numpy as np

from escort.sim.loop import Simulation
from escort.sim.scenario import SCENARIO_ROOT, load_scenario

FLAGSHIP = SCENARIO_ROOT / "thesis" / "7.5-moving-spheres-elbow-up.toml"

EXTRA = """
[[obstacles]]
name = "far ball"
shape = { kind = "sphere", radius = 0.2 }
motion = { kind = "oscillating", center = [6.0, 0.0, 1.0], amplitude = [0.3, 0.0, 0.0], \
frequency = 0.1 }
[[obstacles]]
name = "far box"
shape = { kind = "box", half_extents = [0.1, 0.2, 0.1] }
motion = { kind = "static", position = [0.0, 7.0, 1.0] }
[[obstacles]]
name = "incoming ball"
shape = { kind = "sphere", radius = 0.1 }
motion = { kind = "linear", position = [4.0, 0.8, 1.2], velocity = [-1.5, 0.0, 0.0] }
"""


def _flagship(broad_phase: bool, extra: str = EXTRA, leader: bool = True) -> Simulation:
    text = FLAGSHIP.read_text() + extra
    if not leader:
        text = text.replace("leader_links = true", "leader_links = false")
    text += f"\n[avoidance.estimator]\nbroad_phase = {str(broad_phase).lower()}\n"
    return Simulation(load_scenario(FLAGSHIP, text=text))


def test_the_controller_senses_the_same_with_and_without_the_broad_phase():
    on, off = _flagship(True), _flagship(False)
    assert on.world.environment_sensor.estimator.broad_phase is not None
    assert off.world.environment_sensor.estimator.broad_phase is None
    M = on.world.n_obstacles
    asleep = woken = 0
    for k in range(3000):
        a, b = on.step(k), off.step(k)
        np.testing.assert_array_equal(a.sensed.active, b.sensed.active)
        for f in ("distance", "d_dot", "normal", "robot_point", "obstacle_point"):
            x, y = getattr(a.sensed.pairs, f), getattr(b.sensed.pairs, f)
            np.testing.assert_array_equal(x[a.sensed.active], y[b.sensed.active], err_msg=f)
        for f in a.sensed.contacts._fields:
            np.testing.assert_array_equal(
                getattr(a.sensed.contacts, f), getattr(b.sensed.contacts, f), err_msg=f
            )
        np.testing.assert_array_equal(a.tau, b.tau)
        # beyond the range: +inf in both; asleep obstacles' witnesses NaN (not measured)
        np.testing.assert_array_equal(
            np.isinf(a.sensed.pairs.distance), np.isinf(b.sensed.pairs.distance)
        )
        est = on.world.environment_sensor.estimator
        if est.measured is not None:
            gone = np.setdiff1d(np.arange(M), est.measured)
            asleep += len(gone)
            assert np.all(np.isnan(a.sensed.pairs.robot_point[:, gone]))
            assert np.all(np.isfinite(b.sensed.pairs.robot_point[:, gone]))
            if 9 in est.measured:
                woken += 1
        on.advance(a)
        off.advance(b)
    assert asleep > 3000
    assert woken > 100  # the incoming ball woke up (it comes within range near t = 2.4 s)


def test_a_steps_block_is_its_own_whatever_the_later_steps_measure():
    """With the broad phase the sensor writes its kept arrays at every step; the world copies
    them into each step's block, which later steps leave unchanged (with and without the
    leader's capsules in the block)."""
    for leader in (True, False):
        sim = _flagship(True, leader=leader)
        kept = []
        for k in range(300):
            step = sim.step(k)
            kept.append(
                (step.sensed, {f: a.copy() for f, a in step.sensed.pairs._asdict().items()})
            )
            sim.advance(step)
        for sensed, copy in kept:
            for f, a in copy.items():
                np.testing.assert_array_equal(getattr(sensed.pairs, f), a, err_msg=f)
