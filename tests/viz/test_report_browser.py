"""The report in a real browser: headless Chromium (Debian's package) driven by playwright.

Skipped only where Chromium or playwright-python is not installed; CI installs both
(``.ci/run`` installs the ``chromium`` package, the ``test`` extra brings playwright).
The test opens a report from disk with every network request refused and asserts: no
console errors, a 3-D canvas that is not blank, a scene that changes when the time slider
moves (and when playing), and every figure loaded; that a full-page capture right after
load and a printout hold every figure; that at 1280x800 the view's controls are above the
fold; and that in every shipped scenario nothing (the legend, the readouts) covers the
follower's tool in the 3-D view.
"""

from __future__ import annotations

import io
import re

import numpy as np
import pytest

from escort.sim.scenario import load_scenario, shipped_scenarios
from escort.viz.report import (
    CHROMIUM_ARGS,
    chromium_path,
    report_url,
    screenshot_report,
    write_report,
)

pytestmark = pytest.mark.browser

CHROMIUM = chromium_path()
try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover - the test extra installs it
    sync_playwright = None

if CHROMIUM is None:
    pytest.skip(
        "no Chromium here (apt-get install -y chromium): the report's browser test is skipped",
        allow_module_level=True,
    )
if sync_playwright is None:
    pytest.skip(
        "playwright-python is not installed (pip install -e '.[test]'): browser test skipped",
        allow_module_level=True,
    )


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_ARGS))
        yield b
        b.close()


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)


class _Session:
    """One page with console errors, page errors and refused requests recorded."""

    def __init__(self, browser, path, width=1280, height=900):
        self.page = browser.new_page(viewport={"width": width, "height": height})
        self.errors: list[str] = []
        self.network: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))
        self.page.route("**/*", self._route)
        self.page.goto(report_url(path), wait_until="load")
        self.page.wait_for_function("document.body.dataset.replay !== 'loading'", timeout=30000)

    def _route(self, route):
        url = route.request.url
        if url.startswith(("file:", "data:", "blob:")):
            route.continue_()
        else:
            self.network.append(url)
            route.abort()

    def canvas_shot(self) -> np.ndarray:
        self.page.evaluate("() => new Promise(r => requestAnimationFrame(() => r()))")
        return _pixels(self.page.locator("#viewer-canvas canvas").screenshot())

    def close(self):
        self.page.close()


@pytest.mark.parametrize("name", ["3d", "planar", "real"])
def test_report_in_chromium(browser, request, name):
    """Synthetic 3-D and planar runs (obstacles, lines) and a real flagship run."""
    if name == "real":
        path = request.getfixturevalue("real_report")
    else:
        path, _ = request.getfixturevalue("reports")[name]
    s = _Session(browser, path)
    try:
        page = s.page
        state = page.evaluate("document.body.dataset.replay")
        status = page.locator("#viewer-status").text_content()
        assert state == "ready", f"replay {state}: {status}; console: {s.errors}"

        # the 3-D canvas shows something (not a flat background)
        first = s.canvas_shot()
        assert first.shape[0] > 300
        assert first.shape[1] > 500
        assert first.std(axis=(0, 1)).mean() > 8.0, "the 3-D canvas is blank"

        # moving the time slider changes the scene
        frames = page.evaluate("window.escortReplay.frames")
        assert frames > 50 if name != "real" else frames > 30
        slider = page.locator("#time-slider")
        slider.fill(str(frames - 1))
        assert page.evaluate("window.escortReplay.frame") == frames - 1
        now, end = page.locator("#time-label").text_content().removesuffix(" s").split(" / ")
        assert now == end  # the last frame is the end of the run
        moved = s.canvas_shot()
        changed = np.mean(np.abs(moved - first).max(axis=2) > 24)
        assert changed > 0.002, f"the scene did not change with the slider ({changed:.4%})"

        # playing advances time
        slider.fill("0")
        page.locator("#play").click()
        page.wait_for_function("window.escortReplay.frame > 3", timeout=10000)
        page.locator("#play").click()

        # view buttons and toggles work without errors
        for view in ("top", "front", "side", "iso"):
            page.locator(f"[data-view={view}]").click()
        page.locator("[data-toggle=paths]").uncheck()

        # every figure is loaded
        figures = page.evaluate(
            "[...document.querySelectorAll('.figures img')]"
            ".map(i => [i.alt, i.complete && i.naturalWidth > 0])"
        )
        expected = len(list((path.parent / "figures").glob("*.png")))
        assert len(figures) == expected >= 9
        assert all(ok for _, ok in figures), [alt for alt, ok in figures if not ok]

        assert s.network == [], f"the report fetched {s.network}"
        assert s.errors == [], f"console errors: {s.errors}"
    finally:
        s.close()


def test_screenshot_report(reports, tmp_path):
    path, _ = reports["3d"]
    out = screenshot_report(path, tmp_path / "shot.png", width=1000, height=700)
    pixels = _pixels(out.read_bytes())
    assert pixels.shape == (700, 1000, 3)
    assert pixels.std() > 10


def _figure_boxes(page) -> list[tuple[str, list[float]]]:
    """(alt, [left, top, width, height]) of every figure image, in page coordinates."""
    return page.evaluate(
        "[...document.querySelectorAll('.figures img')].map(i => {"
        "const r = i.getBoundingClientRect();"
        "return [i.alt, [r.left + scrollX, r.top + scrollY, r.width, r.height]]; })"
    )


def test_a_full_page_capture_right_after_load_shows_every_figure(browser, reports):
    """Figures decoded lazily left 7-10 of 11 cards empty in such a capture."""
    path, _ = reports["3d"]
    s = _Session(browser, path, width=1280, height=800)
    try:
        pixels = _pixels(s.page.screenshot(full_page=True))
        boxes = _figure_boxes(s.page)
        assert len(boxes) >= 9
        for alt, (x, y, w, h) in boxes:
            card = pixels[int(y) : int(y + h), int(x) : int(x + w)]
            assert card.size > 0, alt
            assert card.std() > 10, f"figure {alt!r} is empty in the capture"
        assert s.errors == []
    finally:
        s.close()


def test_a_printout_holds_every_figure(browser, reports):
    """Printed (or saved as PDF), the page embeds every figure as an image, and the canvas."""
    path, _ = reports["3d"]
    s = _Session(browser, path, width=1280, height=800)
    try:
        figures = len(_figure_boxes(s.page))
        pdf = s.page.pdf(format="A4", print_background=True)
        images = len(re.findall(rb"/Subtype\s*/Image", pdf))
        assert images >= figures + 1, f"{images} images in the PDF for {figures} figures"
    finally:
        s.close()


def test_the_view_controls_are_above_the_fold_at_1280x800(browser, real_report):
    s = _Session(browser, real_report, width=1280, height=800)
    try:
        boxes = s.page.evaluate(
            "[...document.querySelectorAll('[data-view], #play, #time-slider')].map(e => {"
            "const r = e.getBoundingClientRect(); return [e.textContent || e.id, r.top, r.bottom];"
            "})"
        )
        assert len(boxes) == 6
        for name, top, bottom in boxes:
            assert top >= 0, name
            assert bottom <= 800, f"{name!r} is at {top:.0f}-{bottom:.0f} px"
    finally:
        s.close()


SHIPPED = sorted(shipped_scenarios().items())


@pytest.fixture(scope="module")
def shipped_reports(tmp_path_factory):
    """Every shipped scenario, run for 0.1 s, with its report page (no figures)."""
    from escort.sim.runner import run

    out = {}
    for name, scenario_path in SHIPPED:
        run_dir = tmp_path_factory.mktemp("shipped") / name
        run(load_scenario(scenario_path), out_dir=run_dir, duration=0.1)
        out[name] = write_report(run_dir, figures=False)
    return out


def test_nothing_covers_the_follower_tool_in_the_shipped_scenarios(browser, shipped_reports):
    """In the default view of every shipped scenario, at every frame, the follower's tool
    point is drawn inside the canvas and the page's topmost element there is the canvas
    itself: the 3-D legend (and the readouts) sometimes covered it."""
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    try:
        for name, path in shipped_reports.items():
            page.goto(report_url(path), wait_until="load")
            page.wait_for_function("document.body.dataset.replay !== 'loading'", timeout=30000)
            assert page.evaluate("document.body.dataset.replay") == "ready", name
            hits = page.evaluate(
                """() => {
                  const r = window.escortReplay, out = [];
                  const canvas = document.querySelector('#viewer-canvas canvas');
                  const box = canvas.getBoundingClientRect();
                  for (let i = 0; i < r.frames; i++) {
                    r.setFrame(i);
                    const p = r.toolOnScreen(i);
                    const inside = p.inFront && p.x > box.left && p.x < box.right &&
                      p.y > box.top && p.y < box.bottom;
                    const top = inside ? document.elementFromPoint(p.x, p.y) : null;
                    out.push([i, inside, top === canvas, top ? top.className || top.id : '']);
                  }
                  return out;
                }"""
            )
            assert hits, name
            for i, inside, bare, what in hits:
                assert inside, f"{name}: frame {i}: the tool is outside the view"
                assert bare, f"{name}: frame {i}: {what!r} covers the follower's tool"
    finally:
        page.close()


@pytest.fixture(scope="module")
def camera_reports(tmp_path_factory):
    """The ball crossing the camera's line of sight, 3 s, with the term and without."""
    from escort.sim.runner import run

    out = {}
    for name in ("ball-crossing", "ball-crossing-off"):
        run_dir = tmp_path_factory.mktemp("camera") / name
        result = run(load_scenario(name), out_dir=run_dir, duration=3.0)
        out[name] = (write_report(run_dir, figures=False), result)
    return out


def test_the_camera_view_renders_and_changes_as_the_replay_plays(browser, camera_reports):
    """The camera panel shows the scene from the camera (not a blank panel), its picture
    changes from frame to frame and while playing; the readouts say clear or blocked as
    the log has it, and the sight line's state follows the log at every frame."""
    for name, (path, result) in camera_reports.items():
        s = _Session(browser, path, width=1280, height=900)
        try:
            page = s.page
            assert page.evaluate("document.body.dataset.replay") == "ready", s.errors
            assert page.evaluate("window.escortReplay.cameraView !== null")
            box = page.locator("#camera-view canvas").bounding_box()
            assert box["width"] > 200
            assert box["height"] > 120
            frames = page.evaluate("window.escortReplay.frames")
            shots = {}
            for i in (0, frames // 2, frames - 1):
                page.evaluate(f"window.escortReplay.setFrame({i})")
                shots[i] = page.evaluate("window.escortReplay.cameraView.signature()")
                assert shots[i]["busy"] > 0.05, f"{name}: the camera view is blank at frame {i}"
            assert len({round(v["mean"], 2) for v in shots.values()}) == 3, shots
            # the readout and the sight line follow the log's line_of_sight_clear
            t = result.log["t"]
            clear = result.log["line_of_sight_clear"].all(axis=1)
            states = page.evaluate(
                "() => { const r = window.escortReplay, out = [];"
                " for (let i = 0; i < r.frames; i += 3) {"
                " r.setFrame(i); out.push([r.cameraView.clear(i),"
                " document.getElementById('hud-view').textContent,"
                " parseFloat(document.getElementById('time-label').textContent)]); }"
                " return out; }"
            )
            for shown, text, when in states:
                k = int(np.argmin(np.abs(t - when)))
                assert shown == bool(clear[k]), (name, when)
                assert text.startswith("clear" if shown else "blocked"), (name, when, text)
            if name.endswith("-off"):
                assert not all(c for c, _, _ in states), "the ball never blocked the baseline"
            else:
                assert all(c for c, _, _ in states)
            # playing changes the camera's picture
            page.evaluate("window.escortReplay.setFrame(0)")
            before = page.evaluate("window.escortReplay.cameraView.signature()")
            page.locator("#play").click()
            page.wait_for_function("window.escortReplay.frame > 20", timeout=20000)
            page.locator("#play").click()
            after = page.evaluate("window.escortReplay.cameraView.signature()")
            assert after["mean"] != before["mean"]
            assert s.network == []
            assert s.errors == [], s.errors
        finally:
            s.close()
