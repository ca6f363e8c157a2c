"""The sessions page counts and pages every session (issue 20: it showed the newest 1000 of 10,000
with no count and no pager); the page number is kept in the URL."""
from __future__ import annotations

import sqlite3
from datetime import datetime, timedelta

import pytest

from tests.app.conftest import Service

from .conftest import WIDE, Page

N = 1234


@pytest.fixture(scope="module")
def many(tmp_path_factory, browser):
    svc = Service(tmp_path_factory.mktemp("many"))
    con = sqlite3.connect(svc.data_dir / "armcal.db", timeout=30)
    robot = con.execute("SELECT id FROM robot WHERE key = 'irb120'").fetchone()[0]
    start = datetime(2026, 1, 1)
    con.executemany("INSERT INTO measurement_session (id, name, robot_id, measurement, n_samples, n_joints, has_split, "
                    "setup, created_at) VALUES (?, ?, ?, 'cable', 0, 6, 0, '{\"anchor\": null, \"fix_anchor\": false, "
                    "\"tool\": null, \"fix_tool\": false, \"fit_offset\": true}', ?)",
                    [(i, f"session {i}", robot, (start + timedelta(seconds=i)).isoformat(" ")) for i in range(1, N + 1)])
    con.commit()
    con.close()
    yield svc
    svc.stop()


def _ids(page: Page) -> list[int]:
    return [int(x) for x in page.page.eval_on_selector_all("#sessions-table tbody tr", "rows => rows.map(r => r.dataset.sessionId)")]


def test_the_sessions_page_counts_and_pages_all_sessions(browser, many):
    context = browser.new_context(viewport=WIDE)
    page = Page(context.new_page(), many.url)
    page.goto("/")
    count = page.page.locator("#sessions-count")
    assert (count.get_attribute("data-count"), count.get_attribute("data-pages")) == (str(N), "25")
    assert "Sessions 1–50 of 1,234" in count.inner_text()
    assert _ids(page) == list(range(N, N - 50, -1))                   # newest first
    assert page.page.is_disabled("#pager-prev") and page.page.is_enabled("#pager-next")
    page.page.click("#pager-last")
    page.page.wait_for_selector("#sessions[data-page='25']")
    assert _ids(page) == list(range(N - 24 * 50, 0, -1))             # the oldest 34, down to session 1
    assert page.page.url.endswith("/?page=25") and page.page.is_disabled("#pager-next")
    page.page.click("#pager-prev")
    page.page.wait_for_selector("#sessions[data-page='24']")
    assert _ids(page)[0] == N - 23 * 50
    page.page.go_back()
    page.page.wait_for_selector("#sessions[data-page='25']")
    page.goto("/?page=3")
    page.page.wait_for_selector("#sessions[data-page='3']")
    assert _ids(page)[0] == N - 100
    context.close()
    assert not page.errors, page.errors
