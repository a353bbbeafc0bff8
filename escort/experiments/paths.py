"""The two paths of the control step, whole runs apart: do their logs agree? (issue 13)

``python -m escort.experiments.paths [SCENARIO ...] [--duration S] [--tol 1e-9]
[--method field cbf_qp velocity_damper]`` runs each
scenario (default: every thesis scenario, at full length; with each avoidance law given,
default its own) on the compiled path and on the
readable reference path (escort.compiled), in one process, and compares every logged
array but the timings: the largest difference relative to max(1, |value|) of each field,
and whether the same entries are non-finite. Prints a table (the worst field of each
scenario) and exits 1 when a scenario's logs differ by more than ``--tol``, 2 on bad input.
``make reproduce`` runs it after the reproduction: the claims are measured on the compiled
path, and this says they are the reference's too.

A log difference grows along a run where the dynamics amplify it (a contact switching on a
step earlier); the unit tests (tests/test_compiled.py) compare single steps from the same
state, this compares whole trajectories.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
from rich.console import Console
from rich.table import Table

from escort import compiled
from escort.errors import ScenarioError
from escort.experiments.compare import METHODS, with_method
from escort.sim.runner import simulate
from escort.sim.scenario import SCENARIO_ROOT, Scenario, load_scenario

__all__ = ["compare_logs", "main", "path_difference"]

#: log fields that measure time, not the run
TIMINGS = ("control_step_us",)


def compare_logs(fast: dict[str, np.ndarray], reference: dict[str, np.ndarray]) -> dict[str, float]:
    """Per field, the largest |fast - reference| / max(1, |reference|) (inf where the
    fields' shapes or non-finite entries differ); timings are left out."""
    out: dict[str, float] = {}
    for key in sorted(set(fast) | set(reference)):
        if key in TIMINGS or key.endswith("_us"):
            continue
        if key not in fast or key not in reference:
            out[key] = float("inf")
            continue
        a = np.asarray(reference[key])
        b = np.asarray(fast[key])
        if a.dtype.kind not in "fiub" or b.dtype.kind not in "fiub":
            out[key] = 0.0 if np.array_equal(a, b) else float("inf")
            continue
        a, b = a.astype(float), b.astype(float)
        if a.shape != b.shape:
            out[key] = float("inf")
            continue
        finite = np.isfinite(a)
        if not np.array_equal(finite, np.isfinite(b)) or not np.array_equal(
            a[~finite], b[~finite], equal_nan=True
        ):
            out[key] = float("inf")
            continue
        if not finite.any():
            out[key] = 0.0
            continue
        scale = np.maximum(1.0, np.abs(a[finite]))
        out[key] = float(np.max(np.abs(a[finite] - b[finite]) / scale))
    return out


def path_difference(scenario: Scenario) -> dict[str, float]:
    """:func:`compare_logs` of ``scenario`` run on both paths."""
    fast = simulate(scenario)
    with compiled.reference_path():
        reference = simulate(scenario)
    return compare_logs(fast.log, reference.log)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", help="names or paths (default: the thesis's)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds")
    parser.add_argument("--tol", type=float, default=1e-9, help="largest relative difference")
    parser.add_argument(
        "--method", nargs="+", choices=list(METHODS), default=None, help="avoidance laws"
    )
    args = parser.parse_args(argv)
    console = Console()
    names = args.scenarios or sorted(p.stem for p in (SCENARIO_ROOT / "thesis").glob("*.toml"))
    try:
        scenarios = [load_scenario(name) for name in names]
    except ScenarioError as err:
        console.print(f"[red]error:[/red] {err}")
        return 2
    if args.duration is not None:
        scenarios = [s.with_overrides(duration=args.duration) for s in scenarios]
    if args.method:
        runs = []
        for scenario in scenarios:
            for method in args.method:
                changed = with_method(scenario, method)
                if isinstance(changed, str):
                    console.print(f"[red]error:[/red] {scenario.name}: {changed}")
                    return 2
                runs.append((f"{scenario.name} ({method})", changed))
    else:
        runs = [(scenario.name, scenario) for scenario in scenarios]
    table = Table(title=f"logs of the compiled and the reference path (tolerance {args.tol:g})")
    for column in ("scenario", "fields", "worst field", "difference", ""):
        table.add_column(column)
    failed = 0
    for label, scenario in runs:
        diff = path_difference(scenario)
        worst = max(diff, key=lambda k: diff[k]) if diff else "-"
        value = diff.get(worst, 0.0)
        ok = value <= args.tol
        failed += not ok
        table.add_row(label, str(len(diff)), worst, f"{value:.2g}", "ok" if ok else "[red]DIFFERS")
    console.print(table)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
