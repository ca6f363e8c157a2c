"""The robot side over HTTP against the real service: campaign programs, a program filtered through a
job's model, the ISO 9283 plan and report (JSON with figures, printable HTML)."""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest

from armcal_client import ArmCal
from calib_core.io.writer import write_csv
from calib_core.use.model_file import CalibratedModel
from calib_core.robot.program_filter import FilterOptions, filter_program
from calib_core.robot.programs import krl, rapid
from calib_core.simulate.session import simulate

PROGRAMS = Path(__file__).resolve().parents[1] / "core" / "programs"


@pytest.fixture(scope="module")
def job(service, tmp_path_factory):
    data, _ = simulate("laser-tracker", seed=2)
    path = tmp_path_factory.mktemp("robot-side") / "tracker.csv"
    write_csv(data, path)
    session = service.upload(path.read_bytes(), filename="tracker.csv", name="robot side", tool="0,0,118").json()
    (j,) = service.client.post("/jobs", json={"session_id": session["id"], "algorithm": "lm"}).json()
    assert service.wait_job(j["id"], timeout=120)["status"] == "succeeded"
    return j["id"], data


def test_a_campaign_program(service):
    table = "q1,q2,q3,q4,q5,q6\n0,10,20,0,45,0\n-30,20,-10,5,60,30\n"
    r = service.client.post("/programs", json={"csv": table, "format": "krl", "approach": 2, "dwell": 1})
    assert r.status_code == 200 and 'filename="ArmCalCampaign.src"' in r.headers["content-disposition"]
    np.testing.assert_allclose(krl.read_joint_moves(r.text)[1::2], [[0, 10, 20, 0, 45, 0], [-30, 20, -10, 5, 60, 30]])
    bad = service.client.post("/programs", json={"csv": "q1,q2,q3,q4,q5,q6\n0,10,abc,0,45,0\n", "format": "rapid"})
    assert bad.status_code == 422 and "row 1 (line 2), column 'q3'" in bad.json()["detail"]
    assert service.client.post("/programs", json={"csv": table, "format": "rapid", "robot": "nope"}).status_code == 404
    assert service.client.post("/programs", json={"csv": table, "format": "fanuc"}).status_code == 422


def test_a_program_filtered_through_a_jobs_model(service, job):
    job_id, _ = job
    content = (PROGRAMS / "cell3.mod").read_bytes()
    r = service.client.post(f"/jobs/{job_id}/filter", files={"file": ("cell3.mod", content)},
                            data={"branch": "nearest", "threshold_mm": "5"})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["filename"] == "cell3-filtered.mod" and out["summary"]["n_targets"] == 6
    model = CalibratedModel(service.client.get(f"/jobs/{job_id}/model").json())
    local = filter_program(model, content.decode(), rapid, FilterOptions(branch="nearest", threshold_mm=5))
    assert out["program"] == local.text                       # the service filters as the library does
    raw = service.client.post(f"/jobs/{job_id}/filter", files={"file": ("cell3.mod", content)},
                              data={"branch": "nearest", "download": "true"})
    assert raw.content == local.text.encode() and "cell3-filtered.mod" in raw.headers["content-disposition"]
    bad = service.client.post(f"/jobs/{job_id}/filter", files={"file": ("x.mod", b"MODULE M\n  CONST robtarget p:=[[1,2],"
                                                                              b"[1,0,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\n")})
    assert bad.status_code == 422 and bad.json()["detail"].startswith("file: line 2: robtarget p")
    unknown = service.client.post(f"/jobs/{job_id}/filter", files={"file": ("x.abc", b"hello")})
    assert unknown.status_code == 422 and "cannot tell the language" in unknown.json()["detail"]
    assert service.client.post("/jobs/999999/filter", files={"file": ("x.mod", content)}).status_code == 404


def test_iso_plan_and_report(service, job):
    job_id, _ = job
    plan = service.client.post("/iso9283/plan", json={"robot": "irb120", "tcp": [0, 0, 118], "cycles": 4}, timeout=120)
    assert plan.status_code == 200, plan.text
    p = plan.json()
    assert len(p["points"]) == 5 and p["size_mm"] > 200 and p["cycle_order"] == ["P1", "P5", "P4", "P3", "P2"]
    program = service.client.post("/iso9283/plan", json={"robot": "irb120", "tcp": [0, 0, 118], "cycles": 4,
                                                          "format": "rapid"}, timeout=120)
    assert program.status_code == 200 and len(rapid.read_joint_moves(program.text)) == 20
    too_big = service.client.post("/iso9283/plan", json={"robot": "irb120", "tcp": [0, 0, 118], "cube_size": 2000},
                                  timeout=120)
    assert too_big.status_code == 422 and "the largest found is" in too_big.json()["detail"]
    rows = list(csv.DictReader(io.StringIO(p["csv"])))
    rng = np.random.default_rng(0)
    lines = ["pose,cycle,x_c,y_c,z_c,x,y,z," + ",".join(f"q{j}" for j in range(1, 7))]
    for r in rows:
        lines.append(",".join([r["pose"], r["cycle"], r["x_c"], r["y_c"], r["z_c"],
                               *(repr(float(r[c]) + 0.5 + rng.normal(0, 0.02)) for c in ("x_c", "y_c", "z_c")),
                               *(r[f"q{j}"] for j in range(1, 7))]))
    meas = ("\n".join(lines) + "\n").encode()
    r = service.client.post("/iso9283/report", files={"measurements": ("m.csv", meas)}, data={"job_id": str(job_id)})
    assert r.status_code == 200, r.text
    body = r.json()
    rep = body["report"]
    assert rep["n_poses"] == 5 and rep["after_predicted"] is not None and rep["model"]["job_id"] == job_id
    assert all(abs(s["AP_p"] - 0.5 * np.sqrt(3)) < 0.05 for s in rep["before"]["poses"])
    assert {"bars", "clouds"} <= set(body["figures"]) and body["figures"]["bars"]["data"]
    html = service.client.post("/iso9283/report", files={"measurements": ("m.csv", meas)}, data={"format": "html"})
    assert html.status_code == 200 and html.headers["content-type"].startswith("text/html")
    assert "<svg" in html.text and "<script" not in html.text.lower()
    bad = service.client.post("/iso9283/report", files={"measurements": ("m.csv", b"pose,cycle,x_c\n1,1,0\n")})
    assert bad.status_code == 422 and bad.json()["detail"].startswith("measurements: line 1: header")
    no_q = service.client.post("/iso9283/report", files={"measurements": ("m.csv", b"\n".join(
        l.encode() for l in [",".join(x.split(",")[:8]) for x in lines]) + b"\n")}, data={"job_id": str(job_id)})
    assert no_q.status_code == 422 and "commanded joints" in no_q.json()["detail"]


def test_the_python_client_on_the_robot_side(service, job, tmp_path):
    job_id, _ = job
    with ArmCal(service.url) as api:
        program = api.campaign_program("q1,q2,q3,q4,q5,q6\n0,10,20,0,45,0\n", "urscript", dwell=0.5)
        assert "sleep(0.5)" in program and "movej([" in program
        out = api.filter_program(job_id, PROGRAMS / "cell3.src", path=tmp_path / "f.src", branch="nearest")
        assert out.filename == "cell3-filtered.src" and out.summary["n_targets"] == 5
        assert (tmp_path / "f.src").read_text() == out.program
        plan = api.iso9283_plan(tcp=[0, 0, 118], cycles=3)
        rows = list(csv.DictReader(io.StringIO(plan["csv"])))
        lines = ["pose,cycle,x_c,y_c,z_c,x,y,z"] + [",".join([r["pose"], r["cycle"], r["x_c"], r["y_c"], r["z_c"],
                                                                 r["x_c"], r["y_c"], str(float(r["z_c"]) + 0.3)])
                                                        for r in rows]
        (tmp_path / "m.csv").write_text("\n".join(lines) + "\n")
        report = api.iso9283_report(tmp_path / "m.csv", html_path=tmp_path / "r.html")
        assert [s["AP_z"] for s in report["before"]["poses"]] == pytest.approx([0.3] * 5, abs=1e-9)
        assert "<svg" in (tmp_path / "r.html").read_text()
