"""Cost growth: the flagship step with N extra obstacles, half far beyond the sensing range.

Issue 13's goal: with 1, 10, 50, 100 and 200 extra obstacles (spheres and boxes, half of
them far beyond rho0) the control step grows at most linearly, and an obstacle far beyond
rho0 costs at most 0.2 us per step (a broad phase).

The scenario is the flagship, ``7.5-moving-spheres-elbow-up``, with N extra
``[[obstacles]]`` appended to its text (``load_scenario(path, text=...)``), half spheres and
half boxes:

- *far*: 4 to 8 m from the middle of the workspace, half static and half moving slowly
  (oscillating, circular, linear, 1 to 10 cm/s);
- *near*: static, placed around the workspace so that their surfaces stay 0.5 to 1.5 m
  from every capsule of both robots over the run (the robots' capsules are recorded by a
  run without them), so never within the sensing range (0.25 m): the trajectory is that
  of the flagship, whatever N, and only the cost of measuring them changes.

Every configuration is a :class:`~escort.sim.loop.Simulation` (``Simulation.step`` is the
timed control step of ``escort run``, ``control_step_us`` in its log), and all of them are
advanced in lockstep: step k of every configuration is timed before step k + 1 of any, so a
shared machine's load shifts them alike. Configurations: N = 0, 1, 10, 50, 100, 200 mixed
(N/2 far, N/2 near), and far only and near only for the two largest N, each with the broad
phase on and, where escort has the option (``[avoidance.estimator] broad_phase``), off. The
marginal cost per far and per near obstacle: the least-squares fit of the median step to
``a + b_far n_far + b_near n_near`` over the configurations with N >= 1 of one setting, and
the difference between the two largest far-only (near-only) configurations; the first far
obstacle's cost (N = 1 against N = 0) apart.

Prints a table (rich) and JSON lines; ``--figure PATH`` writes the step time against N.

    .venv/bin/python benchmarks/growth_bench.py [--duration 2] [--counts 0 1 10 50 100 200]
        [--figure docs/performance-growth.png] [--broad-phase on off]
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import platform
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from escort.geometry import DistanceEstimator
from escort.sim.loop import Simulation
from escort.sim.scenario import find_scenario, load_scenario

FLAGSHIP = "7.5-moving-spheres-elbow-up"
#: the middle of the flagship's workspace (between the two robots) [m]
CENTRE = np.array([0.65, 0.4, 0.9])
HAS_SWITCH = "broad_phase" in inspect.signature(DistanceEstimator.__init__).parameters


def _segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(P,) [m] the distance of each point (P, 3) to the nearest of the segments (S, 2, 3)."""
    a, b = segments[:, 0], segments[:, 1]
    u = b - a
    uu = np.maximum(np.sum(u * u, -1), 1e-300)
    s = np.clip(np.einsum("psi,si->ps", points[:, None, :] - a[None], u) / uu, 0.0, 1.0)
    closest = a[None] + s[..., None] * u[None]
    return np.sqrt(np.sum((points[:, None, :] - closest) ** 2, -1)).min(axis=1)


def robot_sweep(text: str, duration: float) -> tuple[np.ndarray, float]:
    """The capsule axes (S, 2, 3) of both robots every 10 ms of the flagship run, and the
    largest capsule radius [m]."""
    sim = Simulation(load_scenario(find_scenario(FLAGSHIP), text=text))
    n = round(duration / sim.dt)
    segments = []
    for k in range(n):
        step = sim.step(k)
        if k % 10 == 0:
            segments.append(step.kin.capsules)
            if step.leader is not None:
                segments.append(step.leader.kin.capsules)
        sim.advance(step)
    radius = float(sim.follower.capsule_radii.max())
    if sim.leader is not None:
        radius = max(radius, float(sim.leader.robot.capsule_radii.max()))
    return np.concatenate(segments), radius


def _shape(kind: str, size: float, rng: np.random.Generator) -> tuple[str, float]:
    """A sphere or box table (its TOML) and its bounding radius [m]."""
    if kind == "sphere":
        return f'{{ kind = "sphere", radius = {size:.4f} }}', size
    h = size * rng.uniform(0.6, 1.0, 3)
    rot = rng.uniform(-180.0, 180.0)
    half = ", ".join(f"{x:.4f}" for x in h)
    return (
        f'{{ kind = "box", half_extents = [{half}], rotation_deg = {rot:.2f} }}',
        float(np.linalg.norm(h)),
    )


def _far_motion(i: int, position: np.ndarray, rng: np.random.Generator) -> str:
    p = ", ".join(f"{x:.4f}" for x in position)
    kind = i % 4
    if kind in (0, 2):  # half of the far ones are static
        return f'{{ kind = "static", position = [{p}] }}'
    if i % 8 == 1:  # slow oscillation: 2 pi f |A| <= 6 cm/s
        a = ", ".join(f"{x:.3f}" for x in rng.uniform(-0.3, 0.3, 3))
        return f'{{ kind = "oscillating", center = [{p}], amplitude = [{a}], frequency = 0.05 }}'
    if i % 16 == 3:  # slow drift, 1-3 cm/s
        v = ", ".join(f"{x:.4f}" for x in rng.uniform(-0.02, 0.02, 3))
        return f'{{ kind = "linear", position = [{p}], velocity = [{v}] }}'
    return (  # a slow circle, 0.2 m at 0.3 rad/s: 6 cm/s
        f'{{ kind = "circular", center = [{p}], radius = 0.2, angular_speed = 0.3, '
        f"phase = {rng.uniform(0, 6.28):.3f} }}"
    )


def extra_obstacles(
    n_far: int, n_near: int, sweep: np.ndarray, radius: float, seed: int = 13
) -> str:
    """``[[obstacles]]`` tables: ``n_far`` far ones and ``n_near`` near ones (module
    docstring), alternately spheres and boxes, the same for the same counts and seed."""
    rng = np.random.default_rng(seed)
    blocks = []
    for i in range(n_far):
        kind = "sphere" if i % 2 == 0 else "box"
        direction = rng.normal(size=3)
        direction[2] = abs(direction[2]) * 0.3
        direction /= np.linalg.norm(direction)
        position = CENTRE + rng.uniform(4.0, 8.0) * direction
        shape, _ = _shape(kind, rng.uniform(0.05, 0.2), rng)
        blocks.append(
            f'[[obstacles]]\nname = "far {kind} {i}"\nshape = {shape}\n'
            f"motion = {_far_motion(i, position, rng)}\n"
        )
    placed = 0
    while placed < n_near:
        kind = "sphere" if placed % 2 == 0 else "box"
        shape, bound = _shape(kind, rng.uniform(0.05, 0.15), rng)
        c = rng.uniform([-1.5, -1.5, 0.1], [3.0, 3.0, 2.6], size=(64, 3))
        gap = _segment_distance(c, sweep) - radius - bound
        ok = np.nonzero((gap >= 0.5) & (gap <= 1.5))[0]
        if not len(ok):
            continue
        p = ", ".join(f"{x:.4f}" for x in c[ok[0]])
        blocks.append(
            f'[[obstacles]]\nname = "near {kind} {placed}"\nshape = {shape}\n'
            f'motion = {{ kind = "static", position = [{p}] }}\n'
        )
        placed += 1
    return "\n".join(blocks)


def scenario_text(base: str, extra: str, broad_phase: bool | None) -> str:
    """The flagship's text with the extra obstacles (and the broad-phase switch) appended."""
    text = base.rstrip() + "\n\n" + extra
    if broad_phase is not None:
        text += f"\n[avoidance.estimator]\nbroad_phase = {str(broad_phase).lower()}\n"
    return text


def _fit(rows: list[dict]) -> tuple[float, float, float]:
    """Least squares: median = a + b_far n_far + b_near n_near -> (a, b_far, b_near) [us],
    over the configurations with extra obstacles (N = 0 is the step without a broad phase
    at work: its fixed cost shows as the first obstacle's, reported apart)."""
    rows = [r for r in rows if r["extra"] > 0]
    X = np.array([[1.0, r["far"], r["near"]] for r in rows])
    y = np.array([r["median_us"] for r in rows])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(coef[0]), float(coef[1]), float(coef[2])


def configurations(counts: list[int]) -> list[tuple[int, int]]:
    """(far, near) counts: N mixed (odd N: one more far), and far-only and near-only at the
    two largest N."""
    configs = [(n - n // 2, n // 2) for n in counts]
    for n in sorted(set(counts))[-2:]:
        if n > 1:
            configs += [(n, 0), (0, n)]
    return list(dict.fromkeys(configs))


def lockstep(sims: dict[tuple, Simulation]) -> list[dict]:
    """Every simulation stepped in lockstep (module docstring): one row per configuration."""
    n = min(sim.n_steps for sim in sims.values())
    wall = {key: np.empty(n) for key in sims}
    cpu = {key: np.empty(n) for key in sims}
    keys = list(sims)
    for k in range(n):
        for key in keys:
            sim = sims[key]
            c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
            step = sim.step(k)
            w1, c1 = time.perf_counter_ns(), time.thread_time_ns()
            wall[key][k], cpu[key][k] = (w1 - w0) * 1e-3, (c1 - c0) * 1e-3
            sim.advance(step)
        keys.reverse()  # alternate the order, so no configuration always runs first
    return [
        {
            "broad_phase": setting,
            "extra": far + near,
            "far": far,
            "near": near,
            "steps": n,
            "median_us": float(np.median(w)),
            "p99_us": float(np.percentile(w, 99)),
            "cpu_median_us": float(np.median(cpu[(setting, far, near)])),
        }
        for (setting, far, near), w in wall.items()
    ]


def report(rows: list[dict], settings: list[str], meta: dict) -> None:
    """The table and fit (rich) and their JSON lines."""
    n = rows[0]["steps"]
    table = Table(title=f"{FLAGSHIP} + N obstacles, {n} steps in lockstep")
    for column in ("broad phase", "N", "far", "near", "median", "p99", "CPU median"):
        table.add_column(column, justify="right")
    for r in rows:
        table.add_row(
            r["broad_phase"],
            str(r["extra"]),
            str(r["far"]),
            str(r["near"]),
            f"{r['median_us']:.1f} µs",
            f"{r['p99_us']:.0f} µs",
            f"{r['cpu_median_us']:.1f} µs",
        )
        rounded = {k: round(v, 2) if isinstance(v, float) else v for k, v in r.items()}
        print(json.dumps({**meta, **rounded}))
    Console().print(table)
    fit_table = Table(title="marginal cost per obstacle [µs per step]")
    columns = (
        "broad phase",
        "base (fit)",
        "per far (fit)",
        "per near (fit)",
        "per far (difference)",
        "per near (difference)",
        "first far obstacle",
    )
    for column in columns:
        fit_table.add_column(column, justify="right")
    for setting in settings:
        mine = [r for r in rows if r["broad_phase"] == setting]
        a, b_far, b_near = _fit(mine)
        by_n = {(r["far"], r["near"]): r["median_us"] for r in mine}
        first = by_n.get((1, 0), np.nan) - by_n.get((0, 0), np.nan)
        far_only = sorted(n for n, m in by_n if m == 0 and n > 1)[-2:]
        near_only = sorted(m for n, m in by_n if n == 0 and m > 1)[-2:]
        d_far = d_near = float("nan")
        if len(far_only) == 2:  # between the two largest far-only configurations
            lo, hi = far_only
            d_far = (by_n[(hi, 0)] - by_n[(lo, 0)]) / (hi - lo)
        if len(near_only) == 2:
            lo, hi = near_only
            d_near = (by_n[(0, hi)] - by_n[(0, lo)]) / (hi - lo)
        fit_table.add_row(
            setting,
            *(f"{v:.1f}" for v in (a,)),
            *(f"{v:.3f}" for v in (b_far, b_near, d_far, d_near)),
            f"{first:.1f}",
        )
        fit = {
            "broad_phase": setting,
            "fit_base_us": round(a, 2),
            "per_far_obstacle_us": round(b_far, 3),
            "per_near_obstacle_us": round(b_near, 3),
            "per_far_obstacle_difference_us": round(d_far, 3),
            "per_near_obstacle_difference_us": round(d_near, 3),
            "first_far_obstacle_us": round(first, 2),
        }
        print(json.dumps({**meta, **fit}))
    Console().print(fit_table)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds")
    parser.add_argument("--counts", type=int, nargs="+", default=[0, 1, 10, 50, 100, 200])
    parser.add_argument(
        "--broad-phase",
        nargs="+",
        choices=["on", "off"],
        default=["on", "off"] if HAS_SWITCH else ["on"],
        help="with and/or without the broad phase ([avoidance.estimator] broad_phase)",
    )
    parser.add_argument("--figure", default=None, help="write the step time against N here")
    parser.add_argument("--label", default="", help="a note for the JSON lines (e.g. 'main')")
    args = parser.parse_args()
    if not HAS_SWITCH:  # an escort from before the broad phase (main's, for the baseline)
        if args.broad_phase != ["on"]:
            raise SystemExit("this escort has no broad_phase option: use --broad-phase on")
        args.broad_phase = ["none"]
    path = find_scenario(FLAGSHIP)
    base = path.read_text()
    longer = args.duration + 0.1
    sweep, radius = robot_sweep(base.replace("duration = 20.0", f"duration = {longer}"), longer)
    base = base.replace("duration = 20.0", f"duration = {args.duration}")
    sims: dict[tuple, Simulation] = {}
    for setting in args.broad_phase:
        switch = None if setting == "none" else setting == "on"
        for far, near in configurations(args.counts):
            text = scenario_text(base, extra_obstacles(far, near, sweep, radius), switch)
            sims[(setting, far, near)] = Simulation(load_scenario(path, text=text))
    load_before = os.getloadavg()[0]
    rows = lockstep(sims)
    meta = {
        "label": args.label,
        "python": platform.python_version(),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    report(rows, args.broad_phase, meta)
    if args.figure:
        _figure(rows, args.figure, rows[0]["steps"])


def _figure(rows: list[dict], path: str, steps: int) -> None:
    """Median (left) and p99 (right) step time against N, one line per setting; the
    far-only and near-only configurations as separate markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.0))
    colours = {"off": "tab:red", "none": "tab:red", "on": "tab:blue"}
    names = {"off": "broad phase off", "none": "main (no broad phase)", "on": "broad phase on"}
    for setting in dict.fromkeys(r["broad_phase"] for r in rows):
        mine = [r for r in rows if r["broad_phase"] == setting]
        mixed = sorted(
            (r for r in mine if r["far"] - r["near"] in (0, 1)), key=lambda r: r["extra"]
        )
        colour = colours.get(setting, "k")
        for ax, key in zip(axes, ("median_us", "p99_us"), strict=True):
            x = [r["extra"] for r in mixed]
            ax.plot(
                x, [r[key] for r in mixed], "o-", color=colour, label=f"{names[setting]}, mixed"
            )
            for which, marker in (("far", "^"), ("near", "v")):
                only = [r for r in mine if r[which] == r["extra"] and r["extra"] > 1]
                ax.plot(
                    [r["extra"] for r in only],
                    [r[key] for r in only],
                    marker,
                    color=colour,
                    alpha=0.7,
                    label=f"{names[setting]}, {which} only",
                )
    for ax, title in zip(axes, ("median", "p99"), strict=True):
        ax.set_xlabel("extra obstacles N (mixed: half far, half near)")
        ax.set_ylabel(f"control step, {title} [µs]")
        ax.set_ylim(bottom=0.0)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{FLAGSHIP}: step cost growth ({steps} steps in lockstep)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(json.dumps({"figure": path}))


if __name__ == "__main__":
    main()
