"""The tool paths in space: in 3-D (thesis figure 7.2) and in projection with the walls (7.3).

The reference path x_d(t) and the follower's tool path x(t); in the projections, every
static half-space obstacle seen edge-on in a view is drawn as its boundary line in the
obstacle's own colour (:func:`escort.viz.palette.obstacle_style`), hatched on its solid
side. Figure 7.3's captions name the views "XY", "ZY" and "YZ"; two of those are the same
plane, so the three orthogonal views XY, XZ and YZ are drawn.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from escort.geometry import HalfSpace
from escort.viz.data import RunData, decimation_indices
from escort.viz.palette import SeriesStyle
from escort.viz.plotting import (
    AXES,
    COLORS,
    MAX_POINTS,
    figure_legend,
    finished,
    new_figure,
    obstacle_style,
)
from escort.viz.shapes import scene_shapes

__all__ = ["fig_path_3d", "fig_path_projections"]


def _walls(run: RunData) -> list[tuple[str, HalfSpace, SeriesStyle]]:
    """(name, shape, style) of the static half-space obstacles of the scene."""
    return [
        (str(o.get("name", f"obstacle {j}")), built.shape, obstacle_style(j))
        for j, (o, built) in enumerate(zip(run.obstacles, scene_shapes(run), strict=True))
        if isinstance(built.shape, HalfSpace) and not o.get("moving", False)
    ]


def _paths(run: RunData) -> list[tuple[str, np.ndarray]]:
    """(role, decimated positions (N, 3)) of the reference, leader and follower tools."""
    idx = decimation_indices(run.t, max_points=MAX_POINTS)
    out = []
    for role in ("reference", "leader", "follower"):
        key = f"{role}_position"
        if key in run.log:
            out.append((role, run.log[key][idx]))
    return out


def _cube(points: np.ndarray, margin: float) -> tuple[np.ndarray, float]:
    """Centre and half-width of the square (cube) view around ``points``, with a margin."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.05) * margin


def fig_path_3d(run: RunData) -> Figure | None:
    """The tool paths in 3-D (figure 7.2)."""
    if run.planar or not run.has("follower_position"):
        return None
    fig = new_figure(6.4, 5.6)
    ax = fig.add_subplot(projection="3d")
    paths = [(r, p) for r, p in _paths(run) if r != "leader"]
    for role, p in paths:
        ax.plot(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            "--" if role == "reference" else "-",
            color=COLORS[role],
            lw=1.1 if role == "reference" else 1.4,
            label="reference (from the leader)" if role == "reference" else role,
        )
    f = dict(paths)["follower"]
    ax.scatter(*f[0], color=COLORS["follower"], marker="o", s=25, label="start")
    ax.scatter(*f[-1], color=COLORS["follower"], marker="s", s=25, label="end")
    mid, half = _cube(np.concatenate([p for _, p in paths]), 1.1)
    for i, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        setter(mid[i] - half, mid[i] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Tool paths (figure 7.2)")
    figure_legend(fig, [ax], loc="outside lower center")
    return finished(fig)


def _projection(
    ax: Axes,
    view: tuple[int, int],
    paths: list[tuple[str, np.ndarray]],
    walls: list[tuple[str, HalfSpace, SeriesStyle]],
    extent: np.ndarray,
) -> None:
    """One view (axes a, b) of the reference and follower paths, the walls seen edge-on."""
    a, b = view
    mid, half = _cube(extent[:, [a, b]], 1.2)
    for role, p in paths:
        if role == "leader":
            continue
        ax.plot(
            p[:, a],
            p[:, b],
            "--" if role == "reference" else "-",
            color=COLORS[role],
            lw=1.0 if role == "reference" else 1.3,
            label=role,
        )
    f = dict(paths)["follower"]
    ax.plot(*f[0, [a, b]], "o", color=COLORS["follower"], ms=4)
    for name, wall, style in walls:
        n2 = wall.unit_normal[[a, b]]
        if abs(wall.unit_normal[3 - a - b]) > 1e-6:
            continue  # not seen edge-on in this view
        if abs(float(n2 @ mid) - wall.offset) > half * np.sqrt(2.0) * float(np.linalg.norm(n2)):
            continue  # outside the view
        _wall_line(ax, n2, wall.offset, mid, half, style, name)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"{AXES[a]} [m]")
    ax.set_ylabel(f"{AXES[b]} [m]")
    ax.set_title(f"{AXES[a].upper()}{AXES[b].upper()} view")


def fig_path_projections(run: RunData) -> Figure | None:
    """The tool paths projected on XY, XZ and YZ with the static walls (figure 7.3)."""
    if not run.has("follower_position"):
        return None
    views = [(0, 1)] if run.planar else [(0, 1), (0, 2), (1, 2)]
    fig = new_figure(7.6 if len(views) > 1 else 5.2, 3.2 if len(views) > 1 else 4.6)
    axs = fig.subplots(1, len(views), squeeze=False)[0]
    paths = _paths(run)
    extent = np.concatenate([p for r, p in paths if r != "leader"])
    walls = _walls(run)
    for ax, view in zip(axs, views, strict=True):
        _projection(ax, view, paths, walls, extent)
    fig.suptitle(
        "Tool paths in projection, walls edge-on (figure 7.3)", fontweight="bold", fontsize=10
    )
    figure_legend(fig, axs, loc="outside lower center")
    return finished(fig)


def _wall_line(
    ax: Axes,
    n2: np.ndarray,
    d: float,
    mid: np.ndarray,
    half: float,
    style: SeriesStyle,
    name: str,
) -> None:
    """Draw the boundary n2 . p = d of a half-space seen edge-on, hatched on its solid side."""
    nn = float(np.linalg.norm(n2))
    if nn < 1e-9:
        return
    n2 = n2 / nn
    d = d / nn
    tangent = np.array([-n2[1], n2[0]])
    foot = mid + (d - float(n2 @ mid)) * n2
    span = 4.0 * half
    p0, p1 = foot - span * tangent, foot + span * tangent
    solid = [p0, p1, p1 - span * n2, p0 - span * n2]
    ax.add_patch(
        Polygon(
            solid,
            closed=True,
            facecolor=style.color,
            alpha=0.15,
            edgecolor="none",
            hatch="///",
        )
    )
    ax.plot([p0[0], p1[0]], [p0[1], p1[1]], style.linestyle, color=style.color, lw=1.6, label=name)
