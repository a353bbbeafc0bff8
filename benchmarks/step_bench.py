"""Control-step timings: escort's step beside the bare pinocchio calls it needs.

For a scenario (default: 7.1, the follower mirroring a KR16 leader), prints a table and one
JSON object (last line): microseconds per control step (median and p99 over the run; the
step is both robots' kinematics, the leader's PD and acceleration, the objective and the
follower's controller), the microseconds of the bare pinocchio calls one step needs,
measured in the same run, their ratio, and the real-time factor of the whole loop
(plants and logging included). Goals (issue 4): ratio <= 3, real-time factor >= 10.

    .venv/bin/python benchmarks/step_bench.py [--scenario 7.1-no-obstacles] [--duration 5]
"""

from __future__ import annotations

import argparse
import json
import platform
import timeit

import numpy as np
import pinocchio as pin
from rich.console import Console
from rich.table import Table

from escort.cli import resolve_scenario
from escort.sim.runner import Simulation, simulate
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="7.1-no-obstacles")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds")
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    scenario = load_scenario(resolve_scenario(args.scenario)).with_overrides(duration=args.duration)
    result = simulate(scenario)  # the whole loop: plants, logging, summary
    steps_us = result.log["control_step_us"]

    sim = Simulation(scenario)
    parts = [bare_calls(sim.follower, sim.q_f, sim.dq_f, dynamics=True, gravity=False, aba=False)]
    if sim.leader is not None:
        parts.append(
            bare_calls(sim.leader_robot, sim.q_l, sim.dq_l, dynamics=False, gravity=True, aba=True)
        )

    def bare():
        for part in parts:
            part()

    number = 2000
    bare_us = (
        float(np.median(timeit.repeat(bare, number=number, repeat=args.repeat))) / number * 1e6
    )
    results = {
        "control_step_median_us": float(np.median(steps_us)),
        "control_step_p99_us": float(np.percentile(steps_us, 99)),
        "bare_pinocchio_per_step_us": bare_us,
        "ratio_step_to_bare": float(np.median(steps_us)) / bare_us,
        "real_time_factor": result.summary["real_time_factor"],
        "simulated_s": result.summary["duration_s"],
    }
    table = Table(title=f"control step: {scenario.name} ({args.duration:g} s simulated)")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for key, value in results.items():
        table.add_row(key, f"{value:.2f}")
    Console().print(table)
    meta = {
        "scenario": scenario.name,
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
    }
    print(json.dumps({**meta, **{k: round(v, 3) for k, v in results.items()}}))


if __name__ == "__main__":
    main()
