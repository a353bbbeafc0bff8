"""The campaign's results table: one flat row per scene, as CSV and as JSON lines.

A row holds the scene's ``stem``, its ``status`` and failure ``categories``, every field of
its summary (escort's summary.json, nested keys joined by ``_``: ``control_step_us_p99``),
the outcome's metrics (escort.campaign.outcome), the scene's parameters (escort.campaign
generator: robots, distances, trajectory, objective, field, obstacles...), the worker's
``host``, ``code`` and ``wall_s``, and ``run_dir`` when its run directory was kept.
"""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Any

from escort import run_dir as files
from escort.campaign.store import CampaignStore
from escort.campaign.worker import TIMING_KEYS

__all__ = [
    "FAILED_STATUSES",
    "comparable",
    "failure_classes",
    "flat_row",
    "kept_failures",
    "worst",
    "write_tables",
]

#: Statuses that count as a failure of the scene.
FAILED_STATUSES = ("collision", "diverged", "lost control", "timeout", "crashed", "rejected")

#: Columns first in the tables, in this order; the others follow sorted.
LEADING = ("stem", "status", "categories", "follower", "leader", "field", "min_clearance_m")


def _flatten(prefix: str, value: object, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}_{k}" if prefix else k, v, out)
    elif isinstance(value, list):
        out[prefix] = json.dumps(value)
    else:
        out[prefix] = value


def flat_row(record: dict) -> dict:
    """The table row of one record (module docstring)."""
    row = {"stem": record["stem"], "status": record["status"]}
    row["categories"] = "; ".join(record.get("categories", []))
    row["failed"] = record["status"] in FAILED_STATUSES
    _flatten("", record.get("params", {}), row)
    summary = dict(record.get("summary", {}))
    summary.pop("scenario", None)
    _flatten("", summary, row)
    _flatten("", record.get("metrics", {}), row)
    for key in ("stop_reason", "host", "code", "wall_s", "run_dir"):
        if key in record:
            row[key] = record[key]
    if record.get("error"):
        row["error"] = str(record["error"]).strip().splitlines()[-1]
    return row


def _columns(rows: list[dict]) -> list[str]:
    seen = {k for row in rows for k in row}
    return [k for k in LEADING if k in seen] + sorted(seen - set(LEADING))


def write_tables(store: CampaignStore, records: list[dict]) -> list[dict]:
    """results.csv and results.jsonl of the campaign directory; the rows."""
    rows = [flat_row(r) for r in records]
    columns = _columns(rows)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    files.write_atomic(store.root / "results.csv", buffer.getvalue())
    lines = [json.dumps({k: row.get(k) for k in columns}) for row in rows]
    files.write_atomic(store.root / "results.jsonl", "\n".join(lines) + ("\n" if lines else ""))
    return rows


def _number(record: dict, key: str) -> float:
    value = record.get("summary", {}).get(key)
    return value if isinstance(value, int | float) and math.isfinite(value) else math.nan


def worst(records: list[dict], k: int) -> list[dict]:
    """The worst scenes that did not fail: the ``k`` with the smallest exact clearance and
    the ``k`` with the largest RMS projected position error (each scene once)."""
    ok = [r for r in records if r["status"] == "ok"]
    by_clearance = sorted(
        (r for r in ok if not math.isnan(_number(r, "min_clearance_m"))),
        key=lambda r: _number(r, "min_clearance_m"),
    )
    by_error = sorted(
        (r for r in ok if not math.isnan(_number(r, "rms_projected_position_error_m"))),
        key=lambda r: -_number(r, "rms_projected_position_error_m"),
    )
    out: dict[str, dict] = {}
    for r in by_clearance[:k] + by_error[:k]:
        out.setdefault(r["stem"], r)
    return list(out.values())


def comparable(record: dict) -> dict:
    """A record without what depends on the machine or the run's place (timings, host,
    run directory): equal for the same scene run anywhere."""
    out = {k: v for k, v in record.items() if k not in ("host", "wall_s", "run_dir")}
    out["summary"] = {k: v for k, v in record.get("summary", {}).items() if k not in TIMING_KEYS}
    return out


def _other_body(name: str) -> str:
    """The kind of the body a follower capsule hit: itself, the leader, or an obstacle's
    shape kind (generated obstacles are named "<kind> <index>")."""
    if name.endswith("(self)"):
        return "itself"
    if name.startswith("leader "):
        return "the leader"
    return name.rsplit(" ", 1)[0] if name.rsplit(" ", 1)[-1].isdigit() else name


def failure_classes(record: dict) -> set[str]:
    """The failure classes of a record: ``collision: <follower capsule> / <other kind>``
    per pair, ``divergence: <cause>``, and its status for the other failures."""
    out = set()
    for c in record.get("categories", []):
        if c.startswith("collision: "):
            mine, other = c[len("collision: ") :].split(" / ", 1)
            out.add(f"collision: {mine} / {_other_body(other)}")
        elif c.startswith("divergence: "):
            out.add(c)
    if record["status"] in FAILED_STATUSES and not out:
        out.add(record["status"])
    return out


def kept_failures(records: list[dict], per_class: int) -> list[dict]:
    """Up to ``per_class`` failures of each failure class (the first by scene), whose run
    directories a campaign keeps: every class is shown, the disk stays bounded."""
    chosen: dict[str, dict] = {}
    counts: dict[str, int] = {}
    for r in sorted(records, key=lambda r: r["stem"]):
        classes = failure_classes(r)
        if any(counts.get(c, 0) < per_class for c in classes):
            chosen[r["stem"]] = r
            for c in classes:
                counts[c] = counts.get(c, 0) + 1
    return list(chosen.values())
