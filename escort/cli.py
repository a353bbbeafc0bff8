"""The ``escort`` command line.

Every user error is an :class:`~escort.errors.EscortError`: it is printed on one or two
lines, without a traceback, and the command exits with status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
from rich.console import Console
from rich.table import Table

from escort.errors import EscortError


def _fmt_deg(values: np.ndarray) -> str:
    return ", ".join(f"{v:g}" for v in np.round(np.rad2deg(values), 1))


def cmd_info(args: argparse.Namespace, console: Console) -> int:
    """Print the available robots and the KR16's home pose."""
    from escort.robots import ROBOTS

    table = Table(title="Robots", show_lines=False)
    for column in ("name", "DOF", "joint limits (deg)", "mass (kg)", "reach (m)", "capsules"):
        left = column in ("name", "joint limits (deg)")
        table.add_column(column, justify="left" if left else "right")
    robots = {name: factory() for name, factory in ROBOTS.items()}
    for name, robot in robots.items():
        limits = "\n".join(
            f"{lo:7.1f} .. {hi:6.1f}"
            for lo, hi in zip(np.rad2deg(robot.lower), np.rad2deg(robot.upper), strict=True)
        )
        table.add_row(
            name,
            str(robot.nq),
            limits,
            f"{robot.total_mass:.2f}",
            f"{robot.reach(samples=args.samples):.3f}",
            str(robot.n_capsules),
        )
    console.print(table)
    kr16 = robots["kr16"]
    T = kr16.fk(kr16.home)
    console.print(
        f"KR16 home pose: q = [{_fmt_deg(kr16.home)}] deg; flange at "
        f"{(np.round(T[:3, 3], 4) + 0.0).tolist()} m, "
        f"tool axis {(np.round(T[:3, 2], 4) + 0.0).tolist()}",
        highlight=False,
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    from escort import __version__

    parser = argparse.ArgumentParser(
        prog="escort",
        description="Coordinated control of robot manipulators with obstacle avoidance.",
    )
    parser.add_argument("--version", action="version", version=f"escort {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    info = sub.add_parser("info", help="list the available robots", description=cmd_info.__doc__)
    info.add_argument(
        "--samples",
        type=int,
        default=5000,
        help="random configurations used to estimate each robot's reach (default 5000)",
    )
    info.set_defaults(handler=cmd_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    console = Console()
    if not hasattr(args, "handler"):
        parser.print_help()
        return 0
    try:
        return int(args.handler(args, console) or 0)
    except EscortError as exc:
        Console(stderr=True).print(f"[bold red]escort:[/] {exc}", highlight=False)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
