"""Using a job's model over HTTP: model file, exports, predict, compensate, validate, templates."""
import csv
import io

import numpy as np
import pytest

from calib_core.io.writer import write_csv
from calib_core.use.model_file import CalibratedModel
from calib_core.simulate.session import simulate


@pytest.fixture(scope="module")
def tracker(tmp_path_factory):
    data, truth = simulate("laser-tracker", seed=1)
    path = tmp_path_factory.mktemp("tracker") / "tracker.csv"
    write_csv(data, path)
    return data, truth, path.read_bytes()


@pytest.fixture(scope="module")
def tracker_jobs(service, tracker):
    _, _, content = tracker
    sessions = []
    for name in ("tracker", "tracker again"):
        r = service.upload(content, filename="tracker.csv", name=name, tool="0,0,118")
        assert r.status_code == 201, r.text
        sessions.append(r.json())
    jobs = service.client.post("/jobs", json={"session_id": sessions[0]["id"], "algorithms": ["lm", "rbf"]}).json()
    done = {j["algorithm"]: service.wait_job(j["id"], timeout=120) for j in jobs}
    assert {j["status"] for j in done.values()} == {"succeeded"}
    return sessions, done


def test_model_file_predicts_what_the_job_reported(service, tracker_jobs, tracker):
    data, _, _ = tracker
    _, jobs = tracker_jobs
    for key, job in jobs.items():
        r = service.client.get(f"/jobs/{job['id']}/model")
        assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
        doc = r.json()
        assert doc["job_id"] == job["id"] and doc["algorithm"] == key
        model = CalibratedModel(doc)
        result = service.client.get(f"/jobs/{job['id']}/result").json()
        test = [p for p in result["points"] if p["split"] == "test"]
        err = np.linalg.norm(data.measurements[[p["index"] for p in test]]
                             - model.predict(data.joints[[p["index"] for p in test]]), axis=1)
        np.testing.assert_allclose(err, [p["after"] for p in test], atol=1e-9)
        assert doc["metrics"]["after"]["test"]["rmse"] == pytest.approx(result["metrics"]["after"]["test"]["rmse"])
        q = np.degrees(data.joints[:4])
        pred = service.client.post(f"/jobs/{job['id']}/predict", json={"joints": q.tolist()}).json()
        np.testing.assert_allclose(pred["points"], model.tool_positions(data.joints[:4]), atol=1e-9)
        assert pred["prediction"] == "full" and pred["in_region"] == [True] * 4 and pred["transfer"] is None
        # another tool point: what transfers, and the answer says what
        other = service.client.post(f"/jobs/{job['id']}/predict",
                                    json={"joints": q.tolist(), "tool": [150, 0, 120]}).json()
        np.testing.assert_allclose(other["points"], model.tool_positions(data.joints[:4], (150, 0, 120)), atol=1e-9)
        assert other["tool"] == [150, 0, 120]
        assert [t["type"] for t in other["transfer"]] == ([] if key == "lm" else ["rbf_network"])
        bad = service.client.post(f"/jobs/{job['id']}/predict", json={"joints": q.tolist(), "tool": [1, 2]})
        assert bad.status_code == 422


def test_exports(service, tracker_jobs):
    _, jobs = tracker_jobs
    lm, rbf = jobs["lm"]["id"], jobs["rbf"]["id"]
    urdf = service.client.get(f"/jobs/{lm}/export", params={"format": "urdf"})
    assert urdf.status_code == 200 and urdf.headers["content-type"].startswith("application/xml")
    assert "armcal_flange" in urdf.text and "Left out" not in urdf.text
    assert "Left out: rbf RBF network" in service.client.get(f"/jobs/{rbf}/export", params={"format": "urdf"}).text
    table = service.client.get(f"/jobs/{rbf}/export", params={"format": "dh-csv"}).text
    assert "Test RMSE: this geometry" in table and "theta_offset_deg" in table
    geometry = service.client.get(f"/jobs/{rbf}/export-geometry").json()
    assert geometry["source"] in ("fitted", "lm") and geometry["note"] in table
    assert geometry["test_rmse"]["method"] == pytest.approx(
        service.client.get(f"/jobs/{rbf}/result").json()["metrics"]["after"]["test"]["rmse"])
    assert f"this geometry {geometry['test_rmse']['export']:.4f} mm" in table
    assert service.client.get(f"/jobs/{lm}/export-geometry").json()["source"] == "method"
    model = service.client.get(f"/jobs/{rbf}/export", params={"format": "model"}).json()
    assert model["predictor"]["type"] == "rbf_network"
    legacy = service.client.get(f"/jobs/{rbf}/export").json()
    assert "NOT in this file" in legacy["note"] and f"/jobs/{rbf}/model" in legacy["note"]
    r = service.client.get(f"/jobs/{lm}/export", params={"format": "step"})
    assert r.status_code == 422


def test_compensate_reaches_targets(service, tracker_jobs, tracker):
    data, _, _ = tracker
    _, jobs = tracker_jobs
    job = jobs["rbf"]["id"]
    model = CalibratedModel(service.client.get(f"/jobs/{job}/model").json())
    q = data.joints[:6]
    targets = model.tool_positions(q) + np.array([0.8, -0.5, 0.3])
    body = {"targets": targets.tolist(), "joints": np.degrees(q).tolist()}
    out = service.client.post(f"/jobs/{job}/compensate", json=body).json()
    assert out["max_error_mm"] < 1e-6 and len(out["rows"]) == 6
    commands = np.radians([r["joints_deg"] for r in out["rows"]])
    np.testing.assert_allclose(model.tool_positions(commands), targets, atol=1e-6)
    rows = list(csv.DictReader(io.StringIO(out["csv"])))
    assert float(rows[0]["q1"]) == pytest.approx(out["rows"][0]["joints_deg"][0])
    text = "x,y,z\n" + "".join(f"{x},{y},{z}\n" for x, y, z in targets)
    from_csv = service.client.post(f"/jobs/{job}/compensate", json={"csv": text}).json()
    assert from_csv["max_error_mm"] < 1e-6
    bad = service.client.post(f"/jobs/{job}/compensate", json={"csv": "x,y,z\n1,2,abc\n"})
    assert bad.status_code == 422 and "column 'z'" in bad.json()["detail"]
    bad = service.client.post(f"/jobs/{job}/compensate", json={"targets": [[1, 2, 3], [1, 2]]})
    assert bad.status_code == 422 and "targets[1]" in bad.json()["detail"]
    # without nominal solutions: the nominal inverse kinematics from a start pose, flags counted
    start = np.degrees(q[0]).tolist()
    out = service.client.post(f"/jobs/{job}/compensate", json={"targets": targets[:1].tolist(), "start": start,
                                                               "max_change_deg": 0.5}).json()
    assert out["summary"]["nominal"] == "computed" and out["summary"]["max_change_deg"] == 0.5
    assert out["rows"][0]["nominal_error_mm"] < 1e-3 and out["max_error_mm"] < 1e-6
    assert set(out["rows"][0]["flags"]) <= {"large_change", "nominal_miss", "at_limit", "not_converged"}
    off = service.client.post(f"/jobs/{job}/compensate", json={"targets": targets[:1].tolist(),
                                                               "joints": [[0, 0, 0, 0, 0, 0]]}).json()
    assert "nominal_miss" in off["rows"][0]["flags"] and off["summary"]["nominal_miss"] == 1
    bad = service.client.post(f"/jobs/{job}/compensate", json={"targets": [[400, 0, 500]], "start": [0, 0]})
    assert bad.status_code == 422 and "start: expected 6 joint angles" in bad.json()["detail"]


def test_validate_on_the_same_data_equals_the_job(service, tracker_jobs, paper_session):
    sessions, jobs = tracker_jobs
    job = jobs["lm"]["id"]
    r = service.client.post(f"/jobs/{job}/validate", json={"session_id": sessions[1]["id"], "keep_frame": True})
    assert r.status_code == 201, r.text
    v = r.json()
    result = service.client.get(f"/jobs/{job}/result").json()
    for split in ("train", "test"):
        for k, value in result["metrics"]["after"][split].items():
            assert v["data"]["metrics"][split][k] == pytest.approx(value, rel=1e-9)
    assert v["data"]["registration"]["mode"] == "kept"
    assert any("training session itself" in w for w in v["data"]["warnings"])
    own = service.client.post(f"/jobs/{job}/validate", json={"session_id": sessions[0]["id"]}).json()
    assert own["data"]["registration"]["mode"] == "registered"
    assert any("own training session" in w for w in own["data"]["warnings"])
    listed = service.client.get(f"/jobs/{job}/validations").json()
    assert listed["count"] >= 2 and listed["data"][0]["id"] == own["id"] and "points" not in listed["data"][0]["data"]
    assert listed["data"][1]["data"]["baseline"]["metrics"]["all"]["rmse"] > 1.0       # the nominal robot
    for kind in ("errors", "workspace"):
        fig = service.client.get(f"/jobs/{job}/validations/{v['id']}/plots/{kind}").json()
        assert fig["data"] and "layout" in fig
    assert service.client.get(f"/jobs/{job}/validations/{v['id']}/plots/pie").status_code == 404
    # another robot's or another sensor's session is refused, naming the field
    r = service.client.post(f"/jobs/{job}/validate", json={"session_id": paper_session["id"]})
    assert r.status_code == 422 and "session_id" in r.json()["detail"] and "cable" in r.json()["detail"]
    assert service.client.post(f"/jobs/{job}/validate", json={"session_id": 999999}).status_code == 404


def test_residuals_and_workspace_for_position_data(service, tracker_jobs):
    _, jobs = tracker_jobs
    job = jobs["lm"]["id"]
    rows = list(csv.DictReader(io.StringIO(service.client.get(f"/jobs/{job}/residuals.csv").text)))
    r0 = rows[0]
    assert np.hypot(np.hypot(float(r0["dx_mm"]), float(r0["dy_mm"])), float(r0["dz_mm"])) == \
        pytest.approx(float(r0["error_after_mm"]))
    fig = service.client.get(f"/jobs/{job}/plots/workspace").json()
    assert fig["data"][0]["type"] == "scatter3d"


def test_model_errors(service, paper_session):
    assert service.client.get("/jobs/999999/model").status_code == 404
    (job,) = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithm": "ekf",
                                                "options": {"n_passes": 300}}).json()
    r = service.client.get(f"/jobs/{job['id']}/model")     # a ~3 s job: still queued or running
    assert r.status_code == 409 and f"job {job['id']} is" in r.json()["detail"]
    service.client.post(f"/jobs/{job['id']}/cancel")


@pytest.mark.parametrize("measurement", ["cable", "position"])
@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_templates_upload_as_they_are(service, measurement, fmt):
    r = service.client.get(f"/templates/session.{fmt}", params={"measurement": measurement})
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    from calib_core.io.read import read_dataset
    data = read_dataset(io.StringIO(r.text) if fmt == "csv" else io.StringIO(r.text), filename=f"t.{fmt}")
    assert data.measurement == measurement and len(data) == 3


def test_validation_after_the_tracker_moved(service, tracker_jobs, tracker):
    """The same robot measured by a tracker set up again (20 deg about z, +400 mm): the same figures."""
    data, _, _ = tracker
    sessions, jobs = tracker_jobs
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    text = "q1,q2,q3,q4,q5,q6,x,y,z\n" + "".join(
        ",".join(repr(float(v)) for v in [*np.degrees(q), *(y @ R.T + [400.0, 0, 0])]) + "\n"
        for q, y in zip(data.joints, data.measurements))
    r = service.upload(text.encode(), filename="moved.csv", name="tracker moved", tool="0,0,118")
    assert r.status_code == 201, r.text
    job = jobs["rbf"]["id"]
    moved = service.client.post(f"/jobs/{job}/validate", json={"session_id": r.json()["id"]}).json()["data"]
    same = service.client.post(f"/jobs/{job}/validate", json={"session_id": sessions[1]["id"],
                                                              "keep_frame": True}).json()["data"]
    for k in ("rmse", "mean_abs", "max", "sd"):
        assert moved["metrics"]["all"][k] == pytest.approx(same["metrics"]["all"][k], abs=0.03)
        assert moved["baseline"]["metrics"]["all"][k] == pytest.approx(same["baseline"]["metrics"]["all"][k], abs=1e-6)
    assert moved["registration"]["change"]["rotation_deg"] == pytest.approx(20.0, abs=0.05)
    assert moved["registration"]["change"]["translation_norm_mm"] == pytest.approx(400.0, abs=2.0)
    kept = service.client.post(f"/jobs/{job}/validate", json={"session_id": r.json()["id"], "keep_frame": True})
    assert kept.json()["data"]["metrics"]["all"]["rmse"] > 100.0
    listed = service.client.get(f"/jobs/{job}/validations").json()["data"]
    assert {v["data"]["registration"]["mode"] for v in listed} == {"registered", "kept"}
    bad = service.client.post(f"/jobs/{job}/validate", json={"session_id": r.json()["id"], "keep_frame": "maybe"})
    assert bad.status_code == 422
