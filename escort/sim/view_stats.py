"""The camera's part of the summary: how much of the run the operator saw (docs/log-format.md).

:class:`ViewStats` keeps, at every control step whatever the log rate, whether every target's
line of sight was clear and in view, whether the nominal viewpoint was feasible, the smallest
line-of-sight clearance and the viewpoint error; :func:`view_summary` turns them into the
summary's keys: the fractions of the run with a clear view and in view, the longest
occlusion, the same over the steps where the reference viewpoint was feasible (its own sight
lines clear, its camera point outside every obstacle and leader capsule), and the RMS
viewpoint error.
"""

from __future__ import annotations

import math

import numpy as np

from escort.sensing.sight import Sight

__all__ = ["ViewStats", "longest_run", "view_summary"]


def longest_run(flags: np.ndarray) -> int:
    """The length of the longest run of consecutive True values in ``flags`` (T,)."""
    if not flags.any():
        return 0
    padded = np.concatenate([[False], flags, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return int((edges[1::2] - edges[::2]).max())


class ViewStats:
    """Per-step view values of a run of ``n_steps`` steps (module docstring); ``push``
    whether the line-of-sight term is on (its largest push is kept)."""

    def __init__(self, n_steps: int, push: bool) -> None:
        self.clear = np.zeros(n_steps, dtype=bool)
        self.in_view = np.zeros(n_steps, dtype=bool)
        self.feasible = np.zeros(n_steps, dtype=bool)
        self.clearance = np.full(n_steps, np.inf)  # smallest line-of-sight clearance [m]
        self.viewpoint_error = np.zeros(n_steps)  # |c - c_d| [m]
        self.push = np.zeros(n_steps) if push else None  # |W_s| [m/s^2, rad/s^2]

    def add(
        self, k: int, sight: Sight, reference_camera: np.ndarray, push: np.ndarray | None
    ) -> None:
        """Record step ``k``: its ``sight``, the reference's camera position (3,) [m] and the
        line-of-sight term's push (6,) (None: off)."""
        self.clear[k] = sight.all_clear
        self.in_view[k] = sight.all_in_view
        self.feasible[k] = bool(sight.reference_feasible)
        self.clearance[k] = float(sight.clearance.min())
        self.viewpoint_error[k] = math.dist(sight.camera[:3, 3].tolist(), reference_camera.tolist())
        if self.push is not None and push is not None:
            self.push[k] = math.sqrt(float(push @ push))


def _fraction(flags: np.ndarray) -> float | None:
    return float(np.mean(flags)) if len(flags) else None


def view_summary(stats: ViewStats, n: int, dt: float) -> dict:
    """The summary keys of the first ``n`` steps (module docstring; ``dt`` [s])."""
    clear, in_view = stats.clear[:n], stats.in_view[:n]
    feasible = stats.feasible[:n]
    clearance = stats.clearance[:n]
    finite = clearance[np.isfinite(clearance)]
    error = stats.viewpoint_error[:n]
    out = {
        "clear_view_fraction": _fraction(clear),
        "longest_occlusion_s": longest_run(~clear) * dt,
        "in_view_fraction": _fraction(in_view),
        "min_line_of_sight_clearance_m": float(finite.min()) if len(finite) else None,
        "reference_feasible_fraction": _fraction(feasible),
        "clear_view_fraction_feasible": _fraction(clear[feasible]),
        "longest_occlusion_feasible_s": longest_run(~clear & feasible) * dt,
        "in_view_fraction_feasible": _fraction(in_view[feasible]),
        "rms_viewpoint_error_m": float(np.sqrt(np.mean(error**2))) if n else float("nan"),
    }
    if stats.push is not None:
        out["max_line_of_sight_push"] = float(stats.push[:n].max()) if n else 0.0
    return out
