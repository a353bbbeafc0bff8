"""The colours of the report: one per series, the same in the figures and in the 3-D view.

The palette is Okabe and Ito's (*Color Universal Design*, 2008), chosen to stay apart for
readers with any of the common colour-vision deficiencies; the figures add line styles, so
that no series is told from another by its colour alone.

- the robots and the reference: the leader blue, the follower orange, the reference black
  (dashed in the figures, a dark dot and path in the 3-D view);
- contact is vermillion (the zero-clearance line, contact spans, saturated torques), and no
  other series uses it but a blocked line of sight, the camera's contact (a clear one is
  bluish green);
- each obstacle gets :func:`obstacle_style` ``(j)`` from its own colours, never the leader's,
  the follower's or contact's: its clearance curve, its outline in the path projections and
  the snapshots, and its body in the 3-D view share it;
- the other series of a figure (the projected error, the orientation error, ...) have colours
  of their own in :data:`COLORS`.

The 3-D view reads these through the page's replay data (``meta.colors``, escort/viz/replay.py),
so that there is one table of colours.
"""

from __future__ import annotations

from typing import NamedTuple

from matplotlib.colors import LinearSegmentedColormap

__all__ = [
    "COLORS",
    "DISTANCE_CMAP",
    "DISTANCE_STOPS",
    "OBSTACLE_COLORS",
    "OBSTACLE_LINESTYLES",
    "OKABE_ITO",
    "SeriesStyle",
    "obstacle_style",
]

#: Okabe-Ito's eight colours.
OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "bluish_green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "reddish_purple": "#CC79A7",
}

#: Series colours used consistently across figures and the 3-D replay.
COLORS = {
    "reference": OKABE_ITO["black"],
    "leader": OKABE_ITO["blue"],
    "follower": OKABE_ITO["orange"],
    "projected": OKABE_ITO["bluish_green"],
    "orientation": OKABE_ITO["reddish_purple"],
    "secondary": OKABE_ITO["sky_blue"],
    "repulsion": OKABE_ITO["reddish_purple"],
    "collision": OKABE_ITO["vermillion"],
    "band": OKABE_ITO["yellow"],
    "limit": "#6E6E6E",
    "estimate": OKABE_ITO["black"],
    "obstacle": "#8C8C8C",
    "sight_clear": OKABE_ITO["bluish_green"],
    "sight_blocked": OKABE_ITO["vermillion"],
    "viewpoint": OKABE_ITO["sky_blue"],
}

#: Colours of the obstacles, in turn: none is the leader's, the follower's, contact's or the
#: far end of the distance colours (bluish green), which the closest-point lines take.
OBSTACLE_COLORS = (
    OKABE_ITO["reddish_purple"],
    OKABE_ITO["sky_blue"],
    "#8C564B",  # tab10 brown and grey: Okabe-Ito has no more colours to spare
    "#7F7F7F",
)
#: Line styles of the obstacles, in turn once their colours are used up.
OBSTACLE_LINESTYLES = ("-", "--", "-.")


class SeriesStyle(NamedTuple):
    """How a series is drawn: its colour and its matplotlib line style."""

    color: str
    linestyle: str


def obstacle_style(j: int) -> SeriesStyle:
    """The colour and line style of obstacle ``j`` (scene.json order): colours first, then
    the next line style; distinct for the first 12 obstacles."""
    n = len(OBSTACLE_COLORS)
    return SeriesStyle(
        OBSTACLE_COLORS[j % n], OBSTACLE_LINESTYLES[(j // n) % len(OBSTACLE_LINESTYLES)]
    )


#: Distance colour stops (fraction of rho0, colour): contact vermillion, amber halfway,
#: bluish green at rho0 and beyond (no yellow: thin rods must show on a light background).
#: Shared with the page (the closest-point rods and their scale).
DISTANCE_STOPS = (
    (0.0, OKABE_ITO["vermillion"]),
    (0.5, OKABE_ITO["orange"]),
    (1.0, OKABE_ITO["bluish_green"]),
)

#: The distance colormap of the figures (the planar snapshots' lines), from DISTANCE_STOPS.
DISTANCE_CMAP = LinearSegmentedColormap.from_list("escort_distance", list(DISTANCE_STOPS))
