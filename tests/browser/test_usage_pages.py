"""The pages of using a calibration, in Chromium at 1280 and 420 px: compensation (upload targets,
download joints), validation on the job page, downloads and the workspace view, the compare page
with 13 runs, the upload templates and the runs table's progress bars."""
from __future__ import annotations

import csv
import io
from dataclasses import replace

import numpy as np
import pytest

from calib_core.io.writer import write_csv
from calib_core.use.model_file import CalibratedModel
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate

from .conftest import NARROW, WIDE, Page

VIEWPORTS = {"1280": WIDE, "420": NARROW}


@pytest.fixture(scope="module")
def loop(web, tmp_path_factory):
    """A 3-D session, a second one of the same setup, 13 lm runs (seeds 0-12) and an ann run."""
    data, _ = simulate(replace(PRESETS["laser-tracker"], n_poses=120), seed=5)
    path = tmp_path_factory.mktemp("usage") / "tracker.csv"
    write_csv(data, path)
    sessions = [web.upload(path.read_bytes(), filename="tracker.csv", name=name, tool="0,0,118").json()
                for name in ("tracker cell", "tracker cell, next day")]
    jobs = []
    for seed in range(13):
        jobs += web.client.post("/jobs", json={"session_id": sessions[0]["id"], "algorithm": "lm", "seed": seed}).json()
    (ann,) = web.client.post("/jobs", json={"session_id": sessions[0]["id"], "algorithm": "ann",
                                            "options": {"n_networks": 1, "max_iter": 80}}).json()
    for j in [*jobs, ann]:
        assert web.wait_job(j["id"], timeout=180)["status"] == "succeeded"
    return {"data": data, "sessions": sessions, "lm": [j["id"] for j in jobs], "ann": ann["id"]}


def _page(browser, web, size):
    context = browser.new_context(viewport=VIEWPORTS[size])
    page = Page(context.new_page(), web.url)
    page.page.set_default_timeout(60_000)
    return context, page


def _no_overflow(page, name):
    overflow = page.page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 1, f"{name}: the page is {overflow} px wider than the window"


@pytest.mark.parametrize("size", VIEWPORTS)
def test_compensate_page_uploads_targets_and_downloads_joints(browser, web, loop, size, tmp_path):
    job = loop["ann"]
    model = CalibratedModel(web.client.get(f"/jobs/{job}/model").json())
    q = loop["data"].joints[:8]
    targets = model.tool_positions(q) + np.array([0.7, -0.4, 0.2])
    table = "x,y,z,q1,q2,q3,q4,q5,q6\n" + "".join(
        ",".join(repr(float(v)) for v in [*t, *np.degrees(row)]) + "\n" for t, row in zip(targets, q))
    (tmp_path / "targets.csv").write_text(table)
    context, page = _page(browser, web, size)
    page.goto(f"/jobs/{job}/compensate")
    page.page.set_input_files("#targets-file", str(tmp_path / "targets.csv"))
    page.page.wait_for_function("() => document.getElementById('targets-text').value.length > 0")
    page.page.click("#compensate-button")
    page.page.wait_for_selector("#compensation[data-ready='true']", state="attached")
    assert page.page.locator("#commands-table tbody tr").count() == 8
    errors = [float(v) for v in page.page.eval_on_selector_all("#commands-table tbody tr", "rs => rs.map(r => r.dataset.error)")]
    assert max(errors) < 1e-6
    with page.page.expect_download() as info:
        page.page.click("#commands-download")
    rows = list(csv.DictReader(io.StringIO(open(info.value.path()).read())))
    commands = np.radians([[float(r[f"q{j}"]) for j in range(1, 7)] for r in rows])
    np.testing.assert_allclose(model.tool_positions(commands), targets, atol=1e-6)
    outside = int((~model.in_region(commands)).sum())          # commands beyond the calibrated region
    assert page.page.get_attribute("#compensation-flags li[data-flag=out_of_region]", "data-count") == str(outside)
    assert "outside the calibrated region" in page.page.text_content("#compensation-flags li[data-flag=out_of_region]")
    _no_overflow(page, "compensate")
    page.screenshot(f"compensate-{size}")
    # a nominal solution that is none (the zero pose for the first target) is flagged and counted
    wrong = table.splitlines()[:2] + [",".join(table.splitlines()[2].split(",")[:3] + ["0"] * 6)]
    page.page.fill("#targets-text", "\n".join(wrong) + "\n")
    page.page.fill("#nominal_tolerance_mm", "10")          # the simulated robot is mm off nominal
    page.page.click("#compensate-button")
    page.page.wait_for_function("() => document.querySelectorAll('#commands-table tbody tr').length === 2")
    page.page.wait_for_selector("#compensation[data-ready='true']", state="attached")
    flags = page.page.eval_on_selector_all("#commands-table tbody tr", "rs => rs.map(r => r.dataset.flags)")
    assert "nominal_miss" not in flags[0] and "nominal_miss" in flags[1]
    assert page.page.get_attribute("#compensation-flags li[data-flag=nominal_miss]", "data-count") == "1"
    assert "more than 10 mm" in page.page.text_content("#compensation-flags li[data-flag=nominal_miss]")
    assert page.page.locator("#commands-table tbody tr[data-row='2'] [data-flag=nominal_miss]").count() == 1
    # a bad table names the cell, next to the form
    page.allow_http_error(422)
    page.page.fill("#targets-text", "x,y,z\n1,2,abc\n")
    page.page.click("#compensate-button")
    page.page.wait_for_selector("#compensate-error:not(:empty)")
    assert "column 'z'" in page.page.text_content("#compensate-error")
    context.close()
    assert not page.errors, page.errors


@pytest.mark.parametrize("size", VIEWPORTS)
def test_job_page_validates_on_another_session(browser, web, loop, size):
    job = loop["lm"][0]
    context, page = _page(browser, web, size)
    page.goto(f"/jobs/{job}")
    page.page.wait_for_selector("#result[data-plots-done='true']", state="attached")
    assert page.wait_plots()["plot-workspace"] == "true"
    hrefs = page.page.eval_on_selector_all("#downloads a[download]", "els => els.map(e => e.getAttribute('href'))")
    assert f"/api/v1/jobs/{job}/model" in hrefs and f"/api/v1/jobs/{job}/export?format=urdf" in hrefs
    for href in hrefs:
        assert web.client.get(href.removeprefix("/api/v1")).status_code == 200
    page.page.wait_for_selector("#export-geometry[data-ready='true']", state="attached")
    assert page.page.locator("#export-note").count() == 0           # lm is geometric
    page.page.wait_for_selector("#validate-session option", state="attached")
    page.page.select_option("#validate-session", str(loop["sessions"][1]["id"]))
    before = int(page.page.get_attribute("#validations", "data-count") or 0)
    page.page.click("#validate-button")
    page.page.wait_for_function(f"() => Number(document.getElementById('validations').dataset.count) === {before + 1}")
    page.page.wait_for_function("() => ['errors', 'workspace'].every(k => "
                                "document.getElementById('plot-validation-' + k)?.dataset.rendered === 'true')")
    assert set(page.wait_plots().values()) == {"true"}     # the validation's figures drawn, WebGL included
    v = web.client.get(f"/jobs/{job}/validations").json()["data"][0]
    result = web.client.get(f"/jobs/{job}/result").json()
    shown = page.page.get_attribute(f"#validations-table tr[data-validation-id='{v['id']}'] td[data-metric=rmse]", "data-value")
    assert float(shown) == v["data"]["metrics"]["all"]["rmse"]
    # the same data set, the frame registered on it: close to the run's own test metrics, and said so
    assert v["data"]["metrics"]["test"]["rmse"] == pytest.approx(result["metrics"]["after"]["test"]["rmse"], abs=0.02)
    page.page.wait_for_selector(f"#validation-details[data-validation-id='{v['id']}']", state="attached")
    assert "registered on this session" in page.page.text_content("#validation-registration")
    baseline = v["data"]["baseline"]["metrics"]["all"]["rmse"]
    assert float(page.page.get_attribute("#validation-baseline strong", "data-value")) == baseline
    assert float(page.page.get_attribute(f"#validations-table tr[data-validation-id='{v['id']}'] "
                                         "td[data-metric=nominal-rmse]", "data-value")) == baseline
    assert "training session itself" in page.page.text_content("#validation-details")
    assert "registered" in page.page.text_content(f"#validations-table tr[data-validation-id='{v['id']}'] td[data-metric=setup]")
    # keeping the stored frame gives the run's own test metrics back exactly
    page.page.check("#validate-keep-frame")
    page.page.click("#validate-button")
    page.page.wait_for_function(f"() => Number(document.getElementById('validations').dataset.count) === {before + 2}")
    kept = web.client.get(f"/jobs/{job}/validations").json()["data"][0]
    assert kept["data"]["registration"]["mode"] == "kept"
    assert kept["data"]["metrics"]["test"]["rmse"] == pytest.approx(result["metrics"]["after"]["test"]["rmse"], rel=1e-9)
    page.page.wait_for_selector(f"#validation-details[data-validation-id='{kept['id']}']", state="attached")
    assert "stored tracker frame was kept" in page.page.text_content("#validation-registration")
    _no_overflow(page, "job")
    page.screenshot(f"job-validation-{size}")
    context.close()
    assert not page.errors, page.errors


def test_network_job_says_which_geometry_its_exports_hold(page, web, loop):
    page.goto(f"/jobs/{loop['ann']}")
    page.page.wait_for_selector("#export-geometry[data-ready='true']", state="attached")
    geometry = web.client.get(f"/jobs/{loop['ann']}/export-geometry").json()
    note = page.page.text_content("#export-note")
    assert "The URDF and the DH table hold" in note and "Left out: ann residual network" in note
    assert page.page.get_attribute("#export-geometry", "data-source") == geometry["source"]
    for key in ("export", "method", "lm"):
        shown = page.page.get_attribute(f"#export-note [data-metric={key}]", "data-value")
        assert float(shown) == geometry["test_rmse"][key]
    urdf = web.client.get(f"/jobs/{loop['ann']}/export", params={"format": "urdf"}).text
    assert "Left out: ann residual network" in urdf and geometry["note"] in urdf


@pytest.mark.parametrize("size", VIEWPORTS)
def test_compare_13_runs_fits_and_keeps_metric_columns(browser, web, loop, size):
    ids = ",".join(map(str, loop["lm"]))
    fig = web.client.get("/compare/plots/errors", params={"job_ids": ids}).json()
    assert len(fig["layout"]["annotations"]) == 13            # one panel per run, not one cloud
    context, page = _page(browser, web, size)
    page.goto(f"/compare?job_ids={ids}")
    page.page.wait_for_selector("#comparison[data-plots-done='true']", state="attached")
    assert set(page.wait_plots().values()) == {"true"}
    _no_overflow(page, "compare")
    width = page.page.evaluate("window.innerWidth")
    for plot in page.page.eval_on_selector_all(".plot .main-svg", "els => els.map(e => e.getBoundingClientRect().right)"):
        assert plot <= width + 1, "a figure is cut off at the window's edge"
    cell = page.page.locator(f"#compare-table tr[data-job-id='{loop['lm'][12]}'] td[data-split=test][data-metric=rmse]")
    cell.scroll_into_view_if_needed()
    box, first = cell.bounding_box(), page.page.locator(f"#compare-table tr[data-job-id='{loop['lm'][12]}'] td").first.bounding_box()
    assert 0 <= box["x"] and box["x"] + box["width"] <= width + 1, "the test RMSE column cannot be reached"
    assert first["x"] >= -1 and first["x"] + first["width"] <= box["x"] + 1, "the run column scrolled away"
    page.screenshot(f"compare-13-{size}")
    context.close()
    assert not page.errors, page.errors


def test_templates_and_progress_bars(page, web, loop):
    page.goto("/")
    page.page.wait_for_selector("#templates a", state="attached")
    links = page.page.eval_on_selector_all("#templates a[download]", "els => els.map(e => e.getAttribute('href'))")
    assert len(links) == 6           # cable and position (CSV, JSON), several targets and pose (CSV)
    for href in links:
        r = web.client.get(href.removeprefix("/api/v1"))
        assert r.status_code == 200 and ('q1' in r.text or '"samples"' in r.text)
    page.goto(f"/sessions/{loop['sessions'][0]['id']}")
    page.page.wait_for_selector("#jobs[data-all-final='true']", state="attached")
    bars = page.page.eval_on_selector_all("#jobs-table progress", "els => els.map(e => e.value)")
    assert len(bars) == 14 and set(bars) == {100}
