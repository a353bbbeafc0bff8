"""The thesis's claims (chapters 5-7) on its scenarios, judged by the exact clearance.

The same claim functions as ``make reproduce`` (escort.experiments.reproduce), on the same
scenarios; where a claim does not need the whole run, the run is shortened (the reproduction
runs everything at full length and writes docs/reproduction.md).
"""

from __future__ import annotations

import pytest

from escort.experiments import reproduce as rp
from escort.sim.runner import run
from escort.sim.scenario import load_scenario

pytestmark = pytest.mark.slow

_CACHE: dict = {}


def result(name: str, duration: float | None = None, text_edit=None):
    key = (name, duration, text_edit)
    if key not in _CACHE:
        scenario = load_scenario(rp.THESIS / f"{name}.toml")
        if text_edit is not None:
            scenario = load_scenario(scenario.path, text=scenario.source.text.replace(*text_edit))
        _CACHE[key] = run(scenario, out_dir=False, duration=duration)
    return _CACHE[key]


def assert_all(findings):
    failed = [f"{f.section}: {f.claim} -- measured {f.measured}" for f in findings if not f.holds]
    assert not failed, "\n".join(failed)


def test_71_converges_through_singular_passages():
    assert_all(rp.claim_71(result("7.1-no-obstacles", duration=12.0)))


@pytest.mark.parametrize("name", ["7.2-room-distance", "7.2-room-ttc"])
def test_72_projected_error_vanishes_against_the_walls(name):
    assert_all(rp.claim_72(result(name)))


def test_72_fields_compared_give_numbers():
    """At 1 kHz (make reproduce adds 4 kHz): the thesis's larger control effort of the TTC
    field is measured and holds; its "less oscillatory" is reported with its dependence on
    the threshold (docs/reproduction.md)."""
    alone = rp.variant("7.2-room-ttc", ttc_alone=True)
    rates = [rp.Rates(1e-3, result("7.2-room-distance"), alone)]
    findings = rp.claim_72_compare(rates, result("7.2-room-ttc"))
    assert findings[1].holds, findings[1].measured
    assert "reversals" in findings[0].measured
    assert findings[0].verdict in ("yes", "refuted", "depends")
    assert "| 1 ms | front wall | (5.4) |" in rp.wall_table(rates)


def test_72_the_ttc_field_does_not_chatter_at_1_khz():
    """The TTC field at the closing rate the step leaves: at 1 kHz in 7.2 its force switched
    on and off 5350 times in 18 s (about 300 per second) and the torque changed by 2767 N m
    RMS from one step to the next; now it switches about as rarely as the distance field and
    its torques change from step to step by the distance field's order (1 N m RMS)."""
    ttc, distance = result("7.2-room-ttc"), result("7.2-room-distance")
    assert rp.force_switches(ttc) < 1.0
    _, _, change_ttc = rp.effort(ttc)
    _, _, change_distance = rp.effort(distance)
    assert change_ttc < 3.0 * change_distance
    assert ttc.summary["collision_steps"] == 0


def test_73_gets_around_the_ball_and_recovers():
    assert_all(rp.claim_73(result("7.3-moving-ball")))


def test_74_joint_3_stays_off_the_floor():
    assert_all(rp.claim_74(result("7.4-room-full-robot", duration=8.0)))


def test_75_elbow_down_tracks_worse_and_nothing_collides():
    # the whole 20 s: the elbow-down start falls behind over the run (at 10 s the ratio of
    # RMS errors is still about 1.2)
    up = result("7.5-moving-spheres-elbow-up")
    down = result("7.5-moving-spheres-elbow-down")
    assert_all(rp.claim_75(up, down))


def test_59_task_space_reaches_zero_projected_error_joint_space_does_not():
    edit = ("projected_reference = false", "projected_reference = true")
    assert_all(
        rp.claim_59(
            result("5.9-elbow-wall-task-space"),
            result("5.9-elbow-wall-joint-space"),
            result("5.9-elbow-wall-joint-space", text_edit=edit),
        )
    )


def test_662_field_responses():
    assert_all(rp.claim_662())


def test_67_gamma_helps_near_a_swinging_box():
    findings = rp.claim_67(
        result("6.7-elbow-hanging-box"),
        result("6.7-elbow-hanging-box", text_edit=("gamma = true", "gamma = false")),
        result(
            "6.7-elbow-hanging-box",
            duration=2.0,
            text_edit=("gamma_acceleration = false", "gamma_acceleration = true"),
        ),
    )
    assert_all(findings)
