"""Browser tests: the real service (uvicorn + Huey worker + SQLite, from tests/app) driven by
Playwright through Debian's Chromium (/usr/bin/chromium, headless; no Playwright browser download).

Without Chromium or Playwright the tests skip with the reason, unless ``ARMCAL_REQUIRE_BROWSER=1``
(CI): then they fail. Screenshots and timings go to ``test-output/`` beside the repo's tests.
"""
from __future__ import annotations

import base64
import json
import os
from pathlib import Path

import pytest

from tests.app.conftest import REPO, Service, paper, paper_csv, setup_fields  # noqa: F401 (fixtures)

CHROMIUM = Path(os.environ.get("ARMCAL_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-quic",
                 "--no-first-run", "--disable-component-update", "--disable-sync",
                 # WebGL on (scattergl, scatter3d) through ANGLE's software rasteriser; no --disable-gpu,
                 # which would turn WebGL off and let the pages fall back to SVG unseen
                 "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
OUTPUT = REPO / "test-output"
SCREENSHOTS = OUTPUT / "screenshots"
WIDE = {"width": 1280, "height": 800}
NARROW = {"width": 420, "height": 860}


def _unavailable(reason: str):
    if os.environ.get("ARMCAL_REQUIRE_BROWSER") == "1":
        pytest.fail(f"ARMCAL_REQUIRE_BROWSER=1 but {reason} (run .ci/install-browser)", pytrace=False)
    pytest.skip(f"{reason}; install with `bash .ci/install-browser` to run the browser tests")


@pytest.fixture(scope="session")
def playwright_api():
    if not CHROMIUM.exists():
        _unavailable(f"no Chromium at {CHROMIUM}")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("the Python package 'playwright' is not installed")
    with sync_playwright() as pw:
        yield pw


@pytest.fixture(scope="session")
def browser(playwright_api):
    b = playwright_api.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
    page = b.new_page()
    webgl = page.evaluate("!!document.createElement('canvas').getContext('webgl')")
    page.close()
    if not webgl:
        b.close()
        _unavailable(f"Chromium at {CHROMIUM} has no WebGL with {' '.join(CHROMIUM_ARGS)}")
    yield b
    b.close()


@pytest.fixture(scope="session")
def web(tmp_path_factory, browser):
    """The dashboard's service with two worker processes (started after the browser check)."""
    svc = Service(tmp_path_factory.mktemp("web"))
    svc.start_worker(workers=2)
    yield svc
    svc.stop()


# every Content-Security-Policy violation becomes a console error (recorded as a test failure)
REPORT_CSP_VIOLATIONS = """document.addEventListener('securitypolicyviolation', (e) => console.error(
    `CSP violation: ${e.violatedDirective} blocked ${e.blockedURI || '(inline)'} in ${e.sourceFile}:${e.lineNumber}`));"""

# text nodes that are only "null" or "undefined": a missing value appended to the page as text
STRAY_TEXT = """(() => { const w = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT); const out = [];
    while (w.nextNode()) { const t = w.currentNode.nodeValue.trim(); if (t === 'null' || t === 'undefined')
        out.push(`${t} in <${w.currentNode.parentElement.tagName.toLowerCase()} id=${w.currentNode.parentElement.id}>`); }
    return out; })()"""

# the number of non-white pixels in a PNG (base64), counted by the page's own canvas
COUNT_INK = """async (b64) => {
    const img = new Image(); img.src = 'data:image/png;base64,' + b64; await img.decode();
    const c = document.createElement('canvas'); c.width = img.width; c.height = img.height;
    const ctx = c.getContext('2d'); ctx.drawImage(img, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data; let n = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i] < 245 || d[i + 1] < 245 || d[i + 2] < 245) n++;
    return n; }"""


# Chromium aborts requests in flight when the host's network interfaces change (tests/deploy
# creates docker networks in another worker) and logs this; it is no error of the page, and a
# figure it leaves undrawn still fails the test that waits for it.
HOST_NETWORK_EVENTS = ("net::ERR_NETWORK_CHANGED",)


class Page:
    """A Playwright page that records console errors, uncaught exceptions and CSP violations."""

    def __init__(self, page, base_url: str):
        self.page = page
        self.base = base_url
        self.errors: list[str] = []
        self.allowed: list[str] = list(HOST_NETWORK_EVENTS)
        page.on("console", self._console)
        page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        page.add_init_script(REPORT_CSP_VIOLATIONS)

    def _console(self, message) -> None:
        if message.type == "error" and not any(a in message.text for a in self.allowed):
            self.errors.append(f"console.{message.type}: {message.text}")

    def allow_http_error(self, status: int) -> None:
        """Chromium logs every 4xx response as a console error; allow the one a test provokes."""
        self.allowed.append(f"the server responded with a status of {status}")

    def goto(self, path: str, ready: bool = True):
        self.page.goto(self.base + path)
        if ready:
            self.page.wait_for_selector("#app[data-ready]", state="attached", timeout=30_000)

    def wait_plots(self, timeout: float = 60_000) -> dict:
        """Wait until every plot container has data-rendered set by the page after Plotly drew.

        Fails when Plotly shows its "WebGL is not supported" box anywhere, and when a figure the
        page calls drawn has a WebGL layer with nothing on it (the SVG layers hidden for the look).
        """
        self.page.wait_for_function(
            "() => { const p = [...document.querySelectorAll('.plot')];"
            " return p.length > 0 && p.every(e => e.dataset.rendered !== 'false'); }", timeout=timeout)
        boxes = self.page.evaluate("[...document.querySelectorAll('.no-webgl')].map(e => e.closest('.plot')?.id)")
        assert not boxes, f"Plotly's 'WebGL is not supported' box in {boxes}"
        stray = self.page.evaluate(STRAY_TEXT)
        assert not stray, f"a stray {stray} in the page (a null or undefined appended as text)"
        rendered = self.page.evaluate("Object.fromEntries([...document.querySelectorAll('.plot')]"
                                      ".map(e => [e.id, e.dataset.rendered]))")
        for plot_id, state in rendered.items():
            if state == "true":
                ink = self.webgl_ink(plot_id)
                assert ink is None or ink > 0, f"{plot_id}: the page says drawn, its WebGL layer is blank"
        return rendered

    def overlapping_labels(self, plot_id: str) -> list[str]:
        """Pairs of a figure's annotations (subplot titles) and its legend whose boxes overlap."""
        return self.page.evaluate("""(id) => {
            const plot = document.getElementById(id);
            const boxes = [...plot.querySelectorAll('g.annotation'), ...plot.querySelectorAll('g.legend')]
                .map(e => [e.textContent.slice(0, 40), e.getBoundingClientRect()]).filter(([, b]) => b.width && b.height);
            const out = [];
            for (let i = 0; i < boxes.length; i++) for (let j = i + 1; j < boxes.length; j++) {
                const [a, p] = boxes[i], [b, q] = boxes[j];
                if (Math.min(p.right, q.right) - Math.max(p.left, q.left) > 1 && Math.min(p.bottom, q.bottom) - Math.max(p.top, q.top) > 1)
                    out.push(`${a} / ${b}`);
            }
            return out; }""", plot_id)

    def table_fit(self, table_id: str) -> dict:
        """A table's scrollWidth against the clientWidth of its scrolling box, and each column
        heading's right edge against the box's right edge (px)."""
        return self.page.evaluate("""(id) => { const t = document.getElementById(id), box = t.closest('.table-wrap');
            const right = box.getBoundingClientRect().right;
            return {scroll: box.scrollWidth, client: box.clientWidth,
                    visible: [...t.querySelectorAll('thead tr:last-child th')].filter(th => th.getBoundingClientRect().width > 0)
                        .map(th => [th.textContent, th.getBoundingClientRect().right <= right + 1])}; }""", table_id)

    def webgl_ink(self, plot_id: str) -> int | None:
        """Non-white pixels of a plot's WebGL layer on screen (None: the plot has no WebGL canvas)."""
        target = self.page.locator(f"#{plot_id} .plot-target")
        if not target.locator(".gl-container canvas").count():
            return None
        target.scroll_into_view_if_needed()
        hide = "([id, v]) => document.querySelectorAll(`#${id} .main-svg`).forEach(s => { s.style.visibility = v; })"
        self.page.evaluate(hide, [plot_id, "hidden"])
        try:
            png = target.screenshot(animations="disabled")
        finally:
            self.page.evaluate(hide, [plot_id, ""])
        return self.page.evaluate(COUNT_INK, base64.b64encode(png).decode())

    def screenshot(self, name: str) -> Path:
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        path = SCREENSHOTS / f"{name}.png"
        self.page.screenshot(path=str(path), full_page=True)
        return path


@pytest.fixture
def page(browser, web):
    context = browser.new_context(viewport=WIDE)
    p = Page(context.new_page(), web.url)
    p.page.set_default_timeout(30_000)
    yield p
    context.close()
    assert not p.errors, "errors in the browser console:\n" + "\n".join(p.errors)


@pytest.fixture(scope="session")
def timings():
    """Collected timings, written to test-output/browser-timings.json at the end."""
    data: dict = {}
    yield data
    OUTPUT.mkdir(exist_ok=True)
    (OUTPUT / "browser-timings.json").write_text(json.dumps(data, indent=2) + "\n")
