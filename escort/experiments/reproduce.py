"""What the thesis claims, measured: run its scenarios and check each claim.

``python -m escort.experiments.reproduce [--out runs/reproduce] [--doc docs/reproduction.md]``
(``make reproduce``) runs every thesis scenario at full length, evaluates each claim of
chapters 5-7 on the runs' logs and summaries, prints a table and writes it, with the
numbers, to the markdown file. ``tests/sim/test_thesis_claims.py`` evaluates the same
claims (the same functions) on the same scenarios.

Every claim is judged on the *exact* clearance (coal) and on logged quantities, never on
the estimator the controller used.
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from escort.control.repulsion import (
    DistanceField,
    RepulsiveField,
    TimeToCollisionField,
    distance_equilibrium,
)
from escort.sim.runner import Result, run
from escort.sim.scenario import SCENARIO_ROOT, load_scenario, set_scenario_value

THESIS = SCENARIO_ROOT / "thesis"


@dataclass
class Finding:
    """One claim's verdict: what was measured and whether the claim holds.

    ``required`` claims are what escort must deliver (no collision, convergence, the
    projected-error guarantee); the others are the thesis's observations, which the
    reproduction confirms or refutes, and a refutation is a finding rather than a failure.
    """

    section: str
    claim: str
    measured: str
    holds: bool
    required: bool = True
    depends: bool = False  # an observation that holds for some settings and not for others

    @property
    def verdict(self) -> str:
        if self.holds:
            return "yes"
        if self.depends:
            return "depends"
        return "**no**" if self.required else "refuted"


def load_and_run(name: str, out: Path | None, **overrides: Any) -> Result:
    scenario = load_scenario(THESIS / f"{name}.toml")
    return run(scenario, out_dir=False if out is None else out / name, quiet=True, **overrides)


def no_collision(result: Result) -> Finding:
    s = result.summary
    return Finding(
        result.scenario.name,
        "no collision (exact clearance > 0 at every step)",
        f"min clearance {s['min_clearance_m'] * 1e3:.1f} mm, "
        f"{s['collision_steps']} collision steps",
        s["collision_steps"] == 0 and not s["interrupted"],
    )


# ---- per-section claims ----------------------------------------------------------------


def claim_71(r: Result) -> list[Finding]:
    s = r.summary
    det = np.abs(r.log["det_j"])
    q5 = np.rad2deg(np.abs(r.log["follower_q"][:, 4])).min()
    return [
        Finding(
            "7.1",
            "without obstacles the follower converges: final position error < 1 mm, "
            "orientation error < 1 mrad",
            f"{s['final_position_error_m'] * 1e3:.4f} mm, "
            f"{s['final_orientation_error_rad'] * 1e3:.4f} mrad",
            s["final_position_error_m"] < 1e-3 and s["final_orientation_error_rad"] < 1e-3,
        ),
        Finding(
            "7.1",
            "the trajectory passes near singular configurations, visible in det J",
            f"the wrist comes within {q5:.1f} deg of q5 = 0; min |det J| = {det.min():.4f} "
            f"= {det.min() / np.median(det):.2f} x median",
            q5 < 10.0 and det.min() < 0.3 * np.median(det),
        ),
    ]


def claim_72(r: Result) -> list[Finding]:
    s = r.summary
    return [
        no_collision(r),
        Finding(
            r.scenario.name,
            "while the reference is inside a wall, the error projected on the wall's tangent "
            "plane goes to zero (final < 5 mm)",
            f"final projected error {s['final_projected_position_error_m'] * 1e3:.3f} mm "
            f"(final error {s['final_position_error_m'] * 1e3:.0f} mm)",
            s["final_projected_position_error_m"] < 5e-3,
        ),
    ]


def reversals(x: np.ndarray, threshold: float) -> int:
    """Direction changes of a signal that move it by more than ``threshold`` (hysteresis),
    so micro-chatter of the discrete loop does not count as oscillation."""
    count, direction, extreme = 0, 0, x[0] if len(x) else 0.0
    for value in x:
        if direction >= 0 and value > extreme:
            extreme = value
            direction = 1 if direction == 0 and value > x[0] + threshold else direction
        elif direction <= 0 and value < extreme:
            extreme = value
            direction = -1 if direction == 0 and value < x[0] - threshold else direction
        if direction == 1 and value < extreme - threshold:
            count, direction, extreme = count + 1, -1, value
        elif direction == -1 and value > extreme + threshold:
            count, direction, extreme = count + 1, 1, value
    return count


#: Reversal thresholds [m] at which the near-contact oscillation of 7.2 is judged.
THRESHOLDS = (1e-3, 2e-3, 5e-3, 10e-3)


def contact_stretches(c: np.ndarray, reach: float) -> list[tuple[int, int]]:
    """(start, stop) of the contiguous stretches where the clearance ``c`` is within reach."""
    contact = c < reach
    edges = np.flatnonzero(np.diff(np.concatenate([[0], contact.astype(int), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def wall_reversals(r: Result, threshold: float) -> dict[str, float]:
    """Per wall: reversals of the tool's clearance to it by more than ``threshold`` [m], per
    second of contact (the tool within the sensing range of that wall)."""
    log, t = r.log, r.log["t"]
    dt = float(t[1] - t[0])
    est = np.where(np.isfinite(log["estimated_distance"]), log["estimated_distance"], np.inf)
    out = {}
    for j, obstacle in enumerate(r.scene["obstacles"]):
        c = est[:, 0, j]
        stretches = contact_stretches(c, r.scene["rho0"])
        seconds = sum(stop - start for start, stop in stretches) * dt
        if seconds > 0:
            flips = sum(reversals(c[a:b], threshold) for a, b in stretches)
            out[obstacle["name"]] = flips / seconds
    return out


def oscillation(r: Result, threshold: float = 1e-3) -> float:
    """Reversals of the tool's clearance by more than ``threshold`` [m] per second of
    contact, over every wall."""
    log, t = r.log, r.log["t"]
    est = np.where(np.isfinite(log["estimated_distance"]), log["estimated_distance"], np.inf)
    c = est[:, 0].min(axis=1)  # the tool's clearance to the nearest obstacle [m]
    stretches = contact_stretches(c, r.scene["rho0"])
    seconds = sum(stop - start for start, stop in stretches) * float(t[1] - t[0])
    flips = sum(reversals(c[a:b], threshold) for a, b in stretches)
    return flips / seconds if seconds > 0 else 0.0


def force_switches(r: Result) -> float:
    """How often per second the commanded repulsion switches between zero and non-zero."""
    W = np.linalg.norm(r.log["repulsive_force"][:, :3], axis=1)
    on = W > 0.0
    return float(np.count_nonzero(on[1:] != on[:-1])) / float(r.log["t"][-1])


def effort(r: Result, window: float = 0.02) -> tuple[float, float, float]:
    """(RMS torque [N m] and peak |W| [m/s^2], both of 20 ms averages, and the RMS of the
    step-to-step torque change [N m]): the control effort without the discrete loop's
    step-to-step switching."""
    t, tau = r.log["t"], r.log["follower_tau"]
    n = max(1, round(window / float(t[1] - t[0])))
    kernel = np.ones(n) / n
    smooth = np.stack([np.convolve(tau[:, i], kernel, mode="valid") for i in range(tau.shape[1])])
    W = np.linalg.norm(r.log["repulsive_force"][:, :3], axis=1)
    W_smooth = np.convolve(W, kernel, mode="valid")
    change = float(np.sqrt(np.mean(np.diff(tau, axis=0) ** 2)))
    return float(np.sqrt(np.mean(smooth**2))), float(W_smooth.max()), change


@dataclass
class Rates:
    """The 7.2 runs at one control rate: the distance field and (5.4) alone."""

    dt: float
    distance: Result
    ttc: Result


def claim_72_alone(ttc: Result) -> Finding:
    """(5.4) alone, discretized for the step: the discrete 'collides at t = infinity'."""
    s, log = ttc.summary, ttc.log
    c = log["tool_clearance"].min(axis=1)
    touching = np.flatnonzero(c <= 0.0)
    when = f"first at t = {log['t'][touching[0]]:.2f} s" if len(touching) else "never"
    return Finding(
        "7.2 (5.4) alone",
        "the TTC field lets the tool approach a wall it is pushed into with d_dot -> 0; it "
        "collides only at t = infinity (6.6.2)",
        f"closest approach {s['min_clearance_m'] * 1e9:.2g} nm; {s['collision_steps']} steps "
        f"touching ({when}): pushed steadily into a wall, d shrinks by a factor per step and "
        "reaches the scale of the model's errors within seconds",
        s["collision_steps"] == 0,
        required=False,
    )


def claim_72_compare(rates: list[Rates], guarded: Result) -> list[Finding]:
    """Oscillation near contact and control effort, distance field against (5.4), by
    reversal threshold, per wall and at two control rates (docs/reproduction.md)."""
    cells, better = [], []
    for rate in rates:
        for threshold in THRESHOLDS:
            a, b = oscillation(rate.distance, threshold), oscillation(rate.ttc, threshold)
            better.append(b < a)
            cells.append(f"dt {rate.dt * 1e3:g} ms, > {threshold * 1e3:g} mm: {a:.2f} vs {b:.2f}")
    switches = "; ".join(
        f"dt {r.dt * 1e3:g} ms {force_switches(r.distance):.1f} vs {force_switches(r.ttc):.1f}"
        for r in rates
    )
    first = rates[0]
    ea, eb, eg = effort(first.distance), effort(first.ttc), effort(guarded)
    holds, refuted = all(better), not any(better)
    return [
        Finding(
            "7.2",
            "the TTC field is less oscillatory near contact than the distance field ...",
            "reversals of the tool's clearance per second in contact, distance vs (5.4): "
            + "; ".join(cells)
            + f". Force switches per second: {switches}",
            holds,
            required=False,
            depends=not holds and not refuted,
        ),
        Finding(
            "7.2",
            "... but with a larger control gain",
            f"20 ms averages at dt 1 ms, distance vs (5.4) vs escort's guarded TTC: RMS torque "
            f"{ea[0]:.0f} vs {eb[0]:.0f} vs {eg[0]:.0f} N m, peak |W| {ea[1]:.0f} vs "
            f"{eb[1]:.0f} vs {eg[1]:.0f} m/s^2; step-to-step torque change RMS {ea[2]:.1f} vs "
            f"{eb[2]:.1f} vs {eg[2]:.1f} N m",
            eb[0] > ea[0] and eb[1] > ea[1],
            required=False,
        ),
    ]


def wall_table(rates: list[Rates]) -> str:
    """Markdown: reversals per second in contact, per wall, threshold and rate."""
    lines = [
        "| rate | wall | field | " + " | ".join(f"> {t * 1e3:g} mm" for t in THRESHOLDS) + " |",
        "| --- | --- | --- | " + " | ".join("---" for _ in THRESHOLDS) + " |",
    ]
    for rate in rates:
        for field, result in (("distance", rate.distance), ("(5.4)", rate.ttc)):
            per = [wall_reversals(result, t) for t in THRESHOLDS]
            for wall in per[0]:
                values = " | ".join(f"{p.get(wall, 0.0):.2f}" for p in per)
                lines.append(f"| {rate.dt * 1e3:g} ms | {wall} | {field} | {values} |")
    return "\n".join(lines)


def recovery_time(r: Result, ball: int = 0, tolerance: float = 0.01) -> tuple[float, float]:
    """(time the ball passed the tool [s], time after that until |e| stays < tolerance [s])."""
    log = r.log
    t = log["t"]
    ball_z = log["obstacle_position"][:, ball, 2]
    tool_z = log["follower_position"][:, 2]
    radius = float(r.scene["obstacles"][ball]["shape"]["radius"])
    gap = radius + (r.scene.get("ee_radius") or 0.0) + r.scene["rho0"]
    passed = np.flatnonzero(ball_z < tool_z - gap)
    if not len(passed):
        return math.nan, math.nan
    t_pass = t[passed[0]]
    e = np.linalg.norm(log["position_error"], axis=1)
    bad = np.flatnonzero((t >= t_pass) & (e >= tolerance))
    t_ok = (
        t[bad[-1] + 1]
        if len(bad) and bad[-1] + 1 < len(t)
        else (t_pass if not len(bad) else math.inf)
    )
    return float(t_pass), float(t_ok - t_pass)


def claim_73(r: Result) -> list[Finding]:
    t_pass, delay = recovery_time(r)
    e = np.linalg.norm(r.log["position_error"], axis=1)
    peak = float(e[r.log["t"] <= t_pass].max()) if np.isfinite(t_pass) else math.nan
    return [
        no_collision(r),
        Finding(
            "7.3",
            "the follower gets around the ball and recovers: |e| < 1 cm within 1.5 s after "
            "the ball has passed",
            f"pushed up to {peak * 1e3:.0f} mm off the reference; the ball passed at "
            f"t = {t_pass:.2f} s; |e| < 1 cm from {delay:.2f} s later on",
            delay <= 1.5,
        ),
    ]


def claim_74(r: Result) -> list[Finding]:
    names = r.scene["robots"]["follower"]["capsule_names"]
    floor = [o["name"] for o in r.scene["obstacles"]].index("floor")
    joint3 = [names.index("upper_arm"), names.index("forearm")]
    c = r.log["clearance"][:, joint3, floor].min()
    return [
        no_collision(r),
        Finding(
            "7.4",
            "joint 3 stays off the floor (whole-robot avoidance)",
            f"closest approach of the upper arm and forearm to the floor {c * 1e3:.1f} mm",
            c > 0.0,
        ),
    ]


def claim_75(up: Result, down: Result) -> list[Finding]:
    a, b = up.summary["rms_position_error_m"], down.summary["rms_position_error_m"]
    return [
        no_collision(up),
        no_collision(down),
        Finding(
            "7.5",
            "elbow-down tracks markedly worse than elbow-up (ratio of RMS position errors)",
            f"RMS error elbow-up {a * 1e3:.0f} mm, elbow-down {b * 1e3:.0f} mm: ratio {b / a:.2f}",
            b / a > 1.5,
        ),
    ]


def claim_59(task: Result, joint: Result, projected: Result) -> list[Finding]:
    a = task.summary["final_projected_position_error_m"]
    b = joint.summary["final_projected_position_error_m"]
    c = projected.summary["final_projected_position_error_m"]
    return [
        no_collision(task),
        Finding(
            "5.9",
            "task space: the steady state has zero projected error (< 1 mm)",
            f"{a * 1e3:.2e} mm",
            a < 1e-3,
        ),
        Finding(
            "5.9",
            "joint space: it does not (with or without the projected reference of 5.23)",
            f"{b * 1e3:.0f} mm; with the projected reference {c * 1e3:.0f} mm",
            b > 1e-2 and c > 1e-2,
        ),
    ]


def simulate_1d(
    field: RepulsiveField,
    kp: float,
    kd: float,
    gap: float,
    dt: float = 1e-4,
    T: float = 8.0,
    x0: float = -0.5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scalar system of 6.6.2 (wall at x = 0, obstacle x > 0, reference at x = gap),
    integrated by symplectic Euler; a field that uses the closing acceleration gets the PD's
    (the distance d = -x closes at d_ddot = kp (x - gap) + kd v without repulsion)."""
    n = int(T / dt)
    x, v = x0, 0.0
    xs, vs = np.empty(n), np.empty(n)
    for i in range(n):
        closing = np.array(kp * (x - gap) + kd * v) if field.uses_closing else None
        F = float(field(np.array(-x), np.array(-v), None, closing))
        v += dt * (-kp * (x - gap) - kd * v - F)
        x += dt * v
        xs[i], vs[i] = x, v
    return np.arange(1, n + 1) * dt, xs, vs


def claim_662() -> list[Finding]:
    kp, kd, gap = 10.0, 8.0, 0.2
    dist = DistanceField(eta=0.002, rho0=0.3)
    _, x, _ = simulate_1d(dist, kp, kd, gap)
    root = distance_equilibrium(dist, kp, gap)
    ttc = TimeToCollisionField(eta=0.05, t0=0.5, dt=1e-4)  # (5.4) alone, as figure 6.5
    _, xt, vt = simulate_1d(ttc, kp, kd, gap)
    return [
        Finding(
            "6.6.2",
            "the distance field's equilibrium is the root of (6.61) (to 1e-4 m)",
            f"settles {(-x[-1]) * 1e3:.3f} mm from the wall; root {root * 1e3:.3f} mm",
            abs(-x[-1] - root) < 1e-4,
        ),
        Finding(
            "6.6.2 (figure 6.5)",
            "in the scalar system the TTC field approaches without the distance field's "
            "oscillation",
            f"reversals of x(t) by more than 1 mm: distance {reversals(x, 1e-3)}, "
            f"TTC {reversals(xt, 1e-3)}",
            reversals(xt, 1e-3) < reversals(x, 1e-3),
        ),
        Finding(
            "6.6.2",
            "the TTC field approaches the wall with d_dot -> 0, never crossing",
            f"after 8 s: {(-xt[-1]) * 1e3:.3f} mm from the wall at {abs(vt[-1]) * 1e3:.3f} mm/s; "
            f"crossed: {bool(np.any(xt >= 0))}",
            bool(np.all(xt < 0)) and -xt[-1] < 0.01 and abs(vt[-1]) < 1e-3,
        ),
    ]


def claim_67(with_gamma: Result, without: Result, with_acceleration: Result) -> list[Finding]:
    a = with_gamma.summary["rms_projected_position_error_m"]
    b = without.summary["rms_projected_position_error_m"]
    acc = with_acceleration.summary
    return [
        no_collision(with_gamma),
        Finding(
            "6.7",
            "near a swinging, rotating box the feed-forward gamma keeps the error tangent to "
            "it small (RMS projected error, with and without gamma)",
            f"{a * 1e3:.2f} mm with gamma, {b * 1e3:.2f} mm without",
            a < b,
        ),
        Finding(
            "6.4.1",
            "the acceleration term of gamma closes an algebraic loop and is not implementable "
            "as such (estimated from past steps, it feeds the robot's acceleration back)",
            "with it: "
            + (
                f"the run stops at t = {acc['duration_s']:.2f} s ({acc['stop_reason']})"
                if acc["interrupted"]
                else f"RMS projected error {acc['rms_projected_position_error_m'] * 1e3:.2f} mm, "
                f"worse than without gamma at all ({b * 1e3:.2f} mm)"
            ),
            # not implementable: it either drives the run out of control or does worse than
            # leaving gamma out
            bool(acc["interrupted"] or acc["rms_projected_position_error_m"] > b),
        ),
    ]


def variant(name: str, *, dt: float | None = None, ttc_alone: bool = False) -> Result:
    """A thesis scenario with another control step, or with the TTC field's guard off."""
    base = load_scenario(THESIS / f"{name}.toml")
    text = base.source.text
    if dt is not None:
        text = set_scenario_value(text, "dt", dt)
    if ttc_alone:
        text = text.replace('field = "ttc"', 'field = "ttc"\nttc_guard = false', 1)
    return run(load_scenario(base.path, text=text), out_dir=False, quiet=True)


def reproduce(
    out: Path | None, progress: Callable[[str], None] = print, tables: dict | None = None
) -> list[Finding]:
    """Run every thesis scenario at full length and evaluate every claim; ``tables`` gets
    the detailed tables of some claims (markdown, by section)."""
    findings: list[Finding] = []
    tables = {} if tables is None else tables

    def go(name: str, **kw: Any) -> Result:
        progress(f"running {name} ...")
        return load_and_run(name, out, **kw)

    findings += claim_71(go("7.1-no-obstacles"))
    distance, ttc = go("7.2-room-distance"), go("7.2-room-ttc")
    findings += claim_72(distance) + claim_72(ttc)
    rates = []
    for dt in (1e-3, 2.5e-4):
        progress(f"running 7.2 with the distance field and with (5.4) alone at dt = {dt} s ...")
        rates.append(
            Rates(
                dt,
                distance if dt == 1e-3 else variant("7.2-room-distance", dt=dt),
                variant("7.2-room-ttc", dt=dt, ttc_alone=True),
            )
        )
    findings += [claim_72_alone(rates[0].ttc), *claim_72_compare(rates, ttc)]
    tables["7.2"] = wall_table(rates)
    findings += claim_73(go("7.3-moving-ball"))
    findings += claim_74(go("7.4-room-full-robot"))
    findings += claim_75(go("7.5-moving-spheres-elbow-up"), go("7.5-moving-spheres-elbow-down"))
    projected = load_scenario(THESIS / "5.9-elbow-wall-joint-space.toml")
    projected_text = projected.source.text.replace(
        "projected_reference = false", "projected_reference = true"
    )
    progress("running 5.9-elbow-wall-joint-space (projected reference) ...")
    proj = run(load_scenario(projected.path, text=projected_text), out_dir=False, quiet=True)
    findings += claim_59(go("5.9-elbow-wall-task-space"), go("5.9-elbow-wall-joint-space"), proj)
    findings += claim_662()
    gamma_on = go("6.7-elbow-hanging-box")
    base = load_scenario(THESIS / "6.7-elbow-hanging-box.toml")
    progress("running 6.7-elbow-hanging-box without gamma, and with its acceleration term ...")
    off = base.source.text.replace("gamma = true", "gamma = false")
    acc = base.source.text.replace("gamma_acceleration = false", "gamma_acceleration = true")
    findings += claim_67(
        gamma_on,
        run(load_scenario(base.path, text=off), out_dir=False),
        run(load_scenario(base.path, text=acc), out_dir=False),
    )
    return findings


#: What changed the figures since the first reproduction (2026-12-12), and why; each cause
#: was measured by running the scenario with the change switched off.
CHANGES = [
    "## Why figures changed since the first reproduction",
    "",
    "- **Time-to-collision field (issue 17)**: escort's TTC field is discretized implicitly and",
    "  guarded (docs/control.md), so 7.2-room-ttc keeps 10.0 mm instead of 0.9 mm and no longer",
    "  chatters; the oscillation claim is judged at four thresholds and two rates for (5.4)",
    "  alone (table below), and (5.4) alone is measured touching the wall (so the thesis's",
    '  "collides only at t = infinity" is refuted at 1 kHz).',
    "  The scalar system of 6.6.2 now creeps to the wall as d' = -r d does (0.000 mm left after",
    "  8 s instead of 0.045 mm), never crossing it.",
    "- **Singularity-robust inverse by default (issue 12)**: the damping grows below",
    "  sigma_min = 0.05. 7.1 ends with the wrist inside that region (sigma_min = 0.031 at",
    "  t = 20 s), so its final error is 0.105 mm instead of 0.0005 mm (`singular_region = 0`",
    "  gives 0.0005 mm back); still well under the claim's 1 mm.",
    "- **Rated joint speeds and torque limits by default (issue 12)**: 7.5 elbow-down ran its",
    "  joints at up to 2.7 times the KR16's rated speeds; held to them by the joint envelope it",
    "  tracks worse (RMS 482 mm instead of 380 mm) and keeps 32 mm from the spheres instead of",
    "  53 mm. The envelope is the cause, not the torque limits: with the follower's torque",
    "  limits off it tracks at 493 mm; with the envelope off it tracks at 365 mm until joint 5",
    "  leaves its limit at t = 12.2 s and the watchdog stops the run. The claim (elbow-down",
    "  tracks markedly worse) holds more strongly.",
    "- **6.4.1 (the acceleration term of gamma)**: with bounded torques and joint speeds the",
    "  run no longer diverges; the claim is judged on the projected error, which is then",
    "  about four times that of leaving gamma out (116 mm against 30 mm). It held",
    "  unconditionally before; it can now fail.",
    "- 6.7 with gamma (26.7 mm instead of 24.9 mm) and 7.3 (about 97 mm instead of 104 mm",
    "  of clearance) change with the same new defaults; which of them moves each was not",
    "  measured separately.",
    "- **The contact fit (issue 12, `contact_fit`, docs/control.md)**: where the joint",
    "  envelope clips a command whose field pushes, the fit replaces the joint-by-joint clip.",
    "  With `contact_fit = false` 6.7 with gamma measures 26.74 mm again and 7.5 elbow-down",
    "  its earlier run. In 6.7 the unit planar elbow's rated speed (10 rad/s, escort's",
    "  default, not the thesis's) bound in 13 steps only, around gamma's spike at 1.37 s (up",
    "  to 2500 rad/s^2 asked when the contact's projector switches): clipped joint by joint,",
    "  that command accelerated the tool into the box at up to 460 m/s^2; fitted, it keeps",
    "  the field's push, and the RMS projected error with gamma became 32.81 mm, above the",
    "  30.41 mm without. That measures how the spike is cut, not gamma, so the scenario now",
    "  sets `speed_limits = false` (the thesis's arm has no rated speed): 27.44 mm. 7.5",
    "  elbow-down tracks at 503 mm instead of 482 mm and keeps 30.7 mm instead of 32.2 mm;",
    "  6.4.1 (133.6 mm instead of 116.5 mm), 7.3 (97.3 mm of clearance instead of 96.7 mm)",
    "  and the (5.4)-alone oscillation table (0.11 reversals per second above 1 mm at 1 kHz",
    "  instead of 0, the distance field's 0.56) moved with these two changes; which one moves",
    "  each was not measured separately.",
    "",
]


def markdown(findings: list[Finding], seconds: float, tables: dict | None = None) -> str:
    lines = [
        "# Reproduction: what the thesis claims, measured",
        "",
        "Generated by `make reproduce` (`python -m escort.experiments.reproduce`), which runs",
        "every scenario of `escort/scenarios/thesis/` at full length and judges each claim on the",
        "exact (coal) clearance and the logged errors. `tests/experiments/test_thesis_claims.py`",
        "checks the same claims with the same code. A claim marked *refuted* is one of the",
        "thesis's observations that escort's runs do not bear out; `make reproduce` fails only",
        "when a requirement (*no*) does not hold.",
        "",
        f"Machine: {platform.machine()}, Python {platform.python_version()}; "
        f"{seconds:.0f} s for all runs.",
        "",
        "| section | claim | measured | holds |",
        "| --- | --- | --- | --- |",
    ]
    for f in findings:
        cells = [f.section, f.claim, f.measured, f.verdict]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    lines.append("")
    lines += CHANGES
    if tables and "7.2" in tables:
        lines += [
            "## 7.2: oscillation near contact, per wall",
            "",
            "Reversals of the tool's clearance to each wall by more than the threshold, per",
            "second of contact with that wall (the tool within the sensing range), for the",
            "distance field and for the time-to-collision field (5.4) alone, at 1 kHz and 4 kHz.",
            "A verdict of *depends* means the thesis's observation holds at some thresholds or",
            "rates and not at others.",
            "",
            tables["7.2"],
            "",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="keep the run directories here")
    parser.add_argument("--doc", type=Path, default=None, help="write the markdown table here")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    tables: dict[str, str] = {}
    findings = reproduce(args.out, tables=tables)
    seconds = time.perf_counter() - start
    text = markdown(findings, seconds, tables)
    print(text)
    if args.doc is not None:
        args.doc.write_text(text)
    return 0 if all(f.holds or not f.required for f in findings) else 1


if __name__ == "__main__":
    raise SystemExit(main())
