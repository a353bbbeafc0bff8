"""Examples 1 and 2 of section 4.1 and figure 4.9: implicit shapes built with R-functions.

    .venv/bin/python examples/geometry_rfunctions.py [--out runs/geometry]

Writes fig4_1_unit_square.png (the boundary Z1 = 0 of the unit square), fig4_2_z1_surface.png
(the surface Z1(x, y)), fig4_3_strange_cross.png (Z2 of two rectangles and four discs) and
fig4_9_z_squared.png (Z^2 of the rotated box of (4.27)-(4.29), whose gradient field points
to the boundary from both sides, which is what makes the descent (4.10) globally convergent).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from escort.geometry import Box, Intersection, Sphere, Union


def unit_square():
    """Example 1: Z1(|x| - 1/2, |y| - 1/2) (slabs as long boxes)."""
    return Intersection(Box([0, 0], [0.5, 1e3]), Box([0, 0], [1e3, 0.5]))


def strange_cross():
    """Example 2: Z2(Z1(b1, b2), Z1(b3, b4), b5, b6, b7, b8)."""
    discs = [Sphere(c, 1.0) for c in ((2, 0), (-2, 0), (0, 2), (0, -2))]
    return Union(Box([0, 0], [2.0, 0.5]), Box([0, 0], [0.5, 2.0]), *discs)


def grid(lim, n=401):
    x = np.linspace(-lim, lim, n)
    X, Y = np.meshgrid(x, x)
    return X, Y, np.stack([X, Y], axis=-1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/geometry"))
    out = parser.parse_args().out
    out.mkdir(parents=True, exist_ok=True)

    X, Y, P = grid(1.0)
    Z = unit_square().value(P)
    fig, ax = plt.subplots(figsize=(4, 4))
    ax.contour(X, Y, Z, levels=[0.0], colors="k")
    ax.set(aspect="equal", xlabel="x", ylabel="y", title="Figure 4.1: Z1(b1, b2) = 0")
    fig.savefig(out / "fig4_1_unit_square.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    fig = plt.figure(figsize=(5, 4))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(X[::8, ::8], Y[::8, ::8], Z[::8, ::8], cmap="viridis", linewidth=0)
    ax.set(xlabel="x", ylabel="y", zlabel="Z1", title="Figure 4.2: Z1 of the unit square")
    fig.savefig(out / "fig4_2_z1_surface.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    X, Y, P = grid(3.5)
    Z = strange_cross().value(P)
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    ax.contourf(X, Y, Z < 0, levels=[0.5, 1.5], colors=["0.75"])
    ax.contour(X, Y, Z, levels=[0.0], colors="k")
    ax.set(aspect="equal", xlabel="x", ylabel="y", title="Figure 4.3: a strange cross")
    fig.savefig(out / "fig4_3_strange_cross.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    # Figure 4.9: Z^2 of the rotated box of (4.27)-(4.28) (our rotation is the thesis's -theta).
    box = Box([0.0, 0.0], [0.6, 0.3], -0.5, form="squared")
    X, Y, P = grid(1.2, 201)
    Z2 = box.value(P) ** 2
    fig = plt.figure(figsize=(5, 4))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(X[::4, ::4], Y[::4, ::4], Z2[::4, ::4], cmap="viridis", linewidth=0)
    ax.set(xlabel="x", ylabel="y", zlabel="Z^2", title="Figure 4.9: Z^2 of a rotated box")
    fig.savefig(out / "fig4_9_z_squared.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote 4 figures to {out}")


if __name__ == "__main__":
    main()
