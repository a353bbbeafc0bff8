"""The robots' part of a generated scene: bases, the leader's motion, the objective.

:func:`draw_layout` samples, inside an :class:`~escort.campaign.envelope.Envelope`, the two
robots and their bases (1.2-1.8 m apart at any bearing, any yaw), a trajectory of the
leader's tool inside its comfortable reach (every trajectory kind, peak planned speed at most
``leader_speed_mps``), an objective of any kind whose planned reference stays inside the
follower's comfortable reach, and the avoidance settings. It returns the scenario tables and
the planned (desired) leader tool and follower reference poses the obstacle generator aims
at. Rejected draws raise :class:`Rejected` with the reason (the generator counts them).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from escort.campaign.envelope import Envelope
from escort.control.objective import LookAt, Mirror, Objective, Offset
from escort.control.trajectory import (
    Circle,
    Lissajous,
    Orientation,
    Trajectory,
    WaypointTrajectory,
)
from escort.robots import ROBOTS
from escort.robots.model import Robot
from escort.spatial import frame_with_z, quaternions_from_matrices, rot_z, rpy, rpy_matrix

__all__ = ["PLAN_RATE_HZ", "Layout", "Rejected", "Table", "draw_layout", "robot_model"]

#: A table of a scenario file, as written to TOML (string keys, TOML values).
Table = dict[str, Any]

#: Rate [Hz] at which the plan (leader tool, reference) is sampled for the checks.
PLAN_RATE_HZ = 10.0

#: Comfortable reach: distances from the shoulder between these fractions of the reach.
SHELL = (0.35, 0.8)

#: Lowest planned tool or reference height [m] above the floor (z = 0).
MIN_HEIGHT = 0.2

#: Initial IK branches a follower or leader may start on, per robot.
BRANCHES = {
    "kr16": ("right/up/noflip", "right/up/flip", "right/down/noflip"),
    "ur5": ("numeric",),
    "panda": ("numeric",),
}


class Rejected(Exception):  # noqa: N818 (a draw the generator throws away, not an error)
    """A draw outside the envelope; ``reason`` is a short category for the statistics."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@functools.lru_cache(maxsize=8)
def _robot_facts(name: str) -> tuple[np.ndarray, float]:
    """(shoulder position in the base frame [m], reach [m]) of a robot model."""
    robot = ROBOTS[name]()
    import pinocchio as pin

    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.home)
    base_inv = robot.base.inverse()
    shoulder = (base_inv * data.oMi[2]).translation.copy()
    return shoulder, robot.reach(samples=2000)


def robot_model(name: str, base: np.ndarray) -> Robot:
    """The robot ``name`` on the world pose ``base`` (4, 4)."""
    return ROBOTS[name](base=base)


@dataclass
class Layout:
    """The robots' tables of a scene and its plan.

    ``tables``: the scenario's ``leader``, ``follower``, ``objective`` and ``avoidance``
    tables; ``params``: flat scene parameters for the results table; ``times`` (n,) [s] and
    ``leader_poses``, ``reference_poses`` (n, 4, 4): the planned leader tool and follower
    reference; ``files``: extra files beside the scenario (a CSV trajectory), name -> text.
    """

    tables: dict[str, Table]
    params: dict[str, Any]
    times: np.ndarray
    leader_poses: np.ndarray
    reference_poses: np.ndarray
    follower: Robot
    leader: Robot
    files: dict[str, str] = field(default_factory=dict)


def _uniform(rng: np.random.Generator, bounds: Sequence[float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _base_pose(position: Sequence[float] | np.ndarray, yaw_deg: float) -> tuple[np.ndarray, Table]:
    T = np.eye(4)
    T[:3, :3] = rot_z(math.radians(yaw_deg))
    T[:3, 3] = position
    table = {"position": [float(x) for x in position], "rpy_deg": [float(yaw_deg), 0.0, 0.0]}
    return T, table


def _shoulder(name: str, base: np.ndarray) -> np.ndarray:
    shoulder, _ = _robot_facts(name)
    return base[:3, :3] @ shoulder + base[:3, 3]


def _in_shell(name: str, base: np.ndarray, points: np.ndarray) -> bool:
    """Whether every point (n, 3) is in the robot's comfortable reach and above MIN_HEIGHT."""
    _, reach = _robot_facts(name)
    r = np.linalg.norm(points - _shoulder(name, base), axis=-1)
    return bool(
        np.all(r >= SHELL[0] * reach)
        and np.all(r <= SHELL[1] * reach)
        and np.all(points[:, 2] >= MIN_HEIGHT)
    )


def _work_point(
    rng: np.random.Generator, name: str, base: np.ndarray, toward: np.ndarray
) -> np.ndarray:
    """A point in the leader's comfortable reach, within 70 deg of azimuth of ``toward``."""
    _, reach = _robot_facts(name)
    shoulder = _shoulder(name, base)
    d = toward - shoulder
    azimuth = math.atan2(d[1], d[0]) + math.radians(rng.uniform(-70.0, 70.0))
    elevation = math.radians(rng.uniform(-25.0, 40.0))
    radius = rng.uniform(SHELL[0] + 0.1, SHELL[1] - 0.1) * reach
    u = np.array(
        [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        ]
    )
    return shoulder + radius * u


def _tool_rpy(rng: np.random.Generator, shoulder: np.ndarray, point: np.ndarray) -> list[float]:
    """A tool orientation (rpy deg) pointing away from the shoulder, tilted down 0-75 deg,
    with a random roll about the tool axis."""
    out = point - shoulder
    azimuth = math.atan2(out[1], out[0])
    tilt = math.radians(rng.uniform(0.0, 75.0))
    z = np.array(
        [math.cos(tilt) * math.cos(azimuth), math.cos(tilt) * math.sin(azimuth), -math.sin(tilt)]
    )
    R = frame_with_z(z) @ rot_z(math.radians(rng.uniform(-180.0, 180.0)))
    return [float(a) for a in np.rad2deg(rpy(R))]


def _ramp_time(t: np.ndarray, ramp: float) -> np.ndarray:
    """C2 time warp from rest: t^3/r^2 - t^4/(2 r^3) below the ramp r [s], t - r/2 above."""
    t = np.asarray(t, float)
    early = t**3 / ramp**2 - t**4 / (2 * ramp**3)
    return np.where(t < ramp, early, t - ramp / 2)


def _orientation(rng: np.random.Generator, base_rpy: list[float]) -> tuple[Table, Orientation]:
    """A periodic trajectory's orientation table (a wobble about ``base_rpy`` [deg]) and
    the :class:`Orientation` it reads as."""
    wobble = [float(rng.uniform(0.0, 15.0)) for _ in range(3)]
    hz = float(rng.uniform(0.0, 0.2))
    table = {"rpy_deg": base_rpy, "wobble_deg": wobble, "wobble_hz": hz}
    return table, Orientation(base_rpy, wobble, hz)


#: A trajectory kind's draw: (rng, center [m], rpy [deg], size [m], duration [s], speed
#: [m/s]) -> (its ``[leader.trajectory]`` table, the trajectory it reads as).
TrajectoryDraw = Callable[
    [np.random.Generator, np.ndarray, list[float], float, float, float],
    tuple[Table, Trajectory],
]


def _waypoints(
    rng: np.random.Generator,
    center: np.ndarray,
    rpy_deg: list[float],
    size: float,
    duration: float,
    speed: float,
) -> tuple[Table, Trajectory]:
    """3-5 waypoints about ``center`` spread over 0.9 of the run, the path shrunk about its
    centre where a minimum-jerk segment (peak speed 1.875 d / T) would exceed ``speed``."""
    n = int(rng.integers(3, 6))
    offsets = rng.uniform(-size, size, (n, 3))
    times = np.linspace(0.0, 0.9 * duration, n)
    dt = times[1] - times[0]
    longest = float(np.linalg.norm(np.diff(offsets, axis=0), axis=1).max())
    scale = min(1.0, speed * dt / (1.875 * max(longest, 1e-9)))
    points = center + scale * offsets
    rpys = [[float(r + rng.uniform(-15.0, 15.0)) for r in rpy_deg] for _ in points]
    time_list = [float(t) for t in times]
    positions = [[float(x) for x in p] for p in points]
    table = {"kind": "waypoints", "times": time_list, "positions": positions, "rpy_deg": rpys}
    return table, WaypointTrajectory(time_list, positions, rpys)


def _circle(
    rng: np.random.Generator,
    center: np.ndarray,
    rpy_deg: list[float],
    size: float,
    duration: float,
    speed: float,
) -> tuple[Table, Trajectory]:
    radius = float(rng.uniform(0.03, size))
    period = max(2 * math.pi * radius / speed, float(rng.uniform(2.0, 10.0)))
    normal = [float(x) for x in _unit(rng.normal(size=3))]
    orientation, reads_as = _orientation(rng, rpy_deg)
    middle = [float(x) for x in center]
    start = float(rng.uniform(-180.0, 180.0))
    table = {
        "kind": "circle",
        "center": middle,
        "radius": radius,
        "period": period,
        "normal": normal,
        "start_angle_deg": start,
        "orientation": orientation,
        "ramp": 1.0,
    }
    return table, Circle(middle, radius, period, normal, start, reads_as, 1.0)


def _lissajous(
    rng: np.random.Generator,
    center: np.ndarray,
    rpy_deg: list[float],
    size: float,
    duration: float,
    speed: float,
) -> tuple[Table, Trajectory]:
    amplitude = rng.uniform(0.0, size, 3)
    frequency = rng.uniform(0.05, 0.4, 3)
    peak = float(np.linalg.norm(2 * math.pi * frequency * amplitude))
    if peak > speed:
        amplitude *= speed / peak
    orientation, reads_as = _orientation(rng, rpy_deg)
    middle = [float(x) for x in center]
    amplitudes = [float(x) for x in amplitude]
    frequencies = [float(x) for x in frequency]
    phases = [float(x) for x in rng.uniform(-180.0, 180.0, 3)]
    table = {
        "kind": "lissajous",
        "center": middle,
        "amplitude": amplitudes,
        "frequency_hz": frequencies,
        "phase_deg": phases,
        "orientation": orientation,
        "ramp": 1.0,
    }
    return table, Lissajous(middle, amplitudes, frequencies, phases, reads_as, 1.0)


class _Sampled(Trajectory):
    """A trajectory given by samples (what a CSV file holds): the sample at or after t."""

    kind = "csv"
    space = "task"

    def __init__(self, times: np.ndarray, poses: np.ndarray) -> None:
        self.times, self.poses = times, poses

    def sample(self, t: float) -> np.ndarray:
        k = int(np.clip(np.searchsorted(self.times, t), 0, len(self.times) - 1))
        return self.poses[k]


def _csv(
    rng: np.random.Generator,
    center: np.ndarray,
    rpy_deg: list[float],
    size: float,
    duration: float,
    speed: float,
    name: str,
) -> tuple[Table, Trajectory, str]:
    """A recorded-session CSV (t, x, y, z, qx, qy, qz, qw at 50 Hz): two sines per axis
    through a C2 ramp from rest, the orientation wobbling about ``rpy_deg``."""
    t = np.arange(0.0, duration + 1e-9, 0.02)
    tau = _ramp_time(t, 1.0)
    amplitude = rng.uniform(0.0, size / 2, (2, 3))
    frequency = rng.uniform(0.05, 0.5, (2, 3))
    phase = rng.uniform(-math.pi, math.pi, (2, 3))
    peak = float(np.linalg.norm((2 * math.pi * frequency * amplitude).sum(axis=0)))
    if peak > speed:
        amplitude *= speed / peak
    offset = np.sum(
        amplitude[:, None]
        * (
            np.sin(2 * math.pi * frequency[:, None] * tau[None, :, None] + phase[:, None])
            - np.sin(phase[:, None])
        ),
        axis=0,
    )
    positions = center + offset
    wobble = np.deg2rad(rng.uniform(0.0, 10.0, 3))
    angles = np.deg2rad(rpy_deg) + wobble * np.sin(2 * math.pi * 0.1 * tau)[:, None]
    R = np.array([rpy_matrix(a) for a in angles])
    q = quaternions_from_matrices(R)
    rows = ["t,x,y,z,qx,qy,qz,qw"]
    rows += [
        ",".join(f"{v:.7f}" for v in (tk, *p, *qk))
        for tk, p, qk in zip(t, positions, q, strict=True)
    ]
    poses = np.tile(np.eye(4), (len(t), 1, 1))
    poses[:, :3, :3], poses[:, :3, 3] = R, positions
    return {"kind": "csv", "path": name}, _Sampled(t, poses), "\n".join(rows) + "\n"


def _objective(
    rng: np.random.Generator,
    kind: str,
    leader_T0: np.ndarray,
    follower_base: np.ndarray,
    leader_base: np.ndarray,
) -> tuple[Table, Objective]:
    """(table, Objective) of an objective ``kind``: the camera 0.3-0.8 m from the tool."""
    if kind == "mirror":
        offset = {
            "position": [float(x) for x in rng.uniform(-0.05, 0.05, 3)],
            "rpy_deg": [float(x) for x in rng.uniform(-10.0, 10.0, 3)],
        }
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = rpy_matrix(np.deg2rad(offset["rpy_deg"])), offset["position"]
        return {"kind": "mirror", "offset": offset}, Mirror(leader_base, follower_base, T)
    toward = _unit(follower_base[:3, 3] + np.array([0, 0, 0.6]) - leader_T0[:3, 3])
    direction = _unit(toward + rng.normal(scale=0.4, size=3))
    if abs(direction[2]) > 0.85:
        raise Rejected("objective", "camera direction too close to vertical")
    standoff = float(rng.uniform(0.3, 0.8))
    if kind == "look_at":
        frame = "world" if rng.uniform() < 0.7 else "tool"
        d = direction if frame == "world" else leader_T0[:3, :3].T @ direction
        table = {
            "kind": "look_at",
            "standoff": standoff,
            "direction": [float(x) for x in d],
            "frame": frame,
        }
        return table, LookAt(standoff, d, frame)
    local = leader_T0[:3, :3].T @ (standoff * direction)  # camera in the tool frame
    R = frame_with_z(-local / np.linalg.norm(local)) @ rot_z(rng.uniform(-math.pi, math.pi))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, local
    offset = {
        "position": [float(x) for x in local],
        "rpy_deg": [float(a) for a in np.rad2deg(rpy(R))],
    }
    return {"kind": "offset", "offset": offset}, Offset(T)


def _avoidance(rng: np.random.Generator, env: Envelope) -> Table:
    field_kind = str(rng.choice(env.fields))
    table: Table = {"field": field_kind}
    if field_kind == "distance":
        table["eta"] = float(math.exp(rng.uniform(math.log(0.01), math.log(0.05))))
    else:
        table["eta"] = float(rng.uniform(0.2, 1.0))
        table["t0"] = float(rng.uniform(0.5, 1.5))
    table["rho0"] = float(rng.uniform(0.2, 0.35))
    table |= {
        "whole_robot": True,
        "leader_links": True,
        "self_collision": True,
    }
    if env.method != "field":  # after the draws: every law gets the same scenes
        table["method"] = "cbf_qp"
    if env.method == "velocity_damper":
        table["constraint"] = "velocity_damper"
    return table


#: Objectives whose follower tool looks at the leader's tool along its z axis, the camera's
#: optical axis under its default mount (mirror puts the tool on the leader's: no view).
CAMERA_OBJECTIVES = ("look_at", "offset")


def _camera(env: Envelope, objective_kind: str) -> Table | None:
    """The [camera] table of a scene (envelope.camera), or None."""
    if not env.camera or objective_kind not in CAMERA_OBJECTIVES:
        return None
    if not env.clear_view:
        return {}
    # aim re-points a look-at frame; an offset's orientation is the leader's tool's, kept
    return {
        "clear_view": {"enabled": True} | ({} if objective_kind == "look_at" else {"aim": False})
    }


def _robot_table(name: str, base_table: Table, branch: str, limits: np.ndarray | None) -> Table:
    table: Table = {"robot": name, "base": base_table, "initial": {"branch": branch}}
    if limits is not None:
        table["torque_limits"] = [float(x) for x in limits]
    return table


_TRAJECTORIES: dict[str, TrajectoryDraw] = {
    "waypoints": _waypoints,
    "circle": _circle,
    "lissajous": _lissajous,
}


def draw_layout(rng: np.random.Generator, env: Envelope, duration: float, stem: str) -> Layout:
    """The robots' part of one scene (module docstring); ``stem`` names a CSV file."""
    from escort.campaign.physics import torque_limits

    follower_name = str(rng.choice(env.followers))
    leader_name = str(rng.choice(env.leaders))
    distance = _uniform(rng, env.base_distance_m)
    bearing = float(rng.uniform(-180.0, 180.0))
    leader_T, leader_base = _base_pose([0.0, 0.0, 0.0], float(rng.uniform(-180.0, 180.0)))
    position = distance * np.array(
        [math.cos(math.radians(bearing)), math.sin(math.radians(bearing)), 0.0]
    )
    follower_T, follower_base = _base_pose(position, float(rng.uniform(-180.0, 180.0)))
    center = _work_point(rng, leader_name, leader_T, _shoulder(follower_name, follower_T))
    rpy_deg = _tool_rpy(rng, _shoulder(leader_name, leader_T), center)
    _, reach = _robot_facts(leader_name)
    size = float(rng.uniform(0.05, 0.2)) * reach / 1.77 + 0.03
    kind = str(rng.choice(env.trajectories))
    files: dict[str, str] = {}
    trajectory: Trajectory
    if kind == "csv":
        name = f"{stem}.csv"
        table, trajectory, text = _csv(
            rng, center, rpy_deg, size, duration, env.leader_speed_mps, name
        )
        files[name] = text
    else:
        table, trajectory = _TRAJECTORIES[kind](
            rng, center, rpy_deg, size, duration, env.leader_speed_mps
        )
    times = np.arange(0.0, duration + 1e-9, 1.0 / PLAN_RATE_HZ)
    leader_poses = np.array([trajectory.sample(float(t)) for t in times])
    if not _in_shell(leader_name, leader_T, leader_poses[:, :3, 3]):
        raise Rejected("leader out of reach", f"{kind} around {np.round(center, 2).tolist()}")
    objective_kind = str(rng.choice(env.objectives))
    objective_table, objective = _objective(
        rng, objective_kind, leader_poses[0], follower_T, leader_T
    )
    reference_poses = np.array([objective.pose(T) for T in leader_poses])
    if not _in_shell(follower_name, follower_T, reference_poses[:, :3, 3]):
        raise Rejected("reference out of reach", objective_kind)
    follower = robot_model(follower_name, follower_T)
    leader = robot_model(leader_name, leader_T)
    limits_f = torque_limits(follower) if env.torque_limits else None
    limits_l = torque_limits(leader) if env.torque_limits else None
    tables = {
        "leader": _robot_table(
            leader_name, leader_base, str(rng.choice(BRANCHES[leader_name])), limits_l
        )
        | {"trajectory": table},
        "follower": _robot_table(
            follower_name, follower_base, str(rng.choice(BRANCHES[follower_name])), limits_f
        )
        | {"controller": _controller(rng)},
        "objective": objective_table,
        "avoidance": _avoidance(rng, env),
    }
    camera = _camera(env, objective_kind)
    if camera is not None:
        tables["camera"] = camera
    params = {
        "follower": follower_name,
        "leader": leader_name,
        "base_distance_m": distance,
        "bearing_deg": bearing,
        "trajectory": kind,
        "objective": objective_kind,
        "method": env.method,
        "field": tables["avoidance"]["field"],
        "rho0_m": tables["avoidance"]["rho0"],
        "camera": camera is not None,
        "follower_branch": tables["follower"]["initial"]["branch"],
    }
    return Layout(tables, params, times, leader_poses, reference_poses, follower, leader, files)


def _controller(rng: np.random.Generator) -> Table:
    """The follower's task-space law with the thesis's gains (kp 64-100, critically damped),
    the joint-limit field (6.97) on top of the default joint-limit envelope."""
    kp = float(rng.uniform(64.0, 100.0))
    kd = 2.0 * math.sqrt(kp)
    return {
        "kind": "task_space",
        "kp": kp,
        "kd": kd,
        "kpo": kp,
        "kdo": kd,
        "joint_limit_field": True,
    }
