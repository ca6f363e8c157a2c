"""The dashboard on a server started with ARMCAL_API_TOKEN: the login form, the session cookie
(HttpOnly, SameSite=Strict: no page script reads it), a live job over SSE (the cookie rides on
EventSource) and downloads; and a page on another port of 127.0.0.1 (same site, so the browser
sends the cookie) that tries to cancel a job and upload a session is refused (issue 20)."""
from __future__ import annotations

import http.server
import threading
from functools import partial

import pytest

from tests.app.conftest import Service, free_port

from .conftest import WIDE, Page

TOKEN = "lab token/+=1"

ATTACK = """<!doctype html><html><head><title>attack</title></head><body><script>
(async () => {
  const api = "%(api)s";
  const out = {cookie: document.cookie};
  const form = new FormData();
  form.append("file", new Blob([%(csv)s], {type: "text/csv"}), "evil.csv");
  form.append("robot", "irb120");
  for (const [name, url, body] of [["cancel", `${api}/jobs/%(job)d/cancel`, undefined], ["upload", `${api}/sessions`, form]]) {
    try {
      await fetch(url, {method: "POST", mode: "no-cors", credentials: "include", body});
      out[name] = "sent";
    } catch (err) { out[name] = String(err); }
  }
  window.attack = out;
})();
</script></body></html>"""


@pytest.fixture(scope="module")
def guarded(tmp_path_factory, browser):
    svc = Service(tmp_path_factory.mktemp("guarded-web"), api_token=TOKEN)
    svc.client.headers["Authorization"] = f"Bearer {TOKEN}"
    yield svc
    svc.stop()


@pytest.fixture
def attacker(tmp_path):
    """A plain HTTP server on another port of 127.0.0.1 serving ``tmp_path``."""
    handler = partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield tmp_path, f"http://127.0.0.1:{server.server_port}"
    server.shutdown()


def _log_in(page: Page) -> None:
    page.allow_http_error(401)
    page.goto("/", ready=False)
    dialog = page.page.wait_for_selector("#token-dialog[open]")
    assert "ARMCAL_API_TOKEN" in dialog.inner_text()
    page.page.fill("#token", TOKEN)
    page.page.click("#token-submit")
    page.page.wait_for_selector("#app[data-ready='true']", state="attached")


def test_login_then_live_job_and_download(browser, guarded, paper_csv, setup_fields):
    ms = guarded.upload(paper_csv.read_bytes(), name="guarded session", **setup_fields).json()
    # no worker yet: the job stays queued, so its page has to follow it over the event stream
    (job,) = guarded.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
    context = browser.new_context(viewport=WIDE)
    page = Page(context.new_page(), guarded.url)
    page.allow_http_error(401)
    page.goto("/", ready=False)
    page.page.wait_for_selector("#token-dialog[open]")
    page.screenshot("token-dialog")
    page.page.fill("#token", "not the token")
    page.page.click("#token-submit")
    page.page.wait_for_selector("#token-dialog[open] >> text=not accepted")
    assert context.cookies() == []
    page.page.fill("#token", TOKEN)
    page.page.click("#token-submit")
    page.page.wait_for_selector("#app[data-ready='true']", state="attached")
    assert page.page.query_selector("#token-dialog") is None
    assert "guarded session" in page.page.inner_text("#app")
    (cookie,) = context.cookies()
    assert (cookie["name"], cookie["httpOnly"], cookie["sameSite"], cookie["path"], cookie["secure"]) == \
        ("armcal_session", True, "Strict", "/", False)
    assert TOKEN not in cookie["value"]
    assert page.page.evaluate("document.cookie") == ""              # no script of the page sees it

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


def test_a_page_on_another_port_can_neither_read_the_cookie_nor_change_data(browser, guarded, attacker,
                                                                             paper_csv, setup_fields):
    """fetch(..., {mode: "no-cors", credentials: "include"}) from http://127.0.0.1:<other port>: the
    browser sends the session cookie (same site), the server refuses by the Origin."""
    for proc in guarded.workers:                       # keep the victim job queued
        guarded.kill_worker(proc)
    guarded.workers.clear()
    ms = guarded.upload(paper_csv.read_bytes(), name="victim", **setup_fields).json()
    (job,) = guarded.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
    before = guarded.client.get("/sessions").json()["count"]
    folder, origin = attacker
    csv = paper_csv.read_text().replace("\n", "\\n")
    (folder / "attack.html").write_text(ATTACK % {"api": guarded.url + "/api/v1", "csv": f'"{csv}"', "job": job["id"]})
    context = browser.new_context(viewport=WIDE)
    page = Page(context.new_page(), guarded.url)
    _log_in(page)
    assert context.cookies()[0]["name"] == "armcal_session"
    page.page.goto(origin + "/attack.html")
    page.page.wait_for_function("() => window.attack && window.attack.upload", timeout=30_000)
    result = page.page.evaluate("window.attack")
    context.close()
    assert result == {"cookie": "", "cancel": "sent", "upload": "sent"}, result
    assert guarded.client.get(f"/jobs/{job['id']}").json()["status"] == "queued"
    assert guarded.client.get(f"/sessions/{ms['id']}").status_code == 200
    assert guarded.client.get("/sessions").json()["count"] == before
    log = guarded.logs[0].read_text()
    assert f'"POST /api/v1/jobs/{job["id"]}/cancel HTTP/1.1" 403' in log, "the cancel reached the server, refused"
    assert '"POST /api/v1/sessions HTTP/1.1" 403' in log
