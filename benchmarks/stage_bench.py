"""Where a control step's time goes: microseconds per step in each stage of the loop.

Runs a scenario through ``escort.sim.runner.simulate`` (the whole loop: step, judge, plants,
summary, log) with each stage's method wrapped in a ``perf_counter`` timer, and prints one
row per stage: the mean time per control step, and its share of the step or of the loop.
Nested stages are indented under the stage that calls them (their time is part of it). A
wrapper costs about 0.2 us per call, so the rows add up to a little more than the step.

    .venv/bin/python benchmarks/stage_bench.py [--scenario NAME] [--duration 3]
        [--method field|cbf_qp|velocity_damper]

Prints a table and one JSON object: {"scenario", "compiled", "steps", "stages": [{"stage",
"depth", "us_per_step"}, ...], "step_us", "loop_us"}. ``ESCORT_COMPILED=0`` measures the
reference path.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from collections.abc import Callable
from typing import Any

from rich.console import Console
from rich.table import Table

from escort import compiled
from escort.control.avoidance import Avoidance
from escort.control.cbf_qp import CbfQpController
from escort.control.follower import TaskSpaceController
from escort.experiments.compare import with_method
from escort.robots.model import Robot
from escort.sensing.coal_pairs import CoalPairs
from escort.sensing.environment import EstimatorSensor
from escort.sensing.judge import ClearanceJudge
from escort.sensing.world import World
from escort.sim.loop import Simulation
from escort.sim.plant import Plant
from escort.sim.runner import simulate
from escort.sim.scenario import load_scenario
from escort.sim.summary import RunStats

#: (class, method, label, depth): depth 1 is part of the step, 2 part of the stage above it;
#: depth 0 is the loop outside the step.
STAGES: list[tuple[type, str, str, int]] = [
    (Simulation, "step", "control step", 0),
    (Simulation, "_leader_step", "leader: snapshot, PD, ABA, objective", 1),
    (Robot, "evaluate", "robot snapshots (the leader's also in the row above)", 1),
    (World, "sense", "sensing (World.sense)", 1),
    (EstimatorSensor, "measure", "environment estimator", 2),
    (CoalPairs, "measure", "leader links and self pairs", 2),
    (Avoidance, "compute", "avoidance mapping (fields, projection)", 1),
    (CbfQpController, "filter", "barrier QP filter (cbf_qp)", 1),
    (TaskSpaceController, "command", "follower law (task space)", 1),
    (ClearanceJudge, "__call__", "exact clearance judge", 0),
    (Plant, "step", "plants (RK4)", 0),
    (RunStats, "add", "run summary", 0),
]


def _timed(
    fn: Callable[..., Any], totals: dict[str, float], calls: dict[str, int], label: str
) -> Callable[..., Any]:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[label] = totals.get(label, 0.0) + time.perf_counter() - t0
            calls[label] = calls.get(label, 0) + 1

    return wrapper


def measure(name: str, duration: float, method: str = "field") -> dict:
    scenario = with_method(load_scenario(name), method)
    if isinstance(scenario, str):
        raise SystemExit(f"{name}: {scenario}")
    scenario = scenario.with_overrides(duration=duration)
    simulate(scenario.with_overrides(duration=0.02))  # compile or load the kernels first
    totals: dict[str, float] = {}
    calls: dict[str, int] = {}
    originals = []
    for cls, method_name, label, _ in STAGES:
        fn = cls.__dict__.get(method_name)
        if fn is None:
            continue
        originals.append((cls, method_name, fn))
        setattr(cls, method_name, _timed(fn, totals, calls, label))
    try:
        t0 = time.perf_counter()
        simulate(scenario)
        loop = time.perf_counter() - t0
    finally:
        for cls, method_name, fn in originals:
            setattr(cls, method_name, fn)
    steps = calls["control step"]
    stages = [
        {
            "stage": label,
            "depth": depth,
            "us_per_step": totals[label] / steps * 1e6,
            "calls_per_step": calls[label] / steps,
        }
        for _, _, label, depth in STAGES
        if label in totals
    ]
    return {
        "scenario": name if method == "field" else f"{name} ({method})",
        "compiled": compiled.active(),
        "steps": steps,
        "stages": stages,
        "step_us": totals.get("control step", 0.0) / steps * 1e6,
        "loop_us": loop / steps * 1e6,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="7.5-moving-spheres-elbow-up")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated seconds")
    parser.add_argument("--method", default="field")
    args = parser.parse_args()
    row = measure(args.scenario, args.duration, args.method)
    path = "compiled" if row["compiled"] else "reference"
    table = Table(title=f"{row['scenario']}, {row['steps']} steps, {path} path")
    table.add_column("stage")
    table.add_column("µs per step", justify="right")
    for stage in row["stages"]:
        table.add_row("  " * stage["depth"] + stage["stage"], f"{stage['us_per_step']:.1f}")
    table.add_row("whole loop (step, judge, plants, summary, log)", f"{row['loop_us']:.1f}")
    Console().print(table)
    print(json.dumps(row))


if __name__ == "__main__":
    main()
