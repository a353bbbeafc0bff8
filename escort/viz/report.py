"""The run report: one self-contained HTML page per run directory.

:func:`write_report` reads a run directory (``docs/log-format.md``), draws the figures
into ``figures/`` (PNG and SVG) and writes ``report.html``: a header with the scenario, its
description and the summary metrics, an interactive 3-D replay of both robots, the
obstacles, the reference and follower frames and the closest-point lines, the figures, and
links to the log files. The page works from disk with nothing fetched from the network:
three.js (vendored, ``assets/three-escort.min.js``, MIT), the viewer script, the style, the
replay data and the figures (as PNG data URIs) are all inlined.

:func:`screenshot_report` takes a PNG of a report in headless Chromium (playwright-python
driving Debian's ``/usr/bin/chromium``); :func:`report_url` is the ``file://`` link to print.
"""

from __future__ import annotations

import base64
import html
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from escort.errors import EscortError
from escort.geometry.ranges import DEFAULT_RANGE
from escort.run_dir import dir_mode, replace_directory, write_atomic
from escort.viz.data import RunData, load_run
from escort.viz.figures import RUN_FIGURES, FigureInfo, write_run_figures
from escort.viz.palette import COLORS, DISTANCE_STOPS
from escort.viz.replay import replay_payload

__all__ = [
    "CHROMIUM_ARGS",
    "THREE_VERSION",
    "chromium_path",
    "report_url",
    "screenshot_report",
    "write_report",
]

#: The vendored three.js (npm package ``three``), see escort/viz/assets/README.md.
THREE_VERSION = "0.170.0"

#: Flags for headless Chromium here: no sandbox (root in CI), software WebGL, no network
#: chatter from background services.
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)


# ---------------------------------------------------------------------------- summary
@dataclass(frozen=True)
class _Metric:
    key: str
    label: str
    unit: str
    scale: float = 1.0
    group: str = "Run"


#: Pairs of a body fixed to the base and a static obstacle: a constant, kept apart from the
#: headline clearance of the pairs that can come closer (summary ``static_min_clearance_m``).
_STATIC_LABEL = "static clearance (base-fixed bodies, static obstacles)"

_METRICS = (
    _Metric("duration_s", "simulated time", "s"),
    _Metric("steps", "control steps", "-"),
    _Metric("dt_s", "control period dt", "ms", 1e3),
    _Metric("interrupted", "interrupted", "-"),
    _Metric("nan_steps", "non-finite steps", "-"),
    _Metric("real_time_factor", "real-time factor", "×"),
    _Metric("wall_time_s", "wall time", "s"),
    _Metric("rms_position_error_m", "RMS position error |e|", "mm", 1e3, "Tracking"),
    _Metric("final_position_error_m", "final position error (last 1 s)", "mm", 1e3, "Tracking"),
    _Metric("rms_orientation_error_rad", "RMS orientation error", "rad", 1.0, "Tracking"),
    _Metric("final_orientation_error_rad", "final orientation error", "rad", 1.0, "Tracking"),
    _Metric(
        "rms_projected_position_error_m", "RMS projected error |S(n) e|", "mm", 1e3, "Tracking"
    ),
    _Metric("final_projected_position_error_m", "final projected error", "mm", 1e3, "Tracking"),
    _Metric("min_clearance_m", "minimum clearance (exact)", "mm", 1e3, "Obstacle avoidance"),
    _Metric("static_min_clearance_m", _STATIC_LABEL, "mm", 1e3, "Obstacle avoidance"),
    _Metric("collision_steps", "steps in contact (clearance <= 0)", "-", 1.0, "Obstacle avoidance"),
    _Metric("estimator_error_m", "estimator error", "mm", 1e3, "Obstacle avoidance"),
    _Metric("max_repulsive_force", "max repulsion |W_p|", "m/s²", 1.0, "Obstacle avoidance"),
    _Metric("clear_view_fraction", "clear view (fraction of the run)", "%", 100.0, "Camera"),
    _Metric("longest_occlusion_s", "longest occlusion", "s", 1.0, "Camera"),
    _Metric("in_view_fraction", "target in the field of view", "%", 100.0, "Camera"),
    _Metric("min_line_of_sight_clearance_m", "min line-of-sight clearance", "mm", 1e3, "Camera"),
    _Metric("reference_feasible_fraction", "nominal viewpoint feasible", "%", 100.0, "Camera"),
    _Metric(
        "clear_view_fraction_feasible", "clear view where it was feasible", "%", 100.0, "Camera"
    ),
    _Metric("longest_occlusion_feasible_s", "longest occlusion where feasible", "s", 1.0, "Camera"),
    _Metric("in_view_fraction_feasible", "in view where feasible", "%", 100.0, "Camera"),
    _Metric("rms_viewpoint_error_m", "RMS viewpoint error", "mm", 1e3, "Camera"),
    _Metric("max_line_of_sight_push", "max line-of-sight push |W_s|", "m/s²", 1.0, "Camera"),
    _Metric("max_torque_nm", "max follower torque", "N m", 1.0, "Robot"),
    _Metric("saturated_steps", "steps with a torque limit active", "-", 1.0, "Robot"),
    _Metric("min_det_j", "min |det J|", "-", 1.0, "Robot"),
    _Metric("control_step_us", "control step", "µs", 1.0, "Timing"),
)


def _fmt(value: object, scale: float = 1.0) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int) and scale == 1.0:
        return f"{value:,}".replace(",", "\u2009")
    if isinstance(value, (int, float)):
        v = float(value) * scale
        if v != v:
            return "NaN"
        if v == 0 or 1e-3 <= abs(v) < 1e6:
            return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.0f}"
        return f"{v:.3e}"
    if isinstance(value, dict):
        return "<br>".join(f"{html.escape(str(k))} {_fmt(v, scale)}" for k, v in value.items())
    return html.escape(str(value))


def _summary_rows(summary: dict[str, Any]) -> str:
    rows = []
    known = {m.key for m in _METRICS} | {"scenario", "stop_reason"}
    group = None
    for m in _METRICS:
        if m.key not in summary:
            continue
        if m.group != group:
            group = m.group
            rows.append(f'<tr class="group"><th colspan="3">{html.escape(group)}</th></tr>')
        rows.append(
            f"<tr><td>{html.escape(m.label)}</td>"
            f'<td class="value" data-key="{m.key}">{_fmt(summary[m.key], m.scale)}</td>'
            f'<td class="unit">{html.escape(m.unit)}</td></tr>'
        )
    others = [k for k in summary if k not in known]
    if others:
        rows.append('<tr class="group"><th colspan="3">Other</th></tr>')
        for k in others:
            rows.append(
                f"<tr><td>{html.escape(k)}</td>"
                f'<td class="value" data-key="{html.escape(k)}">{_fmt(summary[k])}</td>'
                f'<td class="unit"></td></tr>'
            )
    if not rows:
        rows.append('<tr><td colspan="3">no summary.json in this run directory</td></tr>')
    return "\n".join(rows)


def _badges(summary: dict[str, Any]) -> str:
    out = []
    if summary.get("interrupted"):
        out.append('<span class="badge warn">interrupted</span>')
    elif summary:
        out.append('<span class="badge">completed</span>')
    if summary.get("stop_reason"):
        out.append(
            f'<span class="badge warn">stopped: {html.escape(str(summary["stop_reason"]))}</span>'
        )
    if summary.get("nan_steps"):
        out.append(f'<span class="badge warn">{int(summary["nan_steps"])} non-finite steps</span>')
    if summary.get("collision_steps"):
        out.append(
            f'<span class="badge warn">{int(summary["collision_steps"])} steps in contact</span>'
        )
    elif "collision_steps" in summary:
        out.append('<span class="badge">no contact</span>')
    return " ".join(out)


# ---------------------------------------------------------------------------- assets
def _asset(name: str) -> str:
    return resources.files("escort.viz").joinpath("assets", name).read_text(encoding="utf-8")


def _script_safe(text: str) -> str:
    """Text that cannot end an inline <script> element early."""
    return text.replace("</", "<\\/")


def _size(n_bytes: int) -> str:
    """A file size for people: 532 B, 24.1 MB."""
    n = float(n_bytes)
    for unit in ("B", "kB", "MB"):
        if n < 1000:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"


def _png_size(data: bytes) -> tuple[int, int] | None:
    if data[:8] != b"\x89PNG\r\n\x1a\n" or len(data) < 24:
        return None
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def _existing_figures(run: RunData) -> list[FigureInfo]:
    """The figures already in RUN_DIR/figures (for ``write_report(figures=False)``)."""
    folder = run.path / "figures"
    if not folder.is_dir():
        return []
    infos = []
    seen = set()
    for spec in RUN_FIGURES:
        files = tuple(
            p for p in (folder / f"{spec.name}.png", folder / f"{spec.name}.svg") if p.is_file()
        )
        if files and files[0].suffix == ".png":
            infos.append(spec.info(run, files))
            seen.add(spec.name)
    for png in sorted(folder.glob("*.png")):
        if png.stem not in seen:
            svg = png.with_suffix(".svg")
            files = (png, svg) if svg.is_file() else (png,)
            infos.append(FigureInfo(png.stem, png.stem.replace("_", " "), "", "", files))
    return infos


def _figure_cards(run: RunData, infos: Sequence[FigureInfo]) -> str:
    cards = []
    for info in infos:
        png = info.png
        if png is None:
            continue
        data = png.read_bytes()
        wh = _png_size(data)
        dims = f' width="{wh[0]}" height="{wh[1]}"' if wh else ""
        uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
        links = " ".join(
            f'<a href="{html.escape(_rel(run, f))}">{f.suffix[1:].upper()}</a>' for f in info.files
        )
        thesis = (
            f" <span>(thesis figure {html.escape(info.thesis)})</span>"
            if info.thesis and info.thesis != "-"
            else ""
        )
        cards.append(
            f'<figure id="fig-{html.escape(info.name)}" data-figure="{html.escape(info.name)}">'
            # decoded with the page, not when scrolled to: a capture or a print holds them all
            f'<img src="{uri}" alt="{html.escape(info.title)}"{dims} loading="eager" '
            'decoding="sync">'
            f"<figcaption><b>{html.escape(info.title)}.</b> {html.escape(info.caption)}"
            f"{thesis} · {links}</figcaption></figure>"
        )
    if not cards:
        return '<p class="hint">No figures (rebuild with <code>escort report RUN_DIR</code>).</p>'
    return '<div class="figures">\n' + "\n".join(cards) + "\n</div>"


def _rel(run: RunData, path: Path) -> str:
    try:
        return path.resolve().relative_to(run.path.resolve()).as_posix()
    except ValueError:
        return path.resolve().as_uri()


def _file_links(run: RunData) -> str:
    links = []
    for name, what in (
        ("log.npz", "log (numpy .npz)"),
        ("scene.json", "scene"),
        ("summary.json", "summary"),
        ("scenario.toml", "scenario file"),
    ):
        p = run.path / name
        if p.is_file():
            links.append(
                f'<a href="{name}" title="{what}">{name}</a> '
                f"<small>({_size(p.stat().st_size)})</small>"
            )
    if (run.path / "figures").is_dir():
        links.append('<a href="figures/">figures/</a>')
    return " · ".join(links)


#: The colours of the world axes and of the frames' axes in the 3-D view (assets/report.js).
AXIS_COLORS = (("x", "#ff0000"), ("y", "#00bf00"), ("z", "#0000ff"))


def _swatch(color: str, label: str, css: str = "") -> str:
    return (
        f'<li><span class="swatch{css}" style="background:{color}"></span>{html.escape(label)}</li>'
    )


def _distance_scale(rho0: float) -> str:
    """The closest-point rods' colours: the gradient of palette.DISTANCE_STOPS, 0 to rho0."""
    stops = ", ".join(f"{color} {100 * f:g}%" for f, color in DISTANCE_STOPS)
    return (
        '<li class="scale">closest-point rods, by distance [m] (shown within 2 rho0)'
        f'<div class="gradient" style="background:linear-gradient(90deg, {stops})"></div>'
        f'<div class="gradient-labels"><span>0</span><span>{rho0 / 2:g}</span>'
        f"<span>rho0 = {rho0:g}</span></div></li>"
    )


def _legend(meta: dict[str, Any]) -> str:
    """The 3-D view's legend, beside the view (it never covers it): every colour drawn there,
    the axes and the grid."""
    items = [_swatch(COLORS["follower"], "follower (its tool path so far: the orange line)")]
    if "leader" in meta.get("robots", {}):
        items.append(_swatch(COLORS["leader"], "leader"))
    items.append(_swatch(COLORS["reference"], "reference x_d (its path: the dashed line)", " dot"))
    if meta.get("obstacles"):
        names = "".join(
            f'<span class="obstacle"><span class="swatch" style="background:{o["color"]}">'
            f"</span>{html.escape(o['name'])}</span>"
            for o in meta["obstacles"]
        )
        items.append(f'<li class="obstacles">obstacles: {names}</li>')
    axes = " ".join(f'<b style="color:{c}">{a}</b>' for a, c in AXIS_COLORS)
    items.append(
        f'<li><span class="axes">{axes}</span> axes, red green blue: the world frame at the '
        "origin; bold: the follower's tool x, R; thin: the reference x_d, R_d</li>"
    )
    grid = "on the floor (z = 0)" if not meta.get("planar") else "under the plane"
    items.append(f"<li>grid: 0.25 m squares {grid}, numbered in metres</li>")
    if meta.get("camera"):
        items.append(
            _swatch(COLORS["sight_clear"], "the camera's line of sight and field of view, clear")
            + _swatch(COLORS["sight_blocked"], "blocked")
        )
    if meta.get("lines"):
        items.append(_distance_scale(float(meta.get("rho0") or DEFAULT_RANGE)))
    return (
        '<div class="legend" id="viewer-legend" aria-label="legend of the 3-D view">'
        "<ul>" + "".join(items) + "</ul></div>"
    )


def _camera_panel(camera: dict[str, Any] | None) -> str:
    """The camera view: the scene rendered from the follower's camera, with its field of
    view, at every frame (report.js); empty without a ``[camera]``."""
    if not camera:
        return ""
    fov = f"{camera['horizontal_fov_deg']:g} x {camera['vertical_fov_deg']:g} deg"
    return (
        '<figure class="camera-panel" aria-label="camera view">'
        '<div id="camera-view"></div>'
        "<figcaption><b>Camera view</b>: what the operator sees, from the follower's camera "
        f'({fov}); line of sight <span id="camera-view-state">-</span></figcaption>'
        "</figure>"
    )


def _palette_css() -> str:
    """The page's colour variables, from escort.viz.palette (one table of colours)."""
    return (
        f":root {{ --accent: {COLORS['follower']}; --leader: {COLORS['leader']}; "
        f"--alarm: {COLORS['collision']}; }}"
    )


def _page(
    run: RunData, infos: Sequence[FigureInfo], meta: dict[str, Any], blob: bytes, shown_as: str
) -> str:
    from escort import __version__

    three = _asset("three-escort.min.js")
    title = html.escape(run.name)
    planar = " <small>planar</small>" if run.planar else ""
    scenario = (
        f'<details><summary>scenario.toml</summary><pre class="scenario">'
        f"{html.escape(run.scenario_text)}</pre></details>"
        if run.scenario_text
        else ""
    )
    hud_clear = (
        '<div><span>min clearance</span><span id="hud-clearance">-</span></div>'
        if "min_clearance" in meta["arrays"]
        else ""
    )
    static = run.summary.get("static_min_clearance_m")
    if hud_clear and isinstance(static, (int, float)):
        hud_clear += (
            f'<div title="{_STATIC_LABEL}"><span>static clearance</span>'
            f'<span id="hud-static-clearance">{static * 1e3:.0f} mm</span></div>'
        )
    camera = meta.get("camera")
    hud_view = '<div><span>view</span><span id="hud-view">-</span></div>' if camera else ""
    camera_toggle = (
        '<label><input type="checkbox" data-toggle="camera" checked> camera</label>'
        if camera
        else ""
    )
    rate = meta.get("rate_hz", 0.0)
    meta_json = _script_safe(json.dumps(meta, separators=(",", ":")))
    frames_b64 = base64.b64encode(blob).decode("ascii")
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="escort {html.escape(__version__)}">
<title>{title} — escort run report</title>
<style>
{_asset("report.css")}
{_palette_css()}
</style>
</head>
<body data-replay="loading">
<header class="top">
  <h1>{title}{planar} <small>escort run report</small> {_badges(run.summary)}</h1>
  <p class="description">{html.escape(run.description)}</p>
  <nav class="files">Files: {_file_links(run)}</nav>
</header>
<main>
<section id="replay">
  <h2>3-D replay <small style="font-weight:normal;color:#5b6675">({meta["frames"]} frames,
  {rate:.3g} Hz display rate, {meta["duration"]:.2f} s simulated)</small></h2>
  <div class="summary-wrap">
  <div id="viewer" style="flex:1 1 640px;min-width:320px">
    <div id="viewer-canvas">
      <div id="viewer-status">Loading the 3-D replay…</div>
    </div>
    <div class="controls">
      <button id="play" type="button" aria-pressed="false">▶ Play</button>
      <input id="time-slider" type="range" min="0" max="0" step="1" value="0"
        aria-label="time">
      <span class="time" id="time-label">0.00 s</span>
      <label>speed <select id="speed" aria-label="playback speed"></select></label>
      <label><input id="loop" type="checkbox"> loop</label>
      <span class="group">view
        <button type="button" data-view="iso">3-D</button>
        <button type="button" data-view="top">top</button>
        <button type="button" data-view="front">front</button>
        <button type="button" data-view="side">side</button></span>
      <span class="group">
        <label><input type="checkbox" data-toggle="leader" checked> leader</label>
        <label><input type="checkbox" data-toggle-walls checked> obstacles</label>
        <label><input type="checkbox" data-toggle="lines" checked> distances</label>
        <label><input type="checkbox" data-toggle="frames" checked> frames</label>
        <label><input type="checkbox" data-toggle="paths" checked> paths</label>
        {camera_toggle}</span>
    </div>
  </div>
  <div class="side">
    {_camera_panel(camera)}
    <div class="hud" aria-live="polite">
      <div><span>t</span><span id="hud-time">-</span></div>
      <div><span>|e|</span><span id="hud-error">-</span></div>
      {hud_clear}
      {hud_view}
    </div>
    {_legend(meta)}
    <table class="metrics" id="summary">
      <thead><tr><th>summary metric</th><th style="text-align:right">value</th><th>unit</th></tr>
      </thead>
      <tbody>
{_summary_rows(run.summary)}
      </tbody>
    </table>
  </div>
  </div>
  <p class="hint">Drag to orbit, scroll to zoom, right-drag to pan; space: play/pause,
  arrow keys: one frame. The rods join the closest points of a follower capsule and an
  obstacle (or a leader capsule). Half-spaces are drawn as their boundary planes. Each
  colour is its series' colour in the figures below. Units: m, s.</p>
</section>
<section id="figures-section">
  <h2>Figures</h2>
  {_figure_cards(run, infos)}
</section>
<section id="files">
  <h2>Files</h2>
  <p>{_file_links(run)}. Read the log with <code>numpy.load("log.npz")</code>; its keys,
  shapes and units are described in escort's <code>docs/log-format.md</code>.</p>
  {scenario}
</section>
<footer>Written by escort {html.escape(__version__)}. 3-D view: three.js {THREE_VERSION}
(MIT licence, © three.js authors), inlined. Rebuild this page with
<code>escort report {html.escape(shown_as)}</code>.</footer>
</main>
<script type="application/json" id="escort-meta">{meta_json}</script>
<script type="application/octet-stream" id="escort-frames">{frames_b64}</script>
<script>{_script_safe(three)}</script>
<script>{_script_safe(_asset("report.js"))}</script>
</body>
</html>
"""


# ---------------------------------------------------------------------------- API
def write_report(
    run_dir: str | os.PathLike[str], *, figures: bool = True, shown_as: str | None = None
) -> Path:
    """Write ``RUN_DIR/report.html`` (and, with ``figures``, ``RUN_DIR/figures/``).

    Reads ``log.npz``, ``scene.json``, ``summary.json`` and ``scenario.toml`` of a run
    directory (docs/log-format.md). With ``figures=False`` the figures already in
    ``figures/`` are embedded as they are (none if there are none). The figures are drawn
    into a new folder that replaces ``figures/`` only when every one is written, and the page
    is written under a temporary name and renamed into place: an interrupted rebuild leaves
    the previous report whole. ``shown_as`` is how the page names the run directory (default:
    ``run_dir`` as given). Returns the report's path.

    Raises :class:`~escort.errors.EscortError` when ``run_dir`` is not a run directory.
    """
    run = load_run(run_dir)
    infos = _redraw_figures(run) if figures else _existing_figures(run)
    meta, blob = replay_payload(run)
    page = _page(run, infos, meta, blob, str(run_dir) if shown_as is None else shown_as)
    out = run.path / "report.html"
    write_atomic(out, page)
    return out


def _redraw_figures(run: RunData) -> list[FigureInfo]:
    """Every figure, drawn into a staging folder that then replaces ``figures/``."""
    final = run.path / "figures"
    staging = Path(tempfile.mkdtemp(prefix=".figures-", dir=run.path))
    try:
        infos = write_run_figures(run, staging)
        staging.chmod(dir_mode())
        replace_directory(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return [replace(info, files=tuple(final / Path(f).name for f in info.files)) for info in infos]


def report_url(report_path: str | os.PathLike[str]) -> str:
    """The ``file://`` URL of a report (to print for people at a desk)."""
    return Path(report_path).resolve().as_uri()


def chromium_path() -> str | None:
    """The Chromium executable to drive: ``$ESCORT_CHROMIUM``, /usr/bin/chromium, or PATH."""
    env = os.environ.get("ESCORT_CHROMIUM")
    if env and Path(env).is_file():
        return env
    if Path("/usr/bin/chromium").is_file():
        return "/usr/bin/chromium"
    return shutil.which("chromium") or shutil.which("chromium-browser")


def screenshot_report(
    report_path: str | os.PathLike[str],
    png_path: str | os.PathLike[str],
    *,
    width: int = 1280,
    height: int = 800,
    frame: float | None = 0.5,
    full_page: bool = False,
    timeout_s: float = 60.0,
) -> Path:
    """Save a PNG of a report as headless Chromium shows it (viewport ``width`` x ``height``).

    ``frame`` moves the replay to that fraction of the run first (``None``: leave it at the
    start). Needs playwright-python (``pip install playwright``; no browser download) and
    Debian's ``chromium`` package. Raises :class:`~escort.errors.EscortError` when either
    is missing or the page does not load.
    """
    report = Path(report_path)
    if not report.is_file():
        raise EscortError(f"{report}: no such report")
    exe = chromium_path()
    if exe is None:
        raise EscortError("screenshot_report needs Chromium: apt-get install -y chromium")
    try:
        from playwright.sync_api import Error as PlaywrightError
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        raise EscortError("screenshot_report needs playwright: pip install playwright") from exc
    out = Path(png_path)
    out.parent.mkdir(parents=True, exist_ok=True)

    def capture() -> bytes:
        # In a thread of its own: playwright's sync API refuses to run inside an event loop
        # (a notebook, or another playwright session of the caller's).
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=exe, args=list(CHROMIUM_ARGS))
            try:
                page = browser.new_page(viewport={"width": width, "height": height})
                page.goto(report_url(report), wait_until="load", timeout=timeout_s * 1e3)
                page.wait_for_function(
                    "document.body.dataset.replay !== 'loading'", timeout=timeout_s * 1e3
                )
                if frame is not None:
                    page.evaluate(
                        "f => window.escortReplay && window.escortReplay.setFrame("
                        "Math.round(f * (window.escortReplay.frames - 1)))",
                        frame,
                    )
                page.wait_for_timeout(200)
                return page.screenshot(full_page=full_page, type="png")
            finally:
                browser.close()

    try:
        with ThreadPoolExecutor(max_workers=1) as pool:
            data = pool.submit(capture).result()
    except PlaywrightError as exc:
        raise EscortError(f"screenshot of {report} failed: {exc}") from exc
    write_atomic(out, data)
    return out
