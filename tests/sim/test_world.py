"""The world: obstacles from scenario tables, leader capsules and self pairs, and the exact
(coal) clearance judge."""

from __future__ import annotations

import numpy as np
import pytest

from escort.errors import ScenarioError
from escort.robots import kr16
from escort.sim.scenario import SCENARIO_ROOT, load_scenario
from escort.sim.world import build_shape


def test_shapes_from_tables_with_degrees_and_composites():
    box = build_shape({"kind": "box", "half_extents": [0.1, 0.2, 0.3], "rotation_deg": 90.0}, "x")
    assert box.value(np.array([0.0, 0.0, 0.0])) < 0
    union = build_shape(
        {
            "kind": "union",
            "shapes": [
                {"kind": "sphere", "radius": 0.1},
                {"kind": "sphere", "center": [1, 0, 0], "radius": 0.1},
            ],
        },
        "x",
    )
    assert union.value(np.array([1.0, 0.0, 0.0])) < 0 < union.value(np.array([0.5, 0.0, 0.0]))
    with pytest.raises(ScenarioError, match="unknown shape 'blob'"):
        build_shape({"kind": "blob"}, "obstacles[0].shape")
    with pytest.raises(ScenarioError, match="radius"):
        build_shape({"kind": "sphere", "radius": -1.0}, "obstacles[0].shape")


def scenario_with(tmp_path, extra: str):
    text = (SCENARIO_ROOT / "thesis" / "7.1-no-obstacles.toml").read_text() + extra
    path = tmp_path / "case.toml"
    path.write_text(text)
    return load_scenario(path)


def test_bad_obstacle_tables_name_the_field(tmp_path):
    from escort.sim.runner import Simulation

    bad = scenario_with(tmp_path, '\n[[obstacles]]\nshape = { kind = "sphere", radius = -0.2 }\n')
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.shape"):
        Simulation(bad)
    unknown = scenario_with(
        tmp_path, '\n[[obstacles]]\nshape = { kind = "sphere" }\nignore = ["tail"]\n'
    )
    with pytest.raises(ScenarioError, match="unknown follower capsule 'tail'"):
        Simulation(unknown)
    motion = scenario_with(
        tmp_path, '\n[[obstacles]]\nshape = { kind = "sphere" }\nmotion = { kind = "teleport" }\n'
    )
    with pytest.raises(ScenarioError, match="unknown motion 'teleport'"):
        Simulation(motion)


def test_leader_capsules_are_measured_exactly_and_agree_with_coal(tmp_path):
    """Leader links as obstacles: the controller's distances equal the judge's."""
    from escort.sim.runner import Simulation

    s = load_scenario(SCENARIO_ROOT / "thesis" / "7.5-moving-spheres-elbow-up.toml")
    sim = Simulation(s)
    for k in range(0, 3000, 7):
        step = sim.step(k)
        clearance = sim.judge(step)
        g = sim.world.last
        M, Kl = sim.world.n_obstacles, sim.world.Kl
        near = g.active[:, M:]
        np.testing.assert_allclose(
            g.distance[:, M:][near], clearance[:, M : M + Kl][near], atol=1e-9
        )
        sim.advance(step.tau, step.lead)


def test_self_contacts_come_in_opposite_pairs():
    from escort.control.avoidance import Contacts
    from escort.sim.world import World

    robot = kr16()
    q = np.deg2rad([0, -20, 150, 0, 120, 0])  # folded: the flange comes back to the upper arm
    world = World(
        robot,
        q,
        [],
        leader=None,
        q0_leader=None,
        whole_robot=True,
        leader_links=False,
        self_collision=True,
        rho0=0.5,
    )
    kin = robot.kinematics(q, np.zeros(6))
    contacts: Contacts = world.sense(0.0, kin, None)
    assert len(contacts.distance) >= 2
    n = len(contacts.distance) // 2
    np.testing.assert_allclose(contacts.normal[:n], -contacts.normal[n:])
    np.testing.assert_allclose(contacts.distance[:n], contacts.distance[n:])
    for a, b in zip(contacts.capsule[:n], contacts.capsule[n:], strict=True):
        assert (int(a), int(b)) in robot.self_collision_pairs


def test_exact_backend_measures_what_the_estimator_measures():
    """backend = "exact" (coal) and the estimator's closed forms agree on the flagship's
    spheres, walls and leader capsules (and so do the runs that use them)."""
    from escort.sim.runner import Simulation

    path = SCENARIO_ROOT / "thesis" / "7.5-moving-spheres-elbow-up.toml"
    text = path.read_text().replace("whole_robot = true", 'whole_robot = true\nbackend = "exact"')
    exact = Simulation(load_scenario(path, text=text))
    estimated = Simulation(load_scenario(path))
    for k in range(0, 2500, 5):
        a, b = exact.step(k), estimated.step(k)
        ga, gb = exact.world.last, estimated.world.last
        np.testing.assert_array_equal(ga.active, gb.active)
        np.testing.assert_allclose(ga.distance[ga.active], gb.distance[gb.active], atol=1e-9)
        np.testing.assert_allclose(ga.robot_point[ga.active], gb.robot_point[gb.active], atol=1e-6)
        np.testing.assert_allclose(a.tau, b.tau, rtol=1e-6, atol=1e-6)
        exact.advance(a.tau, a.lead)
        estimated.advance(a.tau, a.lead)  # same state for both
