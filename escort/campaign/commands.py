"""``escort campaign run | report | generate``: the command line of a campaign.

Registered under ``escort campaign`` by :func:`add_parser` (escort.cli); each handler takes
the parsed arguments and a console and returns the exit status (0, or 130 after Ctrl-C);
errors are :class:`~escort.errors.EscortError` (exit status 2, one line).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from rich.console import Console

from escort.errors import UsageError

if TYPE_CHECKING:
    from escort.campaign.spec import Campaign

__all__ = ["add_parser"]

#: The parser class of escort's subcommands (escort.cli's, which reports errors its way).
Parser = TypeVar("Parser", bound=argparse.ArgumentParser)


def _campaign(args: argparse.Namespace) -> Campaign:
    from escort.campaign.spec import resolve_campaign

    return resolve_campaign(
        args.family,
        n=args.n,
        seed=args.seed,
        duration=args.duration,
        timeout_s=getattr(args, "timeout", None),
    )


def cmd_run(args: argparse.Namespace, console: Console) -> int:
    """Generate a campaign's scenes, run them on Dask, and write its tables and page."""
    from escort.campaign.execute import run_campaign
    from escort.viz.report import report_url

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: must be at least 1, got {args.workers}")
    if args.scheduler and (args.workers or args.serial):
        raise UsageError("--scheduler: give either an existing cluster or --workers/--serial")
    if args.serial and args.workers:
        raise UsageError("--serial: runs in this process, without the workers --workers asks for")
    campaign = _campaign(args)
    try:
        done = run_campaign(
            campaign,
            args.out,
            scheduler=args.scheduler,
            workers=args.workers,
            serial=args.serial,
            quiet=args.quiet,
        )
    except KeyboardInterrupt:
        console.print(f"interrupted: finished scenes are kept in {args.out}; rerun to resume")
        return 130
    console.print(
        f"{done.generated} scenes generated, {done.ran} run, {done.kept} run directories kept",
        highlight=False,
    )
    console.print(f"report: {report_url(done.page)}", highlight=False, soft_wrap=True)
    return 0


def cmd_report(args: argparse.Namespace, console: Console) -> int:
    """Rewrite a campaign directory's tables (CSV, JSON lines) and page from its results."""
    from escort.campaign.page import export, rates_markdown, write_page
    from escort.campaign.store import CampaignStore
    from escort.viz.report import report_url

    store = CampaignStore(args.dir)
    store.campaign()  # a clear error for a directory that is not a campaign
    page = write_page(store)
    console.print(f"report: {report_url(page)}", highlight=False, soft_wrap=True)
    if args.export is not None:
        copy = export(store, args.export)
        console.print(f"exported: {report_url(copy)}", highlight=False, soft_wrap=True)
    if args.markdown:
        print(rates_markdown(store.records()), end="")
    return 0


def cmd_generate(args: argparse.Namespace, console: Console) -> int:
    """Write a campaign's scenario files without running them."""
    from escort.campaign.generator import generate_scene

    campaign = _campaign(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for i in range(campaign.n):
        scene = generate_scene(
            campaign.envelope, campaign.family, campaign.seed, i, campaign.duration
        )
        for name, text in scene.files.items():
            (out / name).write_text(text)
        (out / f"{scene.stem}.toml").write_text(scene.text)
        if not args.quiet:
            console.print(f"{out / scene.stem}.toml", highlight=False)
    return 0


def _common(p: argparse.ArgumentParser, out_help: str) -> None:
    p.add_argument(
        "family", help="a family ('feasible' or 'stress') or a campaign file (docs/campaign.md)"
    )
    p.add_argument("--n", type=int, help="number of scenes (default: the file's, or 100)")
    p.add_argument("--seed", type=int, help="generator seed (default: the file's, or 0)")
    p.add_argument(
        "--duration",
        type=float,
        help="simulated time of each scene [s] (default: the file's, or 5; at least 0.1)",
    )
    p.add_argument("--out", type=Path, required=True, help=out_help)
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_parser(sub: argparse._SubParsersAction[Parser]) -> None:
    """The ``campaign`` command and its subcommands, on escort's subparsers ``sub``."""
    campaign = sub.add_parser(
        "campaign",
        help="random scenes on Dask, judged exactly (docs/campaign.md)",
        description="Measured safety at scale: generate scenes, run them, report the rates.",
    )
    inner = campaign.add_subparsers(dest="campaign_command", metavar="SUBCOMMAND")
    run = inner.add_parser("run", help=cmd_run.__doc__, description=cmd_run.__doc__)
    _common(run, "campaign directory (new, empty, or the same campaign's, to resume)")
    run.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:8786)")
    run.add_argument(
        "--workers", type=int, help="workers of the embedded cluster (default: one per core)"
    )
    run.add_argument("--serial", action="store_true", help="no Dask: one scene after another")
    run.add_argument(
        "--timeout",
        type=float,
        metavar="SECONDS",
        help="wall time a scene may take before it is killed and recorded (default: the "
        "file's, or 600)",
    )
    run.set_defaults(handler=cmd_run)
    rep = inner.add_parser("report", help=cmd_report.__doc__, description=cmd_report.__doc__)
    rep.add_argument("dir", type=Path, help="a campaign directory")
    rep.add_argument(
        "--export",
        type=Path,
        help="also copy the page, results.csv and the linked scene files here (for docs)",
    )
    rep.add_argument("--markdown", action="store_true", help="print the rates as Markdown")
    rep.set_defaults(handler=cmd_report)
    gen = inner.add_parser("generate", help=cmd_generate.__doc__, description=cmd_generate.__doc__)
    _common(gen, "directory for the scenario files")
    gen.set_defaults(handler=cmd_generate)

    def show_help(args: argparse.Namespace, console: Console) -> int:
        campaign.print_help()
        return 0

    campaign.set_defaults(handler=show_help)
