"""The exact clearance judge: the batched judge beside the pair-by-pair one it replaced.

For each scenario (default: the flagship 7.5, whole-robot avoidance of two moving balls, the
room and the leader's links, and the room of 7.2 with the tool sphere's row), runs the
simulation for ``--duration`` seconds, records what the loop hands the judge at every step
(time, follower and leader capsule segments, tool point), then replays those calls through

- the pair-by-pair judge (:class:`PairByPair`, kept here as the baseline: the judge before
  issue 13, one coal transform set per capsule with ``place_capsule`` and one
  ``coal.ComputeDistance`` call per judged pair from Python), and
- :class:`escort.sensing.judge.ClearanceJudge` (one ``pinocchio.computeDistances`` over its
  own geometry model),

in alternating blocks of every recorded call (``--repeat`` blocks each), so that both see
the same machine. Prints microseconds per call (the median over the blocks of wall time
and of thread CPU time, which leaves out a loaded machine's waits), their ratio, the
largest absolute difference between the two over every call and pair (where either is
+inf, both must be), and the load average. Goal (issue 13): <= 10 us per call on the
flagship.

    .venv/bin/python benchmarks/judge_bench.py [--scenario NAME ...] [--duration 3]
        [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import coal
import numpy as np
import pinocchio as pin
from rich.console import Console
from rich.table import Table

from escort.sensing.judge import ClearanceJudge, place_capsule
from escort.sim.loop import Simulation
from escort.sim.scenario import load_scenario

Call = tuple[float, np.ndarray, np.ndarray | None, np.ndarray]


class PairByPair:
    """The judge before issue 13, on the same coal geometries as ``judge``: every capsule
    and moving piece placed from Python, then one ``coal.ComputeDistance`` per judged pair
    with a cleared result, the minimum over an obstacle's pieces."""

    def __init__(self, judge: ClearanceJudge):
        self.caps, self.leader_caps, self.pieces = judge.caps, judge.leader_caps, judge.pieces
        self.tool_row, self.columns, self.skip = judge.tool_row, judge.columns, judge.skip
        self.n_columns = judge.n_columns
        self.cap_tf = [coal.Transform3s() for _ in self.caps]
        self.piece_tf = [coal.Transform3s() for _ in self.pieces]
        self.leader_tf = [coal.Transform3s() for _ in self.leader_caps]
        self.moving = [o.motion.moving for *_, o in self.pieces]
        for i in range(len(self.pieces)):
            if not self.moving[i]:
                self._place_piece(i, 0.0)
        self.fns = [
            [coal.ComputeDistance(cap, g) for _, g, *_ in self.pieces]
            + [coal.ComputeDistance(cap, lc) for lc in self.leader_caps]
            for cap in self.caps
        ]
        self.req = coal.DistanceRequest()
        self.req.enable_signed_distance = True
        self.res = coal.DistanceResult()

    def _place_piece(self, i: int, t: float) -> None:
        _, _, R0, p0, o = self.pieces[i]
        st = o.state(t)
        self.piece_tf[i].setRotation(st.R @ R0)
        self.piece_tf[i].setTranslation(st.R @ p0 + st.x)

    @staticmethod
    def _place(tfs: list[coal.Transform3s], segments: np.ndarray) -> None:
        for tf, (a, b) in zip(tfs, segments.tolist(), strict=True):
            place_capsule(tf, a, b)

    def __call__(
        self,
        t: float,
        segments: np.ndarray,
        leader_segments: np.ndarray | None = None,
        tool_point: np.ndarray | None = None,
    ) -> np.ndarray:
        if self.tool_row and tool_point is not None:
            segments = np.concatenate([segments, np.stack([tool_point, tool_point])[None]])
        self._place(self.cap_tf, segments)
        for i in range(len(self.pieces)):
            if self.moving[i]:
                self._place_piece(i, t)
        if self.leader_caps and leader_segments is not None:
            self._place(self.leader_tf, leader_segments)
        others = self.piece_tf + self.leader_tf
        out = np.full((len(self.caps), self.n_columns), math.inf)
        req, res, cols, skip = self.req, self.res, self.columns, self.skip
        for k, tf in enumerate(self.cap_tf):
            row = out[k]
            for fn, col, other in zip(self.fns[k], cols, others, strict=True):
                if skip and (k, col) in skip:
                    continue
                res.clear()  # coal's GJK shapes keep a penetration result across calls
                d = fn(tf, other, req, res)
                if d < row[col]:
                    row[col] = d
        return out


def record(name: str, duration: float) -> tuple[Simulation, list[Call]]:
    """The simulation of ``name`` and the judge's calls over its first ``duration`` s."""
    sim = Simulation(load_scenario(name).with_overrides(duration=duration))
    calls: list[Call] = []
    for k in range(sim.n_steps):
        step = sim.step(k)
        leader = None if step.leader is None else step.leader.kin.capsules.copy()
        calls.append((step.t, step.kin.capsules.copy(), leader, step.kin.x.copy()))
        sim.advance(step)
    return sim, calls


def per_call_us(judge, calls: list[Call]) -> tuple[float, float]:
    """(wall, thread CPU) microseconds per call over one pass through ``calls``."""
    c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
    for call in calls:
        judge(*call)
    w1, c1 = time.perf_counter_ns(), time.thread_time_ns()
    return (w1 - w0) * 1e-3 / len(calls), (c1 - c0) * 1e-3 / len(calls)


def max_difference(old, new, calls: list[Call]) -> float:
    """The largest |old - new| [m] over every call and pair (+inf where both are +inf)."""
    worst = 0.0
    for call in calls:
        a, b = old(*call), new(*call)
        if not np.array_equal(np.isinf(a), np.isinf(b)):
            return math.inf
        finite = np.isfinite(a)
        if finite.any():
            worst = max(worst, float(np.abs(a[finite] - b[finite]).max()))
    return worst


def measure(name: str, duration: float, repeat: int) -> dict:
    sim, calls = record(name, duration)
    assert sim.avoidance is not None, f"{name} has nothing to judge"
    new = sim.avoidance.judge
    old = PairByPair(new)
    difference = max_difference(old, new, calls)
    times: dict[str, list[tuple[float, float]]] = {"old": [], "new": []}
    for _ in range(repeat):
        times["old"].append(per_call_us(old, calls))
        times["new"].append(per_call_us(new, calls))
    wall = {k: float(np.median([w for w, _ in v])) for k, v in times.items()}
    cpu = {k: float(np.median([c for _, c in v])) for k, v in times.items()}
    # the pairs coal measures at every call: the judged ones but the static
    active = int(np.asarray(new._geometry_data.activeCollisionPairs).sum())
    return {
        "scenario": name,
        "calls": len(calls),
        "judged_pairs": int(new._judged.sum()),
        "pairs_per_call": active,
        "pair_by_pair_us": wall["old"],
        "batched_us": wall["new"],
        "ratio": wall["old"] / wall["new"],
        "pair_by_pair_cpu_us": cpu["old"],
        "batched_cpu_us": cpu["new"],
        "max_abs_difference_m": difference,
        "load_average_1min": os.getloadavg()[0],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", nargs="+", default=["7.5-moving-spheres-elbow-up", "7.2-room-distance"]
    )
    parser.add_argument("--duration", type=float, default=3.0, help="simulated seconds")
    parser.add_argument("--repeat", type=int, default=7, help="timed passes of each judge")
    args = parser.parse_args()
    rows = [measure(name, args.duration, args.repeat) for name in args.scenario]
    table = Table(title=f"clearance judge, us per call ({args.duration:g} s of calls each)")
    table.add_column("quantity")
    for row in rows:
        table.add_column(row["scenario"], justify="right")
    for key in rows[0]:
        if key != "scenario":
            table.add_row(
                key,
                *(
                    f"{row[key]:.3g}" if isinstance(row[key], float) else str(row[key])
                    for row in rows
                ),
            )
    Console().print(table)
    meta = {"python": platform.python_version(), "pinocchio": pin.__version__}
    for row in rows:
        rounded = {k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}
        rounded["max_abs_difference_m"] = row["max_abs_difference_m"]
        print(json.dumps({**meta, **rounded}))


if __name__ == "__main__":
    main()
