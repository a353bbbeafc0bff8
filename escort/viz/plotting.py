"""The plotting plumbing every escort figure shares: style, colours, decimation, saving.

Figures are :class:`matplotlib.figure.Figure` objects drawn with the Agg/SVG canvases:
pyplot is never imported, so no GUI backend is touched and figures can be made in threads,
servers and CI alike. Long time series are decimated for plotting by a min/max envelope
(:func:`envelope`), so that one-sample peaks (a clearance minimum, a torque spike) survive.
:func:`save_figure` writes PNG (quantized to a 256-colour palette) and SVG without dates,
so that the same run gives byte-identical files.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from cycler import cycler
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from escort.run_dir import write_atomic
from escort.viz.legends import place_legends
from escort.viz.palette import COLORS, DISTANCE_CMAP, OBSTACLE_COLORS, obstacle_style

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

__all__ = [
    "AXES",
    "COLORS",
    "DISTANCE_CMAP",
    "MAX_POINTS",
    "STYLE",
    "TimeSeries",
    "envelope",
    "figure_legend",
    "finish_twin",
    "finished",
    "legend",
    "mask_bins",
    "new_figure",
    "obstacle_style",
    "plot",
    "save_figure",
    "shade",
    "spans",
    "stacked_axes",
    "time_axis",
]

#: One style for every figure: legible at report width, units on every axis.
STYLE: dict[RcKeyType, Any] = {
    "figure.dpi": 100,
    "savefig.dpi": 110,
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.titleweight": "bold",
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "legend.framealpha": 0.85,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.3,
    "path.simplify": True,
    "path.simplify_threshold": 0.5,
    "svg.fonttype": "none",
    "svg.hashsalt": "escort",  # reproducible SVG ids
    # Series name their colours (escort.viz.palette); this cycle is only a fallback that
    # keeps clear of the leader's, the follower's and contact's.
    "axes.prop_cycle": cycler(color=list(OBSTACLE_COLORS)),
}

#: Points per plotted line, after min/max decimation.
MAX_POINTS = 3000
#: Axis names of position components.
AXES = "xyz"

#: A sampled series: times (N,) [s] and values (N,).
TimeSeries = tuple[np.ndarray, np.ndarray]


# ---------------------------------------------------------------------------- figures
def new_figure(width: float = 7.6, height: float = 4.2) -> Figure:
    """A figure of ``width`` x ``height`` inches with constrained layout (no clipped labels)."""
    return Figure(figsize=(width, height), layout="constrained")


def finished(fig: Figure) -> Figure:
    """``fig`` laid out, with its axes legends moved off the data
    (:func:`escort.viz.legends.place_legends`), and its layout then kept as it is (saving
    does not lay it out again: the legends stay where they were measured). Every figure
    maker returns through it."""
    with rc_context(STYLE):
        place_legends(fig)
        fig.set_layout_engine("none")
    return fig


def stacked_axes(fig: Figure, rows: int) -> np.ndarray:
    """``rows`` axes stacked on one shared time axis, as a 1-D array."""
    return fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]


def save_figure(
    fig: Figure, out_dir: str | Path, name: str, formats: Sequence[str] = ("png", "svg")
) -> tuple[Path, ...]:
    """Save ``fig`` as ``out_dir/name.<format>`` for each format, atomically; the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    with rc_context(STYLE):
        for fmt in formats:
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, metadata=_metadata(fmt))
            data = buf.getvalue()
            if fmt == "png":
                data = _quantize_png(data)
            path = out / f"{name}.{fmt}"
            write_atomic(path, data)
            paths.append(path)
            # The layout is done: keep it for the next formats (a third of the time).
            fig.set_layout_engine("none")
    return tuple(paths)


def _quantize_png(data: bytes) -> bytes:
    """A 256-colour palette PNG of a figure: ~3x smaller, indistinguishable for line art."""
    from PIL import Image  # Pillow is a dependency of matplotlib

    image = Image.open(io.BytesIO(data)).convert("RGB")
    palette = image.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out = io.BytesIO()
    palette.save(out, format="PNG", optimize=True)
    return out.getvalue() if out.tell() < len(data) else data


def _metadata(fmt: str) -> dict[str, str | None]:
    # No creation dates: the same run gives byte-identical figures.
    if fmt == "svg":
        return {"Date": None, "Creator": "escort"}
    if fmt == "png":
        return {"Software": "escort"}
    return {}


# ---------------------------------------------------------------------------- decimation
def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> TimeSeries:
    """Decimate (t, y) to about ``max_points`` keeping each bin's minimum and maximum."""
    n = len(t)
    if n <= max_points:
        return t, y
    k = math.ceil(n / (max_points // 2))
    nb = n // k
    yy = y[: nb * k].reshape(nb, k)
    a, b = yy.argmin(axis=1), yy.argmax(axis=1)
    offs = np.arange(nb) * k
    idx = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1) + offs[:, None]
    idx = np.unique(np.concatenate([[0], idx.reshape(-1), np.arange(nb * k, n)]))
    return t[idx], y[idx]


def mask_bins(t: np.ndarray, mask: np.ndarray, max_points: int = MAX_POINTS) -> TimeSeries:
    """Decimate a boolean series by any() over bins: no event is lost."""
    n = len(t)
    if n <= max_points:
        return t, mask
    k = math.ceil(n / max_points)
    nb = n // k
    m = np.asarray(mask[: nb * k].reshape(nb, k).any(axis=1))
    tt = t[: nb * k : k]
    if nb * k < n:
        m = np.append(m, mask[nb * k :].any())
        tt = np.append(tt, t[nb * k])
    return tt, m


def spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Time intervals [start, end] where ``mask`` holds (end: the next sample's time)."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return []
    d = np.diff(np.concatenate([[False], m, [False]]).astype(np.int8))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    t_end = np.append(t[1:], t[-1])
    return [(float(t[a]), float(t_end[b - 1])) for a, b in zip(starts, ends, strict=True)]


# ---------------------------------------------------------------------------- drawing
def plot(ax: Axes, t: np.ndarray, y: np.ndarray, *args: Any, **kwargs: Any) -> list[Line2D]:
    """``ax.plot`` of a time series through its min/max :func:`envelope`."""
    tt, yy = envelope(t, np.asarray(y, dtype=float))
    return ax.plot(tt, yy, *args, **kwargs)


def shade(
    ax: Axes,
    t: np.ndarray,
    mask: np.ndarray,
    color: str,
    alpha: float,
    label: str | None = None,
) -> None:
    """Shade the time spans where ``mask`` holds (one polygon, cheap for long runs)."""
    found = spans(*mask_bins(t, mask))
    if not found:
        return
    x = np.repeat(np.asarray(found).reshape(-1), 2)
    y = np.tile([0.0, 1.0, 1.0, 0.0], len(found))
    ax.fill(x, y, color=color, alpha=alpha, lw=0, transform=ax.get_xaxis_transform(), label=label)


def time_axis(ax: Axes, t: np.ndarray) -> None:
    """The x range of a time series (one second when the series is a single instant)."""
    ax.set_xlim(float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)


def legend(ax: Axes, **kwargs: Any) -> None:
    """A legend of ``ax`` (``loc="upper right"`` unless given) when it has labelled artists;
    :func:`finished` then moves it off the data."""
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc=kwargs.pop("loc", "upper right"), **kwargs)


def finish_twin(ax: Axes, twin: Axes, ylabel: str, **legend_kwargs: Any) -> None:
    """Finish ``twin = ax.twinx()`` once drawn: its label, a range from zero, no grid of its
    own, a right spine; and one legend on ``ax`` for the artists of both."""
    twin.set_ylabel(ylabel)
    twin.set_ylim(bottom=0)
    twin.grid(False)
    twin.spines["right"].set_visible(True)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = twin.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, **legend_kwargs)


def figure_legend(fig: Figure, axes: Sequence[Axes] | np.ndarray, **kwargs: Any) -> None:
    """One legend for the figure: every label of ``axes`` once, in the order first seen."""
    handles, labels = [], []
    for ax in np.asarray(axes).flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, ncols=kwargs.pop("ncols", min(len(labels), 4)), **kwargs)
