"""Planning and diagnostics through the real service: plan poses for a session (JSON and CSV),
the correlation heatmap, and estimate against truth for a simulated session."""
import csv
import io

import numpy as np
import pytest

from calib_core.models.kinematics import Chain, forward
from calib_core.models.robots import load_robot


@pytest.fixture(scope="module")
def realistic(tmp_path_factory):
    from calib_core.simulate.session import simulate, write_simulation
    data, truth = simulate("realistic", seed=3)
    csv_path, _ = write_simulation(data, truth, tmp_path_factory.mktemp("realistic"))
    return csv_path, truth


@pytest.fixture(scope="module")
def realistic_session(service, realistic):
    csv_path, truth = realistic
    opts = truth.run_spec
    r = service.upload(csv_path.read_bytes(), filename=csv_path.name, name="realistic 3",
                       anchor=",".join(map(str, opts.setup.anchor)), tool=",".join(map(str, opts.setup.tool)))
    assert r.status_code == 201, r.text
    return r.json()


@pytest.fixture(scope="module")
def realistic_job(service, realistic_session):
    r = service.client.post("/jobs", json={"session_id": realistic_session["id"], "algorithm": "lm", "seed": 0})
    assert r.status_code == 201, r.text
    job = service.wait_job(r.json()[0]["id"])
    assert job["status"] == "succeeded", job
    return job


def test_plan_json_poses_are_feasible_and_beat_random(service, realistic_session, realistic):
    _, truth = realistic
    r = service.client.post(f"/sessions/{realistic_session['id']}/plan",
                            json={"n": 12, "seed": 1, "floor": 100, "cable_range": [200, 1100]})
    assert r.status_code == 200, r.text
    body = r.json()
    q = np.radians(np.array(body["joints_deg"]))
    assert q.shape == (12, 6) and body["n_existing"] == 120
    robot = load_robot("irb120")
    lo, hi = robot.joint_limits.T
    assert np.all((q >= lo) & (q <= hi))
    p = forward(Chain.from_robot(robot), robot.parameter_vector, q, np.asarray(truth.run_spec.setup.tool))
    assert np.all(p[:, 2] > 100)
    length = np.linalg.norm(p - np.asarray(truth.run_spec.setup.anchor), axis=1)
    assert np.all((length > 200) & (length < 1100))
    assert body["plan"]["log_det"] > body["random"]["log_det"]
    assert body["plan"]["mean_relative_sd"] < body["random"]["mean_relative_sd"]


def test_plan_csv_download(service, realistic_session):
    r = service.client.post(f"/sessions/{realistic_session['id']}/plan", json={"n": 5, "format": "csv"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0] == [f"q{j}" for j in range(1, 7)] and len(rows) == 6


def test_plan_for_the_physical_model(service, realistic_session):
    r = service.client.post(f"/sessions/{realistic_session['id']}/plan",
                            json={"n": 6, "seed": 2, "model": "physical", "candidates": 600})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["model"] == "physical" and len(body["joints_deg"]) == 6
    assert "compliance2_sin(q2)" in body["names"] and "harmonic1_cos1" in body["names"]
    assert body["plan"]["log_det"] > body["random"]["log_det"]


@pytest.mark.parametrize("body, field", [({"n": 0}, "n"), ({"n": 5, "colour": 1}, "colour"),
                                         ({"n": 5, "cable_range": [900, 100]}, "cable_range"),
                                         ({"n": 5, "criterion": "E"}, "criterion"),
                                         ({"n": 5, "model": "neural"}, "model")])
def test_plan_bad_requests_name_the_field(service, realistic_session, body, field):
    r = service.client.post(f"/sessions/{realistic_session['id']}/plan", json=body)
    assert r.status_code == 422 and field in r.text


def test_plan_unknown_session(service):
    r = service.client.post("/sessions/999999/plan", json={"n": 5})
    assert r.status_code == 404 and "session" in r.json()["detail"]


def test_result_diagnostics_and_correlation_plot(service, realistic_job):
    result = service.client.get(f"/jobs/{realistic_job['id']}/result?points=false").json()
    d = result["diagnostics"]
    assert len(d["correlation"]) == len(d["names"]) == len(result["parameters"])
    assert {"O1", "O3", "O4", "condition_number_unit_columns"} <= set(d["indices"])
    offset = {p["name"]: p for p in result["parameters"]}["cable_offset"]
    assert offset["nominal"] is None and offset["source"] == "fitted start"
    fig = service.client.get(f"/jobs/{realistic_job['id']}/plots/correlation").json()
    assert fig["data"][0]["type"] == "heatmap" and fig["data"][0]["x"] == d["names"]


def test_truth_of_a_simulated_session(service, realistic_job):
    r = service.client.get(f"/jobs/{realistic_job['id']}/truth")
    assert r.status_code == 200, r.text
    t = r.json()
    assert (t["preset"], t["seed"], t["truth_robot"], t["kinematics_comparable"]) == ("realistic", 3, "irb120_mdh", False)
    names = {row["name"] for row in t["parameters"]}
    assert {"tool_x", "anchor_x", "cable_offset"} <= names and "a2" not in names
    assert t["tool_points"]["after"]["rmse"] < 0.6 * t["tool_points"]["before"]["rmse"]
    fig = service.client.get(f"/jobs/{realistic_job['id']}/truth/plot").json()
    assert fig["data"][0]["type"] == "bar"


def test_no_truth_for_a_session_that_is_not_simulated(service, paper_session):
    r = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithm": "lm", "seed": 0})
    job = service.wait_job(r.json()[0]["id"])
    r = service.client.get(f"/jobs/{job['id']}/truth")
    assert r.status_code == 404 and "not a simulated session" in r.json()["detail"]


def test_job_drops_near_degenerate_parameters_with_their_reason(service, realistic_session):
    """``drop_near_degenerate`` in POST /jobs reaches the run: the reflector near the flange axis
    leaves joint 5's angles near-degenerate; they are dropped and reported with the noise used."""
    sid = realistic_session["id"]
    r = service.client.post("/jobs", json={"session_id": sid, "algorithm": "lm", "drop_near_degenerate": 0.5})
    assert r.status_code == 201, r.text
    assert r.json()[0]["spec"]["identify"] == {"drop_near_degenerate": 0.5}
    job = service.wait_job(r.json()[0]["id"])
    assert job["status"] == "succeeded", job
    result = service.client.get(f"/jobs/{job['id']}/result?points=false").json()
    near = {d["name"]: d["reason"] for d in result["identifiability"]["dropped"]
            if d["reason"].startswith("near-degenerate")}
    assert {"alpha5", "theta5"} <= set(near), result["identifiability"]["dropped"]
    assert all("at noise 0.5 mm" in reason and "typical error" in reason for reason in near.values())
    identified = {p["name"] for p in result["parameters"]}
    assert not identified & set(near)


@pytest.mark.parametrize("value", [-0.1, 0, "loud", True, [0.3], 1e6, "nan"])
def test_bad_drop_near_degenerate_is_named(service, realistic_session, value):
    r = service.client.post("/jobs", json={"session_id": realistic_session["id"], "algorithm": "lm",
                                           "drop_near_degenerate": value})
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith("drop_near_degenerate: expected a reading noise in mm"), r.text
