"""Snapshots of a planar run (thesis figures 4.8, 4.10, 6.8): robots, obstacles, distances.

Six instants, one of them the closest approach: the follower's and the leader's capsules,
the obstacles (the zero set beta = 0 (4.1) of each shape at its logged pose), the
shortest-distance lines between the robot and the obstacles coloured by distance, the
reference x_d (black cross) and the tool x.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from escort.geometry import Shape
from escort.geometry.ranges import DEFAULT_RANGE
from escort.spatial import quaternion_matrices
from escort.viz.data import RunData
from escort.viz.plotting import (
    COLORS,
    DISTANCE_CMAP,
    figure_legend,
    finished,
    new_figure,
    obstacle_style,
)
from escort.viz.shapes import scene_shapes

__all__ = ["fig_planar_snapshots"]

#: Instants shown.
SNAPSHOTS = 6
#: Margin [m] around everything drawn.
MARGIN = 0.35
#: Default capsule radius [m] when scene.json gives none.
CAPSULE_RADIUS = 0.05


def _snapshot_indices(run: RunData, count: int) -> np.ndarray:
    t = run.t
    targets = np.linspace(t[0], t[-1], count)
    idx = np.searchsorted(t, targets).clip(0, len(t) - 1)
    if run.has_avoidance and count > 2:  # show the closest approach too
        closest = int(np.argmin(run.log["clearance"].min(axis=(1, 2))))
        near = int(np.argmin(np.abs(idx - closest)))
        if 0 < near < count - 1:
            idx[near] = closest
    return np.unique(idx)


def _robots(run: RunData) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """(capsules (T, K, 2, 3), radii (K,), colour) of the leader (drawn first) and follower."""
    out = []
    for role in ("leader", "follower"):
        key = f"{role}_capsules"
        if run.has(key):
            caps = run.log[key]
            default = [CAPSULE_RADIUS] * caps.shape[1]
            radii = np.asarray(run.robot_scene(role).get("capsule_radii", default))
            out.append((caps, radii, COLORS[role]))
    return out


def _obstacle_extents(run: RunData) -> list[np.ndarray]:
    """Corner points (2, 2) of the bounded obstacles at every pose they take (planar view)."""
    out = []
    pos = run.log["obstacle_position"] if run.has("obstacle_position") else None
    for j, built in enumerate(scene_shapes(run)):
        if built.shape is None or pos is None or j >= pos.shape[1]:
            continue
        c, r = built.shape.bounding_sphere()
        if not math.isfinite(r) or r > 5.0:
            continue
        p = pos[:, j, :2]
        quat = run.log["obstacle_quaternion"][0, j] if run.has("obstacle_quaternion") else None
        R = quaternion_matrices(quat) if quat is not None else np.eye(3)
        cw = p + (R @ c)[:2]
        out.append(np.stack([cw.min(axis=0) - r, cw.max(axis=0) + r]))
    return out


def _frame(run: RunData, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (lo, hi) corners of the xy window that holds everything drawn."""
    pts = [caps[..., :2].reshape(-1, 2) for caps, _, _ in _robots(run)]
    for key in ("reference_position", "follower_position"):
        if run.has(key):
            pts.append(run.log[key][idx, :2])
    pts.extend(_obstacle_extents(run))
    allp = np.concatenate(pts)
    return allp.min(axis=0) - MARGIN, allp.max(axis=0) + MARGIN


def _draw_obstacles(ax: Axes, run: RunData, grid: np.ndarray, i: int) -> None:
    """The zero sets of the obstacles at sample ``i``, filled inside, each in its colour."""
    shapes: list[Shape | None] = [built.shape for built in scene_shapes(run)]
    if not shapes:
        return
    pos = run.log["obstacle_position"][i] if run.has("obstacle_position") else None
    quat = run.log["obstacle_quaternion"][i] if run.has("obstacle_quaternion") else None
    for j, shape in enumerate(shapes):
        if shape is None:
            continue
        p = pos[j] if pos is not None and j < len(pos) else np.zeros(3)
        R = quaternion_matrices(quat[j]) if quat is not None and j < len(quat) else np.eye(3)
        with np.errstate(all="ignore"):
            v = np.asarray(shape.value((grid - p) @ R), dtype=float)
        if not (np.nanmin(v) <= 0.0 <= np.nanmax(v)):
            continue
        style = obstacle_style(j)
        ax.contourf(
            grid[..., 0], grid[..., 1], v, levels=[-np.inf, 0.0], colors=[style.color], alpha=0.4
        )
        ax.contour(
            grid[..., 0],
            grid[..., 1],
            v,
            levels=[0.0],
            colors=[style.color],
            linewidths=1.0,
            linestyles=[style.linestyle],
        )


def _capsule_outline(a: np.ndarray, b: np.ndarray, r: float, n: int = 10) -> np.ndarray:
    """Outline (2n, 2) of a planar capsule around segment a-b."""
    u = b - a
    ang = math.atan2(u[1], u[0])
    th1 = np.linspace(ang + math.pi / 2, ang + 3 * math.pi / 2, n)
    th2 = np.linspace(ang - math.pi / 2, ang + math.pi / 2, n)
    c1 = a + r * np.stack([np.cos(th1), np.sin(th1)], -1)
    c2 = b + r * np.stack([np.cos(th2), np.sin(th2)], -1)
    return np.concatenate([c1, c2])


def _draw_robot(ax: Axes, caps: np.ndarray, radii: np.ndarray, color: str) -> None:
    """One robot's capsules (K, 2, 3) at one instant, and its joints as dots."""
    for c in range(caps.shape[0]):
        outline = _capsule_outline(caps[c, 0, :2], caps[c, 1, :2], float(radii[c]))
        ax.add_patch(
            Polygon(outline, closed=True, facecolor=color, alpha=0.55, edgecolor=color, lw=0.8)
        )
    joints = np.concatenate([caps[:, 0, :2], caps[-1:, 1, :2]])
    ax.plot(joints[:, 0], joints[:, 1], "o", color="k", ms=2.5, zorder=4)


def _draw_distances(ax: Axes, run: RunData, i: int, norm: Normalize, rho0: float) -> None:
    """The closest-point lines within 2 rho0 at sample ``i``, coloured by distance."""
    w = run.witness()
    if w is None:
        return
    d = w.distance[i]  # (B, Q)
    show = d < 2 * rho0
    segs = np.stack([w.robot_point[i][..., :2][show], w.obstacle_point[i][..., :2][show]], axis=1)
    if len(segs):
        ax.add_collection(
            LineCollection(list(segs), colors=DISTANCE_CMAP(norm(d[show])), lw=1.2, zorder=5)
        )


def _draw_tool(ax: Axes, run: RunData, i: int) -> None:
    """The reference x_d (black cross) and the follower's tool x at sample ``i``."""
    if run.has("reference_position"):
        ref = run.log["reference_position"][i]
        ax.plot(
            ref[0],
            ref[1],
            "x",
            color=COLORS["reference"],
            ms=8,
            mew=2,
            zorder=6,
            label="reference x_d",
        )
    f = run.log["follower_position"][i]
    ax.plot(f[0], f[1], "o", color=COLORS["follower"], mec="k", ms=4, zorder=6, label="tool x")


def _title(run: RunData) -> str:
    parts = ["follower (orange)"]
    if run.has("leader_capsules"):
        parts.append("leader (blue)")
    if run.obstacles:
        parts.append("obstacles")
    if run.witness() is not None:
        parts.append("shortest-distance lines")
    return "Snapshots: " + ", ".join(parts)


def fig_planar_snapshots(run: RunData) -> Figure | None:
    """Snapshots of a planar run with the shortest-distance lines (figures 4.8, 4.10, 6.8)."""
    if not run.planar or not run.has("follower_capsules"):
        return None
    idx = _snapshot_indices(run, SNAPSHOTS)
    cols = 3 if len(idx) > 3 else len(idx)
    rows = math.ceil(len(idx) / cols)
    lo, hi = _frame(run, idx)
    aspect = float((hi - lo)[1] / max((hi - lo)[0], 1e-9))
    panel = (7.6 - 1.2) / cols
    fig = new_figure(7.6, min(panel * aspect, 4.0) * rows + 1.4)
    axs = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 220), np.linspace(lo[1], hi[1], 220))
    grid = np.stack([gx, gy, np.zeros_like(gx)], axis=-1)
    rho0 = run.rho0 or DEFAULT_RANGE
    norm = Normalize(vmin=0.0, vmax=rho0)
    for ax, i in zip(axs.flat, idx, strict=False):
        _draw_obstacles(ax, run, grid, i)
        for caps, radii, color in _robots(run):
            _draw_robot(ax, caps[i], radii, color)
        _draw_distances(ax, run, i, norm, rho0)
        _draw_tool(ax, run, i)
        ax.set_title(f"t = {run.t[i]:.2f} s", fontweight="normal")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.2)
    for ax in axs.flat[len(idx) :]:
        ax.set_visible(False)
    for ax in axs[-1]:
        ax.set_xlabel("x [m]")
    for ax in axs[:, 0]:
        ax.set_ylabel("y [m]")
    fig.suptitle(_title(run), fontweight="bold", fontsize=10)
    fig.colorbar(
        ScalarMappable(norm=norm, cmap=DISTANCE_CMAP),
        ax=axs,
        label="distance [m]",
        shrink=0.8,
        pad=0.01,
    )
    _obstacle_keys(axs.flat[0], run)
    figure_legend(fig, axs, loc="outside lower center")
    return finished(fig)


def _obstacle_keys(ax: Axes, run: RunData) -> None:
    """Legend entries (no data) naming each obstacle in its colour."""
    for j, o in enumerate(run.obstacles):
        style = obstacle_style(j)
        ax.fill([], [], color=style.color, alpha=0.4, label=str(o.get("name", f"obstacle {j}")))
