"""The session page of a three-target and of a pose session in Chromium (WebGL through
SwiftShader): the measurement figure draws x, y, z of every target, or a pose's position and
orientation, as WebGL points on screen; 'suggest more poses' plans every target and a pose."""
from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from tests.app.target_data import long_csv, pose_csv

TRACES = "[...document.querySelector('#plot-measurements .plot-target').data].map(t => [t.name, t.type])"


@pytest.fixture(scope="module")
def sessions(web, tmp_path_factory):
    folder = tmp_path_factory.mktemp("session-figures")
    smr = web.upload(long_csv(folder / "smr.csv", step=8).read_bytes(), filename="smr.csv", robot="irb120_mdh",
                     tools="SMR1=0.3,-4,124")
    pose = web.upload(pose_csv(folder / "poses.csv", n=60, orientation="angles").read_bytes(), filename="poses.csv")
    assert smr.status_code == 201 and pose.status_code == 201, (smr.text, pose.text)
    return {"smr": smr.json()["id"], "pose": pose.json()["id"]}


def _drawn_measurements(page, session_id: int) -> list:
    """The measurement figure's traces as drawn; fails unless its WebGL layer has points on screen."""
    page.goto(f"/sessions/{session_id}")
    rendered = page.wait_plots()
    assert rendered["plot-measurements"] == "true", rendered
    ink = page.webgl_ink("plot-measurements")
    assert ink is not None, "the measurement figure has no WebGL canvas"
    assert ink > 0, "the measurement figure's WebGL layer is blank"
    return page.page.evaluate(TRACES)


def test_the_session_page_draws_every_target(page, sessions):
    traces = _drawn_measurements(page, sessions["smr"])
    assert traces == [[f"{t} {c}", "scattergl"] for t in ("SMR1", "SMR2", "SMR3") for c in "xyz"]
    assert page.page.locator("#plot-measurements g.annotation").count() == 3        # a panel per target
    assert page.page.text_content("#meas-h") == "Measured position of each target (SMR1, SMR2, SMR3) per point"
    page.screenshot("session-targets-1280")


def test_the_pose_session_page_draws_the_position_and_the_orientation(page, sessions):
    traces = _drawn_measurements(page, sessions["pose"])
    names = ("x [mm]", "y [mm]", "z [mm]", "rx [deg]", "ry [deg]", "rz [deg]")
    assert traces == [[name, "scattergl"] for name in names]
    assert page.page.locator("#plot-measurements g.annotation").count() == 2        # position, orientation
    page.screenshot("session-pose-1280")


@pytest.mark.parametrize("kind, readings", [
    ("smr", "3 targets (SMR1, SMR2, SMR3): 9 readings per pose."),
    ("pose", "Pose data: 6 readings per pose (position and orientation, the orientation at {weight:.3f} mm per "
             "degree)."),
])
def test_the_session_page_plans_every_target_and_a_pose(page, web, sessions, kind, readings):
    """The page's plan (n x 3000 candidates: a plan job on the worker) is the API's, and says what
    each pose reads (a pose session's 'auto' weight: estimated from its data)."""
    page.goto(f"/sessions/{sessions[kind]}")
    page.page.fill("#plan-n", "3")
    page.page.click("#plan-submit")
    page.page.wait_for_selector("#plan-result[data-ready='true']", state="attached", timeout=300_000)
    api = web.client.post(f"/sessions/{sessions[kind]}/plan", json={"n": 3, "floor": 80}, timeout=300).json()
    assert page.page.text_content("#plan-readings") == readings.format(weight=api["orientation_weight"] or 0)
    o1 = page.page.locator("#plan-indices tr[data-index='O1'] td")
    assert float(o1.nth(0).get_attribute("data-value")) > float(o1.nth(1).get_attribute("data-value"))
    with page.page.expect_download() as info:
        page.page.click("#plan-download")
    table = list(csv.reader(io.StringIO(open(info.value.path()).read())))
    np.testing.assert_allclose(np.array(table[1:], dtype=float), api["joints_deg"], atol=1e-6)
