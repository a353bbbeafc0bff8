"""Obstacle avoidance over time: the follower's clearance and the repulsion it feels.

The clearance is the exact surface distance (coal) between the follower's capsules and
each obstacle and leader capsule, independent of the controller's own estimate
(``estimated_distance``, the closest-point estimator of chapter 4); the repulsion is the
field of (5.1)/(5.4) mapped to the end effector by (5.33).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from escort.viz.data import RunData
from escort.viz.palette import SeriesStyle
from escort.viz.plotting import (
    COLORS,
    envelope,
    finish_twin,
    finished,
    new_figure,
    obstacle_style,
    plot,
    shade,
    stacked_axes,
    time_axis,
)

__all__ = ["clearance_groups", "fig_clearance", "fig_repulsive_force"]


def clearance_groups(run: RunData) -> list[tuple[str, np.ndarray, SeriesStyle]]:
    """(label, min over follower capsules and group members, style) of exact clearance per
    group: one group per obstacle (its :func:`~escort.viz.palette.obstacle_style`), one for
    all the leader's capsules (the leader's colour)."""
    c = run.judged_clearance()  # (T, B, P), +inf where the distance cannot change
    names = run.pair_names()
    M = len(run.obstacles)
    per_pair = c.min(axis=1)  # (T, P)
    groups = [
        (names[j], per_pair[:, j], obstacle_style(j))
        for j in range(min(M, per_pair.shape[1]))
        if np.isfinite(per_pair[:, j]).any()
    ]
    if per_pair.shape[1] > M:
        leader = SeriesStyle(COLORS["leader"], "-")
        groups.append(("leader (all capsules)", per_pair[:, M:].min(axis=1), leader))
    return groups


def fig_clearance(run: RunData) -> Figure | None:
    """Exact clearance of the follower to each obstacle with the rho0 band and contacts."""
    if not run.has_avoidance:
        return None
    t = run.t
    fig = new_figure(8.4, 3.6)
    ax = fig.add_subplot()
    rho0 = run.rho0
    groups = clearance_groups(run)
    lo = min(float(np.min(g)) for _, g, _ in groups)
    for label, g, style in groups:
        plot(ax, t, g, style.linestyle, color=style.color, label=label, lw=1.2)
    overall = run.min_clearance()
    if run.has("estimated_distance"):
        # NaN marks a pair beyond the sensing range: the minimum over the others (a gap
        # only where no pair was in range)
        d = run.log["estimated_distance"]
        est = np.where(np.isnan(d), np.inf, d).min(axis=(1, 2))
        est = np.where(np.isfinite(est), est, np.nan)
        label = "estimated minimum (controller)"
        plot(ax, t, est, ":", color=COLORS["estimate"], lw=1.0, label=label)
    if rho0:
        ax.axhspan(
            0.0,
            rho0,
            color=COLORS["band"],
            alpha=0.18,
            lw=0,
            label=f"influence zone rho0 = {rho0:g} m",
        )
    ax.axhline(0.0, color=COLORS["collision"], lw=0.9)
    shade(ax, t, overall <= 0.0, COLORS["collision"], 0.3, label="contact (clearance <= 0)")
    top = 3.0 * rho0 if rho0 else float(np.percentile(overall, 95)) * 1.5 + 0.1
    ax.set_ylim(min(lo * 1.1, -0.02 * top), top)
    ax.set_ylabel("clearance [m]")
    ax.set_xlabel("time [s]")
    ax.set_title("Clearance of the follower (exact, min over its capsules)")
    time_axis(ax, t)
    fig.legend(loc="outside right upper")
    return finished(fig)


def fig_repulsive_force(run: RunData) -> Figure | None:
    """Magnitude of the repulsion mapped to the end effector (5.33)."""
    if not run.has("repulsive_force"):
        return None
    t = run.t
    W = run.log["repulsive_force"]
    fig = new_figure(7.6, 3.9 if not run.planar else 2.8)
    n = 1 if run.planar else 2
    axs = stacked_axes(fig, n)
    plot(
        axs[0],
        t,
        np.linalg.norm(W[:, :3], axis=1),
        color=COLORS["repulsion"],
        label="|W_p| (position)",
    )
    axs[0].set_ylabel("|W_p| [m/s^2]")
    axs[0].set_title("Repulsion mapped to the end effector (5.33)")
    if n == 2:
        plot(
            axs[1],
            t,
            np.linalg.norm(W[:, 3:], axis=1),
            color=COLORS["secondary"],
            label="|W_o| (orientation)",
        )
        axs[1].set_ylabel("|W_o| [rad/s^2]")
    if run.has("active_contacts"):
        tw = axs[0].twinx()
        tt, ac = envelope(t, run.log["active_contacts"].astype(float))
        tw.step(
            tt, ac, where="post", color=COLORS["limit"], lw=0.8, alpha=0.7, label="active contacts"
        )
        finish_twin(axs[0], tw, "active pairs [-]", loc="upper right", ncols=2)
    for ax in axs:
        ax.set_ylim(bottom=0)
        time_axis(ax, t)
    axs[-1].set_xlabel("time [s]")
    return finished(fig)
