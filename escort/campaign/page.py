"""The campaign's page, ``report.html``: self-contained (figures inlined as PNG), offline.

:func:`write_page` writes the tables (escort.campaign.results) and the page: the campaign,
the collision and divergence rates with 95 % confidence intervals (Wilson, and the exact
Clopper-Pearson upper bound) for all scenes, per field and per follower and leader robot;
the failure categories (collisions by body pair, divergences by cause, torque saturation,
loader and generator rejections, timeouts, crashes); histograms of the minimum clearance,
the RMS projected position error, the peak torque (absolute and as a fraction of its
limit), the control step's time and the recovery time; collisions
by obstacle speed (the stress family's figure of merit); the worst scenes and every failure,
linked to their scene files and, where kept, their own reports.
"""

from __future__ import annotations

import base64
import html
import io
import itertools
import json
import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from escort import run_dir as files
from escort.campaign.intervals import clopper_pearson, wilson
from escort.campaign.results import FAILED_STATUSES, failure_classes, worst, write_tables
from escort.campaign.store import CampaignStore

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: A campaign's record of one scene (escort.campaign.worker), as read from results/.
Record = dict[str, Any]

__all__ = ["export", "rate_rows", "rates_markdown", "write_page"]

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 70em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
td.l { text-align: left; }
h2 { margin-top: 1.8em; border-bottom: 1px solid #ddd; }
img { max-width: 100%; }
.small { color: #666; font-size: 0.9em; }
"""


def _esc(x: object) -> str:
    return html.escape(str(x))


def _table(header: list[str], rows: list[list[Any]], left: int = 1) -> str:
    head = "".join(f"<th>{_esc(h)}</th>" for h in header)
    body = []
    for row in rows:
        cells = [
            f'<td class="l">{c}</td>' if i < left else f"<td>{c}</td>" for i, c in enumerate(row)
        ]
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    _, cp_hi = clopper_pearson(k, n)
    if n == 0:
        return "-"
    return f"{k} ({_pct(k / n)}; {_pct(lo)}-{_pct(hi)}; &le; {_pct(cp_hi)})"


def _is_collision(r: dict) -> bool:
    return any(c.startswith("collision") for c in r.get("categories", []))


def _is_divergence(r: dict) -> bool:
    return r["status"] == "diverged"


def _lost_control(r: dict) -> bool:
    return "lost control" in r.get("categories", [])


def _group_value(record: dict, key: str) -> str:
    params = record.get("params", {})
    if key != "law":
        return str(params.get(key))
    method = params.get("method", "field")  # campaigns before the envelope's method: fields
    return f"field {params.get('field')}" if method == "field" else f"method {method}"


def rate_rows(records: list[dict]) -> list[tuple[str, int, int, int, int, int]]:
    """(group, scenes, collisions, divergences, unflagged losses of control, failures) for
    all scenes, per avoidance law (the field kind for the thesis's fields, else the method)
    and per follower and leader robot."""
    groups: list[tuple[str, list[dict]]] = [("all scenes", records)]
    for key, label in (("law", ""), ("follower", "follower "), ("leader", "leader ")):
        values = sorted({_group_value(r, key) for r in records})
        for v in values:
            groups.append((f"{label}{v}", [r for r in records if _group_value(r, key) == v]))
    return [
        (
            name,
            len(rs),
            sum(_is_collision(r) for r in rs),
            sum(_is_divergence(r) for r in rs),
            sum(_lost_control(r) for r in rs),
            sum(r["status"] in FAILED_STATUSES for r in rs),
        )
        for name, rs in groups
    ]


def _figure(plot: Callable[[Figure], None]) -> str:
    """An inline PNG <img> of a matplotlib figure drawn by ``plot(fig)``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6.4, 3.4), dpi=90)
    try:
        plot(fig)
        fig.tight_layout()
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png")
    finally:
        plt.close(fig)
    data = base64.b64encode(buffer.getvalue()).decode()
    return f'<img alt="figure" src="data:image/png;base64,{data}">'


def _values(records: list[dict], key: str) -> np.ndarray:
    """A summary field (or, failing that, a metric) of every record that has a finite one."""
    out = []
    for r in records:
        v = r.get("summary", {}).get(key, r.get("metrics", {}).get(key))
        if isinstance(v, dict):
            v = v.get("median")
        if isinstance(v, int | float) and math.isfinite(v):
            out.append(float(v))
    return np.array(out)


def _histogram(
    records: list[Record], key: str, xlabel: str, log: bool = False, split: str | None = None
) -> str:
    """A histogram figure of a summary field, one series per value of params[split] (or of
    the status, for ``split="status"``)."""

    def plot(fig: Figure) -> None:
        ax = fig.add_subplot()
        groups = {"all": records}
        if split:
            groups = {}
            for r in records:
                value = r["status"] if split == "status" else r["params"].get(split)
                groups.setdefault(str(value), []).append(r)
        data = {k: _values(v, key) for k, v in sorted(groups.items())}
        data = {k: v[v > 0] if log else v for k, v in data.items()}
        finite = [v for v in data.values() if len(v)]
        if not finite:
            ax.text(0.5, 0.5, "no data", ha="center", transform=ax.transAxes)
            return
        allv = np.concatenate(finite)
        bins = (
            np.geomspace(allv.min(), allv.max() * 1.0001, 40)
            if log and allv.min() > 0
            else np.linspace(allv.min(), allv.max() + 1e-12, 40)
        )
        for label, v in data.items():
            ax.hist(v, bins=bins.tolist(), alpha=0.6, label=f"{label} ({len(v)})")
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("scenes")
        ax.legend(fontsize=8)

    return _figure(plot)


def _speed_figure(records: list[Record]) -> str:
    """Collision rate by the scene's fastest obstacle speed (bins of 0.25 m/s)."""

    def plot(fig: Figure) -> None:
        ax = fig.add_subplot()
        speeds = np.array([r["params"].get("max_obstacle_speed_mps", 0.0) for r in records])
        hit = np.array([_is_collision(r) for r in records])
        edges = np.arange(0.0, max(speeds.max(initial=0.0), 0.25) + 0.25, 0.25)
        centers, rates, lows, highs = [], [], [], []
        for a, b in itertools.pairwise(edges):
            inside = (speeds >= a) & (speeds < b)
            n, k = int(inside.sum()), int(hit[inside].sum())
            if n:
                lo, hi = wilson(k, n)
                centers.append((a + b) / 2)
                rates.append(k / n)
                lows.append(k / n - lo)
                highs.append(hi - k / n)
        ax.errorbar(centers, rates, yerr=[lows, highs], fmt="o", capsize=3)
        ax.set_xlabel("fastest obstacle of the scene [m/s]")
        ax.set_ylabel("collision rate (95 % Wilson)")
        ax.set_ylim(-0.02, 1.02)

    return _figure(plot)


def _highest_safe_speed(records: list[Record]) -> str:
    speeds = sorted({round(r["params"].get("max_obstacle_speed_mps", 0.0), 2) for r in records})
    hit = [r["params"].get("max_obstacle_speed_mps", 0.0) for r in records if _is_collision(r)]
    first_hit = min(hit, default=math.inf)
    safe = [s for s in speeds if s < first_hit]
    if not safe:
        return "none: the slowest scene collided"
    return f"{max(safe):.2f} m/s (every scene whose fastest obstacle was slower had no collision)"


def _outrun_table(records: list[Record]) -> str:
    """Collisions split by whether the fastest obstacle was slower than the follower tool's
    escape speed (``escape_speed_mps``, :func:`escort.campaign.physics.escape_speed`), per
    follower; records without it (older campaigns) are left out, and said so."""
    known = [r for r in records if r["params"].get("escape_speed_mps") is not None]
    if not known:
        return "<p>Not recorded in these scenes (their generator predates escape_speed_mps).</p>"
    rows = []
    for follower in sorted({str(r["params"].get("follower")) for r in known}):
        of = [r for r in known if str(r["params"].get("follower")) == follower]
        cells: list[Any] = [_esc(follower)]
        for slower in (True, False):
            part = [
                r
                for r in of
                if (
                    r["params"].get("max_obstacle_speed_mps", 0.0)
                    <= r["params"]["escape_speed_mps"]
                )
                == slower
            ]
            k = sum(_is_collision(r) for r in part)
            cells.append(_rate(k, len(part)) if part else "-")
        rows.append(cells)
    note = f"<p class='small'>{len(records) - len(known)} scenes without the figure left out.</p>"
    table = _table(["follower", "obstacles the tool can outrun", "faster obstacles"], rows)
    return table + (note if len(known) < len(records) else "")


def _counts(header: str, counts: Counter[str]) -> str:
    if not counts:
        return "<p>None.</p>"
    return _table([header, "scenes"], [[_esc(k), v] for k, v in counts.most_common(40)])


def _categories(records: list[dict]) -> str:
    counts = Counter(c for r in records for c in r.get("categories", []))
    kinds: dict[str, Counter] = {
        "collision": Counter(),
        "divergence": Counter(),
        "other": Counter(),
    }
    for c, n in counts.items():
        kind = c.split(":", 1)[0] if c.split(":", 1)[0] in kinds else "other"
        kinds[kind][c.split(": ", 1)[1] if kind != "other" else c] += n
    out = [
        "<h3>Collisions by body pair</h3>",
        _counts("kind of body hit", _bodies_hit(records)),
        _counts("follower body / kind of body hit", _collision_kinds(records)),
        "<h3>Divergences by cause</h3>",
        _counts("cause", kinds["divergence"]),
        "<h3>Other categories</h3>",
        _counts("category", kinds["other"]),
    ]
    return "\n".join(out)


def _bodies_hit(records: list[dict]) -> Counter[str]:
    """Scenes with a collision against each kind of body (an obstacle's shape kind, the
    leader, the follower itself)."""
    out: Counter[str] = Counter()
    for r in records:
        out.update({kind.split(" / ", 1)[1] for kind in _collision_kinds([r])})
    return out


def _collision_kinds(records: list[dict]) -> Counter[str]:
    """Collisions by (follower capsule, kind of the other body: obstacle shape kind, leader
    link, self), one count per scene and kind."""
    out: Counter[str] = Counter()
    for r in records:
        out.update(
            c[len("collision: ") :] for c in failure_classes(r) if c.startswith("collision: ")
        )
    return out


def _generator_table(store: CampaignStore, records: list[dict]) -> str:
    reasons: Counter[str] = Counter()
    for r in records:
        raw = r.get("params", {}).get("generator_rejection_reasons")
        if raw:
            reasons.update(json.loads(raw) if isinstance(raw, str) else raw)
    if not reasons:
        return "<p>No draw was rejected.</p>"
    return _table(
        ["reason a draw was redrawn", "draws"], [[_esc(k), v] for k, v in reasons.most_common()]
    )


def _link(store: CampaignStore, stem: str, runs: bool = True) -> str:
    scene = f'<a href="scenes/{stem}.toml">{stem}</a>'
    if runs and (store.runs / stem / "report.html").is_file():
        scene += f' (<a href="runs/{stem}/report.html">report</a>)'
    return scene


def _fmt(v: object, digits: int = 4) -> str:
    return f"{v:.{digits}g}" if isinstance(v, int | float) else "-"


def _scene_rows(store: CampaignStore, records: list[Record], runs: bool = True) -> list[list[str]]:
    rows = []
    for r in records:
        s = r.get("summary", {})
        rows.append(
            [
                _link(store, r["stem"], runs),
                _esc(r["status"]),
                _esc(r["params"].get("follower", "")),
                _esc(r["params"].get("field", "")),
                _fmt(s.get("min_clearance_m")),
                _fmt(s.get("rms_projected_position_error_m")),
                _esc("; ".join(r.get("categories", []))[:160]),
            ]
        )
    return rows


def _rates_section(records: list[Record]) -> str:
    rows = [
        [_esc(name), n, _rate(c, n), _rate(d, n), _rate(lost, n), _rate(f, n)]
        for name, n, c, d, lost, f in rate_rows(records)
    ]
    header = ["scenes", "n", "collisions", "divergences", "lost control", "any failure"]
    return _table(header, rows)


#: The clear-view goal (issue 14): the target in clear sight this share of the time.
CLEAR_VIEW_GOAL = 0.99


def _clear_view_section(records: list[Record]) -> str:
    """The camera scenes' line of sight (docs/clear-view.md): a row for all and per law,
    then the histogram of the clear-view fraction."""
    with_camera = [r for r in records if "clear_view_fraction" in r.get("summary", {})]
    if not with_camera:
        return "<p>No scene carried a camera (envelope camera = false, or no look-at scene).</p>"
    groups: dict[str, list[Record]] = {"all": with_camera}
    for r in with_camera:
        groups.setdefault(_group_value(r, "law"), []).append(r)
    rows = []
    for name, group in groups.items():
        clear = _values(group, "clear_view_fraction")
        clear_feasible = _values(group, "clear_view_fraction_feasible")
        occlusion = _values(group, "longest_occlusion_s")
        rows.append(
            [
                _esc(name),
                len(group),
                _fmt(float(np.median(clear)) if len(clear) else None),
                _rate(int(np.sum(clear >= CLEAR_VIEW_GOAL)), len(clear)),
                _rate(int(np.sum(clear_feasible >= CLEAR_VIEW_GOAL)), len(clear_feasible)),
                _fmt(float(np.median(occlusion)) if len(occlusion) else None),
                _fmt(float(np.max(occlusion)) if len(occlusion) else None),
            ]
        )
    header = [
        "scenes with a camera",
        "n",
        "median clear-view fraction",
        f"clear \u2265 {CLEAR_VIEW_GOAL:g} of the time",
        "the same while the viewpoint was feasible",
        "median longest occlusion [s]",
        "longest occlusion [s]",
    ]
    return _table(header, rows) + _histogram(
        with_camera, "clear_view_fraction", "clear-view fraction of the run", split="field"
    )


def _header(campaign: dict, records: list[dict]) -> str:
    env = campaign["envelope"]
    wall = sum(r.get("wall_s", 0.0) or 0.0 for r in records)
    facts = [
        ("family", campaign["family"]),
        ("seed", campaign["seed"]),
        ("scenes finished", f"{len(records)} of {campaign['n']}"),
        ("simulated per scene", f"{campaign['duration']:g} s"),
        ("scene wall time, summed over workers", f"{wall / 3600:.2f} h"),
        ("followers / leaders", f"{', '.join(env['followers'])} / {', '.join(env['leaders'])}"),
        ("obstacles per scene", f"{env['obstacles'][0]}-{env['obstacles'][1]}"),
        ("fastest obstacle", f"{env['max_speed_mps']:g} m/s"),
        ("escort", campaign.get("escort", "")),
        ("code (escort.provenance)", _code_versions(records)),
    ]
    return _table(["", ""], [[_esc(k), _esc(v)] for k, v in facts], left=2)


def _code_versions(records: list[dict]) -> str:
    """The source digests of the records' code, with their counts when there are several."""
    counts = Counter(str(r.get("code", "not recorded")) for r in records)  # older records
    if len(counts) <= 1:
        return next(iter(counts), "")
    mixed = ", ".join(
        f"{code} ({n} scene{'' if n == 1 else 's'})" for code, n in counts.most_common()
    )
    return f"MIXED: {mixed}"


def write_page(store: CampaignStore, target: Path | None = None, runs: bool = True) -> Path:
    """results.csv, results.jsonl and report.html of a campaign directory (or of ``target``,
    with links to the kept runs only if ``runs``); the page's path."""
    campaign = store.campaign()
    records = store.records()
    write_tables(store, records)
    ran = [r for r in records if "summary" in r]
    failures = [r for r in records if r["status"] in FAILED_STATUSES]
    parts = [
        f"<h1>escort campaign: {_esc(campaign['family'])}, seed {campaign['seed']}</h1>",
        _header(campaign, records),
        "<h2>Rates</h2>",
        '<p class="small">Each cell: scenes with the event (rate; 95 % Wilson interval; '
        "&le; the exact 95 % Clopper-Pearson upper bound). Collisions are any exact "
        "clearance &le; 0 (obstacles, the leader's links, the follower itself); divergences "
        "are runs escort stopped (a non-finite or diverging state); lost control: runs escort "
        "did not stop whose joints went more than 0.1 rad past their limits or faster than "
        "twice their rated speed; failures add timeouts, crashes and rejections.</p>",
        _rates_section(records),
        "<h2>Failure categories</h2>",
        _categories(records),
        "<h3>Draws the generator redrew</h3>",
        _generator_table(store, records),
        "<h2>Distributions</h2>",
        _histogram(ran, "min_clearance_m", "minimum exact clearance [m]", split="status"),
        _histogram(
            ran,
            "rms_projected_position_error_m",
            "RMS projected position error [m]",
            log=True,
            split="follower",
        ),
        _histogram(
            ran,
            "peak_torque_fraction",
            "peak follower torque / its joint's limit",
            split="follower",
        ),
        _histogram(ran, "max_torque_nm", "peak follower torque [N m]", log=True, split="follower"),
        _histogram(ran, "control_step_us", "median control step [us]", log=True, split="follower"),
        _histogram(
            ran,
            "recovery_time_s",
            "recovery time: longest stretch with |P e| > 5 cm [s]",
            split="field",
        ),
        "<h2>Clear view</h2>",
        '<p class="small">Scenes whose follower carries a camera (look-at and offset '
        "objectives, envelope camera = true): the share of the run the exact line of sight "
        "from the camera to the leader's tool was clear (docs/clear-view.md); a viewpoint is "
        "feasible when its own sight line is clear. The line-of-sight term is "
        f"{'on' if campaign['envelope'].get('clear_view') else 'off'} in this campaign.</p>",
        _clear_view_section(ran),
        "<h2>Collisions by obstacle speed</h2>",
        f"<p>Highest fastest-obstacle speed with no collision: "
        f"{_esc(_highest_safe_speed(ran))}.</p>",
        _speed_figure(ran),
        '<p class="small">Collisions (95 % Wilson) by whether the scene\'s fastest obstacle '
        "is slower than the follower tool's escape speed at the start, the least speed its "
        "rated joint speeds give it in every direction (escape_speed_mps): a faster obstacle "
        "can be dodged but not always outrun.</p>",
        _outrun_table(ran),
        "<h2>Worst scenes that did not fail</h2>",
        _table(
            [
                "scene",
                "status",
                "follower",
                "field",
                "min clearance [m]",
                "RMS P e [m]",
                "categories",
            ],
            _scene_rows(store, worst(records, campaign.get("keep_worst", 10)), runs),
        ),
        f"<h2>Failures ({len(failures)})</h2>",
        _table(
            [
                "scene",
                "status",
                "follower",
                "field",
                "min clearance [m]",
                "RMS P e [m]",
                "categories",
            ],
            _scene_rows(store, failures, runs),
        ),
        '<p class="small">Each scene is an ordinary scenario file: <code>escort run '
        "scenes/STEM.toml</code> reproduces it. Tables: results.csv, results.jsonl.</p>",
    ]
    page = (
        '<!DOCTYPE html>\n<html><head><meta charset="utf-8">'
        f"<title>escort campaign {_esc(campaign['family'])} {campaign['seed']}</title>"
        f"<style>{STYLE}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n"
    )
    path = (target or store.root) / "report.html"
    files.write_atomic(path, page)
    return path


def rates_markdown(records: list[dict]) -> str:
    """The rates table (:func:`rate_rows`) in Markdown, for docs."""

    def cell(k: int, n: int) -> str:
        lo, hi = wilson(k, n)
        return f"{k} ({100 * k / n:.1f} %, {100 * lo:.1f}-{100 * hi:.1f} %)" if n else "-"

    lines = [
        "| scenes | n | collisions | divergences | lost control | any failure |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, n, c, d, lost, f in rate_rows(records):
        cells = " | ".join(cell(k, n) for k in (c, d, lost, f))
        lines.append(f"| {name} | {n} | {cells} |")
    return "\n".join(lines) + "\n"


def export(store: CampaignStore, target: Path) -> Path:
    """A copy of the campaign's results for documentation in ``target``: the page (without
    links to run directories, which stay behind), results.csv, and the scene files of the
    failures and the worst scenes it links to; the page's path."""
    import shutil

    target.mkdir(parents=True, exist_ok=True)
    (target / "scenes").mkdir(exist_ok=True)
    records = store.records()
    linked = [r for r in records if r["status"] in FAILED_STATUSES]
    linked += worst(records, store.campaign().get("keep_worst", 10))
    for r in linked:
        if not store.has_scene(r["stem"]):
            continue  # a scene the generator could not draw
        text, extra, _ = store.read_scene(r["stem"])
        files.write_atomic(target / "scenes" / f"{r['stem']}.toml", text)
        for name, content in extra.items():
            files.write_atomic(target / "scenes" / name, content)
    page = write_page(store, target, runs=False)
    shutil.copyfile(store.root / "results.csv", target / "results.csv")
    return page
