"""Checks before the first step: a run that starts in collision or outside the joint limits.

With the exact (coal) distances, at t = 0 and the initial configurations: every follower
capsule against every obstacle (but the pairs an obstacle ``ignore`` s) and every leader
capsule (two bases standing in each other show here), and the follower's non-adjacent
capsule pairs against each other; every joint of both robots against its limits. A finding
stops the run before it starts (a :class:`~escort.errors.ScenarioError`, exit status 2,
naming the pair and its distance or the joint and its angle), unless the scenario opts in
with ``[scenario] allow_initial_contact`` / ``allow_initial_outside_limits``; the summary
then records what was allowed (``initial_contacts``, ``initial_outside_limits``).
"""

from __future__ import annotations

from typing import NamedTuple

import coal
import numpy as np

from escort.robots.model import Robot
from escort.sensing.judge import ClearanceJudge, place_capsule
from escort.sim.build import Parts
from escort.sim.scenario import Scenario

__all__ = ["StartCheck", "check_start", "refuse_unsafe_start"]

#: Joint angles this far past a limit [rad] still count as within it (rounding of IK).
LIMIT_TOLERANCE = 1e-9


class StartCheck(NamedTuple):
    """What the checks found: one line per pair in contact (distance <= 0) and per joint
    outside its limits."""

    contacts: list[str]
    outside_limits: list[str]


def _outside_limits(role: str, robot: Robot, q: np.ndarray) -> list[str]:
    out = []
    for i, (angle, lo, hi) in enumerate(zip(q, robot.lower, robot.upper, strict=True)):
        if not lo - LIMIT_TOLERANCE <= angle <= hi + LIMIT_TOLERANCE:
            out.append(
                f"{role} joint {i + 1} at {np.rad2deg(angle):.1f} deg is outside "
                f"[{np.rad2deg(lo):.1f}, {np.rad2deg(hi):.1f}] deg"
            )
    return out


def _self_contacts(robot: Robot, q: np.ndarray) -> list[str]:
    """The follower's non-adjacent capsule pairs in contact at q."""
    segments = robot.capsules(q)
    caps, tfs = [], []
    for seg, r in zip(segments, robot.capsule_radii, strict=True):
        caps.append(coal.Capsule(float(r), float(np.linalg.norm(seg[1] - seg[0]))))
        tf = coal.Transform3s()
        place_capsule(tf, seg[0].tolist(), seg[1].tolist())
        tfs.append(tf)
    out = []
    for a, b in robot.self_collision_pairs:
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        req.enable_signed_distance = True
        d = coal.distance(caps[a], tfs[a], caps[b], tfs[b], req, res)
        if d <= 0.0:
            names = robot.capsule_names
            out.append(f"follower capsules {names[a]!r} and {names[b]!r} at {d * 1e3:.1f} mm")
    return out


def check_start(parts: Parts) -> StartCheck:
    """The checks of the module docstring on the built ``parts``."""
    follower, q0 = parts.follower, parts.q0_follower
    limits = _outside_limits("follower", follower, q0)
    q_leader = None
    if parts.leader is not None:
        q_leader = parts.leader.law.q0
        limits += _outside_limits("leader", parts.leader.robot, q_leader)
    contacts = _self_contacts(follower, q0)
    judge = None
    if parts.avoidance is not None:
        judge = parts.avoidance.judge
    elif parts.leader is not None:  # no obstacles: the leader's links still count
        judge = ClearanceJudge(follower, q0, [], parts.leader.robot)
    if judge is not None:
        leader_caps = None
        if parts.leader is not None:
            leader_caps = parts.leader.robot.capsules(parts.leader.law.q0)
        clearance = judge(0.0, follower.capsules(q0), leader_caps, follower.fk(q0)[:3, 3])
        others = [o.name for o in judge.obstacles]
        if parts.leader is not None:
            others += [f"leader capsule {n!r}" for n in parts.leader.robot.capsule_names]
        for k, name in enumerate(follower.capsule_names):
            for j in np.flatnonzero(clearance[k] <= 0.0):
                contacts.append(
                    f"follower capsule {name!r} and {others[j]} at {clearance[k, j] * 1e3:.1f} mm"
                )
    return StartCheck(contacts, limits)


def refuse_unsafe_start(scenario: Scenario, found: StartCheck) -> None:
    """Raise the scenario error of the module docstring for what is not opted in."""
    run = scenario.spec.scenario
    if found.contacts and not run.allow_initial_contact:
        raise scenario.fail(
            ["follower", "initial"],
            f"the run would start in contact: {'; '.join(found.contacts)} (to run it anyway, "
            "set [scenario] allow_initial_contact = true)",
        )
    if found.outside_limits and not run.allow_initial_outside_limits:
        role = "leader" if found.outside_limits[0].startswith("leader") else "follower"
        raise scenario.fail(
            [role, "initial"],
            f"the run would start outside the joint limits: {'; '.join(found.outside_limits)} "
            "(to run it anyway, set [scenario] allow_initial_outside_limits = true)",
        )
