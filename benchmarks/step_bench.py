"""Control-step timings: escort's step beside the floor of the calls it needs.

For each scenario (default: 7.1, the follower mirroring a KR16 leader, and the flagship 7.5,
whole-robot avoidance of the room, two balls and the leader's links), prints a table and one
JSON object per scenario: microseconds per control step (median and p99 over the run; the
step is both robots' kinematics, the leader's PD and acceleration, the objective, the
distances and the follower's controller with its avoidance terms), the floor measured in
the same run -- the bare pinocchio calls one step needs plus, with obstacles, one coal
distance query per (follower capsule, obstacle or leader capsule or self) pair -- their
ratio, and the real-time factor of the whole loop (plants, exact clearance judge and
logging included), after a short run in the same process that loads the compiled kernels.
Goals: 7.1 ratio <= 3 and real-time factor >= 10; flagship median <= 150 us, p99 <= 300 us,
ratio <= 3, real-time factor >= 5 (issue 13). ``ESCORT_COMPILED=0`` measures the reference
path.

    .venv/bin/python benchmarks/step_bench.py [--scenario NAME ...] [--duration 5]
        [--method field cbf_qp]   (each scenario with each avoidance law, in turn)
"""

from __future__ import annotations

import argparse
import json
import platform
import timeit

import coal
import numpy as np
import pinocchio as pin
from rich.console import Console
from rich.table import Table

from escort.experiments.compare import with_method
from escort.sim.loop import Simulation
from escort.sim.runner import simulate
from escort.sim.scenario import load_scenario

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def bare_calls(robot, q, dq, *, dynamics: bool, gravity: bool, aba: bool):
    """The pinocchio calls (and data reads) one robot's part of a control step is made of."""
    m, d, ee, zero = robot.model, robot.data, robot.ee_frame, np.zeros(robot.nq)
    joints = [int(j) for j in robot.capsule_joints]

    def calls():
        out = []
        if dynamics:
            out.append(pin.crba(m, d, q))
            out.append(pin.nonLinearEffects(m, d, q, dq))
        if gravity:
            out.append(pin.computeGeneralizedGravity(m, d, q))
        pin.forwardKinematics(m, d, q, dq, zero)
        pin.computeJointJacobians(m, d)
        out.append(pin.updateFramePlacement(m, d, ee).homogeneous)
        out.append(pin.getFrameJacobian(m, d, ee, LWA))
        out.append(pin.getFrameClassicalAcceleration(m, d, ee, LWA).vector)
        out.extend(d.oMi[j].homogeneous for j in joints)
        out.append(d.J.copy())
        if aba:
            out.append(pin.aba(m, d, q, dq, zero))
        return out

    return calls


def coal_queries(sim: Simulation):
    """One coal distance query per pair the step measures (the distance part of the floor)."""
    world = sim.world
    if world is None:
        return None, 0
    caps = [coal.Capsule(float(r), 0.5) for r in sim.follower.capsule_radii]
    others = [geom for _, geom, *_ in sim.avoidance.judge.pieces]
    if world.Kl:
        others += [coal.Capsule(float(r), 0.5) for r in sim.leader.robot.capsule_radii]
    pairs = [(c, o) for c in caps for o in others]
    if world.links is not None:
        pairs += [(caps[a], caps[b]) for a, b in world.links.self_pairs]
    fns = [(coal.ComputeDistance(a, b), coal.Transform3s(), coal.Transform3s()) for a, b in pairs]
    req, res = coal.DistanceRequest(), coal.DistanceResult()

    def queries():
        for fn, ta, tb in fns:
            fn(ta, tb, req, res)

    # coal's ComputeDistance keeps raw pointers to the geometries: keep them alive
    queries.geometries = (caps, others)
    return queries, len(pairs)


def measure(name: str, duration: float, repeat: int, method: str = "field") -> dict:
    scenario = with_method(load_scenario(name), method)
    if isinstance(scenario, str):
        raise SystemExit(f"{name}: {scenario}")
    scenario = scenario.with_overrides(duration=duration)
    # the compiled kernels are loaded from their on-disk cache (or compiled) at their first
    # call in a process: a short run first, so that the figures are the loop's steady state
    # (performance_report.py measures that one-off cost as the cold start)
    simulate(scenario.with_overrides(duration=0.02))
    result = simulate(scenario)  # the whole loop: plants, judge, logging, summary
    steps_us = result.log["control_step_us"]

    sim = Simulation(scenario)
    parts = [bare_calls(sim.follower, sim.q_f, sim.dq_f, dynamics=True, gravity=False, aba=False)]
    if sim.leader is not None:
        parts.append(
            bare_calls(sim.leader.robot, sim.q_l, sim.dq_l, dynamics=False, gravity=True, aba=True)
        )
    queries, n_pairs = coal_queries(sim)
    if queries is not None:
        parts.append(queries)

    def bare():
        for part in parts:
            part()

    number = 1000
    floor_us = float(np.median(timeit.repeat(bare, number=number, repeat=repeat))) / number * 1e6
    return {
        "scenario": scenario.name if method == "field" else f"{scenario.name} ({method})",
        "pairs": n_pairs,
        "control_step_median_us": float(np.median(steps_us)),
        "control_step_p99_us": float(np.percentile(steps_us, 99)),
        "floor_per_step_us": floor_us,
        "ratio_step_to_floor": float(np.median(steps_us)) / floor_us,
        "real_time_factor": result.summary["real_time_factor"],
        "simulated_s": result.summary["duration_s"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", nargs="+", default=["7.1-no-obstacles", "7.5-moving-spheres-elbow-up"]
    )
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds")
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument(
        "--method",
        nargs="+",
        default=["field"],
        help="avoidance laws (escort compare's: field, cbf_qp, velocity_damper)",
    )
    args = parser.parse_args()
    rows = [
        measure(name, args.duration, args.repeat, method)
        for name in args.scenario
        for method in args.method
    ]
    table = Table(title=f"control step ({args.duration:g} s simulated each)")
    table.add_column("quantity")
    for row in rows:
        table.add_column(row["scenario"], justify="right")
    for key in rows[0]:
        if key != "scenario":
            table.add_row(key, *(f"{row[key]:.2f}" for row in rows))
    Console().print(table)
    meta = {"python": platform.python_version(), "pinocchio": pin.__version__}
    for row in rows:
        rounded = {k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}
        print(json.dumps({**meta, **rounded}))


if __name__ == "__main__":
    main()
