"""The static description of a run's scene, ``scene.json`` (docs/log-format.md).

Robots (kind, base, capsules, joint and torque limits), obstacles (the scenario's shape and
motion tables) and what the avoidance acts on: with the log's poses, enough to redraw every
frame of the run (the report does).
"""

from __future__ import annotations

import math

import numpy as np

from escort.robots.model import Robot
from escort.sim.loop import Simulation
from escort.sim.plant import Plant
from escort.sim.schema import RobotSpec

__all__ = ["scene_description"]


def scene_description(sim: Simulation) -> dict:
    """The static scene for scene.json (docs/log-format.md)."""
    spec = sim.scenario.spec
    av = None if sim.avoidance is None else sim.avoidance.spec
    world = sim.world

    def robot_entry(robot: Robot, robot_spec: RobotSpec, plant: Plant) -> dict:
        return {
            "kind": robot_spec.robot,
            "base": robot.base.homogeneous.tolist(),
            "capsule_names": list(robot.capsule_names),
            "capsule_radii": robot.capsule_radii.tolist(),
            "joint_lower": robot.lower.tolist(),
            "joint_upper": robot.upper.tolist(),
            "torque_limits": [
                None if not math.isfinite(v) else v for v in plant.torque_limits.tolist()
            ],
        }

    robots = {"follower": robot_entry(sim.follower, spec.follower, sim.follower_plant)}
    camera = {} if sim.camera is None else {"camera": camera_entry(sim)}
    if sim.leader is not None and spec.leader is not None:
        robots["leader"] = robot_entry(sim.leader.robot, spec.leader, sim.leader.plant)
    return {
        "scenario": sim.scenario.name,
        "description": sim.scenario.description,
        "planar": bool(sim.follower.planar),
        "dt": sim.dt,
        "robots": robots,
        "obstacles": [
            {
                "name": o.name,
                "shape": dict(spec_o.shape),
                "motion": dict(spec_o.motion),
                "moving": o.motion.moving,
            }
            for o, spec_o in zip(
                [] if world is None else world.environment, spec.obstacles, strict=True
            )
        ],
        "leader_links_are_obstacles": bool(av and av.leader_links),
        "whole_robot": bool(av and av.whole_robot),
        "ee_radius": None
        if world is None or world.bodies.whole_robot
        else float(world.bodies.tool_radius),
        "rho0": av.rho0 if av is not None else None,
        "static_pairs": []
        if sim.avoidance is None
        else np.argwhere(sim.avoidance.judge.static[: sim.follower.n_capsules]).tolist(),
    } | camera


def camera_entry(sim: Simulation) -> dict:
    """The ``[camera]`` of scene.json: mount, field of view, range, targets, the bodies left
    out of each target's line of sight, and whether the line-of-sight term is on."""
    assert sim.camera is not None
    c, spec = sim.camera.camera, sim.camera.spec
    return {
        "mount": c.mount.tolist(),
        "horizontal_fov_deg": spec.horizontal_fov_deg,
        "vertical_fov_deg": spec.vertical_fov_deg,
        "near": c.near,
        "far": c.far,
        "camera_margin": c.camera_margin,
        "target_margin": c.target_margin,
        "targets": [{"frame": t.frame, "offset": list(t.offset)} for t in spec.targets],
        "left_out": sim.camera.lines.left_out.tolist(),
        "clear_view": sim.camera.law is not None,
    }
