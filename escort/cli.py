"""The ``escort`` command line: ``run``, ``compare``, ``list``, ``info``, ``report``, ``open``.

Every user error is an :class:`~escort.errors.EscortError`: it is printed on one or two
lines, without a traceback, and the command exits with status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np
from rich.console import Console
from rich.table import Table

from escort.errors import EscortError, ScenarioError, UsageError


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


def cmd_list(args: argparse.Namespace, console: Console) -> int:
    """List the shipped scenarios with one-line descriptions."""
    from escort.sim.scenario import FLAGSHIP, SCENARIO_ROOT, load_scenario, shipped_scenarios

    shipped = shipped_scenarios()
    if not shipped:
        raise EscortError(f"no shipped scenarios found in {SCENARIO_ROOT} (a broken install?)")
    table = Table(title="Shipped scenarios")
    table.add_column("name")
    table.add_column("description")
    for name, path in shipped.items():
        description = load_scenario(path).description
        first = description.split(". ")[0].replace("\n", " ").strip()
        table.add_row(name + (" (flagship)" if name == FLAGSHIP else ""), first)
    console.print(table)
    return 0


def _summary_table(summary: dict) -> Table:
    table = Table(title=f"summary: {summary['scenario']}", show_header=False)
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in summary.items():
        if key in ("scenario", "stop_reason"):
            continue
        if isinstance(value, dict):
            value = ", ".join(f"{k} {v:.4g}" for k, v in value.items())
        elif isinstance(value, float):
            value = f"{value:.6g}"
        table.add_row(key, str(value))
    return table


def cmd_run(args: argparse.Namespace, console: Console) -> int:
    """Simulate a scenario and write its run directory (log, summary, report)."""
    from escort.run_dir import RunDirectory
    from escort.sim.runner import default_run_dir, marker, simulate, write_files
    from escort.sim.scenario import find_scenario, load_scenario

    for flag, value in (("--duration", args.duration),):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UsageError(f"{flag}: must be a positive number of seconds, got {value:g}")
    path = find_scenario(args.scenario)
    scenario = load_scenario(path)
    if args.duration is not None or args.seed is not None:
        scenario = scenario.with_overrides(duration=args.duration, seed=args.seed)
    directory = RunDirectory(args.out or default_run_dir(scenario), force=args.force)
    directory.check()  # before the first step: nothing is simulated for nothing
    report = scenario.spec.output.report and not args.no_report
    with directory.locked():
        if not args.quiet:
            console.print(f"running [bold]{scenario.name}[/] ({path})", highlight=False)
        result = simulate(scenario, quiet=args.quiet, console=Console(stderr=True))
        complete = not result.interrupted
        target = directory.target(complete)

        def fill(staging: Path) -> None:
            write_files(result, staging)
            if report:
                from escort.viz.report import write_report

                with _status(console, args.quiet, "writing the report"):
                    write_report(staging, shown_as=str(target))

        try:
            written = directory.write(fill, complete=complete, marker=marker(result))
        except KeyboardInterrupt:
            print(
                f"escort: interrupted while writing {target}; nothing of this run was written "
                "(a previous run there is untouched)",
                file=sys.stderr,
            )
            return 130
    result.run_dir = written
    if not args.quiet:
        console.print(_summary_table(result.summary))
        console.print(f"run directory: {written}", highlight=False, soft_wrap=True)
        if report:
            from escort.viz.report import report_url

            url = report_url(written / "report.html")
            console.print(f"report: {url}", highlight=False, soft_wrap=True)
    if result.stop_reason:
        kept = ""
        if written != directory.path:
            kept = f"; {directory.path} still holds the previous complete run"
        print(f"escort: stopped: {result.stop_reason} (in {written}{kept})", file=sys.stderr)
        return 130 if result.stop_reason.startswith("interrupted") else 1
    return 0


def _scenario_paths(names: Sequence[str]) -> list[Path]:
    """Scenario files from names, files or directories (every ``*.toml`` in one, sorted)."""
    from escort.sim.scenario import find_scenario

    paths: list[Path] = []
    for name in names:
        if Path(name).is_dir():
            found = sorted(Path(name).glob("*.toml"))
            if not found:
                raise UsageError(f"{name}: a directory without scenario files (*.toml)")
            paths += found
        else:
            paths.append(find_scenario(name))
    return paths


def cmd_compare(args: argparse.Namespace, console: Console) -> int:
    """Run scenarios with several avoidance laws and tabulate them side by side."""
    from escort.experiments.compare import (
        METHODS,
        compare,
        markdown,
        table,
        write_csv,
        write_html,
    )
    from escort.run_dir import RunDirectory
    from escort.sim.scenario import load_scenario

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration: must be a positive number of seconds, got {args.duration:g}")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS] or ([] if methods else ["(none)"])
    if unknown:
        raise UsageError(f"--methods: unknown method {unknown[0]!r}; known: {', '.join(METHODS)}")
    scenarios = [load_scenario(p) for p in _scenario_paths(args.scenarios)]
    out = args.out
    directory = RunDirectory(out, force=args.force)
    directory.check()
    progress = None if args.quiet else (lambda what: console.print(f"running {what}"))
    rows: list = []

    def fill(staging: Path) -> None:
        rows.extend(
            compare(scenarios, methods, out=staging, duration=args.duration, progress=progress)
        )
        write_csv(rows, staging / "compare.csv")
        write_html(rows, staging / "compare.html")
        (staging / "compare.md").write_text(markdown(rows))

    with directory.locked():
        written = directory.write(fill, complete=True, marker={"compare": methods})
    console.print(table(rows))
    console.print(f"table: {written / 'compare.csv'}, page: {written / 'compare.html'}")
    return 0


@contextlib.contextmanager
def _status(console: Console, quiet: bool, what: str) -> Iterator[None]:
    """A spinner with ``what`` while it runs (nothing when quiet or not on a terminal)."""
    if quiet or not console.is_terminal:
        yield
        return
    with console.status(what):
        yield


def _run_dir(value: str) -> Path:
    path = Path(value)
    if not (path / "log.npz").is_file():
        raise ScenarioError(f"{path}: not a run directory (no log.npz); see 'escort run --help'")
    return path


def cmd_report(args: argparse.Namespace, console: Console) -> int:
    """Rebuild the figures and report.html of a run directory."""
    from escort.viz.report import report_url, write_report

    run_dir = _run_dir(args.run_dir)
    with _status(console, False, "writing the report"):
        try:
            report = write_report(run_dir)
        except OSError as exc:  # not the temporary name the error was raised on
            raise EscortError(f"{run_dir}: cannot write its report: {exc.strerror or exc}") from exc
    console.print(f"report: {report_url(report)}", highlight=False, soft_wrap=True)
    return 0


def cmd_open(args: argparse.Namespace, console: Console) -> int:
    """Open a run's report in the desktop's browser (or print its file:// link)."""
    import webbrowser

    from escort.viz.report import report_url, write_report

    run_dir = _run_dir(args.run_dir)
    report = run_dir / "report.html"
    if not report.is_file():
        report = write_report(run_dir)
    url = report_url(report)
    opened = False
    try:
        opened = webbrowser.open(url)
    except webbrowser.Error:
        opened = False
    what = "opened" if opened else "open this in a browser"
    console.print(f"{what}: {url}", highlight=False, soft_wrap=True)
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with escort's one-line errors: ``escort: <what>; see 'escort run --help'``
    (exit status 2), instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        print(f"escort: {message}; see '{self.prog} --help'", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    from escort import __version__
    from escort.sim.scenario import FLAGSHIP

    parser = _Parser(
        prog="escort",
        description="Coordinated control of robot manipulators with obstacle avoidance.",
    )
    parser.add_argument("--version", action="version", version=f"escort {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    info = sub.add_parser("info", help="list the available robots", description=cmd_info.__doc__)
    info.add_argument(
        "--samples",
        type=int,
        default=5000,
        help="random configurations used to estimate each robot's reach (default 5000)",
    )
    info.set_defaults(handler=cmd_info)

    run = sub.add_parser(
        "run",
        help="simulate a scenario and write its run directory",
        description=f"{cmd_run.__doc__} With no SCENARIO, runs the flagship ({FLAGSHIP}).",
    )
    run.add_argument(
        "scenario", nargs="?", help="a scenario file or a shipped scenario's name (escort list)"
    )
    run.add_argument(
        "--out",
        type=Path,
        help="run directory (default runs/<scenario-stem>/): a new or empty directory, or one "
        "escort wrote",
    )
    run.add_argument(
        "--force", action="store_true", help="replace --out even if escort did not write it"
    )
    run.add_argument("--duration", type=float, help="override [scenario] duration [s]")
    run.add_argument("--seed", type=int, help="override [scenario] seed")
    run.add_argument("--no-report", action="store_true", help="do not write the report")
    run.add_argument("--quiet", action="store_true", help="no progress bar or summary table")
    run.set_defaults(handler=cmd_run)

    cmp = sub.add_parser(
        "compare",
        help="run scenarios with several avoidance laws, side by side",
        description=f"{cmd_compare.__doc__} Writes compare.csv, compare.md, compare.html and "
        "every run's directory (<scenario>/<method>/) into --out.",
    )
    cmp.add_argument(
        "scenarios",
        nargs="+",
        metavar="SCENARIO",
        help="scenario files, shipped names or directories of scenario files",
    )
    cmp.add_argument(
        "--methods",
        default="field,cbf_qp,velocity_damper",
        help="comma-separated: field, cbf_qp, velocity_damper (default: all three)",
    )
    cmp.add_argument("--out", type=Path, default=Path("runs/compare"), help="default runs/compare")
    cmp.add_argument(
        "--force", action="store_true", help="replace --out even if escort did not write it"
    )
    cmp.add_argument("--duration", type=float, help="override every scenario's duration [s]")
    cmp.add_argument("--quiet", action="store_true", help="no progress lines")
    cmp.set_defaults(handler=cmd_compare)

    lst = sub.add_parser("list", help="list the shipped scenarios", description=cmd_list.__doc__)
    lst.set_defaults(handler=cmd_list)

    rep = sub.add_parser("report", help="rebuild a run's report", description=cmd_report.__doc__)
    rep.add_argument("run_dir", help="a run directory (holding log.npz)")
    rep.set_defaults(handler=cmd_report)

    opn = sub.add_parser("open", help="open a run's report", description=cmd_open.__doc__)
    opn.add_argument("run_dir", help="a run directory (holding log.npz)")
    opn.set_defaults(handler=cmd_open)

    from escort.campaign.commands import add_parser as add_campaign_parser

    add_campaign_parser(sub)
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
        # plain print: no wrapping, so the message stays on its one or two lines
        print(f"escort: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # permissions, a full disk... where escort did not expect them
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"escort: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("escort: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
