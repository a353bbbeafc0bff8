"""The control step with each avoidance law, interleaved step by step in one process.

One simulation per law (default: the flagship with ``field`` and ``cbf_qp``), advanced in
lockstep: step k of every law is timed before step k + 1 of any, so every law sees the
same machine (a shared machine's load shifts all of them alike). Prints, per law, the
median and p99 of the step's wall time and of its thread CPU time (the CPU time leaves out
the waits of a loaded machine), and the share of steps whose QP was solved.

    .venv/bin/python benchmarks/law_bench.py [--scenario NAME] [--duration 5]
        [--method field cbf_qp velocity_damper]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from escort.experiments.compare import with_method
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="7.5-moving-spheres-elbow-up")
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--method", nargs="+", default=["field", "cbf_qp"])
    args = parser.parse_args()
    base = load_scenario(args.scenario).with_overrides(duration=args.duration)
    sims = {}
    for method in args.method:
        variant = with_method(base, method)
        if isinstance(variant, str):
            raise SystemExit(f"{args.scenario} with {method}: {variant}")
        sims[method] = Simulation(variant)
    n = min(sim.n_steps for sim in sims.values())
    wall = {m: np.empty(n) for m in sims}
    cpu = {m: np.empty(n) for m in sims}
    solved = dict.fromkeys(sims, 0)
    for k in range(n):
        for method, sim in sims.items():
            c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
            step = sim.step(k)
            w1, c1 = time.perf_counter_ns(), time.thread_time_ns()
            wall[method][k], cpu[method][k] = (w1 - w0) * 1e-3, (c1 - c0) * 1e-3
            if step.barrier is not None and step.barrier.status == 1:
                solved[method] += 1
            sim.advance(step)
    table = Table(title=f"{args.scenario}, {n} steps, laws interleaved step by step")
    for column in ("law", "wall median", "wall p99", "CPU median", "CPU p99", "QP solved"):
        table.add_column(column, justify="left" if column == "law" else "right")
    for method in sims:
        row = {
            "scenario": args.scenario,
            "method": method,
            "wall_median_us": float(np.median(wall[method])),
            "wall_p99_us": float(np.percentile(wall[method], 99)),
            "cpu_median_us": float(np.median(cpu[method])),
            "cpu_p99_us": float(np.percentile(cpu[method], 99)),
            "qp_solved_share": solved[method] / n,
        }
        table.add_row(
            method,
            *(f"{row[k]:.0f} µs" for k in ("wall_median_us", "wall_p99_us")),
            *(f"{row[k]:.0f} µs" for k in ("cpu_median_us", "cpu_p99_us")),
            f"{100 * row['qp_solved_share']:.0f} %",
        )
        print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}))
    Console().print(table)


if __name__ == "__main__":
    main()
