"""Browser tests: the real service (uvicorn + Huey worker + SQLite, from tests/app) driven by
Playwright through Debian's Chromium (/usr/bin/chromium, headless; no Playwright browser download).

Without Chromium or Playwright the tests skip with the reason, unless ``ARMCAL_REQUIRE_BROWSER=1``
(CI): then they fail. Screenshots and timings go to ``test-output/`` beside the repo's tests.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.app.conftest import REPO, Service, paper, paper_csv, setup_fields  # noqa: F401 (fixtures)

CHROMIUM = Path(os.environ.get("ARMCAL_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-quic",
                 "--no-first-run", "--disable-component-update", "--disable-sync",
                 # WebGL (scattergl) through the software rasteriser, since the GPU is off
                 "--enable-unsafe-swiftshader"]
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
    yield b
    b.close()


@pytest.fixture(scope="session")
def web(tmp_path_factory, browser):
    """The dashboard's service with two worker processes (started after the browser check)."""
    svc = Service(tmp_path_factory.mktemp("web"))
    svc.start_worker(workers=2)
    yield svc
    svc.stop()


class Page:
    """A Playwright page that records console errors and uncaught exceptions."""

    def __init__(self, page, base_url: str):
        self.page = page
        self.base = base_url
        self.errors: list[str] = []
        self.allowed: list[str] = []
        page.on("console", self._console)
        page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))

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
        """Wait until every plot container has data-rendered set by the page after Plotly drew."""
        self.page.wait_for_function(
            "() => { const p = [...document.querySelectorAll('.plot')];"
            " return p.length > 0 && p.every(e => e.dataset.rendered !== 'false'); }", timeout=timeout)
        return self.page.evaluate("Object.fromEntries([...document.querySelectorAll('.plot')]"
                                  ".map(e => [e.id, e.dataset.rendered]))")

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
