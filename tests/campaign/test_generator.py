"""The scene generator: deterministic files, escort accepts them, and they are inside the
envelope they were drawn from."""

from __future__ import annotations

import math

import numpy as np
import pytest
import tomllib

from escort.campaign.envelope import FAMILIES, MOTION_KINDS, Envelope
from escort.campaign.generator import generate_scene
from escort.campaign.obstacles import _motion, _peak_speed, _shape
from escort.campaign.physics import escape_speed
from escort.geometry.tables import motion_from_table, shape_from_table
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario

BOUNDED = (
    "sphere",
    "box",
    "ellipsoid",
    "cylinder",
    "capsule",
    "union",
    "intersection",
    "superellipsoid",
)


@pytest.fixture(scope="module")
def scenes():
    env = FAMILIES["feasible"]
    return [generate_scene(env, "feasible", 5, i, 1.0) for i in range(3)]


def test_the_same_seed_and_index_give_the_same_bytes(scenes):
    again = generate_scene(FAMILIES["feasible"], "feasible", 5, 1, 1.0)
    assert again.text == scenes[1].text
    assert again.files == scenes[1].files
    assert len({s.text for s in scenes}) == 3  # and other indices other scenes


def _builds(scene, directory) -> Simulation:
    """escort's build of a generated scene written into ``directory`` (with its files);
    raises as ``escort run`` would, pre-flight check included."""
    directory.mkdir(exist_ok=True)
    for name, text in scene.files.items():
        (directory / name).write_text(text)
    (directory / f"{scene.stem}.toml").write_text(scene.text)
    return Simulation(load_scenario(directory / f"{scene.stem}.toml"))


def test_escort_accepts_every_generated_scene(scenes, tmp_path):
    for scene in scenes:
        sim = _builds(scene, tmp_path)  # builds and passes the pre-flight check
        assert not sim.start.contacts
        assert not sim.start.outside_limits


def test_generated_scenes_are_inside_the_envelope(scenes):
    env = FAMILIES["feasible"]
    for scene in scenes:
        data = tomllib.loads(scene.text)
        base = np.array(data["follower"]["base"]["position"])
        assert (
            env.base_distance_m[0] - 1e-6 <= np.linalg.norm(base) <= env.base_distance_m[1] + 1e-6
        )
        obstacles = data.get("obstacles", [])
        assert env.obstacles[0] <= len(obstacles) <= env.obstacles[1]
        av = data["avoidance"]
        assert all(av[k] for k in ("whole_robot", "leader_links", "self_collision"))
        assert data["follower"]["controller"]["joint_limit_field"]
        assert len(data["follower"]["torque_limits"]) in (6, 7)
        for o in obstacles:
            shape = shape_from_table(o["shape"], "shape")
            motion = motion_from_table(o.get("motion", {"kind": "static"}), "motion")
            radius = shape.bounding_sphere()[1]
            if math.isfinite(radius):
                assert _peak_speed(motion, radius, 1.0) <= env.max_speed_mps * (1 + 1e-6)


@pytest.mark.parametrize("kind", BOUNDED)
def test_every_shape_kind_builds_within_its_size(kind):
    rng = np.random.default_rng(0)
    for _ in range(20):
        r = float(rng.uniform(0.04, 0.2))
        shape = shape_from_table(_shape(rng, kind, r), "shape")
        assert shape.bounding_sphere()[1] <= 1.75 * r
        assert shape.value(np.zeros(3)) < 0 or kind in ("union", "intersection")


@pytest.mark.parametrize("kind", MOTION_KINDS)
def test_every_motion_kind_keeps_its_speed(kind):
    """Every point of the shape (within its bounding radius) moves at most at the asked speed
    (waypoints are scaled by the generator afterwards; rotations are capped at a turn per
    second, so they may be slower)."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        speed, radius = float(rng.uniform(0.2, 1.5)), float(rng.uniform(0.05, 0.25))
        table = _motion(rng, kind, speed, radius, 5.0)
        peak = _peak_speed(motion_from_table(table, "motion"), radius, 5.0)
        if kind in ("static",):
            assert peak == 0.0
        elif kind != "waypoints":
            assert peak <= speed * (1 + 1e-9)


def test_an_envelope_rejects_bad_ranges():
    with pytest.raises(ValueError, match="base_distance_m"):
        Envelope(base_distance_m=[2.0, 1.0])
    with pytest.raises(ValueError, match="clear_view: needs camera"):
        Envelope(camera=False, clear_view=True)
    with pytest.raises(ValueError, match="method = 'field' only"):
        Envelope(method="cbf_qp", clear_view=True)


def test_look_at_and_offset_scenes_carry_a_camera_and_mirror_scenes_none(scenes):
    for scene in scenes:
        data = tomllib.loads(scene.text)
        looks = data["objective"]["kind"] in ("look_at", "offset")
        assert ("camera" in data) == looks == scene.params["camera"]
        assert "clear_view" not in data.get("camera", {})  # measuring only, by default


def test_every_law_gets_the_same_scenes(scenes, tmp_path):
    """The law draws nothing: a campaign of another law (or with the line-of-sight term) holds
    the same scenes, but for the [avoidance] method lines and [camera.clear_view]."""
    feasible = FAMILIES["feasible"].model_dump()
    for change, lines in (
        ({"method": "cbf_qp"}, {'method = "cbf_qp"'}),
        ({"method": "velocity_damper"}, {'method = "cbf_qp"', 'constraint = "velocity_damper"'}),
        ({"clear_view": True}, {"[camera.clear_view]", "enabled = true", ""}),
    ):
        env = Envelope(**(feasible | change))
        for index in (0, 2):  # a look-at scene (with a camera) and a mirror one (none)
            scene = scenes[index]
            other = generate_scene(env, "feasible", 5, index, 1.0)
            ours = [x for x in scene.text.splitlines() if not x.startswith("#")]
            theirs = [x for x in other.text.splitlines() if not x.startswith("#")]
            if not scene.params["camera"] and "clear_view" in change:
                assert theirs == ours
                continue
            added = list(theirs)
            for line in ours:
                added.remove(line)
            if "clear_view" in change and scene.params["objective"] == "offset":
                lines = lines | {"aim = false"}  # aim re-points look-at frames only
            assert set(added) == lines, change
            assert other.params == scene.params | {"method": env.method}
            _builds(other, tmp_path / f"{index}-{env.method}-{env.clear_view}")


def test_the_command_in_a_scene_header_writes_the_same_file(scenes, tmp_path):
    from escort.cli import main

    line = next(x for x in scenes[2].text.splitlines() if "Written again by:" in x)
    command = line.split("Written again by: ", 1)[1].split()
    assert command[:3] == ["escort", "campaign", "generate"]
    out = tmp_path / "again"
    assert main([*command[1:-1], str(out), "--quiet"]) == 0
    for scene in scenes:
        assert (out / f"{scene.stem}.toml").read_text() == scene.text
        for name, text in scene.files.items():
            assert (out / name).read_text() == text


def test_stress_scenes_are_accepted_and_inside_their_envelope(tmp_path):
    env = FAMILIES["stress"]
    for index in range(2):
        scene = generate_scene(env, "stress", 5, index, 1.0)
        for name, text in scene.files.items():
            (tmp_path / name).write_text(text)
        path = tmp_path / f"{scene.stem}.toml"
        path.write_text(scene.text)
        sim = Simulation(load_scenario(path))
        assert not sim.start.contacts
        assert not sim.start.outside_limits
        drawn = tomllib.loads(scene.text)["obstacles"]
        assert len(drawn) >= env.obstacles[0]
        assert scene.params["max_obstacle_speed_mps"] <= env.max_speed_mps * (1 + 1e-9)
        # the recorded escape speed is the follower tool's at the scene's own start
        assert scene.params["escape_speed_mps"] == pytest.approx(
            escape_speed(sim.follower, sim.q_f), rel=1e-9
        )


def test_a_scene_too_short_for_the_plan_is_refused():
    from escort.errors import EscortError

    with pytest.raises(EscortError, match=r"at least 0\.1 s"):
        generate_scene(FAMILIES["feasible"], "feasible", 5, 0, 0.05)


def test_stress_structures_stand_clear_or_glide_in_and_never_start_in_contact(tmp_path):
    """Traps, slits and obstacles on the reference, all asked for: each is in the scene,
    standing from the start or gliding in by its time (the reference stays close to where
    the follower starts), within the family's speed, and escort's pre-flight check passes."""
    always = {"reference_inside": 1.0, "trap": 1.0, "passage": 1.0, "obstacles": [0, 0]}
    env = Envelope(**(FAMILIES["stress"].model_dump() | always))
    scene = generate_scene(env, "stress", 5, 0, 2.0)
    drawn = {o["name"]: o for o in tomllib.loads(scene.text)["obstacles"]}
    assert set(drawn) == {"reference inside", "U trap", "narrow passage"}
    assert scene.params["structures"] == "reference inside;U trap;narrow passage"
    for o in drawn.values():
        motion = o["motion"]
        assert motion["kind"] in ("static", "waypoints")
        if motion["kind"] == "waypoints":  # at rest in its place from its arrival on
            assert 0.0 < motion["times"][-1] <= 2.0
    assert scene.params["max_obstacle_speed_mps"] <= env.max_speed_mps
    for name, text in scene.files.items():
        (tmp_path / name).write_text(text)
    path = tmp_path / f"{scene.stem}.toml"
    path.write_text(scene.text)
    sim = Simulation(load_scenario(path))
    assert not sim.start.contacts
    assert not sim.start.outside_limits


def test_the_line_of_sight_term_runs_in_offset_scenes_without_aim(tmp_path):
    """aim re-points a look-at frame; an offset scene's term keeps its orientation."""
    change = {"objectives": ["offset"], "clear_view": True}
    scene = generate_scene(
        Envelope(**(FAMILIES["feasible"].model_dump() | change)), "feasible", 5, 0, 1.0
    )
    data = tomllib.loads(scene.text)
    assert data["camera"]["clear_view"] == {"enabled": True, "aim": False}
    _builds(scene, tmp_path / "offset")


# ---- what the robots can do ---------------------------------------------------------------


def _support_minimum(generators, center, n_dirs=20000, seed=0):
    """An upper bound on a zonotope's inradius about zero by sampling: the least, over random
    unit directions u, of its support sum_i |u^T g_i| less u^T center's magnitude (the
    inradius is the least over all directions, so the sampled least is at least that)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n_dirs, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return float((np.abs(u @ generators).sum(axis=1) - np.abs(u @ center)).min())


@pytest.mark.parametrize("seed", range(5))
def test_the_zonotope_inradius_is_the_least_support_over_directions(seed):
    from escort.campaign.physics import zonotope_inradius

    rng = np.random.default_rng(seed)
    generators = rng.normal(size=(3, 6))
    center = rng.normal(scale=0.2, size=3)
    r = zonotope_inradius(generators, center)
    sampled = _support_minimum(generators, center)
    assert 0.0 < r <= sampled + 1e-12
    assert r == pytest.approx(sampled, rel=0.02)  # 20000 directions come within 2 %


def test_a_box_and_a_flat_zonotope():
    from escort.campaign.physics import zonotope_inradius

    assert zonotope_inradius(np.diag([1.0, 2.0, 3.0])) == pytest.approx(1.0)
    assert zonotope_inradius(np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])) == 0.0
    assert zonotope_inradius(np.eye(3), np.array([2.0, 0.0, 0.0])) == 0.0  # zero outside


def test_the_escape_speed_is_reached_and_not_exceeded_in_its_worst_direction():
    """The Panda's tool at a start configuration: no direction's best rated-speed motion is
    slower than escape_speed, and some sampled direction's comes within 2 % of it."""
    from escort.campaign.physics import escape_speed
    from escort.robots import panda

    robot = panda()
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    v = escape_speed(robot, q)
    generators = robot.jacobian(q)[:3] * robot.velocity_limit[None, :]
    sampled = _support_minimum(generators, np.zeros(3))
    assert 0.2 < v <= sampled + 1e-12
    assert v == pytest.approx(sampled, rel=0.02)
