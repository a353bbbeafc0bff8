"""The viewpoint search of the clear-view experiment (escort.experiments.clear_view): the
viewpoint it returns is one the follower can take (its forward kinematics puts the camera
there, looking at the target), clear of every body and seeing the target; the nominal one
when that is clear; none behind a screen that hides every viewpoint."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from escort.experiments.clear_view import Oracle, ViewpointSearch, oracle
from escort.sim.build import build
from escort.sim.runner import run
from escort.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def crossing():
    scenario = load_scenario("ball-crossing-off")
    return build(scenario), run(scenario, out_dir=False, duration=2.3)


def test_the_nominal_viewpoint_when_it_is_clear_else_the_nearest_clear_one(crossing):
    parts, result = crossing
    search = ViewpointSearch(parts)
    log = result.log
    k_clear = int(np.searchsorted(log["t"], 1.0))
    k_blocked = int(np.searchsorted(log["t"], 2.2))
    assert log["reference_view_feasible"][k_clear]
    assert not log["reference_view_feasible"][k_blocked]
    nominal = search.nearest(float(log["t"][k_clear]), log["leader_q"][k_clear])
    assert nominal is not None
    assert nominal.deviation == 0.0
    np.testing.assert_allclose(nominal.camera, log["reference_camera_position"][k_clear], atol=1e-9)
    t, q_l = float(log["t"][k_blocked]), log["leader_q"][k_blocked]
    found = search.nearest(t, q_l)
    assert found is not None
    assert found.deviation > 0.05
    # independently: the follower at found.q has its camera there, looking at the target,
    # collision-free, and its line of sight clear
    follower, lines = parts.follower, parts.camera.lines
    T_camera = lines.camera.pose(follower.fk(found.q))
    np.testing.assert_allclose(T_camera[:3, 3], found.camera, atol=1e-8)
    sight = lines.measure(t, follower.fk(found.q), found.q, q_l)
    target = sight.targets[0]
    z = (target - found.camera) / np.linalg.norm(target - found.camera)
    np.testing.assert_allclose(T_camera[:3, 2], z, atol=1e-8)
    assert sight.all_clear
    assert sight.all_in_view
    leader_caps = parts.leader.robot.capsules(q_l)
    assert (parts.avoidance.judge(t, follower.capsules(found.q), leader_caps) > 0.0).all()
    assert abs(found.standoff - 0.7) <= 0.2 + 1e-9
    angle = np.degrees(
        np.arccos(np.clip(found.direction @ search.nominal_direction(np.eye(4)), -1, 1))
    )
    assert angle <= 45.0 + 1e-9


def test_the_oracle_over_a_run(crossing):
    parts, result = crossing
    found = oracle(parts, result, rate_hz=5.0)
    assert found.exists.all()
    assert found.needed[0] == 0.0
    assert found.needed.max() > 0.05  # the ball blocks the nominal view at 2.2 s
    assert found.clear_where_possible(result) < 1.0  # and the baseline's view
    assert found.rms_needed > 0.0


def test_clear_where_possible_counts_every_logged_step():
    """Samples every 10 rows: the second finds no viewpoint, so rows 10-19 do not count. An
    occlusion of rows 3-5, between two clear samples, counts at every row it lasts (the
    samples alone would see a clear view throughout); one at row 12, where no viewpoint
    exists, does not count."""
    found = Oracle(
        times=np.array([0.0, 0.01, 0.02]),
        rows=np.array([0, 10, 20]),
        exists=np.array([True, False, True]),
        needed=np.zeros(3),
    )
    clear = np.ones((30, 1), dtype=bool)
    clear[3:6] = False
    clear[12] = False
    result = SimpleNamespace(log={"line_of_sight_clear": clear})
    np.testing.assert_array_equal(found.held(30), np.repeat([True, False, True], 10))
    assert found.clear_where_possible(result) == pytest.approx(17 / 20)
    assert np.isnan(found._replace(exists=np.zeros(3, bool)).clear_where_possible(result))


def test_no_viewpoint_behind_the_screen():
    scenario = load_scenario("no-clear-viewpoint-off")
    parts = build(scenario)
    leader = parts.leader
    assert leader is not None
    q_l = leader.law.desired(0)[0]
    assert ViewpointSearch(parts, angle_step_deg=6.0).nearest(0.0, q_l) is None
