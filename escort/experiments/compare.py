"""The avoidance laws side by side: ``escort compare SCENARIO... --methods field,cbf_qp``.

Each scenario runs once per method (its ``[avoidance]`` table rewritten, nothing else) and is
measured the same way, from the run's summary: collisions and the minimum clearance (the
exact coal judge: ``collision_steps``, ``min_clearance_m``), the RMS and final projected
position error, peak and RMS torque, how often the barrier QP relaxed a constraint or fell
back, and the median and p99 control-step time. The methods:

- ``field``: the thesis's repulsive fields, as the scenario file says;
- ``cbf_qp``: ``[avoidance] method = "cbf_qp"``, second-order barriers
  (escort.control.cbf_qp);
- ``velocity_damper``: the same QP with NEO's first-order damper,
  ``constraint = "velocity_damper"``.

A method that does not apply to a scenario (the barrier QP around a joint-space follower
law) gives a row that says so. :func:`compare` returns the rows; :func:`table`,
:func:`write_csv` and :func:`write_html` present them (the HTML page is self-contained).
"""

from __future__ import annotations

import csv
import html
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rich.table import Table

from escort.errors import UsageError
from escort.sim import schema
from escort.sim.runner import Result, run
from escort.sim.scenario import Scenario, load_scenario, locate

__all__ = [
    "COLUMNS",
    "METHODS",
    "Row",
    "compare",
    "table",
    "with_method",
    "write_csv",
    "write_html",
]

#: method -> the ``[avoidance]`` keys it sets (TOML literals).
METHODS: dict[str, dict[str, str]] = {
    "field": {},
    "cbf_qp": {"method": '"cbf_qp"'},
    "velocity_damper": {"method": '"cbf_qp"', "constraint": '"velocity_damper"'},
}


@dataclass
class Row:
    """One (scenario, method) run: its ``summary`` (empty when the method did not apply,
    ``note`` says why) and run directory."""

    scenario: str
    method: str
    summary: dict = field(default_factory=dict)
    note: str = ""
    run_dir: Path | None = None


def _ms(key: str) -> Callable[[dict], float | None]:
    return lambda s: None if s.get(key) is None else 1e3 * s[key]


#: (header, short header, unit, getter from a summary, format) of every column after the
#: scenario and the method; the terminal table uses the short headers.
COLUMNS: tuple[tuple[str, str, str, Callable[[dict], float | int | None], str], ...] = (
    ("collisions", "coll.", "steps", lambda s: s.get("collision_steps"), "{:d}"),
    ("min clearance", "min clr", "mm", _ms("min_clearance_m"), "{:.1f}"),
    ("RMS projected error", "RMS Pe", "mm", _ms("rms_projected_position_error_m"), "{:.2f}"),
    ("final projected error", "fin Pe", "mm", _ms("final_projected_position_error_m"), "{:.3f}"),
    ("RMS error", "RMS e", "mm", _ms("rms_position_error_m"), "{:.1f}"),
    ("peak torque", "peak τ", "N m", lambda s: s.get("max_torque_nm"), "{:.0f}"),
    ("RMS torque", "RMS τ", "N m", lambda s: s.get("rms_torque_nm"), "{:.0f}"),
    ("slack steps", "slack", "steps", lambda s: s.get("barrier_slack_steps"), "{:d}"),
    ("fallbacks", "fallb", "steps", lambda s: s.get("qp_fallback_steps"), "{:d}"),
    ("step median", "med", "µs", lambda s: s.get("control_step_us", {}).get("median"), "{:.0f}"),
    ("step p99", "p99", "µs", lambda s: s.get("control_step_us", {}).get("p99"), "{:.0f}"),
)


def cells(row: Row) -> list[str]:
    """The row's values as text ("-": not measured for this method; the note otherwise)."""
    if not row.summary:
        return [row.note] + [""] * (len(COLUMNS) - 1)
    out = []
    for _, _, _, get, fmt in COLUMNS:
        value = get(row.summary)
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            out.append("-")
        else:
            out.append(fmt.format(int(value) if fmt == "{:d}" else float(value)))
    return out


def with_method(scenario: Scenario, method: str) -> Scenario | str:
    """``scenario`` with the ``[avoidance]`` keys of ``method`` (:data:`METHODS`), or the
    reason it does not apply."""
    if method not in METHODS:
        raise UsageError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    values = METHODS[method]
    if not values:
        return scenario
    if not isinstance(scenario.spec.follower.controller, schema.TaskSpaceSpec):
        return "n/a (joint_space law)"
    text = set_avoidance_values(scenario.source.text, values)
    header = f"# escort compare: [avoidance] {', '.join(f'{k} = {v}' for k, v in values.items())}\n"
    return load_scenario(scenario.path, text=header + text)


def set_avoidance_values(text: str, values: dict[str, str]) -> str:
    """Replace (or add) ``key = literal`` lines in the ``[avoidance]`` table of a scenario's
    text (the table is added at the end when the file has none)."""
    lines = text.splitlines()
    for key, literal in values.items():
        source = "\n".join(lines)
        header = locate(source, ["avoidance"])
        line = locate(source, ["avoidance", key])
        if header is None:
            lines += ["", "[avoidance]", f"{key} = {literal}"]
        elif line is not None and line != header:
            lines[line - 1] = f"{key} = {literal}"
        else:
            lines.insert(header, f"{key} = {literal}")
    return "\n".join(lines) + "\n"


def compare(
    scenarios: Sequence[Scenario],
    methods: Sequence[str],
    *,
    out: Path | None = None,
    duration: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Row]:
    """Run every scenario with every method (run directories under ``out/<scenario>/<method>``
    when given, else in memory); ``duration`` [s] overrides every scenario's."""
    for method in methods:
        if method not in METHODS:
            raise UsageError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    rows = []
    for scenario in scenarios:
        for method in methods:
            variant = with_method(scenario, method)
            if isinstance(variant, str):
                rows.append(Row(scenario.name, method, note=variant))
                continue
            if progress is not None:
                progress(f"{scenario.name} with {method}")
            target: Path | bool = False if out is None else out / scenario.name / method
            result: Result = run(variant, out_dir=target, duration=duration, force=False)
            rows.append(Row(scenario.name, method, result.summary, run_dir=result.run_dir))
    return rows


def table(rows: Sequence[Row], title: str = "avoidance laws compared") -> Table:
    """The rows as a rich table."""
    out = Table(title=title)
    out.add_column("scenario", overflow="fold")
    out.add_column("method", overflow="fold")
    for _, short, unit, _, _ in COLUMNS:
        out.add_column(f"{short}\n[{unit}]", justify="right")
    for row in rows:
        out.add_row(row.scenario, row.method, *cells(row))
    return out


def write_csv(rows: Sequence[Row], path: Path) -> Path:
    """The rows as CSV, one header line (unit in brackets)."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["scenario", "method", *(f"{h} [{u}]" for h, _, u, _, _ in COLUMNS)])
        for row in rows:
            writer.writerow([row.scenario, row.method, *cells(row)])
    return path


def markdown(rows: Sequence[Row]) -> str:
    """The rows as a markdown table (the README shows one)."""
    header = ["scenario", "method", *(f"{h} [{u}]" for h, _, u, _, _ in COLUMNS)]
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    for row in rows:
        lines.append("| " + " | ".join([row.scenario, row.method, *cells(row)]) + " |")
    return "\n".join(lines) + "\n"


_STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; }
th, td { padding: 4px 10px; border-bottom: 1px solid #ddd; text-align: right; }
th { background: #f4f4f4; vertical-align: bottom; }
td.name, th.name { text-align: left; }
tr.first td { border-top: 2px solid #999; }
td.bad { color: #b00; font-weight: bold; }
td.note { text-align: left; color: #666; font-style: italic; }
.unit { font-weight: normal; color: #666; }
"""


def write_html(rows: Sequence[Row], path: Path, title: str = "avoidance laws compared") -> Path:
    """A self-contained page (inline style, no script, no external file) with the table and
    what its columns mean."""
    head = "".join(
        f'<th>{html.escape(h)}<br><span class="unit">[{html.escape(u)}]</span></th>'
        for h, _, u, _, _ in COLUMNS
    )
    body, previous = [], None
    for row in rows:
        values = cells(row)
        css = ' class="first"' if row.scenario != previous else ""
        previous = row.scenario
        tds = []
        if not row.summary:  # the method did not apply: say why across the columns
            tds.append(f'<td class="note" colspan="{len(COLUMNS)}">{html.escape(row.note)}</td>')
        else:
            for (header, _, _, _, _), value in zip(COLUMNS, values, strict=True):
                bad = header == "collisions" and value.isdigit() and value != "0"
                tds.append(f"<td{' class=bad' if bad else ''}>{html.escape(value)}</td>")
        body.append(
            f'<tr{css}><td class="name">{html.escape(row.scenario)}</td>'
            f'<td class="name">{html.escape(row.method)}</td>{"".join(tds)}</tr>'
        )
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{_STYLE}</style></head><body>
<h1>{html.escape(title)}</h1>
<table><thead><tr><th class="name">scenario</th><th class="name">method</th>{head}</tr></thead>
<tbody>
{chr(10).join(body)}
</tbody></table>
<p>Every scenario runs once per method, measured the same way (summary.json, docs/log-format.md):
collisions and the minimum clearance by the exact (coal) judge at every control step; the
projected error is the error on the free directions (the field law's projector; for the barrier
QP the tangent planes of the contacts, or I - n n<sup>T</sup> of the direction the QP pushed);
slack steps: steps where the QP relaxed a constraint; fallbacks: failed solves (braking);
step times: the control computation per step (median, p99).
field: the thesis's repulsive fields; cbf_qp: the control-barrier-function QP;
velocity_damper: the same QP with NEO's first-order damper (docs/control.md).</p>
</body></html>
"""
    path.write_text(page, encoding="utf-8")
    return path
