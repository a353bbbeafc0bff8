"""Legends that cover no data.

A figure's axes legends are placed after the figure is drawn (:func:`place_legends`): each
stays at the corner it asked for when no line, marker or bar of its axes (or of a twin
sharing them) passes under it; otherwise it moves to the first free corner of
:data:`CORNERS`; when every corner is taken, it goes back to the corner it asked for and the
y range of each axes beneath is raised just enough that the data in the legend's width pass
below it (*headroom*). Shaded spans and bands (``axhspan``, contact spans) are background,
not data, and may lie beneath a legend.

Everything is measured in display coordinates from matplotlib's own bounding boxes (the
legend's and the axes' window extents) and the artists' transformed paths, after a layout
pass (``Figure.draw_without_rendering``), so constrained layout has placed the axes first.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.container import BarContainer
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.transforms import Bbox

__all__ = ["CORNERS", "MARGIN_PX", "data_under", "place_legends"]

#: Corners a legend may take, in the order they are tried after the one it asked for.
Corner = Literal["upper right", "upper left", "lower right", "lower left"]
CORNERS: tuple[Corner, ...] = ("upper right", "upper left", "lower right", "lower left")
#: Clear space [display px] kept between a legend and the data.
MARGIN_PX = 4.0
#: Layout passes at most (headroom changes tick labels, which can move the axes slightly).
PASSES = 4

_LOC_NAMES = {code: name for name, code in Legend.codes.items()}


class _Data:
    """The data of some axes in display coordinates: segments, round markers, rectangles.

    ``fixed`` marks segments that headroom cannot move (lines in axes coordinates along y,
    e.g. ``axvline``).
    """

    def __init__(self) -> None:
        self.segments: list[np.ndarray] = []  # (N, 2, 2)
        self.fixed: list[np.ndarray] = []  # (N,) bool
        self.points: list[np.ndarray] = []  # (N, 3): x, y, radius
        self.rects: list[np.ndarray] = []  # (N, 4): x0, y0, x1, y1

    def add_polyline(self, xy: np.ndarray, fixed: bool) -> None:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(xy) < 2:
            return
        seg = np.stack([xy[:-1], xy[1:]], axis=1)
        seg = seg[np.isfinite(seg).all(axis=(1, 2))]
        self.segments.append(seg)
        self.fixed.append(np.full(len(seg), fixed))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        def cat(parts: list[np.ndarray], shape: tuple[int, ...], dtype: type = float) -> np.ndarray:
            return np.concatenate(parts) if parts else np.zeros((0, *shape), dtype=dtype)

        return (
            cat(self.segments, (2, 2)),
            cat(self.fixed, (), bool),
            cat(self.points, (3,)),
            cat(self.rects, (4,)),
        )


def _line_data(line: Line2D, ax: Axes, out: _Data) -> None:
    transform = line.get_transform()
    fixed = transform is ax.get_xaxis_transform()
    if line.get_linestyle() not in ("None", "", " ", "none"):
        path = transform.transform_path(line.get_path())
        for poly in path.to_polygons(closed_only=False):
            out.add_polyline(np.asarray(poly, dtype=float), fixed)
    if line.get_marker() not in (None, "None", "", " ", "none"):
        xy = transform.transform(np.asarray(line.get_xydata(), dtype=float))
        r = line.get_markersize() * ax.figure.dpi / 72.0 / 2.0
        xy = xy[np.isfinite(xy).all(axis=1)]
        out.points.append(np.column_stack([xy, np.full(len(xy), r)]))


def _collection_data(coll: object, ax: Axes, out: _Data) -> None:
    if isinstance(coll, LineCollection):
        transform = coll.get_transform()
        for seg in coll.get_segments():
            out.add_polyline(transform.transform(np.asarray(seg, dtype=float)), False)
    elif isinstance(coll, PathCollection):
        xy = coll.get_offset_transform().transform(np.asarray(coll.get_offsets(), dtype=float))
        sizes = np.broadcast_to(np.asarray(coll.get_sizes(), dtype=float), (len(xy),))
        r = np.sqrt(sizes) * ax.figure.dpi / 72.0 / 2.0
        out.points.append(np.column_stack([xy, r]))


def data_under(axes: Iterable[Axes]) -> _Data:
    """The lines, markers, scatter points, line collections and bars of ``axes`` in display
    coordinates (after a draw). Spans, bands and fills are left out: they are background."""
    out = _Data()
    for ax in axes:
        for line in ax.get_lines():
            if line.get_visible():
                _line_data(line, ax, out)
        for coll in ax.collections:
            if coll.get_visible():
                _collection_data(coll, ax, out)
        for container in ax.containers:
            if isinstance(container, BarContainer):
                for patch in container.patches:
                    b = patch.get_window_extent()
                    out.rects.append(np.array([[b.x0, b.y0, b.x1, b.y1]]))
    return out


def _segments_hit(seg: np.ndarray, box: Bbox) -> np.ndarray:
    """Which segments (N, 2, 2) meet the box (Liang-Barsky clipping)."""
    p0 = seg[:, 0]
    d = seg[:, 1] - seg[:, 0]
    t0 = np.zeros(len(seg))
    t1 = np.ones(len(seg))
    hit = np.ones(len(seg), dtype=bool)
    for p, q in (
        (-d[:, 0], p0[:, 0] - box.x0),
        (d[:, 0], box.x1 - p0[:, 0]),
        (-d[:, 1], p0[:, 1] - box.y0),
        (d[:, 1], box.y1 - p0[:, 1]),
    ):
        parallel = p == 0
        hit &= ~(parallel & (q < 0))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(parallel, 0.0, q / np.where(parallel, 1.0, p))
        t0 = np.where(~parallel & (p < 0), np.maximum(t0, r), t0)
        t1 = np.where(~parallel & (p > 0), np.minimum(t1, r), t1)
    return hit & (t0 <= t1)


def _covers(box: Bbox, data: _Data) -> bool:
    """Whether ``box`` (display coordinates) covers any of ``data``."""
    seg, _, pts, rects = data.arrays()
    if len(seg) and _segments_hit(seg, box).any():
        return True
    if len(pts):
        dx = np.maximum(np.maximum(box.x0 - pts[:, 0], pts[:, 0] - box.x1), 0.0)
        dy = np.maximum(np.maximum(box.y0 - pts[:, 1], pts[:, 1] - box.y1), 0.0)
        if np.any(np.hypot(dx, dy) < pts[:, 2]):
            return True
    if len(rects):
        apart = (
            (rects[:, 2] < box.x0)
            | (rects[:, 0] > box.x1)
            | (rects[:, 3] < box.y0)
            | (rects[:, 1] > box.y1)
        )
        if not apart.all():
            return True
    return False


def _highest_under(box: Bbox, data: _Data) -> float:
    """The highest display y of the movable data within the box's x range (-inf if none)."""
    seg, fixed, pts, rects = data.arrays()
    top = -np.inf
    seg = seg[~fixed]
    if len(seg):
        (x0, y0), (x1, y1) = seg[:, 0].T, seg[:, 1].T
        lo, hi = np.minimum(x0, x1), np.maximum(x0, x1)
        keep = (hi >= box.x0) & (lo <= box.x1)
        x0, y0, x1, y1 = x0[keep], y0[keep], x1[keep], y1[keep]
        if len(x0):
            dx = x1 - x0
            vertical = dx == 0
            safe = np.where(vertical, 1.0, dx)

            def y_at(x: np.ndarray) -> np.ndarray:
                return np.where(vertical, np.maximum(y0, y1), y0 + (x - x0) / safe * (y1 - y0))

            a = np.clip(box.x0, np.minimum(x0, x1), np.maximum(x0, x1))
            b = np.clip(box.x1, np.minimum(x0, x1), np.maximum(x0, x1))
            top = max(top, float(np.max(np.maximum(y_at(a), y_at(b)))))
    if len(pts):
        inside = (pts[:, 0] + pts[:, 2] >= box.x0) & (pts[:, 0] - pts[:, 2] <= box.x1)
        if inside.any():
            top = max(top, float(np.max(pts[inside, 1] + pts[inside, 2])))
    if len(rects):
        inside = (rects[:, 2] >= box.x0) & (rects[:, 0] <= box.x1)
        if inside.any():
            top = max(top, float(np.max(rects[inside, 3])))
    return top


def _twins(ax: Axes) -> list[Axes]:
    """``ax`` and the axes drawn on the same rectangle (``twinx``)."""
    here = ax.get_position().bounds
    return [ax] + [
        other
        for other in ax.figure.axes
        if other is not ax and np.allclose(other.get_position().bounds, here)
    ]


def _padded(box: Bbox) -> Bbox:
    return Bbox.from_extents(
        box.x0 - MARGIN_PX, box.y0 - MARGIN_PX, box.x1 + MARGIN_PX, box.y1 + MARGIN_PX
    )


def _raise_top(ax: Axes, legend_box: Bbox) -> bool:
    """Raise ``ax``'s upper y limit so that its data under the legend pass below it."""
    data = data_under([ax])
    high = _highest_under(_padded(legend_box), data)
    frame = ax.get_window_extent()
    target = legend_box.y0 - MARGIN_PX
    if not np.isfinite(high) or high < target or frame.height <= 0:
        return False
    f_data = (high - frame.y0) / frame.height
    f_target = (target - frame.y0) / frame.height
    if f_target <= 0.05:
        return False  # a legend as tall as its axes: nothing to gain
    scale = ax.yaxis.get_transform()
    lo, hi = ax.get_ylim()
    s_lo, s_hi = np.ravel(scale.transform(np.array([[lo], [hi]], dtype=float)))
    s_new = s_lo + (s_hi - s_lo) * f_data / f_target * 1.02
    (new_hi,) = np.ravel(scale.inverted().transform(np.array([[s_new]])))
    ax.set_ylim(lo, float(new_hi))
    return True


def _place(legend: Legend, ax: Axes) -> bool:
    """Put one axes legend where it covers no data; whether a y range had to be raised."""
    axes = _twins(ax)
    data = data_under(axes)
    code = getattr(legend, "_loc", None)  # matplotlib has no public getter
    name = _LOC_NAMES.get(code, "upper right") if isinstance(code, int) else "upper right"
    asked: Corner = name if name in CORNERS else "upper right"
    if not _covers(_padded(legend.get_window_extent()), data):
        return False
    for corner in (asked, *(c for c in CORNERS if c != asked)):
        legend.set_loc(corner)
        if not _covers(_padded(legend.get_window_extent()), data):
            return False
    upper = next(c for c in (asked, *CORNERS) if c.startswith("upper"))
    legend.set_loc(upper)
    box = legend.get_window_extent()
    return any([_raise_top(a, box) for a in axes])


def _layout(fig: Figure) -> None:
    """Place the axes as the figure's layout engine will (no drawing)."""
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)


def place_legends(fig: Figure) -> None:
    """Lay ``fig`` out and move each of its axes legends off its data (see the module
    docstring); on return the layout is that of the final y ranges.

    Figure legends (``fig.legend``, placed outside the axes) are left as they are. A legend
    inside its axes does not change the layout, so the layout is computed again only after
    a y range was raised.
    """
    owned = [(legend, ax) for ax in fig.axes if (legend := ax.get_legend()) is not None]
    _layout(fig)
    for _ in range(PASSES):
        raised = [_place(legend, ax) for legend, ax in owned]
        if not any(raised):
            return
        _layout(fig)
