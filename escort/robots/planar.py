"""The planar two-link elbow of chapters 4-6 (figures 4.8, 5.1, 6.6).

Two revolute joints about the world z axis; the arm moves in the xy-plane and its task
space is the tool position (x, y) only. Links are uniform rods with their mass centers at
mid-length; gravity acts along -y by default (a vertical plane), which the follower's
feedback linearization cancels anyway.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from escort.robots import checks
from escort.robots.ik import Branch, IKSolution
from escort.robots.model import AnalyticIK, CapsuleSpec, Robot


def planar_elbow(
    l1: float = 1.0,
    l2: float = 1.0,
    m1: float = 1.0,
    m2: float = 1.0,
    *,
    radius: float = 0.05,
    base: np.ndarray | pin.SE3 | None = None,
    gravity: Sequence[float] = (0.0, -9.81, 0.0),
    effort_limit: float = np.inf,
    velocity_limit: float = 10.0,
) -> Robot:
    """A planar elbow with link lengths ``l1``, ``l2`` [m] and masses ``m1``, ``m2`` [kg].

    Capsules of ``radius`` [m] cover the two links. Joint ranges are (-pi, pi].
    The end-effector frame ``tool`` is at the tip of link 2. ``gravity`` (3,) [m/s^2];
    ``effort_limit`` [N m] and ``velocity_limit`` [rad/s] per joint (positive, ``inf`` for
    none). Invalid values raise :class:`ModelError` naming the argument.
    """
    for name, value in (("l1", l1), ("l2", l2), ("m1", m1), ("m2", m2)):
        checks.finite_scalar(value, f"planar_elbow: {name}", positive=True)
    radius = checks.finite_scalar(radius, "planar_elbow: radius", non_negative=True)
    g = checks.finite_array(gravity, "planar_elbow: gravity", (3,))
    effort_limit = checks.finite_scalar(
        effort_limit, "planar_elbow: effort_limit", positive=True, allow_inf=True
    )
    velocity_limit = checks.finite_scalar(
        velocity_limit, "planar_elbow: velocity_limit", positive=True, allow_inf=True
    )
    model = pin.Model()
    model.name = "planar_elbow"
    model.gravity = pin.Motion(np.array([*g, 0.0, 0.0, 0.0]))
    placements = (pin.SE3.Identity(), pin.SE3(np.eye(3), np.array([l1, 0.0, 0.0])))
    parent = 0
    for i, (length, mass) in enumerate(((l1, m1), (l2, m2))):
        jid = model.addJoint(
            parent,
            pin.JointModelRZ(),
            placements[i],
            f"q{i + 1}",
            np.array([effort_limit]),
            np.array([velocity_limit]),
            np.array([-np.pi]),
            np.array([np.pi]),
        )
        rod = pin.Inertia(
            mass,
            np.array([length / 2, 0.0, 0.0]),
            np.diag([0.0, mass * length**2 / 12, mass * length**2 / 12]),
        )
        model.appendBodyToJoint(jid, rod, pin.SE3.Identity())
        model.addJointFrame(jid)
        parent = jid
    model.addFrame(
        pin.Frame(
            "tool", parent, pin.SE3(np.eye(3), np.array([l2, 0.0, 0.0])), pin.FrameType.OP_FRAME
        )
    )
    capsules = [
        CapsuleSpec("link1", 1, np.zeros(3), np.array([l1, 0.0, 0.0]), radius),
        CapsuleSpec("link2", 2, np.zeros(3), np.array([l2, 0.0, 0.0]), radius),
    ]
    robot = Robot(
        "planar_elbow",
        model,
        "tool",
        capsules,
        base=base,
        planar=True,
        ik=_analytic_ik(l1, l2),
        branches=(Branch(elbow="up"), Branch(elbow="down")),
        home=np.array([np.pi / 4, -np.pi / 2]),
        description="planar two-link elbow (thesis chapters 4-6)",
    )
    return robot


def _analytic_ik(l1: float, l2: float) -> AnalyticIK:
    def solve(robot: Robot, T_world: np.ndarray, q_near: np.ndarray | None) -> list[IKSolution]:
        """Both elbow solutions reaching the tool position of ``T_world`` (orientation free)."""
        p = robot.base.actInv(np.asarray(T_world[:3, 3], dtype=float))
        x, y = float(p[0]), float(p[1])
        c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        if abs(c2) > 1.0 + 1e-12:
            return []
        q2_abs = float(np.arccos(np.clip(c2, -1.0, 1.0)))
        out = []
        for q2 in (-q2_abs, q2_abs) if q2_abs > 0.0 else (0.0,):
            q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
            q = np.arctan2(np.sin([q1, q2]), np.cos([q1, q2]))
            # Elbow above the base-to-tool line (world +y side of it, seen along +z).
            elbow = np.array([l1 * np.cos(q[0]), l1 * np.sin(q[0])])
            side = x * elbow[1] - y * elbow[0]
            up = side > 0.0 if x >= 0.0 else side < 0.0
            out.append(IKSolution(q, Branch(elbow="up" if up else "down")))
        return out

    return solve
