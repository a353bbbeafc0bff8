"""The follower as a machine: its Jacobian, its joint torques, its control computation time.

det J is the determinant of the follower's position Jacobian (3.37) (planar: 2x2), zero at
singular configurations; the torques are the ones applied after saturation, against the
limits the simulator recorded in scene.json (``robots.follower.torque_limits``,
docs/log-format.md).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from escort.errors import EscortError
from escort.viz.data import RunData
from escort.viz.plotting import (
    COLORS,
    figure_legend,
    finished,
    new_figure,
    plot,
    shade,
    stacked_axes,
    time_axis,
)

__all__ = [
    "fig_control_time",
    "fig_det_j",
    "fig_torques",
    "has_torque_limits",
    "torque_limits",
    "torques_caption",
]


def fig_det_j(run: RunData) -> Figure | None:
    """det J (3.37) and the condition number of the follower's task Jacobian."""
    if not run.has("det_j"):
        return None
    t = run.t
    has_cond = run.has("cond_j")
    fig = new_figure(7.6, 3.9 if has_cond else 2.6)
    axs = stacked_axes(fig, 2 if has_cond else 1)
    unit = "m^2" if run.planar else "m^3"
    plot(axs[0], t, run.log["det_j"], color=COLORS["follower"], label="det J")
    axs[0].axhline(0.0, color=COLORS["limit"], lw=0.8)
    axs[0].set_ylabel(f"det J [{unit}]")
    axs[0].set_title("Follower Jacobian: determinant (3.37) and conditioning")
    if has_cond:
        c = np.asarray(run.log["cond_j"], dtype=float)
        c = np.where(np.isfinite(c) & (c > 0), c, np.nan)
        plot(axs[1], t, np.nan_to_num(c, nan=1e12), color=COLORS["secondary"], label="cond J")
        axs[1].set_yscale("log")
        axs[1].set_ylabel("cond J [-]")
    for ax in axs:
        time_axis(ax, t)
    axs[-1].set_xlabel("time [s]")
    return finished(fig)


def torque_limits(run: RunData, joints: int) -> np.ndarray:
    """The follower's torque limits (joints,) [N m] as scene.json records them; inf where none.

    ``robots.follower.torque_limits`` holds one number per joint, ``null`` for a joint
    without a limit. Runs written before the simulator recorded it have no limits drawn.
    Raises :class:`~escort.errors.EscortError` when the list does not match the log's joints.
    """
    raw = run.robot_scene("follower").get("torque_limits")
    if raw is None:
        return np.full(joints, np.inf)
    if not isinstance(raw, list) or len(raw) != joints:
        raise EscortError(
            f"{run.path / 'scene.json'}: robots.follower.torque_limits must list {joints} "
            f"values (null for none), got {raw!r}"
        )
    return np.array([np.inf if v is None else float(v) for v in raw], dtype=float)


def has_torque_limits(run: RunData) -> bool:
    """Whether scene.json records a torque limit for any follower joint."""
    if not run.has("follower_tau"):
        return False
    return bool(np.isfinite(torque_limits(run, run.log["follower_tau"].shape[1])).any())


def torques_caption(run: RunData) -> str:
    """The torques figure's caption: it speaks of limits only when there are some."""
    if has_torque_limits(run):
        return (
            "Follower joint torques as applied, against the torque limits the scenario "
            "sets (dashed; saturated spans shaded)."
        )
    return "Follower joint torques as applied (the scenario bounds none of them)."


def _joint_panel(
    ax: Axes, run: RunData, j: int, limit: float, saturated: np.ndarray | None
) -> None:
    t = run.t
    plot(ax, t, run.log["follower_tau"][:, j], color=COLORS["follower"], lw=1.0, label="tau")
    if np.isfinite(limit):
        for s in (1, -1):
            ax.axhline(
                s * limit,
                color=COLORS["limit"],
                ls="--",
                lw=0.9,
                label="limit" if s == 1 else None,
            )
    if saturated is not None:
        shade(ax, t, saturated[:, j], COLORS["collision"], 0.25, label="saturated")
    ax.set_ylabel(f"joint {j + 1} [N m]")
    time_axis(ax, t)


def fig_torques(run: RunData) -> Figure | None:
    """Follower joint torques against their limits, with saturated spans shaded."""
    if not run.has("follower_tau"):
        return None
    nf = run.log["follower_tau"].shape[1]
    limits = torque_limits(run, nf)
    cols = 2 if nf > 3 else 1
    rows = math.ceil(nf / cols)
    fig = new_figure(7.6, 1.55 * rows + 0.7)
    axs = fig.subplots(rows, cols, sharex=True, squeeze=False)
    saturated = run.log["follower_tau_saturated"] if run.has("follower_tau_saturated") else None
    for j, ax in enumerate(axs.flat):
        if j < nf:
            _joint_panel(ax, run, j, float(limits[j]), saturated)
        else:
            ax.set_visible(False)
    for ax in axs[-1]:
        ax.set_xlabel("time [s]")
    if nf % cols and rows > 1:
        axs[-2, -1].tick_params(labelbottom=True)
        axs[-2, -1].set_xlabel("time [s]")
    title = "Follower joint torques"
    if np.isfinite(limits).any():
        title += " and their limits"
    fig.suptitle(title, fontweight="bold", fontsize=10)
    figure_legend(fig, axs, loc="outside lower center")
    return finished(fig)


def fig_control_time(run: RunData) -> Figure | None:
    """Wall time of the follower's control computation per step."""
    if not run.has("control_step_us"):
        return None
    us = np.asarray(run.log["control_step_us"], dtype=float)
    if not np.any(np.isfinite(us)) or np.all(us == 0):
        return None
    fig = new_figure(7.6, 2.6)
    a1, a2 = fig.subplots(1, 2, width_ratios=[2.2, 1])
    plot(a1, run.t, us, color=COLORS["secondary"], lw=0.8, label="control step")
    a1.set_xlabel("time [s]")
    a1.set_ylabel("control step [µs]")
    time_axis(a1, run.t)
    a2.hist(us[np.isfinite(us)], bins=60, color=COLORS["secondary"], alpha=0.8)
    med, p99 = np.percentile(us[np.isfinite(us)], [50, 99])
    for v, label in ((med, "median"), (p99, "p99")):
        a2.axvline(
            v,
            color=COLORS["reference"],
            ls="--" if label == "p99" else "-",
            lw=0.9,
            label=f"{label} {v:.0f} µs",
        )
    a2.set_xlabel("control step [µs]")
    a2.set_ylabel("steps [-]")
    fig.suptitle("Control computation time", fontweight="bold", fontsize=10)
    figure_legend(fig, [a1, a2], loc="outside lower center")
    return finished(fig)
