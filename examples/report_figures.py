"""The thesis's geometry figures (4.1-4.3, 4.9, 4.10) and the 1-D responses of 6.6.2 (6.5).

    .venv/bin/python examples/report_figures.py [--out runs/figures]

The shapes come from escort.geometry (R-function composites exactly as in section 4.1);
the scalar system of section 6.6.2 is integrated here with numpy: e'' = -kp e - kd e' + F
with a static obstacle at x = 1 and a constant reference beyond it, for the distance
repulsion (5.1) and the time-to-collision repulsion (5.4). The figures are drawn by
escort.viz.figures and written as PNG and SVG.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from escort.geometry import Box, Sphere, Superellipse, Union
from escort.viz.figures import (
    implicit_contour_figure,
    implicit_surface_figure,
    save_figure,
    scalar_response_figure,
)


def strange_cross():
    """Example 2 of section 4.1: two rectangles and four unit discs (figure 4.3)."""
    return Union(
        Box(center=(0.0, 0.0), half_extents=(2.0, 0.5)),
        Box(center=(0.0, 0.0), half_extents=(0.5, 2.0)),
        *(Sphere(center=c, radius=1.0) for c in ((2.0, 0.0), (-2.0, 0.0), (0.0, 2.0), (0.0, -2.0))),
    )


def scalar_responses(t_end: float = 6.0, dt: float = 1e-4):
    """x(t) of x'' = -kp (x - x_d) - kd x' + F for the repulsions (5.1) and (5.4).

    Obstacle at x = 1 (distance d = 1 - x), reference x_d = 1.5 behind it, start at rest at 0.
    """
    kp, kd, x_d = 4.0, 3.0, 1.5
    eta_d, rho0 = 0.02, 0.5  # (5.1): eta (1/d - 1/rho0) / d^2 for d <= rho0
    eta_t, t0 = 0.5, 1.0  # (5.4): eta (1/Tc - 1/T0) / Tc^2 for 0 < Tc = d / x' <= T0

    def distance(x, v):
        d = max(1.0 - x, 1e-6)
        return -eta_d * (1 / d - 1 / rho0) / d**2 if d <= rho0 else 0.0

    def time_to_collision(x, v):
        d = max(1.0 - x, 1e-6)
        if v <= 0:
            return 0.0
        tc = d / v
        return -eta_t * (1 / tc - 1 / t0) / tc**2 if tc <= t0 else 0.0

    t = np.arange(0.0, t_end, dt)
    out = {}
    for label, force in (
        ("distance repulsion (5.1)", distance),
        ("time-to-collision repulsion (5.4)", time_to_collision),
    ):
        x, v = 0.0, 0.0
        xs = np.empty_like(t)
        for i in range(len(t)):
            xs[i] = x
            a = -kp * (x - x_d) - kd * v + force(x, v)
            v += a * dt  # semi-implicit Euler: stable for the stiff repulsion at this step
            x = min(x + v * dt, 1.0 - 1e-6)
        out[label] = xs
    return t, out, x_d


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/figures"))
    args = parser.parse_args()
    cube = Box(center=(0.0, 0.0), half_extents=(0.5, 0.5))  # Z1(|x| - 1/2, |y| - 1/2)
    figures = {
        "fig4_1_cube": implicit_contour_figure(
            cube, title="A cube in R^2 as Z1 of two inequalities (figure 4.1)", levels=4
        ),
        "fig4_2_cube_surface": implicit_surface_figure(
            cube, title="Z1 of the cube (figure 4.2)", zlabel="Z1(x, y) [m]"
        ),
        "fig4_3_strange_cross": implicit_contour_figure(
            strange_cross(), (-3.5, 3.5), (-3.5, 3.5), title="A strange cross (figure 4.3)"
        ),
        "fig4_9_cube_squared": implicit_surface_figure(
            cube,
            transform=np.square,
            zlabel="Z^2 [m^2]",
            title="Z^2: steepest descent converges to the boundary (figure 4.9)",
        ),
        "fig4_10_superellipse": implicit_contour_figure(
            Superellipse(center=(0.0, 0.0), radii=(1.0, 0.2), exponent=4.0),
            (-1.3, 1.3),
            (-0.6, 0.6),
            title="Superellipse a = 1, b = 0.2 (figure 4.10)",
        ),
    }
    t, responses, x_d = scalar_responses()
    figures["fig6_5_scalar_responses"] = scalar_response_figure(
        t,
        responses,
        obstacle=1.0,
        reference=x_d,
        title="Scalar system near a static obstacle at x = 1 (figure 6.5)",
    )
    for name, fig in figures.items():
        for path in save_figure(fig, args.out, name):
            print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
