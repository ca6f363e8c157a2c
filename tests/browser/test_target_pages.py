"""Several targets and poses in Chromium (WebGL through SwiftShader): the upload form's tool
points per target and orientation weight, the session page, the job page's per-target table and
its per-target and orientation figures drawn, the compare page's verdict per target."""
from __future__ import annotations

import pytest

from tests.app.target_data import long_csv, pose_csv

from .conftest import WIDE, Page


def _upload(page, path, **fields) -> int:
    page.goto("/")
    page.page.set_input_files("#file", str(path))
    for name, value in fields.items():
        if name in ("measurement", "robot"):
            page.page.select_option(f"#{name}", value)
        else:
            page.page.fill(f"#{name}", value)
    page.page.click("#upload-button")
    page.page.wait_for_url("**/sessions/*")
    page.page.wait_for_selector("#app[data-ready='true']", state="attached")
    return int(page.page.url.rstrip("/").rsplit("/", 1)[1])


def _run(web, session_id, *algorithms) -> list[int]:
    r = web.client.post("/jobs", json={"session_id": session_id, "algorithms": list(algorithms)})
    assert r.status_code == 201, r.text
    jobs = [web.wait_job(j["id"], timeout=300) for j in r.json()]
    assert {j["status"] for j in jobs} == {"succeeded"}, jobs
    return [j["id"] for j in jobs]


@pytest.fixture(scope="module")
def uploaded(browser, web, tmp_path_factory):
    """A long-CSV session (SMR1-3 of the real data, SMR1's tool point given) and a pose session
    (orientation weight 2.5), both uploaded through the page, with their jobs."""
    folder = tmp_path_factory.mktemp("target-pages")
    context = browser.new_context(viewport=WIDE)
    page = Page(context.new_page(), web.url)
    smr = _upload(page, long_csv(folder / "smr.csv", step=6), robot="irb120_mdh", tools="SMR1=0.3,-4,124")
    pose = _upload(page, pose_csv(folder / "poses.csv", n=60), measurement="pose", orientation_weight="2.5")
    context.close()
    assert not page.errors, page.errors
    return {"smr": smr, "pose": pose, "smr_jobs": _run(web, smr, "lm", "ukf"), "pose_job": _run(web, pose, "lm")[0],
            "smr_phys": _run(web, smr, "phys")[0]}


def test_the_session_pages_show_the_targets_tools_and_weight(page, web, uploaded):
    smr = web.client.get(f"/sessions/{uploaded['smr']}").json()
    assert smr["targets"] == ["SMR1", "SMR2", "SMR3"] and smr["tools"] == {"SMR1": [0.3, -4.0, 124.0]}
    page.goto(f"/sessions/{uploaded['smr']}")
    assert page.page.text_content("#session-targets") == "SMR1, SMR2, SMR3"
    assert page.page.text_content("#session-tools") == "SMR1: 0.30, -4.00, 124.00"
    pose = web.client.get(f"/sessions/{uploaded['pose']}").json()
    assert pose["measurement"] == "pose" and pose["orientation_weight"] == 2.5
    page.goto(f"/sessions/{uploaded['pose']}")
    assert page.page.text_content("#session-orientation-weight") == "2.500 mm/deg"


def _figures(page, job_id) -> dict:
    page.goto(f"/jobs/{job_id}")
    page.page.wait_for_selector("#result[data-plots-done='true']", state="attached", timeout=60_000)
    return page.wait_plots()        # fails when a figure the page calls drawn has a blank WebGL layer


def test_the_job_page_draws_each_target_and_the_orientation(page, web, uploaded):
    job_id = uploaded["smr_jobs"][0]
    rendered = _figures(page, job_id)
    assert rendered["plot-targets"] == "true" and rendered["plot-orientation"] == "true"
    assert set(rendered.values()) == {"true"}, rendered
    # WebGL points on screen (wait_plots counted their ink); three target panels
    for plot in ("targets", "orientation"):
        assert page.page.locator(f"#plot-{plot} .gl-container canvas").count() >= 1, plot
    assert page.page.locator("#plot-targets g.annotation").count() == 3
    result = web.client.get(f"/jobs/{job_id}/result", params={"points": False}).json()
    cells = page.page.eval_on_selector_all(
        "#targets-table td[data-metric]", "els => els.map(e => [e.closest('tr').dataset.target, "
        "e.closest('tr').dataset.stage, e.closest('tr').dataset.split, e.dataset.metric, e.dataset.value])")
    assert len(cells) == (3 + 1) * 2 * 3
    for target, stage, split, metric, value in cells:
        stored = result["orientation"] if target == "orientation" else result["targets"][target]
        assert float(value) == stored[stage][split][metric], (target, stage, metric)
    page.screenshot("job-targets-1280")


def test_the_phys_job_page_gives_the_tool_tilt_of_several_reflectors(page, web, uploaded):
    page.goto(f"/jobs/{uploaded['smr_phys']}")
    page.page.wait_for_selector("#result[data-ready='true']", state="attached", timeout=60_000)
    result = web.client.get(f"/jobs/{uploaded['smr_phys']}/result", params={"points": False}).json()
    cells = page.page.eval_on_selector_all("#tilt-table td[data-name]", "els => els.map(e => [e.dataset.name, e.dataset.value])")
    assert [name for name, _ in cells] == result["tool_tilt"]["names"]
    assert [float(v) for _, v in cells] == result["tool_tilt"]["values"]
    assert max(abs(v) for v in result["tool_tilt"]["values"]) > 0.01      # deg: the real tool does tilt
    page.goto(f"/jobs/{uploaded['smr_jobs'][0]}")                        # lm: no tilt, no card
    page.page.wait_for_selector("#result[data-ready='true']", state="attached", timeout=60_000)
    assert page.page.locator("#tilt-table").count() == 0


def test_the_pose_job_page_draws_the_orientation_only(page, web, uploaded):
    rendered = _figures(page, uploaded["pose_job"])
    assert rendered["plot-orientation"] == "true" and "plot-targets" not in rendered
    assert page.page.locator("#plot-orientation .gl-container canvas").count() >= 1
    assert set(rendered.values()) == {"true"}, rendered
    result = web.client.get(f"/jobs/{uploaded['pose_job']}/result", params={"points": False}).json()
    rmse = page.page.get_attribute("#targets-table tr[data-target='orientation'][data-stage='after'] "
                                   "td[data-metric='rmse']", "data-value")
    assert float(rmse) == result["orientation"]["after"]["test"]["rmse"]


def test_the_compare_page_gives_the_verdict_per_target(page, web, uploaded):
    ids = ",".join(map(str, uploaded["smr_jobs"]))
    data = web.client.get("/compare", params={"job_ids": ids}).json()
    page.goto(f"/compare?job_ids={ids}")
    page.page.wait_for_selector("#comparison[data-plots-done='true']", state="attached", timeout=60_000)
    page.wait_plots()
    rows = page.page.eval_on_selector_all("#compare-targets tbody tr",
                                          "els => els.map(e => [e.dataset.target, e.dataset.verdict, e.dataset.leader])")
    expected = [[name, v["verdict"], str(v["leader_job_id"])] for name, v in data["targets"].items()]
    assert rows == expected + [["orientation", data["orientation"]["verdict"], str(data["orientation"]["leader_job_id"])]]
    for name, v in data["targets"].items():
        for job_id, rmse in v["test_rmse"].items():
            cell = page.page.get_attribute(f"#compare-targets tr[data-target='{name}'] td[data-job-id='{job_id}']",
                                           "data-value")
            assert float(cell) == rmse
