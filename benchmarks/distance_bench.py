"""Distance timings and accuracy: the estimator beside coal called from Python, same run.

For P = 1, 10, 84 (7 capsules x 12 obstacles) and 200 (10 x 20) robot-capsule/obstacle
pairs on a moving scene (half-spaces, spheres, boxes, ellipsoids, cylinders and leader
capsules, most of them moving, each coming within rho0 of the sweeping robot without touching
it), prints a table (stderr) and one JSON object (stdout):
microseconds per estimator update as the control loop calls it (``checked=False``: median,
p90), microseconds for the same queries through coal (:class:`escort.geometry.ExactDistance`,
one coal call per pair) interleaved in the same loop, their ratio, the accuracy of the
estimator against coal at 1 kHz on the P = 84 scene (error quantiles over the pairs within
rho0 that coal finds clear), and what the public, input-checking path adds to an update (two
more estimators over the same steps after that loop, so as not to disturb its timings, one
checked and one not, alternating: the median of the paired differences).
Two extra rows: the thesis's descent for every shape (``closed_form=False``) and the
control-step scene of the controller issue (5 capsules x (5 walls/floor + 3 spheres + 5
leader capsules)).
Goal: estimator update for 84 pairs no dearer than the 84 coal queries (ratio <= 1) with
p99 error <= 1 mm at 1 kHz.

    .venv/bin/python benchmarks/distance_bench.py [--steps 2000] [--quick]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import numpy as np

from escort.geometry import (
    Box,
    Capsule,
    Circular,
    Cylinder,
    DistanceEstimator,
    Ellipsoid,
    ExactDistance,
    HalfSpace,
    Linear,
    LinkMotion,
    Obstacle,
    Oscillating,
    Sphere,
    Static,
)
from escort.spatial import exp_so3, pose_matrix

DT = 1e-3
RHO0 = 0.3


class LeaderLink:
    """A leader link swinging about a base: its capsule is carried by a LinkMotion that the
    benchmark sets every step, as the simulator would."""

    def __init__(self, base, phase):
        self.base, self.phase = np.asarray(base, float), phase
        self.motion = LinkMotion()
        self.set(0.0)

    def set(self, t):
        w = 1.2
        ang = 0.6 * np.sin(w * t + self.phase)
        rate = 0.6 * w * np.cos(w * t + self.phase)
        R = exp_so3([0.0, ang, 0.0])
        self.motion.set_state(pose_matrix(R, self.base), np.array([0, 0, 0, 0, rate, 0.0]))


def _candidate(kind, i, rng):
    """One random obstacle of a kind (and its LeaderLink for capsules), near the robot."""
    c = np.array([rng.uniform(-0.6, 1.1), rng.uniform(-0.8, 0.8), rng.uniform(0.1, 1.3)])
    R = exp_so3(rng.normal(size=3))
    if kind == "halfspace":
        n_ = rng.normal(size=3)
        n_[2] = abs(n_[2]) if rng.random() < 0.3 else n_[2] * 0.2
        n_ /= np.linalg.norm(n_)
        # a wall through a point beyond the robot's reach, facing it
        return Obstacle(HalfSpace(n_, float(n_ @ (np.array([0.3, 0, 0.6]) - 0.8 * n_))),
                        Static(), name=f"wall{i}"), None  # fmt: skip
    if kind == "capsule":
        link = LeaderLink(c, phase=i)
        return Obstacle(Capsule([0, 0, 0], [0, 0, 0.35], 0.06), link.motion, f"leader{i}"), link
    shape = {
        "sphere": lambda: Sphere([0, 0, 0], rng.uniform(0.05, 0.12)),
        "box": lambda: Box([0, 0, 0], rng.uniform(0.04, 0.15, 3)),
        "ellipsoid": lambda: Ellipsoid([0, 0, 0], rng.uniform(0.05, 0.15, 3)),
        "cylinder": lambda: Cylinder([0, 0, 0], rng.uniform(0.04, 0.1), 0.15),
    }[kind]()
    motion = [
        lambda: Circular(c, 0.15, 1.0 + 0.3 * i, [0.3, 0.2, 1.0], phase=i, rotation=R),
        lambda: Oscillating(c, rng.uniform(-0.2, 0.2, 3), 0.5, phase=i, rotation=R),
        lambda: Linear(c, rng.uniform(-0.05, 0.05, 3), R, rng.uniform(-0.5, 0.5, 3)),
    ][i % 3]()
    return Obstacle(shape, motion, f"{kind}{i}"), None


def _obstacles(n, rng, K, steps):
    """n obstacles cycling through the kinds, most of them moving, each one coming within
    rho0 of the robot during the run but never touching it (a controller keeps clearance):
    rejection sampling against coal along the run."""
    kinds = ["halfspace", "sphere", "box", "ellipsoid", "capsule", "sphere", "halfspace",
             "ellipsoid", "box", "cylinder", "capsule", "halfspace"]  # fmt: skip
    robot, radii = _robot(K)
    times = np.linspace(0.0, steps * DT, 60)
    obs, links = [], []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        for _ in range(400):
            ob, link = _candidate(kind, i, rng)
            ex = ExactDistance([ob])
            d = []
            for t in times:
                if link is not None:
                    link.set(t)
                d.append(ex.distances(t, robot(t)[0], radii).distance.min())
            if 0.02 < min(d) < 0.8 * RHO0:
                break
        obs.append(ob)
        if link is not None:
            links.append(link)
    return obs, links


def _control_step_obstacles():
    obs = [Obstacle(HalfSpace([0, 0, 1], 0.0), name="floor")]
    for n_, d in ([1, 0, 0], -0.9), ([-1, 0, 0], -1.4), ([0, 1, 0], -0.9), ([0, -1, 0], -0.9):
        obs.append(Obstacle(HalfSpace(n_, d)))
    for i in range(3):
        obs.append(Obstacle(Sphere([0, 0, 0], 0.08), Circular([0.5, 0.0, 0.7], 0.25, 1.0 + i,
                                                                phase=2 * i)))  # fmt: skip
    links = [LeaderLink([0.9, -0.3 + 0.15 * i, 0.2 + 0.15 * i], phase=i) for i in range(5)]
    obs += [Obstacle(Capsule([0, 0, 0], [0, 0, 0.3], 0.05), lk.motion) for lk in links]
    return obs, links


def _robot(K):
    """K capsules of a chain sweeping through the workspace (endpoints and velocities)."""
    base = np.linspace(0.0, 1.0, K + 1)

    def at(t):
        s = base[:, None]
        pts = np.concatenate([0.2 + 0.5 * s * np.cos(0.8 * t + 2 * s),
                              0.4 * np.sin(0.6 * t + 3 * s), 0.15 + 0.9 * s], axis=1)  # fmt: skip
        vel = np.concatenate([-0.4 * s * np.sin(0.8 * t + 2 * s),
                              0.24 * np.cos(0.6 * t + 3 * s), 0 * s], axis=1)  # fmt: skip
        return np.stack([pts[:-1], pts[1:]], 1), np.stack([vel[:-1], vel[1:]], 1)

    return at, np.full(K, 0.05)


def run_case(K, obstacles, links, steps, *, accuracy=False, closed_form=True):
    robot, radii = _robot(K)
    est = DistanceEstimator(obstacles, K, radii, sensing_range=RHO0, closed_form=closed_form)
    exact = ExactDistance(obstacles, sensing_range=RHO0)  # the benchmark scenes are coal primitives
    t_est, t_coal, errs = [], [], []
    for i in range(steps):
        t = i * DT
        for lk in links:
            lk.set(t)
        seg, vel = robot(t)
        t0 = time.perf_counter_ns()
        c = est.update(t, seg, vel, dt=DT, checked=False)  # as escort.sim calls it
        t1 = time.perf_counter_ns()
        ex = exact.distances(t, seg, radii)
        t2 = time.perf_counter_ns()
        t_coal.append((t2 - t1) * 1e-3)
        if accuracy and t >= 0.05:
            ok = (ex.distance > 1e-4) & (ex.distance <= RHO0)
            errs.append(np.abs(c.distance - ex.distance)[ok])
        t_est.append((t1 - t0) * 1e-3)
    pair = [DistanceEstimator(obstacles, K, radii, sensing_range=RHO0, closed_form=closed_form)
            for _ in range(2)]  # fmt: skip
    t_pair = np.zeros((steps, 2))  # [unchecked, checked] [us]
    for i in range(steps):
        t = i * DT
        for lk in links:
            lk.set(t)
        seg, vel = robot(t)
        for j in (0, 1) if i % 2 else (1, 0):
            t0 = time.perf_counter_ns()
            pair[j].update(t, seg, vel, dt=DT, checked=bool(j))
            t_pair[i, j] = (time.perf_counter_ns() - t0) * 1e-3
    skip = min(50, steps // 4)
    te, tc = np.array(t_est[skip:]), np.array(t_coal[skip:])
    out = {
        "pairs": K * len(obstacles),
        "K": K,
        "M": len(obstacles),
        "estimator_us_median": float(np.median(te)),
        "estimator_us_p90": float(np.quantile(te, 0.9)),
        "checks_us_median": float(np.median(t_pair[skip:, 1] - t_pair[skip:, 0])),
    }
    if len(tc):
        out.update(coal_us_median=float(np.median(tc)), coal_us_p90=float(np.quantile(tc, 0.9)),
                   ratio=float(np.median(te) / np.median(tc)))  # fmt: skip
    if accuracy and errs:
        e = np.concatenate(errs)
        out["accuracy_m"] = {"pairs_sampled": int(e.size), "p50": float(np.quantile(e, 0.5)),
                             "p99": float(np.quantile(e, 0.99)), "max": float(e.max())}  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="control steps per case (1 kHz)")
    parser.add_argument("--quick", action="store_true", help="300 steps per case")
    args = parser.parse_args()
    steps = 300 if args.quick else args.steps
    rng = np.random.default_rng(20100614)
    results = {"python": platform.python_version(), "numpy": np.__version__,
               "machine": platform.machine(), "steps": steps, "rows": []}  # fmt: skip
    for K, M in ((1, 1), (1, 10), (7, 12), (10, 20)):
        obs, links = _obstacles(M, np.random.default_rng(rng.integers(1 << 31)), K, steps)
        row = run_case(K, obs, links, steps, accuracy=(K, M) == (7, 12))
        row["case"] = f"{K}x{M}"
        results["rows"].append(row)
    obs, links = _obstacles(12, np.random.default_rng(7), 7, steps)
    row = run_case(7, obs, links, steps, accuracy=True, closed_form=False)
    row["case"] = "7x12 descent only"
    results["rows"].append(row)
    obs, links = _control_step_obstacles()
    row = run_case(5, obs, links, steps)
    row["case"] = "5x13 control step"
    results["rows"].append(row)

    lines = [f"{'case':>18} {'pairs':>5} {'estimator us':>13} {'checks us':>10} {'coal us':>9} "
             f"{'ratio':>6} {'p99 err [m]':>12}"]  # fmt: skip
    for r in results["rows"]:
        acc = r.get("accuracy_m", {}).get("p99")
        lines.append(f"{r['case']:>18} {r['pairs']:>5} {r['estimator_us_median']:>13.1f} "
                     f"{r['checks_us_median']:>+10.1f} "
                     f"{r.get('coal_us_median', float('nan')):>9.1f} "
                     f"{r.get('ratio', float('nan')):>6.2f} "
                     f"{'' if acc is None else f'{acc:.2e}':>12}")  # fmt: skip
    print("\n".join(lines), file=sys.stderr)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
