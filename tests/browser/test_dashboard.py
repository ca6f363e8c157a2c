"""The dashboard in Chromium: upload (picker, drag-and-drop, bad file), calibrate from the page,
live progress to the result, numbers equal to the API's, every plot drawn, compare, screenshots."""
from __future__ import annotations

import dataclasses
import time

import pytest

from .conftest import NARROW, OUTPUT, WIDE

QUICK = ["lm", "ukf", "rbf"]


def api_sessions(web) -> list[dict]:
    return web.client.get("/sessions", params={"limit": 1000}).json()["data"]


def upload_through_page(page, csv_path, setup_fields, name: str):
    page.goto("/")
    page.page.set_input_files("#file", str(csv_path))
    page.page.fill("#name", name)
    page.page.fill("#anchor", setup_fields["anchor"])
    page.page.fill("#tool", setup_fields["tool"])
    page.page.click("#upload-button")
    page.page.wait_for_url("**/sessions/*")
    page.page.wait_for_selector("#app[data-ready='true']", state="attached")
    return int(page.page.url.rstrip("/").rsplit("/", 1)[1])


@pytest.fixture(scope="module")
def session_id(browser, web, paper_csv, setup_fields):
    """The paper session, uploaded through the page's file picker."""
    context = browser.new_context(viewport=WIDE)
    from .conftest import Page
    page = Page(context.new_page(), web.url)
    sid = upload_through_page(page, paper_csv, setup_fields, "paper (picker)")
    context.close()
    assert not page.errors, page.errors
    return sid


def test_upload_with_file_picker_shows_the_session(page, web, session_id):
    page.goto(f"/sessions/{session_id}")
    rendered = page.wait_plots()
    assert rendered == {"plot-positions": "true", "plot-measurements": "true"}
    assert page.page.text_content("#summary [data-field=points]") == "120"
    s = web.client.get(f"/sessions/{session_id}").json()
    assert s["name"] == "paper (picker)" and s["n_samples"] == 120 and s["anchor"] is not None
    page.screenshot("session-1280")


def test_upload_by_drag_and_drop(page, web, paper_csv):
    page.goto("/")
    before = len(api_sessions(web))
    content = paper_csv.read_text()
    page.page.evaluate("""(content) => {
        const dt = new DataTransfer();
        dt.items.add(new File([content], "dropped.csv", { type: "text/csv" }));
        const zone = document.getElementById("dropzone");
        zone.dispatchEvent(new DragEvent("dragover", { dataTransfer: dt, bubbles: true, cancelable: true }));
        zone.dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
    }""", content)
    assert "dropped.csv" in page.page.text_content("#file-name")
    page.page.click("#upload-button")
    page.page.wait_for_url("**/sessions/*")
    sessions = api_sessions(web)
    assert len(sessions) == before + 1 and sessions[0]["filename"] == "dropped.csv"
    assert sessions[0]["name"] == "dropped.csv"


def test_bad_upload_shows_row_and_column_and_creates_nothing(page, web, paper_csv, tmp_path):
    lines = paper_csv.read_text().splitlines()
    header = lines[0].split(",")
    row = lines[5].split(",")
    row[header.index("q3")] = "abc"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], *lines[1:5], ",".join(row), *lines[6:]]) + "\n")
    before = len(api_sessions(web))
    page.goto("/")
    page.allow_http_error(422)
    page.page.set_input_files("#file", str(bad))
    page.page.click("#upload-button")
    error = page.page.locator("#file-error")
    error.wait_for(state="visible")
    message = error.text_content()
    assert "row 5" in message and "q3" in message, message
    assert page.page.get_attribute("#file", "aria-invalid") == "true"
    # the message sits next to the file input, inside the drop zone
    assert page.page.locator("#dropzone #file-error").count() == 1
    assert page.page.url.rstrip("/") == web.url and len(api_sessions(web)) == before
    page.screenshot("sessions-bad-upload-1280")


def _wait_runs_final(page, n: int, timeout: float):
    page.page.wait_for_function(
        f"() => {{ const b = document.getElementById('jobs'); return b && b.dataset.allFinal === 'true'"
        f" && b.querySelectorAll('tr[data-job-id]').length >= {n}; }}", timeout=timeout)


def _page_numbers(page, selector: str) -> list[tuple]:
    return page.page.evaluate(f"""[...document.querySelectorAll('{selector} td[data-metric]')]
        .map(td => [td.closest('tr').dataset.jobId || td.closest('tr').dataset.split,
                    td.closest('tr').dataset.stage || td.dataset.split, td.dataset.metric,
                    td.textContent, td.dataset.value])""")


@pytest.fixture(scope="module")
def all_jobs(browser, web, session_id, timings):
    """All 14 methods started from the session page (lm with a changed option), run to the end.

    Returns the page's context (still on the session page) and the jobs, so that every test
    that needs finished jobs works alone and in any order."""
    from .conftest import Page
    context = browser.new_context(viewport=WIDE)
    page = Page(context.new_page(), web.url)
    page.page.set_default_timeout(30_000)
    page.goto(f"/sessions/{session_id}")
    page.page.click("#select-all")
    assert page.page.locator("input[name=method]:checked").count() == 14
    # a changed option goes with the request, keyed by method
    page.page.locator("details.opts[data-key=lm] summary").click()
    page.page.fill("#opt-lm-max_iter", "60")
    page.page.click("#calibrate-button")
    page.page.locator("#calibrate-status a").first.wait_for()
    started = time.monotonic()
    _wait_runs_final(page, 14, timeout=240_000)
    timings["all_14_methods_seconds"] = round(time.monotonic() - started, 1)
    jobs = web.client.get("/jobs", params={"session_id": session_id}).json()["data"]
    yield page, jobs
    context.close()
    assert not page.errors, page.errors


def test_start_all_methods_from_the_page_then_compare(all_jobs, web):
    page, jobs = all_jobs
    assert len(jobs) == 14
    failed = {j["algorithm"]: j["error"] for j in jobs if j["status"] != "succeeded"}
    assert not failed, failed
    assert next(j for j in jobs if j["algorithm"] == "lm")["options"] == {"max_iter": 60}
    # the page's runs table shows the API's states
    states = page.page.evaluate("Object.fromEntries([...document.querySelectorAll('#jobs tr[data-job-id]')]"
                                ".map(r => [r.dataset.jobId, r.dataset.status]))")
    assert states == {str(j["id"]): j["status"] for j in jobs}
    page.screenshot("session-after-all-1280")

    page.page.click("#compare-queued")
    page.page.wait_for_url("**/compare?job_ids=*")
    page.page.wait_for_selector("#comparison[data-ready='true']", state="attached")
    rendered = page.wait_plots()
    assert rendered == {"plot-bars": "true", "plot-errors": "true", "plot-ecdf": "true", "plot-rounds": "true"}
    ids = [j["id"] for j in sorted(jobs, key=lambda j: j["id"])]
    assert page.page.url.endswith("job_ids=" + ",".join(map(str, ids)))
    table = web.client.get("/compare", params={"job_ids": ",".join(map(str, ids))}).json()
    shown = {(int(job), split, metric): (text, value) for job, split, metric, text, value in _page_numbers(page, "#compare-table")}
    assert len(shown) == 14 * 6
    for row in table["rows"]:
        for split in ("train", "test"):
            for metric in ("rmse", "std", "max"):
                text, value = shown[(row["job_id"], split, metric)]
                assert float(value) == row[split][metric] and text == f"{row[split][metric]:.3f}"
    best = page.page.get_attribute(f"#compare-table tr[data-job-id='{table['leader_job_id']}']", "data-best")
    assert best == ("true" if table["verdict"] == "best" else "false")
    assert page.page.get_attribute("#verdict", "data-verdict") == table["verdict"]
    tied = page.page.locator("#compare-table [data-tied='true']").count()
    assert tied == sum(r["tied"] for r in table["rows"])
    # Table II fits the 1280 px window: every column, the interval and the fit time included
    fit = page.table_fit("compare-table")
    assert fit["scroll"] <= fit["client"] and all(shown for _, shown in fit["visible"]), fit
    assert len(fit["visible"]) == 4 + 6 + 2
    assert not page.overlapping_labels("plot-rounds")
    page.screenshot("compare-1280")


def test_job_page_follows_progress_and_shows_the_result(page, web, session_id, timings):
    """One quick method started from the page, its job page opened while it is queued/running."""
    page.goto(f"/sessions/{session_id}")
    page.page.click("#select-none")
    for key in QUICK:
        page.page.check(f"#m-{key}")
    page.page.fill("#seed", "3")
    page.page.click("#calibrate-button")
    link = page.page.locator("#calibrate-status a", has_text="lm")
    link.wait_for()
    job_id = int(link.get_attribute("href").rsplit("/", 1)[1])
    link.click()
    page.page.wait_for_selector("#app[data-status='succeeded']", state="attached", timeout=120_000)
    page.page.wait_for_selector("#result[data-plots-done='true']", state="attached", timeout=60_000)
    rendered = page.wait_plots()
    assert rendered == {f"plot-{k}": "true" for k in ("errors", "ecdf", "histogram", "parameters", "workspace",
                                                       "correlation")}
    log = page.page.locator("#log")
    assert log.count() == 0    # the progress card is gone once the result is shown
    result = web.client.get(f"/jobs/{job_id}/result").json()
    assert result["seed"] == 3
    numbers = _page_numbers(page, "#metrics-table")
    assert len(numbers) == 4 * 4
    for split, stage, metric, text, value in numbers:
        expected = result["metrics"][stage][split][metric]
        assert float(value) == expected and text == f"{expected:.4f}", (split, stage, metric)
    assert page.page.text_content("#condition-number") == f"{result['condition_number']:.1f}"
    assert page.page.locator("#parameters-table tbody tr").count() == len(result["parameters"])
    for d in result["dropped"]:
        assert d["name"] in page.page.text_content("#dropped")
    hrefs = page.page.eval_on_selector_all("a[download]", "els => els.map(e => e.getAttribute('href'))")
    assert hrefs == [f"/api/v1/jobs/{job_id}/model", f"/api/v1/jobs/{job_id}/export?format=urdf",
                     f"/api/v1/jobs/{job_id}/export?format=dh-csv", f"/api/v1/jobs/{job_id}/export?format=json",
                     f"/api/v1/jobs/{job_id}/export?format=csv", f"/api/v1/jobs/{job_id}/residuals.csv"]
    for href in hrefs:
        assert web.client.get(href.removeprefix("/api/v1")).status_code == 200
    page.screenshot("job-1280")
    timings["job_page_120_points_render_ms"] = int(page.page.get_attribute("#plot-errors", "data-render-ms"))


def test_ensemble_job_page_shows_rounds(page, web, all_jobs):
    em = next(j for j in all_jobs[1] if j["algorithm"] == "em")
    page.goto(f"/jobs/{em['id']}")
    page.page.wait_for_selector("#result[data-plots-done='true']", state="attached", timeout=60_000)
    rendered = page.wait_plots()
    assert rendered["plot-rounds"] == "true" and set(rendered.values()) == {"true"}
    fig = web.client.get(f"/jobs/{em['id']}/plots/rounds").json()
    result = web.client.get(f"/jobs/{em['id']}/result").json()
    test_trace = next(t for t in fig["data"] if t["name"].endswith("test"))
    assert test_trace["y"] == [r["test"]["rmse"] for r in result["ensemble_rounds"]]
    weights = next(t for t in fig["data"] if t["type"] == "bar")
    assert weights["y"] == [m["weight"] for m in result["extra"]["members"]]
    assert page.page.locator("#members-table tbody tr").count() == len(result["extra"]["members"])
    note = page.page.inner_text("#members-note")
    groups = " | ".join(", ".join(g) for g in result["extra"]["groups"])
    assert f"{len(result['extra']['groups'])} groups of alike members" in note and f"one share each: {groups}." in note
    left_out = ", ".join(result["extra"]["screened_out"])
    if result["extra"]["choice"] == "stack":
        assert f"{round(100 * result['extra']['shrinkage'])} % of the fitted weights kept" in note
        assert left_out and note.endswith(f"No fitted weight, only their share of the prior (out-of-fold error beyond "
                                          f"2.0 paired standard errors of the best member's): {left_out}.")
    else:
        assert f"{result['extra']['choice']} alone" in note
        assert not left_out and "No fitted weight" not in note
    low = float(page.page.get_attribute("#test-interval", "data-low"))
    assert low == result["test_rmse_interval"]["low"]
    outside = page.page.get_attribute("#region-note", "data-outside")
    assert int(outside) == result["region"]["test_out_of_region"]
    assert page.page.text_content("#export-note").startswith("em is an ensemble method: ")
    assert "em is an ensemble method: " in web.client.get(f"/jobs/{em['id']}/export", params={"format": "json"}).json()["note"]
    page.screenshot("job-em-1280")


def test_failed_job_shows_its_reason(page, web, session_id):
    (job,) = web.client.post("/jobs", json={"session_id": session_id, "algorithm": "ga", "time_limit_seconds": 0.5,
                                            "options": {"generations": 20000}}).json()
    page.goto(f"/jobs/{job['id']}")
    page.page.wait_for_selector("#app[data-status='failed']", state="attached", timeout=60_000)
    error = page.page.text_content("#job-error")
    assert error and error == web.client.get(f"/jobs/{job['id']}").json()["error"]
    page.screenshot("job-failed-1280")


def test_sessions_list_and_empty_compare(page, web, session_id, all_jobs):
    page.goto("/")
    rows = page.page.locator("#sessions-table tbody tr")
    assert rows.count() == len(api_sessions(web))
    stats = {s["session_id"]: s for s in web.client.get("/sessions/stats").json()["data"]}
    cell = page.page.locator(f"#sessions-table tr[data-session-id='{session_id}'] td[data-value]")
    assert float(cell.get_attribute("data-value")) == stats[session_id]["best_rmse"]
    page.screenshot("sessions-1280")
    page.goto("/compare")
    page.page.wait_for_selector("#comparison[data-ready='empty']", state="attached")
    assert "Choose" in page.page.text_content("#comparison")


def test_keyboard_reaches_the_controls(page, session_id):
    page.goto(f"/sessions/{session_id}")
    seen = set()
    for _ in range(60):
        page.page.keyboard.press("Tab")
        seen.add(page.page.evaluate("document.activeElement.id || document.activeElement.tagName"))
    assert {"select-all", "m-lm", "seed"} <= seen
    unlabelled = page.page.evaluate("""[...document.querySelectorAll('input, select')].filter(e =>
        e.type !== 'hidden' && !e.labels?.length && !e.getAttribute('aria-label')).map(e => e.id || e.name)""")
    assert not unlabelled


def test_narrow_window(browser, web, session_id, all_jobs):
    from .conftest import Page
    context = browser.new_context(viewport=NARROW)
    page = Page(context.new_page(), web.url)
    em = next(j for j in all_jobs[1] if j["algorithm"] == "em")
    ids = ",".join(str(j["id"]) for j in all_jobs[1])
    for name, path in (("sessions", "/"), ("session", f"/sessions/{session_id}"), ("job", f"/jobs/{em['id']}"),
                       ("compare", f"/compare?job_ids={ids}")):
        page.goto(path)
        if name != "sessions":
            page.wait_plots()
        overflow = page.page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
        assert overflow <= 1, f"{name}: the page is {overflow} px wider than the 420 px window"
        if name in ("job", "compare"):      # Fig. 2: subplot titles and legend apart
            assert not page.overlapping_labels("plot-rounds"), (name, page.overlapping_labels("plot-rounds"))
        if name == "compare":               # Table II reads without scrolling: run, train and test RMSE
            columns = page.table_fit("compare-table")["visible"]     # job, method, train RMSE, test RMSE, ...
            assert [c for c, _ in columns[:4]] == ["job", "method", "RMSE [mm]", "RMSE [mm]"], columns
            assert all(shown for _, shown in columns[:4]), columns
            assert page.page.is_visible("#compare-caption")
        page.screenshot(f"{name}-420")
    context.close()
    assert not page.errors, page.errors


def test_10k_point_session_job_page_render_time(page, web, setup_fields, timings):
    """Load + render time of the per-point plot of a 10k-point job, printed (not asserted)."""
    from calib_core.io.writer import write_csv
    from calib_core.simulate.presets import PRESETS
    from calib_core.simulate.session import simulate
    dataset, _ = simulate(dataclasses.replace(PRESETS["paper"], n_poses=10_000), seed=1)
    path = OUTPUT / "tmp-10k.csv"
    OUTPUT.mkdir(exist_ok=True)
    write_csv(dataset, path)
    r = web.upload(path.read_bytes(), filename="10k.csv", name="10k points", **setup_fields)
    path.unlink()
    assert r.status_code == 201, r.text
    (job,) = web.client.post("/jobs", json={"session_id": r.json()["id"], "algorithm": "lm"}).json()
    assert web.wait_job(job["id"], timeout=180)["status"] == "succeeded"
    runs = []
    # cold: a new browser profile (empty cache); warm: plotly.js cached, as after any other page
    for visit in ("cold", "warm", "warm"):
        started = time.monotonic()
        page.goto(f"/jobs/{job['id']}", ready=False)
        page.page.wait_for_selector("#plot-errors[data-rendered='true']", state="attached", timeout=60_000)
        wall = time.monotonic() - started
        # the page's own clock (ms since navigation start): when plotly.js was ready, when the plot was drawn
        marks = page.page.evaluate("Object.fromEntries(performance.getEntriesByType('mark')"
                                   ".map(m => [m.name, Math.round(m.startTime)]))")
        runs.append({"visit": visit, "rendered_ms_after_navigation": marks["rendered:plot-errors"],
                     "plotly_ready_ms": marks["plotly-ready"],
                     "plot_fetch_and_draw_ms": int(page.page.get_attribute("#plot-errors", "data-render-ms")),
                     "wall_seconds_goto_to_seen": round(wall, 3)})
        page.wait_plots()
    page.screenshot("job-10k-1280")
    timings["job_page_10k_points"] = {"points": 10_000, "runs": runs}
    print("\n10k-point job page, per-point plot rendered after navigation (page clock): " + ", ".join(
        f"{r['visit']} {r['rendered_ms_after_navigation']} ms (plotly.js ready at {r['plotly_ready_ms']} ms, "
        f"plot fetch + draw {r['plot_fetch_and_draw_ms']} ms)" for r in runs))
    # the plot stays interactive: a relayout (zoom) of the WebGL plot
    t0 = time.monotonic()
    page.page.evaluate("Plotly.relayout(document.querySelector('#plot-errors .plot-target'), {'xaxis.range': [0, 2000]})")
    timings["job_page_10k_points"]["zoom_relayout_seconds"] = round(time.monotonic() - t0, 3)


def test_delete_session_from_its_page(page, web, paper_csv, setup_fields):
    """Cancel keeps the session; confirm deletes it with its run and returns to the list; a failed
    delete (here: already gone) shows the API's reason next to the button."""
    ms = web.upload(paper_csv.read_bytes(), name="to be deleted", **setup_fields).json()
    (job,) = web.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
    assert web.wait_job(job["id"])["status"] == "succeeded"
    page.goto(f"/sessions/{ms['id']}")
    page.page.wait_for_selector("#jobs[data-all-final='true']", state="attached")
    questions = []
    page.page.once("dialog", lambda d: (questions.append(d.message), d.dismiss()))
    page.page.click("#delete-session")
    assert "1 run(s)" in questions[0] and "to be deleted" in questions[0]
    assert web.client.get(f"/sessions/{ms['id']}").status_code == 200
    page.page.once("dialog", lambda d: d.accept())
    page.page.click("#delete-session")
    page.page.wait_for_url(web.url + "/")
    assert web.client.get(f"/sessions/{ms['id']}").status_code == 404
    assert web.client.get(f"/jobs/{job['id']}").status_code == 404

    other = web.upload(paper_csv.read_bytes(), name="deleted elsewhere", **setup_fields).json()
    page.goto(f"/sessions/{other['id']}")
    page.page.wait_for_selector("#jobs[data-all-final='true']", state="attached")
    assert page.page.is_hidden("#compare-session"), "a 'Compare' button with no finished run"
    web.client.delete(f"/sessions/{other['id']}")
    page.allow_http_error(404)
    page.page.once("dialog", lambda d: d.accept())
    page.page.click("#delete-session")
    page.page.wait_for_selector("#delete-error:has-text('no session')")
    page.screenshot("session-delete-error")
