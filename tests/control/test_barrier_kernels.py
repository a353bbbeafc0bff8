"""The collision barriers' compiled kernels against their reference (escort.control.barriers).

The same contacts go to two CollisionBarriers, one built on each path: at random fast
states of a Panda (whole robot, self pairs) next to a static sphere, a spinning and moving
sphere, a turning capsule and a box, and for the tool sphere of a KR16 (whose witness does
not slide). Every row, bias and index agrees to 1e-10 (tests/agreement.py).
"""

from __future__ import annotations

import numpy as np
from agreement import disagreements

from escort import compiled
from escort.control.barriers import CollisionBarriers
from escort.geometry import Obstacle
from escort.geometry.tables import motion_from_table, shape_from_table
from escort.robots import kr16, panda
from escort.sensing.bodies import FollowerBodies
from escort.sensing.world import World


def _obstacles(rng: np.random.Generator, centre: np.ndarray) -> list[Obstacle]:
    def linear(spin: bool) -> object:
        table = {
            "kind": "linear",
            "position": (centre + rng.uniform(-0.25, 0.25, 3)).tolist(),
            "velocity": rng.uniform(-0.5, 0.5, 3).tolist(),
        }
        if spin:
            table["angular_velocity"] = rng.uniform(-4, 4, 3).tolist()
        return motion_from_table(table)

    return [
        Obstacle(
            shape_from_table({"kind": "sphere", "radius": 0.05}),
            motion_from_table({"position": (centre + rng.uniform(-0.2, 0.2, 3)).tolist()}),
        ),
        Obstacle(
            shape_from_table({"kind": "sphere", "radius": 0.04, "center": [0.01, 0, 0]}),
            linear(spin=True),
        ),
        Obstacle(
            shape_from_table(
                {"kind": "capsule", "p0": [0, 0, -0.15], "p1": [0, 0, 0.15], "radius": 0.03}
            ),
            linear(spin=True),
        ),
        Obstacle(
            shape_from_table({"kind": "box", "half_extents": [0.05, 0.08, 0.04]}),
            linear(spin=False),
        ),
    ]


def _twins(**kwargs: object) -> tuple[CollisionBarriers, CollisionBarriers]:
    fast = CollisionBarriers(**kwargs)  # type: ignore[arg-type]
    with compiled.reference_path():
        reference = CollisionBarriers(**kwargs)  # type: ignore[arg-type]
    assert fast._fast
    assert not reference._fast
    return fast, reference


def test_whole_robot_rows_agree_at_random_fast_states(rng: np.random.Generator) -> None:
    robot = panda()
    lo, hi = np.maximum(robot.lower, -2.5), np.minimum(robot.upper, 2.5)
    compared = 0
    for _ in range(30):
        q = rng.uniform(lo, hi)
        dq = rng.uniform(-3, 3, robot.nq)
        kin = robot.kinematics(q, dq)
        centre = kin.capsules[int(rng.integers(robot.n_capsules))].mean(axis=0)
        obstacles = _obstacles(rng, centre)
        world = World(
            FollowerBodies(robot, whole_robot=True),
            obstacles,
            sensing_range=0.4,
            backend="exact",
            self_collision=True,
        )
        fast, reference = _twins(
            robot=robot,
            radii=world.bodies.radii,
            whole_robot=True,
            obstacles=obstacles,
            n_columns=world.n_columns,
        )
        t = float(rng.uniform(0, 2))
        contacts = world.sense(t, kin, None).contacts
        if not len(contacts.distance):
            continue
        problems = disagreements(fast.rows(t, kin, contacts), reference.rows(t, kin, contacts))
        assert not problems, problems
        compared += len(contacts.distance)
    assert compared >= 60


def test_tool_sphere_rows_agree(rng: np.random.Generator) -> None:
    robot = kr16()
    compared = 0
    for _ in range(20):
        q = rng.uniform(np.maximum(robot.lower, -2), np.minimum(robot.upper, 2))
        kin = robot.kinematics(q, rng.uniform(-2, 2, robot.nq))
        obstacles = _obstacles(rng, kin.x)
        world = World(
            FollowerBodies(robot, whole_robot=False, tool_radius=0.05),
            obstacles,
            sensing_range=0.5,
            backend="exact",
        )
        fast, reference = _twins(
            robot=robot,
            radii=world.bodies.radii,
            whole_robot=False,
            obstacles=obstacles,
            n_columns=world.n_columns,
        )
        contacts = world.sense(0.3, kin, None).contacts
        if not len(contacts.distance):
            continue
        problems = disagreements(fast.rows(0.3, kin, contacts), reference.rows(0.3, kin, contacts))
        assert not problems, problems
        compared += len(contacts.distance)
    assert compared >= 10
