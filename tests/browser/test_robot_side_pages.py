"""The robot side in Chromium at 1280 and 420 px: the ISO 9283 page (plan, program download, report
with its figures drawn, printable report) and the job page's program filter (upload, download)."""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest

from calib_core.io.writer import write_csv
from calib_core.robot.programs import rapid
from calib_core.simulate.session import simulate

from .conftest import NARROW, WIDE, Page

VIEWPORTS = {"1280": WIDE, "420": NARROW}
PROGRAMS = Path(__file__).resolve().parents[1] / "core" / "programs"


@pytest.fixture(scope="module")
def job(web, tmp_path_factory):
    data, _ = simulate("laser-tracker", seed=6)
    path = tmp_path_factory.mktemp("robot-pages") / "tracker.csv"
    write_csv(data, path)
    session = web.upload(path.read_bytes(), filename="tracker.csv", name="robot pages", tool="0,0,118").json()
    (j,) = web.client.post("/jobs", json={"session_id": session["id"], "algorithm": "lm"}).json()
    assert web.wait_job(j["id"], timeout=180)["status"] == "succeeded"
    return j["id"]


def _page(browser, web, size):
    context = browser.new_context(viewport=VIEWPORTS[size], accept_downloads=True)
    page = Page(context.new_page(), web.url)
    page.page.set_default_timeout(90_000)
    return context, page


def _measurements(plan_csv: str, offset: float = 0.6) -> str:
    rng = np.random.default_rng(1)
    rows = list(csv.DictReader(io.StringIO(plan_csv)))
    out = ["pose,cycle,x_c,y_c,z_c,x,y,z," + ",".join(f"q{j}" for j in range(1, 7))]
    for r in rows:
        out.append(",".join([r["pose"], r["cycle"], r["x_c"], r["y_c"], r["z_c"],
                             *(repr(float(r[c]) + offset + rng.normal(0, 0.02)) for c in ("x_c", "y_c", "z_c")),
                             *(r[f"q{j}"] for j in range(1, 7))]))
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("size", VIEWPORTS)
def test_iso_page_plans_reports_and_draws(browser, web, job, size, tmp_path):
    context, page = _page(browser, web, size)
    page.goto(f"/iso9283?job_id={job}")
    page.page.fill("#iso-cycles", "5")
    page.page.click("#plan-button")
    page.page.wait_for_selector("#plan-result[data-ready='true']", state="attached")
    assert page.page.locator("#plan-table tbody tr").count() == 5
    with page.page.expect_download() as info:
        page.page.click("#plan-csv")
    plan_csv = Path(info.value.path()).read_text()
    assert len(plan_csv.splitlines()) == 1 + 25
    page.page.click("#plan-rapid")
    page.page.wait_for_selector("#plan-rapid-download")
    with page.page.expect_download() as info:
        page.page.click("#plan-rapid-download")
    moves = rapid.read_joint_moves(Path(info.value.path()).read_text())
    table = np.array([[float(r[f"q{j}"]) for j in range(1, 7)] for r in csv.DictReader(io.StringIO(plan_csv))])
    np.testing.assert_allclose(moves[1::2], table, atol=1e-6)                  # approach, pose, approach, ...
    (tmp_path / "m.csv").write_text(_measurements(plan_csv))
    page.page.set_input_files("#iso-measurements", str(tmp_path / "m.csv"))
    assert page.page.input_value("#iso-job") == str(job)
    page.page.click("#report-button")
    page.page.wait_for_selector("#report-result[data-plots-done='true']", state="attached")
    assert set(page.wait_plots().values()) == {"true"}
    # the figures are drawn: 2 campaigns x 5 poses x 2 metrics bars; 2 campaigns x 5 poses x 5 cycles x 2
    # projections cloud points and the commanded cross in each of the 10 panels
    bars = page.page.eval_on_selector_all("#plot-iso-bars .bars path", "els => els.length")
    assert bars == 2 * 5 * 2
    points = page.page.eval_on_selector_all("#plot-iso-clouds .scatterlayer .trace .point", "els => els.length")
    assert points == 2 * 5 * 5 * 2 + 10
    shown = page.page.eval_on_selector_all("#iso-table tr[data-part='before'] td[data-metric='AP_p']",
                                           "els => els.map(e => Number(e.dataset.value))")
    assert len(shown) == 5 and all(abs(v - 0.6 * np.sqrt(3)) < 0.05 for v in shown)
    assert page.page.locator("#iso-table tr[data-part='after_predicted']").count() == 5
    page.page.click("#report-html")
    page.page.wait_for_selector("#report-download")
    with page.page.expect_download() as info:
        page.page.click("#report-download")
    html = Path(info.value.path()).read_text()
    assert html.count("<svg") == 12 and "<script" not in html.lower()
    overflow = page.page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 1, f"the page is {overflow} px wider than the window"
    page.screenshot(f"iso9283-{size}")
    # a bad file is named next to the form
    page.allow_http_error(422)
    (tmp_path / "bad.csv").write_text("pose,cycle,x_c\n1,1,0\n")
    page.page.set_input_files("#iso-measurements", str(tmp_path / "bad.csv"))
    page.page.click("#report-button")
    page.page.wait_for_selector("#report-error:not(:empty)")
    assert "missing y_c" in page.page.text_content("#report-error")
    context.close()
    assert not page.errors, page.errors


@pytest.mark.parametrize("size", VIEWPORTS)
def test_job_page_filters_a_program(browser, web, job, size):
    context, page = _page(browser, web, size)
    page.goto(f"/jobs/{job}")
    page.page.wait_for_selector("#filter-card", state="attached")
    page.page.set_input_files("#program-file", str(PROGRAMS / "cell3.mod"))
    page.page.select_option("#program-branch", "nearest")
    page.page.click("#filter-button")
    page.page.wait_for_selector("#filter-result[data-ready='true']", state="attached")
    assert page.page.locator("#filter-table tbody tr").count() == 6
    with page.page.expect_download() as info:
        page.page.click("#filter-download")
    assert info.value.suggested_filename == "cell3-filtered.mod"
    filtered = Path(info.value.path()).read_bytes()
    expected = web.client.post(f"/jobs/{job}/filter", files={"file": ("cell3.mod", (PROGRAMS / "cell3.mod").read_bytes())},
                               data={"branch": "nearest", "download": "true"}).content
    assert filtered == expected
    assert page.page.get_attribute("#iso-link", "href") == f"/iso9283?job_id={job}"
    page.screenshot(f"job-filter-{size}")
    context.close()
    assert not page.errors, page.errors
