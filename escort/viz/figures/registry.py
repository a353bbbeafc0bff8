"""The run figures of the report, in report order, and the function that writes them.

Each :class:`FigureSpec` names a figure (its file stem in ``RUN_DIR/figures``), its title
and caption on the page (a text, or a function of the run when the words depend on it), the
thesis figure it mirrors and its maker: a function of a
:class:`~escort.viz.data.RunData` that returns ``None`` when the log lacks what it needs
(a run without obstacles has no clearance figure), never raising for a missing key.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from matplotlib import rc_context
from matplotlib.figure import Figure

from escort.viz.data import RunData, load_run
from escort.viz.figures.avoidance import fig_clearance, fig_repulsive_force
from escort.viz.figures.overview import fig_overview
from escort.viz.figures.paths import fig_path_3d, fig_path_projections
from escort.viz.figures.robot import fig_control_time, fig_det_j, fig_torques, torques_caption
from escort.viz.figures.snapshots import fig_planar_snapshots
from escort.viz.figures.tracking import fig_errors, fig_orientation, fig_position
from escort.viz.figures.view import fig_line_of_sight, line_of_sight_caption
from escort.viz.plotting import STYLE, save_figure

__all__ = ["RUN_FIGURES", "FigureInfo", "FigureSpec", "write_run_figures"]


@dataclass(frozen=True)
class FigureSpec:
    """A run figure: its file stem, title, caption, the thesis figure it mirrors, a maker."""

    name: str
    title: str
    caption: str | Callable[[RunData], str]
    thesis: str
    make: Callable[[RunData], Figure | None]

    def caption_for(self, run: RunData) -> str:
        """The caption of this figure for ``run``."""
        return self.caption if isinstance(self.caption, str) else self.caption(run)

    def info(self, run: RunData, files: tuple[Path, ...]) -> FigureInfo:
        """The figure as written for ``run``, in ``files``."""
        return FigureInfo(self.name, self.title, self.caption_for(run), self.thesis, files)


@dataclass(frozen=True)
class FigureInfo:
    """A figure written to disk: ``files`` holds one path per format (PNG first)."""

    name: str
    title: str
    caption: str
    thesis: str
    files: tuple[Path, ...]

    @property
    def png(self) -> Path | None:
        return next((f for f in self.files if f.suffix == ".png"), None)

    @property
    def svg(self) -> Path | None:
        return next((f for f in self.files if f.suffix == ".svg"), None)


#: The run figures in report order.
RUN_FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec(
        "overview",
        "Key values",
        "One position and orientation component (the "
        "reference's largest motion) of the reference, leader and follower, the error "
        "norms, the minimum clearance and det J on one time axis, like the thesis's "
        "chapter 7 plots.",
        "7.1, 7.4-7.7, 7.9, 7.12, 7.13",
        fig_overview,
    ),
    FigureSpec(
        "position",
        "Position",
        "Every component of the reference, leader and follower tool positions.",
        "7.1 (all components)",
        fig_position,
    ),
    FigureSpec(
        "orientation",
        "Orientation",
        "Roll-pitch-yaw angles of the reference, leader and follower tools (3.45).",
        "7.1 (all components)",
        fig_orientation,
    ),
    FigureSpec(
        "errors",
        "Errors",
        "Position error norm |e| (5.11) and the projected error "
        "|S(n) e| (6.11); geodesic orientation error and |Phi_e| (5.13). Shaded: "
        "within rho0 of an obstacle.",
        "6.7, 7.3-7.13",
        fig_errors,
    ),
    FigureSpec(
        "clearance",
        "Clearance",
        "Exact surface distance from the follower to each "
        "obstacle and to the leader (coal), the controller's estimate of the minimum, "
        "the influence band rho0 and contact events.",
        "7.4-7.13 (distance)",
        fig_clearance,
    ),
    FigureSpec(
        "line_of_sight",
        "Line of sight",
        line_of_sight_caption,
        "-",
        fig_line_of_sight,
    ),
    FigureSpec(
        "repulsive_force",
        "Repulsion",
        "Magnitude of the repulsion mapped to the end "
        "effector (5.33) and the number of active pairs.",
        "5.4, 7.4-7.7",
        fig_repulsive_force,
    ),
    FigureSpec(
        "det_j",
        "det J",
        "Determinant (3.37) and condition number of the follower's "
        "Jacobian: singular configurations.",
        "7.1 (det J)",
        fig_det_j,
    ),
    FigureSpec("torques", "Torques", torques_caption, "-", fig_torques),
    FigureSpec(
        "path_3d", "Path 3-D", "The reference and follower tool paths in 3-D.", "7.2", fig_path_3d
    ),
    FigureSpec(
        "path_projections",
        "Path projections",
        "The tool paths in the XY, XZ and YZ "
        "views, with the static walls seen edge-on (hatched: solid side).",
        "7.3",
        fig_path_projections,
    ),
    FigureSpec(
        "planar_snapshots",
        "Snapshots",
        "The planar robots at several instants "
        "(one at the closest approach) with the shortest-distance lines coloured by "
        "distance; black cross: the reference.",
        "4.8, 4.10, 6.8",
        fig_planar_snapshots,
    ),
    FigureSpec(
        "control_time",
        "Control time",
        "Wall time of the follower's control computation per logged step.",
        "-",
        fig_control_time,
    ),
)


def write_run_figures(
    run: RunData | str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    formats: Sequence[str] = ("png", "svg"),
    names: Iterable[str] | None = None,
) -> list[FigureInfo]:
    """Draw every applicable run figure into ``out_dir`` (default ``RUN_DIR/figures``).

    ``run`` is a run directory or its :class:`~escort.viz.data.RunData`; ``names`` limits
    the figures to those of :data:`RUN_FIGURES` named. Returns the figures written, in
    report order. A figure whose data the log lacks is skipped silently (e.g. the
    clearance figure of a run without obstacles).
    """
    data = run if isinstance(run, RunData) else load_run(run)
    out = Path(out_dir) if out_dir is not None else data.path / "figures"
    wanted = None if names is None else set(names)
    infos = []
    for spec in RUN_FIGURES:
        if wanted is not None and spec.name not in wanted:
            continue
        with rc_context(STYLE):
            fig = spec.make(data)
        if fig is None:
            continue
        files = save_figure(fig, out, spec.name, formats)
        infos.append(spec.info(data, files))
    return infos
