"""The barrier QP's solver, measured: qpsolvers' dense backends on the QPs escort solves.

Runs scenarios with ``[avoidance] method = "cbf_qp"`` (default: the flagship 7.5 and the
room of 7.2), keeps every QP the law handed to its solver, then solves each again with every
installed backend through qpsolvers (cold, and warm-started from the previous problem's
solution where the backend uses it) and with DAQP's own binding (no qpsolvers layer).
Prints microseconds per solve (median, p99) and the largest difference of each backend's
solution from DAQP's. docs/performance.md records a run.

    .venv/bin/python benchmarks/qp_bench.py [--scenario NAME ...] [--duration 4] [--limit 400]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import time

import numpy as np
import qpsolvers
from rich.console import Console
from rich.table import Table

from escort.experiments.compare import with_method
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario


def captured_problems(name: str, duration: float, limit: int) -> list:
    """The QPs (copies) the barrier law solved in the first ``duration`` seconds."""
    scenario = with_method(load_scenario(name), "cbf_qp").with_overrides(duration=duration)
    sim = Simulation(scenario)
    law = sim.avoidance.filter
    problems = []
    solve = law._solve

    def keep(problem):
        if len(problems) < limit:
            problems.append(problem._replace(**{k: getattr(problem, k).copy() for k in "PqGh"}))
        return solve(problem)

    law._solve = keep
    for k in range(sim.n_steps):
        step = sim.step(k)
        sim.advance(step)
    return problems


def time_backend(problems, solver: str, warm: bool) -> tuple[np.ndarray, list]:
    """Microseconds per solve through qpsolvers, and the solutions."""
    times, solutions, previous = [], [], None
    for p in problems:
        problem = qpsolvers.Problem(p.P, p.q, p.G, p.h, lb=p.lb)
        initvals = None
        if warm and previous is not None and len(previous) == len(p.q):
            initvals = previous
        tic = time.perf_counter()
        solution = qpsolvers.solve_problem(problem, solver, initvals=initvals)
        times.append((time.perf_counter() - tic) * 1e6)
        solutions.append(solution.x if solution.found else None)
        previous = solution.x
    return np.array(times), solutions


def time_daqp_direct(problems) -> tuple[np.ndarray, list]:
    """Microseconds per solve with DAQP's own binding (the qpsolvers layer's cost is the
    difference)."""
    import daqp

    times, solutions = [], []
    for p in problems:
        m = len(p.q)
        bupper = np.concatenate([np.full(m, 1e30), p.h])
        blower = np.concatenate([np.maximum(p.lb, -1e30), np.full(len(p.h), -1e30)])
        sense = np.zeros(len(bupper), dtype=ctypes.c_int)
        tic = time.perf_counter()
        x, _, flag, _ = daqp.solve(p.P, p.q, p.G, bupper, blower, sense)
        times.append((time.perf_counter() - tic) * 1e6)
        solutions.append(x if flag > 0 else None)
    return np.array(times), solutions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", nargs="+", default=["7.5-moving-spheres-elbow-up", "7.2-room-distance"]
    )
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--limit", type=int, default=400, help="QPs kept per scenario")
    args = parser.parse_args()
    problems = []
    for name in args.scenario:
        problems += captured_problems(name, args.duration, args.limit)
    sizes = np.array([len(p.q) for p in problems])
    rows = {}
    reference = None
    candidates = [("daqp", False), ("daqp", True), ("proxqp", False), ("proxqp", True)]
    candidates += [("quadprog", False)]
    for solver, warm in candidates:
        if solver not in qpsolvers.available_solvers:
            continue
        times, solutions = time_backend(problems, solver, warm)
        if reference is None:
            reference = solutions
        rows[f"qpsolvers {solver}{' warm' if warm else ''}"] = (times, solutions)
    if "daqp" in qpsolvers.available_solvers:
        rows["daqp binding (no qpsolvers)"] = time_daqp_direct(problems)
    table = Table(title=f"{len(problems)} barrier QPs, {sizes.min()}-{sizes.max()} variables")
    for column in ("backend", "median us", "p99 us", "failed", "max |x - x_daqp|"):
        table.add_column(column, justify="left" if column == "backend" else "right")
    out = []
    for label, (times, solutions) in rows.items():
        failed = sum(s is None for s in solutions)
        diffs = [
            float(np.abs(s - r).max())
            for s, r in zip(solutions, reference, strict=True)
            if s is not None and r is not None
        ]
        worst = max(diffs) if diffs else float("nan")
        median, p99 = float(np.median(times)), float(np.percentile(times, 99))
        table.add_row(label, f"{median:.1f}", f"{p99:.1f}", str(failed), f"{worst:.1e}")
        out.append({"backend": label, "median_us": median, "p99_us": p99, "failed": failed})
    Console().print(table)
    for row in out:
        print(json.dumps({k: round(v, 2) if isinstance(v, float) else v for k, v in row.items()}))


if __name__ == "__main__":
    main()
