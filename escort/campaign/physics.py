"""What the robots can physically do: torque limits and how fast the tool can get away.

The campaign's envelope (docs/campaign.md) is stated in these terms, so that a collision
inside it is the controller's failure and not physics:

- :func:`torque_limits`: the symmetric joint torque limits [N m] every generated scene sets.
  The UR5 and the Panda carry their manufacturers' limits in their URDFs (example-robot-data:
  150/28 N m and 87/12 N m). For the KR16 no limits are published with the thesis's or
  ROS-Industrial's data, so :data:`KR16_TORQUE_LIMITS` is an estimate:
  tau_i = max_q |G_i(q)| + max_q M_ii(q) w_i / t_acc, the torque that holds the arm anywhere
  and brings the joint from rest to its rated speed w_i (docs/robots.md) in t_acc = 0.3 s,
  and at least 20 N m (the static moment of the KR16's rated 16 kg payload at 0.1 m, with
  a quarter of margin) for the wrist, whose modelled inertia carries no payload;
- :func:`escape_acceleration`: the radius [m/s^2] of the largest ball of tool-point
  accelerations the torque limits reach from rest at q, gravity held: the tool can
  accelerate at least that much in every direction. An obstacle closing at v [m/s] is
  matched within v^2 / (2 a) [m] of travel, which the envelope keeps inside the sensing
  range.
"""

from __future__ import annotations

import itertools

import numpy as np

from escort.robots.model import Robot

__all__ = [
    "KR16_TORQUE_LIMITS",
    "WRIST_TORQUE_FLOOR",
    "escape_acceleration",
    "kr16_torque_estimate",
    "torque_limits",
]

#: Time [s] to reach the rated joint speed from rest in the KR16 estimate.
ACCELERATION_TIME = 0.3

#: Least torque limit [N m] of the KR16's wrist joints (A4-A6): the 16 kg rated payload's
#: static moment at 0.1 m, 15.7 N m, with a quarter of margin.
WRIST_TORQUE_FLOOR = 20.0

#: The KR16 estimate of :func:`kr16_torque_estimate`, rounded to 1 N m (A1-A6) [N m].
KR16_TORQUE_LIMITS = (1745.0, 2231.0, 546.0, 20.0, 20.0, 20.0)


def kr16_torque_estimate(robot: Robot, samples: int = 2000, seed: int = 0) -> np.ndarray:
    """The KR16 torque estimate of the module docstring [N m], its maxima over ``samples``
    random configurations within the limits (a fixed ``seed``)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    gravity = np.zeros(robot.nq)
    inertia = np.zeros(robot.nq)
    for q in rng.uniform(lo, hi, size=(samples, robot.nq)):
        gravity = np.maximum(gravity, np.abs(robot.gravity(q)))
        inertia = np.maximum(inertia, np.diag(robot.mass_matrix(q)))
    tau = gravity + inertia * robot.velocity_limit / ACCELERATION_TIME
    tau[3:] = np.maximum(tau[3:], WRIST_TORQUE_FLOOR)
    return tau


def torque_limits(robot: Robot) -> np.ndarray:
    """The joint torque limits [N m] generated scenes give ``robot`` (module docstring)."""
    if robot.name == "kr16":
        return np.array(KR16_TORQUE_LIMITS)
    limits = np.asarray(robot.effort_limit, float)
    if not np.all(np.isfinite(limits)):
        raise ValueError(f"robot {robot.name!r} has no torque limits in its model")
    return limits.copy()


def escape_acceleration(robot: Robot, q: np.ndarray, limits: np.ndarray) -> float:
    """The inradius [m/s^2] about zero of the tool point's reachable accelerations at rest at
    ``q`` under ``limits`` [N m]: a = J_p M^-1 (tau - G), |tau_i| <= limits_i, a zonotope
    whose facets are normal to the cross products of its generators. Zero when the gravity
    torque alone exceeds a limit or the tool cannot move in some direction."""
    J = robot.jacobian(q)[:3]
    A = J @ np.linalg.inv(robot.mass_matrix(q))
    center = -A @ robot.gravity(q)
    generators = A * np.asarray(limits, float)[None, :]
    radius = np.inf
    for i, j in itertools.combinations(range(generators.shape[1]), 2):
        n = np.cross(generators[:, i], generators[:, j])
        norm = float(np.linalg.norm(n))
        if norm < 1e-12 * max(float(np.linalg.norm(generators[:, i])), 1e-300):
            continue
        n /= norm
        radius = min(radius, float(np.abs(n @ generators).sum() - abs(n @ center)))
    return max(0.0, float(radius)) if np.isfinite(radius) else 0.0
