"""The dashboard on a server started with ARMCAL_API_TOKEN: it asks for the token, rejects a wrong
one, and with the right one lists, follows a job live over SSE (the cookie rides on EventSource)
and downloads."""
from __future__ import annotations

import pytest

from tests.app.conftest import Service

from .conftest import WIDE, Page

TOKEN = "lab token/+=1"


@pytest.fixture(scope="module")
def guarded(tmp_path_factory, browser):
    svc = Service(tmp_path_factory.mktemp("guarded-web"), api_token=TOKEN)
    svc.client.headers["Authorization"] = f"Bearer {TOKEN}"
    yield svc
    svc.stop()


def test_token_dialog_then_live_job_and_download(browser, guarded, paper_csv, setup_fields):
    ms = guarded.upload(paper_csv.read_bytes(), name="guarded session", **setup_fields).json()
    # no worker yet: the job stays queued, so its page has to follow it over the event stream
    (job,) = guarded.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
    context = browser.new_context(viewport=WIDE)
    page = Page(context.new_page(), guarded.url)
    page.allow_http_error(401)
    page.goto("/", ready=False)
    dialog = page.page.wait_for_selector("#token-dialog[open]")
    assert "ARMCAL_API_TOKEN" in dialog.inner_text()
    page.screenshot("token-dialog")
    page.page.fill("#token", "not the token")
    page.page.click("#token-submit")
    page.page.wait_for_selector("#token-dialog[open] >> text=not accepted")
    page.page.fill("#token", TOKEN)
    page.page.click("#token-submit")
    page.page.wait_for_selector("#app[data-ready='true']", state="attached")
    assert page.page.query_selector("#token-dialog") is None
    assert "guarded session" in page.page.inner_text("#app")

    page.goto(f"/jobs/{job['id']}")
    page.page.wait_for_selector("#progress-card")
    guarded.start_worker()
    page.page.wait_for_selector("#app[data-status='succeeded']", state="attached", timeout=60_000)
    page.wait_plots()
    assert page.page.query_selector("#metrics-table") is not None
    for link in page.page.query_selector_all("a[download]"):
        response = context.request.get(guarded.url + link.get_attribute("href"))
        assert response.status == 200, (link.get_attribute("href"), response.status)
    context.close()
    assert not page.errors, page.errors
