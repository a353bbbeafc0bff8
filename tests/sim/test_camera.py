"""The camera in a run (issue 14): its line of sight recomputed from the log with fresh
coal objects, the summary recomputed from a full-rate log, a measuring camera that leaves
the run bit-identical, the line-of-sight term over time (a ball crossing the line, an
occluder that leaves no clear viewpoint), and the build errors."""

from __future__ import annotations

import re

import coal
import numpy as np
import pytest

from escort.errors import ScenarioError
from escort.sensing.judge import place_capsule
from escort.sim.loop import Simulation
from escort.sim.runner import run
from escort.sim.scenario import SCENARIO_ROOT, load_scenario
from escort.sim.view_stats import longest_run

CLEAR_VIEW = SCENARIO_ROOT / "clear-view"


def full_rate(name: str):
    """A shipped clear-view scene logged at every control step."""
    text = (CLEAR_VIEW / f"{name}.toml").read_text()
    text = re.sub(r"log_rate_hz = [0-9.]+", "log_rate_hz = 1000.0", text)
    return load_scenario(CLEAR_VIEW / f"{name}.toml", text=text)


@pytest.fixture(scope="module")
def crossing():
    """The ball crossing the line of sight (1.97-2.41 s without the term), both ways."""
    off = run(full_rate("ball-crossing-off"), out_dir=False, duration=3.0)
    on = run(load_scenario("ball-crossing"), out_dir=False, duration=3.0)
    return off, on


def segment_distance(a, b, geometry, R, p):
    """coal's signed distance from the segment a-b (a new radius-0 capsule) to a geometry."""
    segment = coal.Capsule(0.0, float(np.linalg.norm(b - a)))
    tf = coal.Transform3s()
    place_capsule(tf, a.tolist(), b.tolist())
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.enable_signed_distance = True
    return coal.distance(segment, tf, geometry, coal.Transform3s(R, p), request, result)


def capsule_geometry(seg, r):
    axis = seg[1] - seg[0]
    z = axis / np.linalg.norm(axis)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return coal.Capsule(float(r), float(np.linalg.norm(axis))), R, 0.5 * (seg[0] + seg[1])


def test_the_logged_line_of_sight_is_what_coal_measures_from_the_log(crossing):
    """From the log and scene alone (docs/log-format.md): the sight segment from
    camera_position to target_position less its margins, against the ball (a sphere at
    obstacle_position), the leader's and the follower's capsules (their logged end points),
    each a fresh coal object; the left-out columns are +inf."""
    off, _ = crossing
    log, scene = off.log, off.scene
    camera = scene["camera"]
    left_out = np.array(camera["left_out"])
    leader_r = np.array(scene["robots"]["leader"]["capsule_radii"])
    follower_r = np.array(scene["robots"]["follower"]["capsule_radii"])
    M, Kl = len(scene["obstacles"]), len(leader_r)
    ball = coal.Sphere(scene["obstacles"][0]["shape"]["radius"])
    checked = 0
    for k in range(0, len(log["t"]), 97):
        c, p = log["camera_position"][k], log["target_position"][k, 0]
        u = (p - c) / np.linalg.norm(p - c)
        a, b = c + camera["camera_margin"] * u, p - camera["target_margin"] * u
        logged = log["line_of_sight_clearance"][k, 0]
        expected = {0: segment_distance(a, b, ball, np.eye(3), log["obstacle_position"][k, 0])}
        bodies = [(M + i, s, leader_r[i]) for i, s in enumerate(log["leader_capsules"][k])]
        bodies += [
            (M + Kl + i, s, follower_r[i]) for i, s in enumerate(log["follower_capsules"][k])
        ]
        for column, seg, r in bodies:
            expected[column] = segment_distance(a, b, *capsule_geometry(seg, r))
        for column, d in expected.items():
            if left_out[0, column]:
                assert logged[column] == np.inf
            else:
                assert logged[column] == pytest.approx(d, abs=1e-7), (k, column)
                checked += 1
    assert checked > 200
    assert (log["line_of_sight_clearance"][:, 0, 0] < 0.0).any()  # the ball cut the line


def test_the_view_summary_is_the_full_rate_log_summarized(crossing):
    off, _ = crossing
    log, summary, dt = off.log, off.summary, off.scene["dt"]
    assert len(log["t"]) == summary["steps"] + 1 or len(log["t"]) == summary["steps"]
    clear = log["line_of_sight_clear"].all(axis=1)
    feasible = log["reference_view_feasible"]
    in_view = log["target_in_view"].all(axis=1)
    assert summary["clear_view_fraction"] == pytest.approx(clear.mean())
    assert summary["longest_occlusion_s"] == pytest.approx(longest_run(~clear) * dt)
    assert summary["longest_occlusion_s"] > 0.3
    assert summary["in_view_fraction"] == pytest.approx(in_view.mean())
    assert summary["reference_feasible_fraction"] == pytest.approx(feasible.mean())
    assert summary["clear_view_fraction_feasible"] == pytest.approx(clear[feasible].mean())
    error = np.linalg.norm(log["camera_position"] - log["reference_camera_position"], axis=1)
    assert summary["rms_viewpoint_error_m"] == pytest.approx(np.sqrt(np.mean(error**2)))
    finite = log["line_of_sight_clearance"][np.isfinite(log["line_of_sight_clearance"])]
    assert summary["min_line_of_sight_clearance_m"] == pytest.approx(finite.min())
    assert longest_run(np.array([0, 1, 1, 0, 1, 1, 1, 0], dtype=bool)) == 3
    assert longest_run(np.zeros(4, dtype=bool)) == 0


def test_the_term_keeps_the_line_clear_as_the_ball_crosses_it(crossing):
    """Behaviour over time: without the term the ball blocks the view for > 0.3 s; with it
    the view stays clear at every step, nothing collides, and the camera comes back: the
    line-of-sight push has all but faded and the camera is within 2 cm of its nominal viewpoint at
    the end."""
    off, on = crossing
    assert off.summary["clear_view_fraction"] < 0.9
    assert on.summary["clear_view_fraction"] == 1.0
    assert on.summary["min_line_of_sight_clearance_m"] > 0.0
    for result in (off, on):
        assert result.summary["collision_steps"] == 0
        assert result.summary["min_clearance_m"] > 0.1
    push = np.linalg.norm(on.log["line_of_sight_push"], axis=1)
    assert push.max() > 1.0
    assert push[-1] < 0.01 * push.max()
    error = np.linalg.norm(on.log["camera_position"] - on.log["reference_camera_position"], axis=1)
    assert error[-1] < 0.02
    assert on.log["line_of_sight_holding"].all()


def test_a_measuring_camera_leaves_the_run_bit_identical():
    """flagship-clear-view-off is the flagship with a [camera] that only measures (and
    another log rate): at the steps both logged, every key is equal, and so is the
    summary's tracking and clearance."""
    a = run(load_scenario("7.5-moving-spheres-elbow-up"), out_dir=False, duration=0.3)
    b = run(load_scenario("flagship-clear-view-off"), out_dir=False, duration=0.3)
    ka, kb = (np.round(r.log["t"] / 1e-3).astype(int) for r in (a, b))  # logged steps
    both = np.intersect1d(ka, kb)
    assert len(both) >= 16
    ia, ib = np.searchsorted(ka, both), np.searchsorted(kb, both)
    for key in a.log:
        if key != "control_step_us":
            np.testing.assert_array_equal(a.log[key][ia], b.log[key][ib], err_msg=key)
    for key in ("rms_position_error_m", "min_clearance_m", "max_torque_nm"):
        assert a.summary[key] == b.summary[key], key


def test_no_clear_viewpoint_the_follower_stays_safe_and_reports_it():
    """A screen hides the tool from every viewpoint within the freedom: the run reports no
    clear view and no feasible nominal viewpoint, nothing collides, and the term leaves the
    camera where the baseline has it (its push faded out through the screen; only the aim
    turns it, onto the tool)."""
    on = run(load_scenario("no-clear-viewpoint"), out_dir=False, duration=2.0)
    off = run(load_scenario("no-clear-viewpoint-off"), out_dir=False, duration=2.0)
    for result in (on, off):
        assert result.summary["clear_view_fraction"] == 0.0
        assert result.summary["reference_feasible_fraction"] == 0.0
        assert result.summary["collision_steps"] == 0
        assert result.summary["longest_occlusion_s"] == pytest.approx(2.0, abs=2e-3)
    np.testing.assert_allclose(on.log["camera_position"], off.log["camera_position"], atol=1e-3)
    assert on.summary["max_line_of_sight_push"] < 0.01  # faded out through the screen
    assert on.log["view_angle"].max() <= off.log["view_angle"].max()  # aimed at the tool


def test_the_off_scenes_are_the_scenes_without_the_term():
    for path in sorted(CLEAR_VIEW.glob("*-off.toml")):
        on = (CLEAR_VIEW / path.name.replace("-off", "")).read_text()
        off = path.read_text()
        stripped = re.sub(r"\n\[camera\.clear_view\][^\n]*\n", "\n", on)

        def body(text: str) -> str:
            return re.sub(r'description = """.*?"""', "", text, flags=re.S)

        assert body(off.split("\n", 1)[1]) == body(stripped), path.name


def scenario_with(tmp_path, base: str, extra: str):
    text = (SCENARIO_ROOT / base).read_text() + extra
    path = tmp_path / "case.toml"
    path.write_text(text)
    return load_scenario(path)


def test_bad_camera_tables_name_the_field(tmp_path):
    no_avoidance = scenario_with(
        tmp_path, "thesis/7.1-no-obstacles.toml", "\n[camera]\n[camera.clear_view]\n"
    )
    with pytest.raises(ScenarioError, match=r"camera\.clear_view: .*needs collision avoidance"):
        Simulation(no_avoidance)
    with pytest.raises(ScenarioError, match=r"camera\.clear_view\.aim: aim needs a look_at"):
        Simulation(
            scenario_with(
                tmp_path,
                "thesis/7.1-no-obstacles.toml",
                "\n[avoidance]\n[camera]\n[camera.clear_view]\n",
            )
        )
    unknown = scenario_with(
        tmp_path, "clear-view/forearm-off.toml", '\n[[camera.targets]]\nframe = "elbow"\n'
    )
    with pytest.raises(ScenarioError, match=r"camera: .*no frame 'elbow'"):
        Simulation(unknown)
    planar = scenario_with(tmp_path, "thesis/5.9-elbow-wall-task-space.toml", "\n[camera]\n")
    with pytest.raises(ScenarioError, match="3-D follower"):
        Simulation(planar)
    text = (
        (CLEAR_VIEW / "forearm-off.toml").read_text().replace("[camera]\n", "[camera]\nnear = 4\n")
    )
    with pytest.raises(ScenarioError, match="near must be smaller than far"):
        load_scenario(tmp_path / "case.toml", text=text)


def test_several_targets_each_have_their_line_of_sight(tmp_path):
    """The tool and a workpiece in the world: two sight segments logged, a step is clear
    only when both are, and the workpiece's segment counts every leader capsule."""
    text = (
        (CLEAR_VIEW / "forearm-off.toml")
        .read_text()
        .replace(
            "[camera]\n",
            '[camera]\n[[camera.targets]]\nframe = "tool"\n'
            '[[camera.targets]]\nframe = "world"\noffset = [0.2, 0.9, 0.3]\n',
        )
    )
    result = run(load_scenario(tmp_path / "two.toml", text=text), out_dir=False, duration=0.3)
    log, scene = result.log, result.scene
    assert log["target_position"].shape[1:] == (2, 3)
    np.testing.assert_allclose(log["target_position"][:, 1], [[0.2, 0.9, 0.3]] * len(log["t"]))
    np.testing.assert_allclose(log["target_position"][:, 0], log["leader_position"], atol=1e-12)
    assert log["line_of_sight_clearance"].shape[1] == 2
    left_out = np.array(scene["camera"]["left_out"])
    M, Kl = len(scene["obstacles"]), len(scene["robots"]["leader"]["capsule_radii"])
    assert left_out[0, M : M + Kl].sum() == 1  # the tool's own end
    assert not left_out[1, M : M + Kl].any()
    clear = log["line_of_sight_clear"].all(axis=1)
    assert result.summary["clear_view_fraction"] == pytest.approx(clear.mean(), abs=0.01)


def test_the_term_with_the_barrier_qp_is_refused_naming_the_key():
    """The line-of-sight term adds to the field law's output; the barrier QP has none."""
    from escort.sim.build import build
    from escort.sim.scenario import shipped_scenarios

    path = shipped_scenarios()["ball-crossing"]
    text = path.read_text().replace("[avoidance]\n", '[avoidance]\nmethod = "cbf_qp"\n', 1)
    with pytest.raises(ScenarioError, match=r"camera\.clear_view: .*cbf_qp"):
        build(load_scenario(path, text=text))
