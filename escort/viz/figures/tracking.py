"""How well the follower tracks its reference: tool position, orientation and the errors.

The reference x_d, R_d (6.2) is drawn black dashed, the leader's tool blue, the follower's
orange (:data:`escort.viz.palette.COLORS`); orientations as the roll-pitch-yaw angles of
(3.44)-(3.45); the errors are |e| = |x - x_d| (5.11), the projected error |S(n) e| (6.11),
the geodesic angle of R^T R_d and |Phi_e| (5.13).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from escort.viz.data import RunData, rpy
from escort.viz.plotting import (
    AXES,
    COLORS,
    finished,
    legend,
    new_figure,
    plot,
    shade,
    stacked_axes,
    time_axis,
)

__all__ = ["RPY_NAMES", "fig_errors", "fig_orientation", "fig_position"]

#: Names of the roll-pitch-yaw angles of (3.44), in the order of :func:`escort.viz.data.rpy`.
RPY_NAMES = ("phi (z)", "theta (y)", "psi (x)")

Series = Callable[[str], np.ndarray]


def position_dims(run: RunData) -> int:
    """The position components a run moves in: 2 for planar runs, else 3."""
    return 2 if run.planar else 3


def positions(run: RunData) -> Series:
    """The log's positions by key (``reference_position`` ...)."""
    return lambda key: run.log[key]


def rpy_angles(run: RunData) -> Series:
    """Roll-pitch-yaw (T, 3) [rad] of a logged quaternion by key, computed once per run."""
    return lambda key: run.cached(f"rpy:{key}", lambda: rpy(run.log[key]))


def largest_motion(values: np.ndarray) -> int:
    """The component with the largest range: the one a single thesis-style plot shows."""
    return int(np.argmax(np.ptp(values, axis=0))) if len(values) else 0


def draw_trio(ax: Axes, run: RunData, key_format: str, component: int, series: Series) -> None:
    """One component of the reference, leader and follower series (keys ``key_format``)."""
    for role, style in (("reference", "--"), ("leader", "-"), ("follower", "-")):
        key = key_format.format(role)
        if key in run.log:
            plot(
                ax,
                run.t,
                series(key)[:, component],
                style,
                color=COLORS[role],
                label=role,
                lw=1.1 if role == "reference" else 1.3,
            )


def _trio_figure(
    run: RunData,
    key_format: str,
    series: Series,
    rows: Sequence[tuple[int, str]],
    title: str,
) -> Figure:
    """Stacked panels of the reference, leader and follower: one (component, y label) each."""
    fig = new_figure(7.6, 1.9 * len(rows) + 0.6)
    axs = stacked_axes(fig, len(rows))
    for ax, (component, ylabel) in zip(axs, rows, strict=True):
        draw_trio(ax, run, key_format, component, series)
        ax.set_ylabel(ylabel)
        time_axis(ax, run.t)
    axs[0].set_title(title)
    legend(axs[0], ncols=3, loc="upper right")
    axs[-1].set_xlabel("time [s]")
    return finished(fig)


def fig_position(run: RunData) -> Figure | None:
    """Reference, leader and follower tool positions, every component."""
    if not run.has("follower_position"):
        return None
    rows = [(i, f"{AXES[i]} [m]") for i in range(position_dims(run))]
    return _trio_figure(
        run,
        "{}_position",
        positions(run),
        rows,
        "Tool position: reference, leader and follower",
    )


def fig_orientation(run: RunData) -> Figure | None:
    """Roll-pitch-yaw of the reference, leader and follower tools."""
    if not run.has("follower_quaternion"):
        return None
    rows = [(c, f"{RPY_NAMES[c]} [rad]") for c in ([2] if run.planar else [0, 1, 2])]
    return _trio_figure(
        run,
        "{}_quaternion",
        rpy_angles(run),
        rows,
        "Tool orientation (roll-pitch-yaw, eq. 3.45)",
    )


def error_scale(ax: Axes, values: np.ndarray) -> None:
    """Log scale when an error spans more than two decades (a converging run), else 0-based."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    top = float(v.max()) if v.size else 0.0
    late = float(np.median(v[len(v) // 2 :])) if v.size else 0.0
    if top > 0 and 0 < late < top / 100:
        ax.set_yscale("log")
        ax.set_ylim(max(float(v[v > 0].min()), top * 1e-7) * 0.5, top * 2)
    else:
        ax.set_ylim(bottom=0)


def _position_errors(ax: Axes, run: RunData) -> None:
    t = run.t
    e = np.linalg.norm(run.log["position_error"], axis=1)
    plot(ax, t, e * 1e3, color=COLORS["follower"], label="|e| = |x - x_d|  (5.11)")
    if run.has("projected_position_error"):
        ep = np.linalg.norm(run.log["projected_position_error"], axis=1)
        plot(ax, t, ep * 1e3, color=COLORS["projected"], label="projected |S(n) e|  (6.11)")
    if run.has("active_contacts"):
        shade(
            ax,
            t,
            run.log["active_contacts"] > 0,
            COLORS["band"],
            0.25,
            label="within rho0 of an obstacle",
        )
    ax.set_ylabel("position error [mm]")
    error_scale(ax, e * 1e3)
    ax.set_title("Synchronization errors" + (" (log scale)" if ax.get_yscale() == "log" else ""))
    legend(ax, loc="upper right", ncols=3)


def _orientation_errors(ax: Axes, run: RunData) -> None:
    angle = run.log["orientation_error_angle"]
    plot(ax, run.t, angle, color=COLORS["orientation"], label="geodesic angle of R^T R_d")
    if run.has("orientation_error"):
        phi = np.linalg.norm(run.log["orientation_error"], axis=1)
        plot(
            ax,
            run.t,
            phi,
            "--",
            color=COLORS["secondary"],
            lw=1.0,
            label="|Phi_e| (roll-pitch-yaw, 5.13)",
        )
    ax.set_ylabel("orientation error [rad]")
    error_scale(ax, angle)
    legend(ax, loc="upper right", ncols=2)


def fig_errors(run: RunData) -> Figure | None:
    """Position and orientation error norms, and the projected position error."""
    if not run.has("position_error"):
        return None
    two = run.has("orientation_error_angle") and not run.planar
    fig = new_figure(7.6, 4.6 if two else 2.8)
    axs = stacked_axes(fig, 2 if two else 1)
    _position_errors(axs[0], run)
    if two:
        _orientation_errors(axs[1], run)
    for ax in axs:
        time_axis(ax, run.t)
    axs[-1].set_xlabel("time [s]")
    return finished(fig)
