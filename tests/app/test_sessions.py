"""Uploads: validated before any row is written; listing, samples, deletion."""
import json
import math

import pytest

HEADER = "q1,q2,q3,q4,q5,q6,L\n"


def _count(service) -> int:
    return service.client.get("/sessions").json()["count"]


def test_upload_stores_session_and_samples(service, paper_session, paper):
    dataset = paper[0]
    assert paper_session["n_samples"] == len(dataset) == 120
    assert paper_session["measurement"] == "cable" and paper_session["robot_key"] == "irb120"
    assert paper_session["has_split"] and paper_session["anchor"] == [float(v) for v in paper[1].run_spec.setup.anchor]
    samples = service.client.get(f"/sessions/{paper_session['id']}/samples", params={"limit": 5}).json()
    assert samples["count"] == 120 and len(samples["data"]) == 5
    first = samples["data"][0]
    assert first["index"] == 0 and first["split"] == dataset.split[0]
    assert first["q"] == pytest.approx([math.degrees(v) for v in dataset.joints[0]], abs=1e-9)
    assert first["values"] == pytest.approx(dataset.measurements[0].tolist(), abs=1e-9)
    got = service.client.get(f"/sessions/{paper_session['id']}").json()
    assert got == paper_session


def test_sessions_newest_first_and_paginated(service, paper_csv):
    ids = [service.upload(paper_csv.read_bytes(), name=f"page{i}").json()["id"] for i in range(3)]
    page = service.client.get("/sessions", params={"limit": 2}).json()
    assert [s["id"] for s in page["data"]] == ids[::-1][:2]
    assert page["count"] >= 3
    nxt = service.client.get("/sessions", params={"skip": 2, "limit": 1}).json()
    assert nxt["data"][0]["id"] == ids[0]


def test_json_upload(service, paper):
    dataset = paper[0]
    doc = {"measurement": "cable", "angle_unit": "rad",
           "samples": [{"q": q, "L": m[0]} for q, m in zip(dataset.joints.tolist(), dataset.measurements.tolist())]}
    r = service.upload(json.dumps(doc).encode(), filename="data.json", name="json")
    assert r.status_code == 201, r.text
    assert r.json()["n_samples"] == 120 and not r.json()["has_split"]


def _rows(paper, n=None, bad=None):
    """The paper data as CSV text (deg, mm), the first ``n`` rows, one cell replaced by ``bad``."""
    joints, lengths = paper[0].joints.tolist(), paper[0].measurements.tolist()
    lines = [",".join(repr(v) for v in (*map(math.degrees, q), m[0])) for q, m in zip(joints, lengths)][:n]
    if bad is not None:
        row, col, value = bad
        cells = lines[row].split(",")
        cells[col] = value
        lines[row] = ",".join(cells)
    return (HEADER + "\n".join(lines) + "\n").encode()


@pytest.mark.parametrize("case", ["not_csv", "missing_column", "non_numeric", "nan", "too_few", "too_big",
                                  "unknown_robot", "bad_anchor", "outside_limits", "binary"])
def test_bad_upload_is_rejected_and_stores_nothing(service, paper, case):
    before = _count(service)
    fields, filename = {}, "data.csv"
    if case == "not_csv":
        content, filename, expect = b"hello world\nthis is prose\n", "notes.txt", ["line 1", "not a CSV"]
    elif case == "missing_column":
        content = _rows(paper).replace(b"q1,q2,q3,q4,q5,q6,L", b"q1,q2,q3,q4,q5,L,x")
        expect = ["q6"]
    elif case == "non_numeric":
        content, expect = _rows(paper, bad=(4, 2, "abc")), ["row 5", "'q3'", "abc"]
    elif case == "nan":
        content, expect = _rows(paper, bad=(9, 6, "nan")), ["row 10", "'L'"]
    elif case == "too_few":
        content, expect = _rows(paper, n=8), ["too few readings", "8"]
    elif case == "too_big":
        content, expect = _rows(paper) * 20, ["upload limit"]
    elif case == "unknown_robot":
        content, fields, expect = _rows(paper), {"robot": "no_such_arm"}, ["robot", "no_such_arm", "irb120"]
    elif case == "bad_anchor":
        content, fields, expect = _rows(paper), {"anchor": "1,2"}, ["anchor"]
    elif case == "outside_limits":
        content, expect = _rows(paper, bad=(2, 0, "400")), ["row 3", "'q1'", "limits"]
    else:
        content, expect = b"\x00\x01\x02binary", ["binary"]
    r = service.upload(content, filename=filename, **fields)
    assert 400 <= r.status_code < 500, r.text
    detail = r.json()["detail"]
    for text in expect:
        assert text in detail, (case, detail)
    assert _count(service) == before


def test_missing_form_field_names_it(service, paper_csv):
    """A bad upload form gets one message naming the field and what it allows, not pydantic's list."""
    file = {"file": ("d.csv", paper_csv.read_bytes())}
    robots = ", ".join(r["key"] for r in sorted(service.client.get("/robots").json()["data"], key=lambda r: r["key"]))
    cases = [({"files": file}, f"robot: missing form field; give a robot key or id, one of {robots} "
                               "(irb120_mdh: modified DH, for laser-tracker data of an IRB120)"),
             ({"data": {"robot": "irb120"}, "files": {"other": ("x", b"1")}},
              "file: missing form field; upload the measurement file (CSV or JSON) as 'file'"),
             ({"files": file, "data": {"robot": "irb120", "measurement": "laser"}},
              "measurement: got 'laser'; allowed: 'cable', 'position' or 'pose'"),
             ({"files": file, "data": {"robot": "irb120", "fix_tool": "maybe"}},
              "fix_tool: got 'maybe'; allowed: true or false")]
    for request, detail in cases:
        r = service.client.post("/sessions", **request)
        assert r.status_code == 422 and r.json()["detail"] == detail, r.text


def test_delete_session_takes_its_jobs(service, paper_csv, setup_fields):
    ms = service.upload(paper_csv.read_bytes(), name="to delete", **setup_fields).json()
    job = service.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()[0]
    service.wait_job(job["id"])
    r = service.client.delete(f"/sessions/{ms['id']}")
    assert r.status_code == 200 and "1 job" in r.json()["message"]
    assert service.client.get(f"/sessions/{ms['id']}").status_code == 404
    assert service.client.get(f"/jobs/{job['id']}").status_code == 404
    assert service.client.get(f"/sessions/{ms['id']}/samples").status_code == 404
    assert service.client.delete(f"/sessions/{ms['id']}").status_code == 404


def test_delete_is_refused_while_a_job_is_unfinished(tmp_path, paper_csv, setup_fields):
    from .conftest import Service
    svc = Service(tmp_path)   # no worker: the job stays queued
    try:
        ms = svc.upload(paper_csv.read_bytes(), name="busy", **setup_fields).json()
        (job,) = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
        r = svc.client.delete(f"/sessions/{ms['id']}")
        assert r.status_code == 409 and f"unfinished job(s) ({job['id']})" in r.json()["detail"]
        assert svc.client.get(f"/sessions/{ms['id']}/samples").json()["count"] == 120
        svc.client.post(f"/jobs/{job['id']}/cancel")
        assert svc.client.delete(f"/sessions/{ms['id']}").status_code == 200
    finally:
        svc.stop()
