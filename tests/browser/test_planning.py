"""Campaign planning and diagnostics in Chromium: 'suggest more poses' on a session page with its
CSV download, and a job page with the diagnostics heatmap and estimate against truth."""
from __future__ import annotations

import csv
import io

import numpy as np
import pytest


@pytest.fixture(scope="module")
def realistic_session(web, tmp_path_factory):
    from calib_core.simulate.session import simulate, write_simulation
    data, truth = simulate("realistic", seed=4)
    csv_path, _ = write_simulation(data, truth, tmp_path_factory.mktemp("realistic-web"))
    opts = truth.run_spec
    r = web.upload(csv_path.read_bytes(), filename=csv_path.name, name="realistic seed 4",
                   anchor=",".join(map(str, opts.setup.anchor)), tool=",".join(map(str, opts.setup.tool)))
    assert r.status_code == 201, r.text
    return r.json()


def test_suggest_more_poses_and_download_them(page, web, realistic_session):
    page.goto(f"/sessions/{realistic_session['id']}")
    page.page.fill("#plan-n", "8")
    page.page.fill("#plan-floor", "120")
    page.page.click("#plan-submit")
    page.page.wait_for_selector("#plan-result[data-ready='true']", state="attached", timeout=60_000)
    rows = page.page.locator("#plan-indices tbody tr")
    assert rows.count() == 5
    o1 = page.page.locator("#plan-indices tr[data-index='O1'] td")
    assert float(o1.nth(0).get_attribute("data-value")) > float(o1.nth(1).get_attribute("data-value"))
    with page.page.expect_download() as info:
        page.page.click("#plan-download")
    text = open(info.value.path()).read()
    table = list(csv.reader(io.StringIO(text)))
    assert table[0] == [f"q{j}" for j in range(1, 7)] and len(table) == 9
    api = web.client.post(f"/sessions/{realistic_session['id']}/plan",
                          json={"n": 8, "floor": 120, "cable_range": [150, 1000]}).json()
    np.testing.assert_allclose(np.array(table[1:], dtype=float), api["joints_deg"], atol=1e-6)
    page.screenshot("session-plan-1280")


def test_job_page_gives_each_correlated_pair_its_pose_clustered_r(page, web, realistic_session):
    """With every candidate kept the wrist pairs are correlated; the page gives both r of each."""
    r = web.client.post("/jobs", json={"session_id": realistic_session["id"], "algorithm": "lm", "seed": 0,
                                       "drop_near_degenerate": "off"})
    job = web.wait_job(r.json()[0]["id"], timeout=120)
    page.goto(f"/jobs/{job['id']}")
    page.page.wait_for_selector("#result[data-diagnostics-done='true']", state="attached", timeout=60_000)
    pairs = web.client.get(f"/jobs/{job['id']}/result?points=false").json()["diagnostics"]["correlated_pairs"]
    items = page.page.locator("#correlated-pairs li")
    assert items.count() == len(pairs) >= 1
    for k, pair in enumerate(pairs):
        text = items.nth(k).inner_text()
        assert f"r = {pair['r']:.3f} (pose-clustered {pair['r_pose_clustered']:.3f})" in text, text


def test_job_page_shows_diagnostics_and_truth(page, web, realistic_session):
    r = web.client.post("/jobs", json={"session_id": realistic_session["id"], "algorithm": "lm", "seed": 0})
    job = web.wait_job(r.json()[0]["id"], timeout=120)
    assert job["status"] == "succeeded"
    page.goto(f"/jobs/{job['id']}")
    page.page.wait_for_selector("#result[data-diagnostics-done='true']", state="attached", timeout=60_000)
    rendered = page.wait_plots()
    assert rendered["plot-correlation"] == "true" and rendered["plot-truth"] == "true"
    result = web.client.get(f"/jobs/{job['id']}/result?points=false").json()
    d = result["diagnostics"]
    assert page.page.locator("#vif-table tbody tr").count() == len(d["names"])
    assert page.page.locator("#correlated-pairs li").count() == len(d["correlated_pairs"])
    shown = float(page.page.get_attribute("#indices-table td[data-index='O1']", "data-value"))
    assert shown == pytest.approx(d["indices"]["O1"])
    offset = page.page.locator("#parameters-table tr[data-source='fitted start']")
    assert offset.count() >= 1 and "start (fitted)" in offset.first.text_content()
    truth = web.client.get(f"/jobs/{job['id']}/truth").json()
    assert page.page.locator("#truth-table tbody tr").count() == len(truth["parameters"])
    after = page.page.locator("#truth-tool-points tr[data-stage='after'] td").first.get_attribute("data-value")
    assert float(after) == pytest.approx(truth["tool_points"]["after"]["rmse"])
    page.screenshot("job-diagnostics-truth-1280")
