"""Sessions with several targets and with poses through the real service (HTTP on 127.0.0.1,
SQLite, a Huey worker): upload and download, jobs of every method, figures, compare, export.

The several-target data are the real IRB120 laser-tracker poses (SMR1-3) written as a long CSV
into the test's folder; the pose data are simulated (``target_data.pose_csv``).
"""
from __future__ import annotations

import base64
import csv
import io

import numpy as np
import pytest

from armcal_client import ArmCal
from calib_core.io.read import read_dataset
from calib_core.methods import algorithm_keys

from .conftest import Service
from .target_data import lasertracker, long_csv, pose_csv, simulated_poses

TOOL = "SMR1=0.3,-4.0,124.0"


@pytest.fixture(scope="module")
def svc(tmp_path_factory):
    service = Service(tmp_path_factory.mktemp("targets"))
    service.start_worker(workers=2)
    yield service
    service.stop()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("files")
    return {"long": long_csv(folder / "smr.csv", step=4), "small": long_csv(folder / "smr-small.csv", step=16),
            "pose": pose_csv(folder / "poses.csv", n=60)}


@pytest.fixture(scope="module")
def long_session(svc, files):
    r = svc.upload(files["long"].read_bytes(), filename="smr.csv", robot="irb120_mdh", tools=TOOL)
    assert r.status_code == 201, r.text
    return r.json()


@pytest.fixture(scope="module")
def pose_session(svc, files):
    r = svc.upload(files["pose"].read_bytes(), filename="poses.csv", orientation_weight="2.5")
    assert r.status_code == 201, r.text
    return r.json()


def _run(svc, session_id, *algorithms, timeout=600):
    body = {"session_id": session_id, **({"algorithm": algorithms[0]} if len(algorithms) == 1
                                         else {"algorithms": list(algorithms)})}
    r = svc.client.post("/jobs", json=body)
    assert r.status_code == 201, r.text
    jobs = [svc.wait_job(j["id"], timeout=timeout) for j in r.json()]
    assert [j["status"] for j in jobs] == ["succeeded"] * len(jobs), [(j["algorithm"], j["error"]) for j in jobs]
    return [j["id"] for j in jobs]


@pytest.fixture(scope="module")
def long_jobs(svc, long_session):
    return _run(svc, long_session["id"], "lm", "ekf")


@pytest.fixture(scope="module")
def pose_job(svc, pose_session):
    return _run(svc, pose_session["id"], "lm")[0]


def test_a_long_csv_session_keeps_its_targets_and_downloads_back(svc, long_session, files):
    data = lasertracker(step=4)
    assert long_session["targets"] == ["SMR1", "SMR2", "SMR3"]
    assert long_session["tools"] == {"SMR1": [0.3, -4.0, 124.0]}
    assert long_session["n_samples"] == len(data) and long_session["has_split"]
    samples = svc.client.get(f"/sessions/{long_session['id']}/samples", params={"limit": 10000}).json()["data"]
    assert np.array_equal([s["values"] for s in samples], data.measurements)         # 3 K values a row, mm
    summary = svc.client.get(f"/sessions/{long_session['id']}/summary").json()
    assert [m["name"] for m in summary["measurements_mm"]][3:6] == ["x[SMR2]", "y[SMR2]", "z[SMR2]"]
    assert summary["measurements_mm"][4]["max"] == data.measurements[:, 4].max()
    download = svc.client.get(f"/sessions/{long_session['id']}/data.csv")
    assert download.status_code == 200 and download.headers["content-type"].startswith("text/csv")
    back = read_dataset(download.content, filename="back.csv")
    sent = read_dataset(files["long"].read_bytes(), filename="smr.csv")
    assert back.targets == sent.targets and np.array_equal(back.measurements, sent.measurements)
    assert np.allclose(back.joints, sent.joints, rtol=0, atol=1e-12) and list(back.split) == list(sent.split)


def test_a_pose_session_keeps_its_rows_and_its_orientation_weight(svc, pose_session, files):
    _, positions, rotations = simulated_poses(60)
    assert pose_session["measurement"] == "pose" and pose_session["targets"] is None
    assert pose_session["orientation_weight"] == 2.5
    samples = svc.client.get(f"/sessions/{pose_session['id']}/samples").json()["data"]
    values = np.array([s["values"] for s in samples])
    assert values.shape == (60, 12)
    assert np.allclose(values[:, :3], positions, rtol=0, atol=1e-9)                   # mm
    assert np.allclose(values[:, 3:].reshape(-1, 3, 3), rotations, rtol=0, atol=1e-12)  # the plain matrix
    back = read_dataset(svc.client.get(f"/sessions/{pose_session['id']}/data.csv").content, filename="b.csv")
    assert back.measurement == "pose"
    assert np.allclose(back.rotations(), rotations, rtol=0, atol=1e-12)
    assert np.allclose(back.points()[:, 0], positions, rtol=0, atol=1e-9)


@pytest.mark.parametrize("fields, message", [
    ({"tools": "SMR9=0,0,100"}, "tools: no target named 'SMR9'; the data has SMR1, SMR2, SMR3"),
    ({"tool": "0,0,100"}, "tool: the data has 3 targets (SMR1, SMR2, SMR3); give a tool point per target"),
    ({"tools": "SMR1=0,0"}, "tools.SMR1: expected three finite numbers"),
    ({"orientation_weight": "heavy"}, "orientation_weight: expected 'auto' or mm per degree"),
])
def test_bad_tool_points_and_weights_are_refused_and_store_nothing(svc, files, fields, message):
    before = svc.client.get("/sessions").json()["count"]
    r = svc.upload(files["small"].read_bytes(), filename="smr.csv", robot="irb120_mdh", **fields)
    assert r.status_code == 422 and r.json()["detail"].startswith(message), r.text
    assert svc.client.get("/sessions").json()["count"] == before


def test_a_long_csv_beyond_the_joint_limits_is_refused_naming_the_file_row(svc, files):
    """The limits are checked after the rows are grouped into poses: the 422 names the file's data
    row where the pose starts (a row per target), and nothing is stored."""
    header, *rows = files["small"].read_text().splitlines()
    for r in range(6, 9):                                           # the third pose: rows 7-9
        cells = rows[r].split(",")
        rows[r] = ",".join(cells[:1] + ["150"] + cells[2:])
    before = svc.client.get("/sessions").json()["count"]
    r = svc.upload(("\n".join([header, *rows]) + "\n").encode(), filename="smr.csv", robot="irb120")
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith("file: row 7, column 'q2': 150 deg is outside the robot's limits"), r.text
    assert "pose(s) of 3 rows each" in r.json()["detail"]
    assert svc.client.get("/sessions").json()["count"] == before


def _decoded(values) -> np.ndarray:
    """A figure's array: a plain list or plotly.js's typed array ``{"dtype", "bdata"}``."""
    if isinstance(values, dict):
        return np.frombuffer(base64.b64decode(values["bdata"]), dtype=values["dtype"])
    return np.asarray(values, dtype=float)


@pytest.mark.timeout(900)             # 14 methods on a machine shared with other runs
@pytest.mark.parametrize("kind", ["small", "pose"])
def test_every_method_runs_on_several_targets_and_on_poses(svc, files, kind):
    """Each method succeeds on the session; its result pools every target's readings (the pooled
    test MSE is the mean of the targets' MSEs) and reports the orientation; its model file is
    saved."""
    session = svc.upload(files[kind].read_bytes(), filename=files[kind].name, robot="irb120_mdh"
                         if kind == "small" else "irb120").json()
    keys = list(algorithm_keys())
    for job_id, key in zip(_run(svc, session["id"], *keys, timeout=840), keys):
        result = svc.client.get(f"/jobs/{job_id}/result").json()
        pooled = result["metrics"]["after"]["test"]["rmse"]
        assert result["orientation"]["after"]["test"]["rmse"] > 0, key
        if kind == "small":
            per_target = [result["targets"][t]["after"]["test"]["rmse"] for t in ("SMR1", "SMR2", "SMR3")]
            assert pooled == pytest.approx(np.sqrt(np.mean(np.square(per_target))), rel=1e-9), key
            assert set(result["points"][0]["targets"]) == {"SMR1", "SMR2", "SMR3"}
        else:
            assert result["targets"] is None and "orientation_after" in result["points"][0]
        assert svc.client.get(f"/jobs/{job_id}/model").status_code == 200, key


def test_per_target_and_orientation_figures_hold_the_stored_errors(svc, long_jobs, pose_job):
    job_id = long_jobs[0]
    points = svc.client.get(f"/jobs/{job_id}/result").json()["points"]
    fig = svc.client.get(f"/jobs/{job_id}/plots/targets").json()
    titles = [a["text"] for a in fig["layout"]["annotations"]]
    assert titles == ["SMR1: error [mm]", "SMR2: error [mm]", "SMR3: error [mm]"]
    smr3_after_test = [t for t in fig["data"] if t["yaxis"] == "y3" and t["name"] == "after (test)"]
    test_points = [p for p in points if p["split"] == "test"]
    assert len(smr3_after_test) == 1
    assert np.allclose(_decoded(smr3_after_test[0]["y"]), [p["targets"]["SMR3"]["after"] for p in test_points],
                       rtol=1e-6)
    fig = svc.client.get(f"/jobs/{job_id}/plots/orientation").json()
    (after_test,) = [t for t in fig["data"] if t["name"] == "after (test)"]
    assert np.allclose(_decoded(after_test["y"]), [p["orientation_after"] for p in test_points], rtol=1e-6)

    pose_points = svc.client.get(f"/jobs/{pose_job}/result").json()["points"]
    fig = svc.client.get(f"/jobs/{pose_job}/plots/orientation").json()
    (before_train,) = [t for t in fig["data"] if t["name"] == "before (train)"]
    assert np.allclose(_decoded(before_train["y"]),
                       [p["orientation_before"] for p in pose_points if p["split"] == "train"], rtol=1e-6)
    missing = svc.client.get(f"/jobs/{pose_job}/plots/targets")
    assert missing.status_code == 404 and "one target" in missing.json()["detail"]


def test_compare_ranks_each_target_and_the_orientation(svc, long_jobs, pose_job):
    data = svc.client.get("/compare", params={"job_ids": ",".join(map(str, long_jobs))}).json()
    assert set(data["targets"]) == {"SMR1", "SMR2", "SMR3"} and data["verdict"] in ("best", "tied")
    results = {j: svc.client.get(f"/jobs/{j}/result", params={"points": False}).json() for j in long_jobs}
    for name, verdict in [*data["targets"].items(), ("orientation", data["orientation"])]:
        rmse = {int(k): v for k, v in verdict["test_rmse"].items()}
        stored = {j: (r["orientation"] if name == "orientation" else r["targets"][name])["after"]["test"]["rmse"]
                  for j, r in results.items()}
        assert rmse == pytest.approx(stored, rel=1e-9), name
        assert verdict["leader_job_id"] == min(stored, key=stored.get)
        assert verdict["verdict"] in ("best", "tied")
        assert (verdict["verdict"] == "tied") == bool(verdict["tied_job_ids"])
    across = svc.client.get("/compare", params={"job_ids": f"{long_jobs[0]},{pose_job}"}).json()
    assert across["targets"] is None and across["orientation"] is None and across["note"]


def test_exports_of_a_several_target_job_hold_every_tool_point(svc, long_jobs, pose_job):
    job_id = long_jobs[0]
    table = {r["name"]: r["estimate"] for r in svc.client.get(f"/jobs/{job_id}/export").json()["parameters"]}
    robot_file = svc.client.get(f"/jobs/{job_id}/export").json()
    for name in ("SMR1", "SMR2", "SMR3"):
        assert robot_file["tools"][name] == [table[f"tool_{c}[{name}]"] for c in "xyz"]
    assert robot_file["robot"]["tool"] == robot_file["tools"]["SMR1"]
    points = svc.client.get(f"/jobs/{job_id}/result").json()["points"]
    rows = list(csv.DictReader(io.StringIO(svc.client.get(f"/jobs/{job_id}/residuals.csv").text)))
    assert float(rows[7]["error_after_mm[SMR2]"]) == points[7]["targets"]["SMR2"]["after"]
    assert float(rows[7]["orientation_after_deg"]) == points[7]["orientation_after"]
    for job in (job_id, pose_job):
        for fmt in ("urdf", "dh-csv", "model"):
            r = svc.client.get(f"/jobs/{job}/export", params={"format": fmt})
            assert r.status_code == 200, (job, fmt, r.text)
        assert "<robot" in svc.client.get(f"/jobs/{job}/export", params={"format": "urdf"}).text


def test_the_client_uploads_tool_points_per_target_and_reads_the_verdicts(svc, files, long_jobs):
    with ArmCal(svc.url) as client:
        session = client.upload(files["small"], robot="irb120_mdh", tools={"SMR2": (75.0, 87.0, 217.0),
                                                                           "SMR3": (151.0, -4.0, 125.0)})
        assert session.raw["tools"] == {"SMR2": [75.0, 87.0, 217.0], "SMR3": [151.0, -4.0, 125.0]}
        poses = client.upload(files["pose"], orientation_weight=0.5)
        assert poses.raw["orientation_weight"] == 0.5
        compared = client.compare(long_jobs)
        assert compared.targets == compared.raw["targets"] and set(compared.targets) == {"SMR1", "SMR2", "SMR3"}
        assert compared.orientation["leader_job_id"] in long_jobs


def test_the_templates_of_several_targets_and_poses_upload_as_they_are(svc):
    targets = svc.client.get("/templates/session.csv", params={"measurement": "targets"})
    assert targets.text.splitlines()[0] == "q1,q2,q3,q4,q5,q6,target,x,y,z,split"
    data = read_dataset(targets.content, filename="t.csv")
    assert data.targets == ("SMR1", "SMR2") and len(data) == 3 and list(data.split) == ["train", "train", "test"]
    pose = svc.client.get("/templates/session.csv", params={"measurement": "pose"})
    data = read_dataset(pose.content, filename="p.csv")
    assert data.measurement == "pose" and np.allclose(data.rotations()[1], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    refused = svc.client.get("/templates/session.json", params={"measurement": "pose"})
    assert refused.status_code == 422 and refused.json()["detail"].startswith("fmt: the pose template is a CSV")


def test_validation_on_several_targets_or_poses_scores_each_target_and_the_orientation(svc, long_jobs, pose_job,
                                                                                      long_session, pose_session):
    for job_id, session, names in ((long_jobs[0], long_session, {"SMR1", "SMR2", "SMR3"}),
                                   (pose_job, pose_session, {"tool"})):
        r = svc.client.post(f"/jobs/{job_id}/validate", json={"session_id": session["id"]})
        assert r.status_code == 201, r.text
        report = r.json()["data"]
        assert set(report["targets"]) == names and report["orientation"] is not None
        after, nominal = report["metrics"]["all"]["rmse"], report["baseline"]["metrics"]["all"]["rmse"]
        assert r.json()["rmse"] == after < nominal
        assert report["orientation"]["metrics"]["all"]["rmse"] < report["orientation"]["nominal_metrics"]["all"]["rmse"]
    assert svc.client.get(f"/jobs/{pose_job}/validations").json()["count"] == 1
