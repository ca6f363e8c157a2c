"""Jobs end to end: upload -> job -> SSE progress -> result, equal to the CLI's for the same seed."""
import csv
import io
import json
import subprocess
import sys
import time

import httpx
import pytest

from .conftest import REPO, read_sse


@pytest.fixture(scope="module")
def lm_job(service, paper_session):
    r = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithm": "lm", "seed": 0})
    assert r.status_code == 201, r.text
    (job,) = r.json()
    assert job["status"] == "queued" and job["algorithm"] == "lm" and job["progress"] == 0
    return job


def test_events_stream_progress_then_final_state(service, lm_job):
    with service.client.stream("GET", f"/jobs/{lm_job['id']}/events") as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        assert r.headers["cache-control"] == "no-cache"
        events = [e for e in read_sse(r) if "event" in e]
    ids = [e["id"] for e in events]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    kinds = [(e["event"], e["data"]["status"]) for e in events]
    assert kinds[0] == ("state", "queued") and kinds[-1] == ("state", "succeeded")
    assert ("state", "running") in kinds and any(k == "progress" for k, _ in kinds)
    progress = [e["data"]["progress"] for e in events if e["event"] == "progress"]
    assert progress == sorted(progress) and progress[-1] == 100
    # the run's own clock for the page's ETA: none while queued, then seconds since it started
    assert events[0]["data"]["elapsed_seconds"] is None
    elapsed = [e["data"]["elapsed_seconds"] for e in events if e["event"] == "progress"]
    assert all(isinstance(t, float) for t in elapsed) and elapsed == sorted(elapsed) and 0 <= elapsed[0] < 60

    # resume after the third event: only the later ones come again
    with service.client.stream("GET", f"/jobs/{lm_job['id']}/events",
                               headers={"Last-Event-ID": str(ids[2])}) as r:
        resumed = [e for e in read_sse(r) if "event" in e]
    assert [e["id"] for e in resumed] == ids[3:]


def test_result_equals_cli(service, lm_job, paper_csv, setup_fields):
    job = service.wait_job(lm_job["id"])
    assert job["status"] == "succeeded" and job["progress"] == 100 and job["attempts"] == 1
    result = service.client.get(f"/jobs/{lm_job['id']}/result").json()
    cli = subprocess.run([sys.executable, "-m", "app.cli", "calibrate", str(paper_csv), "--robot", "irb120",
                          "--algorithm", "lm", "--seed", "0", "--anchor", setup_fields["anchor"],
                          "--tool", setup_fields["tool"], "--json"],
                         cwd=REPO, capture_output=True, text=True, check=True)
    expected = json.loads(cli.stdout)
    for key in expected:
        if key != "fit_seconds":
            assert result[key] == expected[key], key
    assert len(result["points"]) == 120
    assert {p["split"] for p in result["points"]} == {"train", "test"}
    assert result["identifiability"]["rank"] > 0
    assert result["metrics"]["after"]["test"]["rmse"] < result["metrics"]["before"]["test"]["rmse"]
    summary = service.client.get(f"/jobs/{lm_job['id']}/result", params={"points": "false"}).json()
    assert summary == {k: v for k, v in result.items() if k != "points"}


def test_several_algorithms_and_listing(service, paper_session):
    r = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithms": ["lm"],
                                           "options": {"lm": {"max_iter": 5}}, "seed": 3})
    assert r.status_code == 201, r.text
    (job,) = r.json()
    assert job["options"] == {"max_iter": 5} and job["seed"] == 3
    done = service.wait_job(job["id"])
    assert done["status"] == "succeeded"
    listed = service.client.get("/jobs", params={"session_id": paper_session["id"], "status": "succeeded"}).json()
    assert job["id"] in [j["id"] for j in listed["data"]]


@pytest.mark.parametrize("body, field", [
    ({"algorithm": "nope"}, "algorithm"),
    ({"algorithm": "lm", "options": {"max_iterations": 5}}, "options: unknown option(s) ['max_iterations'] for lm"),
    ({"algorithm": "lm", "options": {"random_state": 1}}, "random_state"),
    ({"algorithms": ["lm"], "options": {"max_iter": 5}}, "options"),
    ({}, "algorithm"),
    ({"algorithm": "lm", "algorithms": "all"}, "algorithm"),
])
def test_bad_job_requests(service, paper_session, body, field):
    r = service.client.post("/jobs", json={"session_id": paper_session["id"], **body})
    assert r.status_code == 422
    assert field in r.json()["detail"]


def test_unknown_session_404(service):
    r = service.client.post("/jobs", json={"session_id": 10**6, "algorithm": "lm"})
    assert r.status_code == 404 and "session_id" in r.json()["detail"]


def test_failing_method_fails_cleanly_with_reason(service, paper_session):
    """A run stopped by its time limit fails naming the limit; its result is a 409."""
    (job,) = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithm": "ga",
                                                "options": {"generations": 20000}, "time_limit_seconds": 0.5}).json()
    done = service.wait_job(job["id"])
    assert done["status"] == "failed" and done["error"] == "stopped: the time limit of 0.5 s was reached"
    r = service.client.get(f"/jobs/{job['id']}/result")
    assert r.status_code == 409 and "failed" in r.json()["detail"]


def test_too_few_training_rows_rejected_at_upload(service, paper_csv):
    lines = paper_csv.read_text().splitlines()
    rows = [r.rsplit(",", 1)[0] + (",train" if i < 15 else ",test") for i, r in enumerate(lines[1:])]
    r = service.upload(("\n".join([lines[0], *rows]) + "\n").encode(), name="few train")
    assert r.status_code == 422 and "15 training rows" in r.json()["detail"]


def test_cancel_queued_and_final(service, paper_session, lm_job):
    service.wait_job(lm_job["id"])
    r = service.client.post(f"/jobs/{lm_job['id']}/cancel")
    assert r.status_code == 409 and "succeeded" in r.json()["detail"]
    assert service.client.post("/jobs/999999/cancel").status_code == 404


def test_compare_export_residuals(service, lm_job, paper_session):
    service.wait_job(lm_job["id"])
    (other,) = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithm": "rbf",
                                                  "options": {"geometric_basis": False}}).json()
    (same,) = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithm": "lm"}).json()
    service.wait_job(other["id"])
    service.wait_job(same["id"])
    table = service.client.get("/compare", params={"job_ids": f"{lm_job['id']},{other['id']}"}).json()
    assert [row["job_id"] for row in table["rows"]] == [lm_job["id"], other["id"]]
    # a network without the geometric term cannot learn the 2 mm geometric error: clearly worse
    assert table["verdict"] == "best" and table["paired"]
    assert table["best_job_id"] == lm_job["id"] and table["rows"][0]["best"]
    diff = table["rows"][1]["diff_to_leader"]
    assert 0 < diff["low"] <= diff["diff"] <= diff["high"] and not table["rows"][1]["tied"]
    row = table["rows"][0]
    assert row["test_rmse_low"] < row["test"]["rmse"] < row["test_rmse_high"]
    # the same method and seed twice: exactly tied, so nothing is called best
    tied = service.client.get("/compare", params={"job_ids": f"{lm_job['id']},{same['id']}"}).json()
    assert tied["verdict"] == "tied" and tied["best_job_id"] is None
    assert all(r["tied"] and not r["best"] for r in tied["rows"])
    assert tied["leader_job_id"] in (lm_job["id"], same["id"])
    assert tied["tied_job_ids"] == [lm_job["id"], same["id"]] and table["tied_job_ids"] == []
    assert set(table["rows"][0]["test"]) == {"rmse", "std", "max"}
    assert service.client.get("/compare", params={"job_ids": "1,x"}).status_code == 422
    assert service.client.get("/compare", params={"job_ids": "999999"}).status_code == 404

    model = service.client.get(f"/jobs/{lm_job['id']}/export").json()
    from calib_core.models.robots import parse_robot
    calibrated = parse_robot(model["robot"])
    assert calibrated.n_joints == 6
    result = service.client.get(f"/jobs/{lm_job['id']}/result").json()
    by_name = {p["name"]: p for p in model["parameters"]}
    for p in result["parameters"]:
        assert by_name[p["name"]]["estimate"] == pytest.approx(p["estimate"]) and by_name[p["name"]]["identified"]
    rows = list(csv.DictReader(io.StringIO(service.client.get(f"/jobs/{lm_job['id']}/export",
                                                              params={"format": "csv"}).text)))
    assert {r["name"] for r in rows} == set(by_name)
    res = service.client.get(f"/jobs/{lm_job['id']}/residuals.csv")
    assert res.headers["content-type"].startswith("text/csv")
    points = list(csv.DictReader(io.StringIO(res.text)))
    assert len(points) == 120
    assert float(points[0]["error_after_mm"]) == pytest.approx(result["points"][0]["after"])


@pytest.mark.parametrize("kind", ["errors", "histogram", "ecdf", "parameters"])
def test_job_plots(service, lm_job, kind):
    service.wait_job(lm_job["id"])
    fig = service.client.get(f"/jobs/{lm_job['id']}/plots/{kind}").json()
    assert fig["data"] and "layout" in fig


def test_plot_kinds_404(service, lm_job, paper_session):
    service.wait_job(lm_job["id"])
    r = service.client.get(f"/jobs/{lm_job['id']}/plots/pie")
    assert r.status_code == 404 and "errors" in r.json()["detail"] and "parameters" in r.json()["detail"]
    assert service.client.get(f"/jobs/{lm_job['id']}/plots/rounds").status_code == 404
    r = service.client.get("/compare/plots/pie", params={"job_ids": str(lm_job["id"])})
    assert r.status_code == 404 and "bars" in r.json()["detail"]
    for kind in ("bars", "ecdf"):
        fig = service.client.get(f"/compare/plots/{kind}", params={"job_ids": str(lm_job["id"])}).json()
        assert fig["data"]


def wait_for(condition, timeout: float = 60.0) -> None:
    """Poll ``condition()`` until true; fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.05)


def test_cancelled_queued_job_stream(service, paper_session):
    """Cancelled while queued (before a worker takes it): the stream has the two states.

    Both worker processes are first kept busy by long GA runs, so the job is surely still queued.
    """
    long_run = {"session_id": paper_session["id"], "algorithm": "ga", "options": {"generations": 20000}}
    blockers = [service.client.post("/jobs", json=long_run).json()[0] for _ in range(2)]
    for b in blockers:
        wait_for(lambda b=b: service.client.get(f"/jobs/{b['id']}").json()["status"] == "running")
    (job,) = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithm": "lm"}).json()
    service.client.post(f"/jobs/{job['id']}/cancel")
    with service.client.stream("GET", f"/jobs/{job['id']}/events") as r:
        events = read_sse(r)
    assert [e["data"]["status"] for e in events if "event" in e] == ["queued", "cancelled"]
    for b in blockers:
        service.client.post(f"/jobs/{b['id']}/cancel")
    for b in blockers:
        wait_for(lambda b=b: service.client.get(f"/jobs/{b['id']}").json()["status"] == "cancelled")


def test_health(service):
    h = httpx.get(service.url + "/api/v1/health").json()
    assert h == {"status": "ok", "database": "ok", "storage": "ok", "queue": "sqlite", "version": h["version"],
                 "workers": "ok: 1 worker(s) with 2 process(es)"}
    assert httpx.get(service.url + "/docs").status_code == 200
    assert "/api/v1/jobs/{job_id}/events" in httpx.get(service.url + "/api/v1/openapi.json").json()["paths"]


def test_a_run_that_did_not_converge_succeeds_with_warnings(service, paper_session):
    """The job ends succeeded (its result is usable and stored), and the stored result says
    'succeeded with warnings' with the reason, as calibrate --json does."""
    r = service.client.post("/jobs", json={"session_id": paper_session["id"], "algorithm": "lm",
                                           "options": {"max_iter": 1}})
    done = service.wait_job(r.json()[0]["id"])
    assert done["status"] == "succeeded", done
    result = service.client.get(f"/jobs/{done['id']}/result", params={"points": "false"}).json()
    assert result["status"] == "succeeded with warnings" and result["success"] is False
    assert result["converged"] is False
    assert [w["check"] for w in result["warnings"]] == ["convergence"]
    assert "did not converge" in result["warnings"][0]["message"]


def test_algorithms_say_what_carries_to_another_tool(service):
    listed = {a["key"]: a for a in service.client.get("/algorithms").json()["data"]}
    assert listed["lm"]["transfer"]["to_another_tool"] == "full"
    assert listed["phys"]["transfer"]["to_another_tool"] == "full"
    assert listed["rbf"]["transfer"]["to_another_tool"] == "partial"
    assert "whole correction" in listed["rbf"]["transfer"]["note"] and "joint-angle change" in listed["rbf"]["transfer"]["note"]
    assert all(a["transfer"]["note"] for a in listed.values())
