"""The thesis's chapter 7 layout (figures 7.1, 7.4-7.7, 7.9, 7.12, 7.13): key values of a
run stacked on one time axis.

One position and one orientation component (the reference's largest motion) of the
reference, leader and follower; the error norms |e| (5.11), the projected error (6.11) and
the orientation error; the minimum clearance with the rho0 band; det J (3.37). A panel
whose data the log lacks is left out.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from escort.viz.data import RunData
from escort.viz.figures.tracking import (
    RPY_NAMES,
    draw_trio,
    largest_motion,
    position_dims,
    positions,
    rpy_angles,
)

# (the figure modules import the same plotting helpers: import lists, not repeated code)
from escort.viz.plotting import (
    AXES,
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

__all__ = ["fig_overview"]


def _position(ax: Axes, run: RunData) -> None:
    c = largest_motion(run.log["reference_position"][:, : position_dims(run)])
    draw_trio(ax, run, "{}_position", c, positions(run))
    ax.set_ylabel(f"{AXES[c]} [m]")
    legend(ax, ncols=3, loc="upper right")


def _orientation(ax: Axes, run: RunData) -> None:
    angles = rpy_angles(run)
    c = largest_motion(angles("reference_quaternion"))
    draw_trio(ax, run, "{}_quaternion", c, angles)
    ax.set_ylabel(f"{RPY_NAMES[c]} [rad]")


def _errors(ax: Axes, run: RunData) -> None:
    t = run.t
    e = np.linalg.norm(run.log["position_error"], axis=1) * 1e3
    plot(ax, t, e, color=COLORS["follower"], label="|e|")
    if run.has("projected_position_error"):
        ep = np.linalg.norm(run.log["projected_position_error"], axis=1) * 1e3
        plot(ax, t, ep, color=COLORS["projected"], label="projected")
    ax.set_ylabel("|e| [mm]")
    ax.set_ylim(bottom=0)
    if run.has("orientation_error_angle") and not run.planar:
        tw = ax.twinx()
        plot(
            tw,
            t,
            run.log["orientation_error_angle"],
            ":",
            color=COLORS["orientation"],
            label="orientation",
        )
        finish_twin(ax, tw, "angle [rad]", loc="upper right", ncols=3)
    else:
        legend(ax, loc="upper right", ncols=2)


def _clearance(ax: Axes, run: RunData) -> None:
    overall = run.min_clearance()
    plot(ax, run.t, overall, color="k", lw=1.1, label="min clearance")
    if run.rho0:
        ax.axhspan(0.0, run.rho0, color=COLORS["band"], alpha=0.18, lw=0)
        ax.set_ylim(min(float(overall.min()) * 1.1, -0.05 * run.rho0), 3 * run.rho0)
    ax.axhline(0.0, color=COLORS["collision"], lw=0.8)
    shade(ax, run.t, overall <= 0, COLORS["collision"], 0.3)
    ax.set_ylabel("clearance [m]")


def _det_j(ax: Axes, run: RunData) -> None:
    plot(ax, run.t, run.log["det_j"], color=COLORS["follower"])
    ax.axhline(0.0, color=COLORS["limit"], lw=0.8)
    ax.set_ylabel(f"det J [{'m^2' if run.planar else 'm^3'}]")


#: The panels, top to bottom: (whether the run has its data, how to draw it).
_PANELS: tuple[tuple[Callable[[RunData], bool], Callable[[Axes, RunData], None]], ...] = (
    (lambda run: True, _position),
    (
        lambda run: not run.planar and run.has("reference_quaternion", "follower_quaternion"),
        _orientation,
    ),
    (lambda run: run.has("position_error"), _errors),
    (lambda run: run.has_avoidance, _clearance),
    (lambda run: run.has("det_j"), _det_j),
)


def fig_overview(run: RunData) -> Figure | None:
    """The thesis's chapter 7 layout: one position and orientation component, errors,
    clearance and det J stacked on one time axis."""
    if not run.has("follower_position", "reference_position"):
        return None
    panels = [draw for applies, draw in _PANELS if applies(run)]
    fig = new_figure(7.6, 1.45 * len(panels) + 0.7)
    axs = stacked_axes(fig, len(panels))
    for ax, draw in zip(axs, panels, strict=True):
        draw(ax, run)
        time_axis(ax, run.t)
    axs[0].set_title(f"{run.name}: key values")
    axs[-1].set_xlabel("time [s]")
    return finished(fig)
