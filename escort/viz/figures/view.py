"""What the camera saw (issue 14): its line-of-sight clearance over time beside the
follower's collision clearance, the occlusions, and how far the camera left its nominal
viewpoint to see (docs/clear-view.md).

The line-of-sight clearance is the exact distance (coal) from each target's sight segment
to the nearest obstacle, leader capsule or follower capsule (``line_of_sight_clearance``,
the bodies left out by rule excluded), negative where the segment passes through one; the
collision clearance the judge's headline minimum (``clearance``).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from escort.viz.data import RunData
from escort.viz.plotting import (
    COLORS,
    finish_twin,
    finished,
    legend,
    new_figure,
    plot,
    shade,
    stacked_axes,
    time_axis,
)

__all__ = ["fig_line_of_sight", "line_of_sight_caption"]


def fig_line_of_sight(run: RunData) -> Figure | None:
    """Line-of-sight clearance per target and collision clearance; below, the distance from
    the camera to its nominal viewpoint and the line-of-sight push."""
    if not run.has("line_of_sight_clearance", "line_of_sight_clear"):
        return None
    t = run.t
    los = run.line_of_sight_clearance()  # (T, Nt)
    blocked = np.logical_not(np.asarray(run.log["line_of_sight_clear"]).all(axis=1))
    fig = new_figure(8.4, 5.2)
    axs = stacked_axes(fig, 2)
    ax = axs[0]
    Nt = los.shape[1]
    styles = ("-", "--", "-.", ":")
    for i in range(Nt):
        label = "line of sight" if Nt == 1 else f"line of sight, target {i}"
        y = np.where(np.isfinite(los[:, i]), los[:, i], np.nan)
        plot(ax, t, y, styles[i % 4], color=COLORS["sight_clear"], lw=1.3, label=label)
    if run.has_avoidance:
        plot(ax, t, run.min_clearance(), "--", color=COLORS["follower"], lw=1.1,
             label="collision clearance (follower)")  # fmt: skip
    ax.axhline(0.0, color=COLORS["sight_blocked"], lw=0.9)
    shade(ax, t, blocked, COLORS["sight_blocked"], 0.25, label="line of sight blocked")
    finite = los[np.isfinite(los)]
    lo = float(finite.min()) if len(finite) else 0.0
    hi = float(np.percentile(finite, 95)) if len(finite) else 1.0
    ax.set_ylim(min(1.1 * lo, -0.02), max(0.5, 1.2 * hi))
    ax.set_ylabel("clearance [m]")
    ax.set_title("The camera's line of sight to the leader's tool (exact, coal)")
    legend(ax, loc="upper right", ncols=2)
    ax2 = axs[1]
    if run.has("camera_position", "reference_camera_position"):
        error = np.linalg.norm(
            run.log["camera_position"] - run.log["reference_camera_position"], axis=1
        )
        plot(ax2, t, 1e3 * error, color=COLORS["viewpoint"], lw=1.2,
             label="|c - c_nominal| (camera off its nominal viewpoint)")  # fmt: skip
    ax2.set_ylabel("viewpoint error [mm]")
    ax2.set_ylim(bottom=0)
    if run.has("line_of_sight_push"):
        tw = ax2.twinx()
        push = np.linalg.norm(run.log["line_of_sight_push"][:, :3], axis=1)
        plot(tw, t, push, color=COLORS["repulsion"], lw=0.9, label="|W_s,p| line-of-sight push")
        finish_twin(ax2, tw, "push [m/s^2]", loc="upper right", ncols=2)
    else:
        legend(ax2, loc="upper right")
    for a in axs:
        time_axis(a, t)
    axs[-1].set_xlabel("time [s]")
    return finished(fig)


def line_of_sight_caption(run: RunData) -> str:
    """The caption, with the run's clear-view fraction and longest occlusion."""
    s = run.summary
    numbers = ""
    if "clear_view_fraction" in s:
        numbers = (
            f" Clear view {100 * float(s['clear_view_fraction']):.2f} % of the run, longest "
            f"occlusion {float(s['longest_occlusion_s']):.3f} s."
        )
    term = (
        " The line-of-sight term was on."
        if run.has("line_of_sight_push")
        else " The line-of-sight term was off (the camera only measured)."
    )
    return (
        "Exact distance from the camera's sight segment to the nearest obstacle, leader "
        "capsule or follower capsule (negative: the line passes through it; shaded: "
        "blocked), beside the follower's collision clearance; below, how far the camera "
        "was from its nominal viewpoint." + term + numbers
    )
