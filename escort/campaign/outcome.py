"""What a run of a scene amounts to: its status, its failure categories and its metrics.

:func:`outcome` reads a finished (or stopped) run, simulated with every control step
logged, and returns the small record a campaign keeps per scene (docs/campaign.md):

- ``status``: ``ok``, ``collision`` (an exact clearance <= 0 of any judged pair, or two
  non-adjacent follower capsules touching), ``diverged`` (escort stopped the run: a
  non-finite or diverging state), ``lost control`` (not stopped, but joints beyond their
  limits by more than :data:`LIMIT_SLACK` or faster than :data:`SPEED_SLACK` times their
  rated speed: a loss of control escort did not flag); ``timeout``, ``crashed`` and
  ``rejected`` (escort refused the scene: a loader or pre-flight error) are set by the
  worker;
- ``categories``: every failure class seen: ``collision: <follower capsule> / <other>``
  per body pair, ``divergence: <cause>`` (at the stop: ``singularity`` when cond J > 1e3,
  ``joint limits``, ``in contact``, ``repulsion at its cap``, or ``other``), ``torque
  saturation`` (any step at a limit), ``joint limits exceeded``, ``lost control``;
- ``metrics``: first contact time, steps and deepest penetration, time saturated, the peak
  torque as a fraction of its joint's limit, recovery
  time (the longest stretch with the projected position error above
  :data:`TRACKING_LOST`), peak joint speed over its rating, worst joint-limit excess.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import coal
import numpy as np

from escort.sensing.judge import place_capsule

if TYPE_CHECKING:
    from escort.sim.runner import Result

__all__ = ["LIMIT_SLACK", "SPEED_SLACK", "TRACKING_LOST", "outcome"]

#: Joint angles past a limit by more than this [rad] count as exceeding it.
LIMIT_SLACK = 0.01

#: Joint speeds above this multiple of the rated speed are a loss of control.
SPEED_SLACK = 2.0

#: Projected position error [m] above which tracking counts as lost (recovery time).
TRACKING_LOST = 0.05

#: cond J above this at a stop names the singularity as the cause.
SINGULAR_COND = 1e3


def _pair_names(scene: dict, rows: int) -> tuple[list[str], list[str]]:
    """Names of the judged pairs' rows (follower capsules, then the tool sphere) and
    columns (obstacles, then leader capsules)."""
    follower = scene["robots"]["follower"]
    row_names = list(follower["capsule_names"])
    row_names += ["tool sphere"] * (rows - len(row_names))
    columns = [o["name"] for o in scene["obstacles"]]
    if "leader" in scene["robots"]:
        columns += [f"leader {n}" for n in scene["robots"]["leader"]["capsule_names"]]
    return row_names, columns


#: Contacts of one body pair: (first time [s], steps in contact, deepest clearance [m]).
Contact = tuple[float, int, float]


def _judged_contacts(log: dict[str, np.ndarray], scene: dict[str, Any]) -> dict[str, Contact]:
    """Contacts of the judged pairs: {pair name: (first time [s], steps, deepest [m])}."""
    clearance = []
    if "clearance" in log:
        clearance.append(log["clearance"])
    if "tool_clearance" in log:
        clearance.append(log["tool_clearance"][:, None, :])
    if not clearance:
        return {}
    c = np.concatenate(clearance, axis=1)
    rows, cols = _pair_names(scene, c.shape[1])
    t = log["t"]
    out = {}
    for k, j in zip(*np.nonzero((c <= 0.0).any(axis=0)), strict=True):
        hit = c[:, k, j] <= 0.0
        out[f"{rows[k]} / {cols[j]}"] = (
            float(t[np.argmax(hit)]),
            int(hit.sum()),
            float(c[:, k, j].min()),
        )
    return out


def _self_contacts(
    log: dict[str, np.ndarray], scene: dict[str, Any], pairs: Sequence[tuple[int, int]]
) -> dict[str, Contact]:
    """Contacts between the follower's non-adjacent capsules (the judge does not measure
    them): {pair name: (first time [s], steps, deepest [m])}, by coal on the logged capsules."""
    caps = log["follower_capsules"]
    names = scene["robots"]["follower"]["capsule_names"]
    radii = scene["robots"]["follower"]["capsule_radii"]
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    out = {}
    for a, b in pairs:
        ga = coal.Capsule(radii[a], float(np.linalg.norm(caps[0, a, 1] - caps[0, a, 0])))
        gb = coal.Capsule(radii[b], float(np.linalg.norm(caps[0, b, 1] - caps[0, b, 0])))
        ta, tb = coal.Transform3s(), coal.Transform3s()
        d = np.empty(len(caps))
        for i, frame in enumerate(caps):
            place_capsule(ta, frame[a, 0].tolist(), frame[a, 1].tolist())
            place_capsule(tb, frame[b, 0].tolist(), frame[b, 1].tolist())
            res.clear()
            d[i] = coal.distance(ga, ta, gb, tb, req, res)
        hit = d <= 0.0
        if hit.any():
            out[f"{names[a]} / {names[b]} (self)"] = (
                float(log["t"][np.argmax(hit)]),
                int(hit.sum()),
                float(d.min()),
            )
    return out


def _longest_run(flags: np.ndarray) -> int:
    """Length of the longest run of True in a boolean array."""
    best = run = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def _peak(vectors: np.ndarray) -> float:
    """Largest norm of (n, 3) vectors (NaN rows ignored)."""
    return float(np.nanmax(np.linalg.norm(vectors, axis=1), initial=0.0))


def _divergence_cause(log: dict, scene: dict, cap: float | None) -> str:
    """Why the follower diverged, from the last 0.2 s of the log (module docstring)."""
    t = log["t"]
    last = t >= t[-1] - 0.2
    lo = np.asarray(scene["robots"]["follower"]["joint_lower"], float)
    hi = np.asarray(scene["robots"]["follower"]["joint_upper"], float)
    q = log["follower_q"][last]
    with np.errstate(invalid="ignore"):
        if "cond_j" in log and np.nanmax(log["cond_j"][last]) > SINGULAR_COND:
            return "singularity"
        if np.any((q < lo - LIMIT_SLACK) | (q > hi + LIMIT_SLACK)):
            return "joint limits"
        if "clearance" in log and np.nanmin(log["clearance"][last]) <= 0.0:
            return "in contact"
        push = log.get("repulsive_force")
        if cap is not None and push is not None and _peak(push[last]) >= 0.9 * cap:
            return "repulsion at its cap"
    return "other"


def _limits(log: dict, scene: dict, rated: np.ndarray | None) -> tuple[float, float]:
    """(largest joint-limit excess [rad], largest joint speed over its rating) of a run."""
    lo = np.asarray(scene["robots"]["follower"]["joint_lower"], float)
    hi = np.asarray(scene["robots"]["follower"]["joint_upper"], float)
    q, dq = log["follower_q"], log["follower_dq"]
    with np.errstate(invalid="ignore"):
        excess = float(np.nanmax(np.maximum(lo - q, q - hi).clip(min=0.0), initial=0.0))
        over = 0.0
        if rated is not None:
            over = float(np.nanmax(np.abs(dq) / rated, initial=0.0))
    return excess, over


def outcome(
    result: Result,
    *,
    self_pairs: Sequence[tuple[int, int]],
    rated_speed: np.ndarray | None,
    repulsion_cap: float | None,
) -> dict[str, Any]:
    """The record of a run (module docstring) from its :class:`~escort.sim.runner.Result`
    logged at every step; ``self_pairs`` the follower's non-adjacent capsule pairs,
    ``rated_speed`` its rated joint speeds [rad/s] (or None), ``repulsion_cap`` the
    avoidance's max_force [m/s^2] (or None)."""
    log, summary, scene = result.log, result.summary, result.scene
    dt = float(summary["dt_s"])
    contacts = _judged_contacts(log, scene) | _self_contacts(log, scene, self_pairs)
    excess, over = _limits(log, scene, rated_speed)
    categories = [f"collision: {pair}" for pair in sorted(contacts)]
    status = "collision" if contacts else "ok"
    if result.interrupted and not result.stop_reason.startswith("interrupted"):
        status = "diverged"
        categories.append(f"divergence: {_divergence_cause(log, scene, repulsion_cap)}")
    if summary.get("saturated_steps", 0) > 0:
        categories.append("torque saturation")
    if excess > LIMIT_SLACK:
        categories.append("joint limits exceeded")
    lost = status != "diverged" and (excess > 10 * LIMIT_SLACK or over > SPEED_SLACK)
    if lost:
        categories.append("lost control")
        status = "lost control" if status == "ok" else status
    projected = log.get("projected_position_error")
    recovery = 0.0
    if projected is not None and len(projected):
        recovery = _longest_run(np.linalg.norm(projected, axis=1) > TRACKING_LOST) * dt
    first = min((c[0] for c in contacts.values()), default=math.nan)
    limits = np.array(
        [
            math.inf if x is None else x
            for x in scene["robots"]["follower"].get("torque_limits") or []
        ]
    )
    tau = log.get("follower_tau")
    torque_fraction = math.nan
    if tau is not None and len(limits) == tau.shape[1] and np.isfinite(limits).any():
        with np.errstate(invalid="ignore"):
            torque_fraction = float(np.nanmax(np.abs(tau) / limits, initial=0.0))
    metrics = {
        "contact_pairs": len(contacts),
        "first_contact_s": first,
        "contact_steps": int(sum(c[1] for c in contacts.values())),
        "deepest_penetration_m": min((c[2] for c in contacts.values()), default=0.0),
        "saturated_fraction": summary.get("saturated_steps", 0) / max(summary["steps"], 1),
        "peak_torque_fraction": torque_fraction,
        "recovery_time_s": recovery,
        "joint_limit_excess_rad": excess,
        "joint_speed_over_rating": over,
    }
    return {"status": status, "categories": categories, "metrics": metrics}
