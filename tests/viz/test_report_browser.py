"""The report in a real browser: headless Chromium (Debian's package) driven by playwright.

Skipped only where Chromium or playwright-python is not installed; CI installs both
(``.ci/run`` installs the ``chromium`` package, the ``test`` extra brings playwright).
The test opens a report from disk with every network request refused and asserts: no
console errors, a 3-D canvas that is not blank, a scene that changes when the time slider
moves (and when playing), and every figure loaded.
"""

from __future__ import annotations

import io

import numpy as np
import pytest

from escort.viz.report import CHROMIUM_ARGS, chromium_path, report_url, screenshot_report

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
