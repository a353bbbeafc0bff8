"""The judge on superellipsoids and intersections (conservative polytopes, escort.geometry.mesh):
lower bounds of the true clearance within the stated bound, and scenarios that use them run."""

from __future__ import annotations

import numpy as np

from escort.geometry import (
    Circular,
    Cylinder,
    Intersection,
    Obstacle,
    Sphere,
    Superellipsoid,
)
from escort.geometry.mesh import DEFAULT_TOLERANCE
from escort.robots import kr16
from escort.sensing.judge import ClearanceJudge
from escort.sim.runner import simulate
from escort.sim.scenario import load_scenario


def _distance_to_samples(points, segments, radii):
    """(K,) min over ``points`` of the distance to each capsule (an upper bound of the true
    distance when the points are points of the obstacle)."""
    a, b = segments[:, 0], segments[:, 1]
    u = b - a
    s = np.clip(
        np.einsum("kpi,ki->kp", points[None] - a[:, None], u) / (u * u).sum(-1)[:, None], 0, 1
    )
    nearest = a[:, None] + s[..., None] * u[:, None]
    return np.linalg.norm(points[None] - nearest, axis=-1).min(axis=1) - radii


def test_meshed_obstacles_are_judged_from_below_within_the_bound():
    robot = kr16()
    q = robot.home + np.array([0.3, 0.2, -0.1, 0.4, 0.5, 0.0])
    segments = robot.capsules(q)
    tip = segments[-1, 1]
    shapes = [
        Superellipsoid([0, 0, 0], [0.15, 0.1, 0.12], 6.0, rotation=[0.2, 0.4, 0.0]),
        Intersection(Sphere([0, 0, 0], 0.18), Cylinder([0, 0, 0], 0.12, 0.3, rotation=[1, 0, 0])),
    ]
    rng = np.random.default_rng(0)
    for shape in shapes:
        for _ in range(5):
            start = tip + rng.normal(size=3) * 0.25
            obstacle = Obstacle(shape, Circular(start, 0.1, 2.0), name="meshed")
            judge = ClearanceJudge(robot, q, [obstacle], None)
            t = float(rng.uniform(0.0, 3.0))
            judged = judge(t, segments)[:, 0]
            state = obstacle.state(t)
            c, r = shape.bounding_sphere()
            local = c + rng.uniform(-r, r, size=(200_000, 3))
            local = local[shape.value(local) <= 0.0]
            points = local @ state.R.T + state.x
            sampled = _distance_to_samples(points, segments, robot.capsule_radii)
            separated = sampled > 0.01
            assert (judged[separated] <= sampled[separated] + 1e-9).all()
            # 200k samples of a 0.3 m cube are about 5 mm apart: the sampled distance exceeds
            # the true one by at most that much, and the true one the judged by the bound
            assert (judged[separated] >= sampled[separated] - DEFAULT_TOLERANCE - 6e-3).all()


SCENE = """
[scenario]
duration = 0.3
[follower]
robot = "kr16"
base = { position = [0.0, 0.0, 0.0] }
initial = { q_deg = [0.0, -80.0, 100.0, 0.0, 30.0, 0.0] }
[reference]
kind = "static"
pose = { position = [0.0, 1.2, 1.0], rpy_deg = [0.0, 0.0, 180.0] }
[[obstacles]]
name = "superellipsoid"
shape = { kind = "superellipsoid", radii = [0.1, 0.08, 0.12], exponent = 5.0 }
motion = { kind = "linear", position = [0.6, 1.2, 1.0], velocity = [-0.5, 0.0, 0.0] }
[[obstacles]]
name = "rounded box"
shape = { kind = "intersection", shapes = [
  { kind = "box", half_extents = [0.1, 0.1, 0.1] }, { kind = "sphere", radius = 0.13 } ] }
motion = { kind = "static", position = [-0.5, 1.0, 1.2] }
[avoidance]
whole_robot = true
eta = 0.02
rho0 = 0.25
"""


def test_a_scene_with_meshed_obstacles_runs_with_whole_robot_avoidance(tmp_path):
    path = tmp_path / "meshed.toml"
    path.write_text(SCENE)
    result = simulate(load_scenario(path))
    assert not result.interrupted
    assert np.isfinite(result.summary["min_clearance_m"])
    assert result.log["clearance"].shape[-1] == 2
