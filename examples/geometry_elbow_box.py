"""Figure 4.8: a planar elbow moving near a rotated box, with the shortest distances that
the steepest-descent system computes on-line drawn as lines.

    .venv/bin/python examples/geometry_elbow_box.py [--out runs/geometry] [--seconds 4]

The box is the R-function Z1 of the squared slabs (4.27)-(4.28); the estimator runs the
thesis's descent (``closed_form=False``: no closed form for the box) once per 1 kHz step,
warm-started, and the figure overlays snapshots of the arm and its distance lines. The arm is
escort's planar elbow (chapter 4); its links are segments, so the distances are those of
(4.9). Also writes the distances against time, with coal's exact values for comparison.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from escort.geometry import Box, DistanceEstimator, ExactDistance


def arm_segments(q, l1=1.0, l2=1.0):
    """The two links of a planar elbow at joint angles q, (2, 2, 3), z = 0."""
    o1 = np.array([l1 * np.cos(q[0]), l1 * np.sin(q[0]), 0.0])
    o2 = o1 + np.array([l2 * np.cos(q[0] + q[1]), l2 * np.sin(q[0] + q[1]), 0.0])
    return np.array([[np.zeros(3), o1], [o1, o2]])


def robot_segments():
    """escort's planar elbow if the robot layer is there, else the same chain by hand."""
    try:
        from escort.robots import planar_elbow

        robot = planar_elbow()
        return lambda q: robot.capsules(q)
    except Exception:
        return arm_segments


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/geometry"))
    parser.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    box = Box([1.67, 1.70], [0.35, 0.2], 0.63, form="squared")  # (4.27)-(4.28)
    segments = robot_segments()
    est = DistanceEstimator([box], 2, 0.0, rho0=10.0, closed_form=False)
    exact = ExactDistance([box])
    dt, steps = 1e-3, int(args.seconds / 1e-3)
    ts, d_est, d_ex, snaps = [], [], [], []
    for i in range(steps):
        t = i * dt
        q = np.array([0.3 + 0.5 * np.sin(0.8 * t), 0.9 + 0.6 * np.sin(1.3 * t + 0.4)])
        seg = segments(q)
        c = est.update(t, seg, dt=dt)
        ts.append(t)
        d_est.append(c.distance[:, 0])
        d_ex.append(exact.distances(t, seg, 0.0).distance[:, 0])
        if i % (steps // 8) == 0:
            snaps.append((seg, c.robot_point[:, 0], c.obstacle_point[:, 0]))

    fig, ax = plt.subplots(figsize=(5.5, 5))
    X, Y = np.meshgrid(np.linspace(-0.5, 2.5, 301), np.linspace(-0.5, 2.5, 301))
    ax.contourf(X, Y, box.value(np.stack([X, Y], -1)) < 0, levels=[0.5, 1.5], colors=["0.7"])
    for k, (seg, p_rob, p_obs) in enumerate(snaps):
        shade = min(0.2 + 0.8 * k / max(len(snaps) - 1, 1), 1.0)
        for s in seg:
            ax.plot(s[:, 0], s[:, 1], "-o", color=(0.1, 0.3, shade), lw=2, ms=3)
        for a, b in zip(p_rob, p_obs, strict=True):
            ax.plot([a[0], b[0]], [a[1], b[1]], "r-", lw=1)
    ax.set(aspect="equal", xlim=(-0.5, 2.5), ylim=(-0.5, 2.5), xlabel="x [m]", ylabel="y [m]",
           title="Figure 4.8: elbow near a box, distances on-line")  # fmt: skip
    fig.savefig(args.out / "fig4_8_elbow_box.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    d_est, d_ex = np.array(d_est), np.array(d_ex)
    fig, ax = plt.subplots(figsize=(6, 3))
    for k in range(2):
        ax.plot(ts, d_ex[:, k], "k-", lw=3, alpha=0.3, label="coal" if k == 0 else None)
        ax.plot(ts, d_est[:, k], lw=1, label=f"estimator, link {k + 1}")
    ax.set(xlabel="t [s]", ylabel="distance [m]")
    ax.legend()
    fig.savefig(args.out / "fig4_8_distances.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    err = np.abs(d_est - d_ex)[np.array(ts) >= 0.05]
    print(f"wrote 2 figures to {args.out}; max |estimator - coal| after 50 ms: {err.max():.2e} m")


if __name__ == "__main__":
    main()
