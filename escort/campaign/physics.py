"""What the robots can physically do: torque limits and how fast the tool can get away.

The campaign's envelope (docs/campaign.md) is stated in these terms, so that a collision
inside it is the controller's failure and not physics:

- :func:`torque_limits`: the symmetric joint torque limits [N m] every generated scene sets:
  the robot model's effort limits. The UR5 and the Panda carry their manufacturers' limits
  in their URDFs (example-robot-data: 150/28 N m and 87/12 N m); the KR16's are an estimate
  (:data:`escort.robots.kuka_kr16.EFFORT`, docs/robots.md: the torque that holds the arm
  anywhere and brings a joint from rest to its rated speed in 0.3 s, at least 20 N m for the
  wrist). They are written into each scene, so that a scene keeps them if a model changes;
- :func:`escape_acceleration`: the radius [m/s^2] of the largest ball of tool-point
  accelerations the torque limits reach from rest at q, gravity held: the tool can
  accelerate at least that much in every direction. An obstacle closing at v [m/s] is
  matched within v^2 / (2 a) [m] of travel, which the envelope keeps inside the sensing
  range;
- :func:`escape_speed`: the radius [m/s] of the largest ball of tool-point velocities the
  rated joint speeds reach at q: the tool can move at least that fast in every direction.
  The envelope does not require it (the issue's envelope fixes the obstacle speeds); the
  campaign records it, so that a collision with an obstacle faster than the tool can flee
  in its worst direction is told apart (docs/safety.md): such an obstacle can be dodged,
  not outrun.
"""

from __future__ import annotations

import itertools

import numpy as np

from escort.robots.model import Robot

__all__ = ["escape_acceleration", "escape_speed", "torque_limits", "zonotope_inradius"]


def torque_limits(robot: Robot) -> np.ndarray:
    """The joint torque limits [N m] generated scenes give ``robot`` (module docstring)."""
    limits = np.asarray(robot.effort_limit, float)
    if not np.all(np.isfinite(limits)):
        raise ValueError(f"robot {robot.name!r} has no torque limits in its model")
    return limits.copy()


def zonotope_inradius(generators: np.ndarray, center: np.ndarray | None = None) -> float:
    """The radius of the largest ball about zero inside the zonotope
    {center + generators t : |t_i| <= 1} in R^3 (``generators`` (3, m)): the least, over its
    facets (normal to the cross products of two generators), of the support sum_i |n^T g_i|
    less |n^T center|; 0 when zero is outside or the generators span less than R^3."""
    c = np.zeros(3) if center is None else np.asarray(center, float)
    radius = np.inf
    for i, j in itertools.combinations(range(generators.shape[1]), 2):
        n = np.cross(generators[:, i], generators[:, j])
        norm = float(np.linalg.norm(n))
        if norm < 1e-12 * max(float(np.linalg.norm(generators[:, i])), 1e-300):
            continue
        n /= norm
        radius = min(radius, float(np.abs(n @ generators).sum() - abs(n @ c)))
    return max(0.0, float(radius)) if np.isfinite(radius) else 0.0


def escape_acceleration(robot: Robot, q: np.ndarray, limits: np.ndarray) -> float:
    """The inradius [m/s^2] about zero of the tool point's reachable accelerations at rest at
    ``q`` under ``limits`` [N m]: a = J_p M^-1 (tau - G), |tau_i| <= limits_i, a zonotope
    whose facets are normal to the cross products of its generators. Zero when the gravity
    torque alone exceeds a limit or the tool cannot move in some direction."""
    J = robot.jacobian(q)[:3]
    A = J @ np.linalg.inv(robot.mass_matrix(q))
    generators = A * np.asarray(limits, float)[None, :]
    return zonotope_inradius(generators, -A @ robot.gravity(q))


def escape_speed(robot: Robot, q: np.ndarray) -> float:
    """The inradius [m/s] of the tool point's velocities J_p dq at ``q`` with every joint
    within its rated speed, |dq_i| <= w_i (the model's velocity limits; a joint without one
    counts as 0: it does not help). Zero when the tool cannot move in some direction."""
    w = np.asarray(robot.velocity_limit, float)
    w = np.where(np.isfinite(w) & (w > 0), w, 0.0)
    return zonotope_inradius(robot.jacobian(q)[:3] * w[None, :])
