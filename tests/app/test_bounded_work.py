"""Every request bounded (issue 20): a large plan runs as a plan job (progress, the job time
limit, cancelled when its client goes away); a compensate has a row budget and runs off the
event loop; numbers are numbers; one length limit for a session's name; sessions page."""
import json
import signal
import sqlite3
import threading
import time

import httpx
import pytest

from .conftest import API, Service, children, new_connection_client, wait_until

LARGE = {"n": 500, "candidates": 20000}              # the plan: minutes of work


@pytest.fixture(scope="module")
def svc(tmp_path_factory):
    s = Service(tmp_path_factory.mktemp("bounded"))
    s.start_worker(workers=2)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def session(svc, paper_csv, setup_fields):
    r = svc.upload(paper_csv.read_bytes(), name="bounded", **setup_fields)
    assert r.status_code == 201, r.text
    return r.json()


def _plans(svc, session_id) -> list[dict]:
    return svc.client.get("/plans", params={"session_id": session_id}).json()["data"]


def _runs(svc) -> list[int]:
    """The run processes below the worker processes."""
    return [run for consumer in svc.workers for worker in children(consumer.pid) for run in children(worker)]


def test_four_abandoned_large_plans_stop(svc, session):
    def abandon():
        with pytest.raises(httpx.TimeoutException):
            httpx.post(svc.url + API + f"/sessions/{session['id']}/plan", json=LARGE, timeout=1)

    known = {p["id"] for p in _plans(svc, session["id"])}
    clients = [threading.Thread(target=abandon) for _ in range(4)]
    for c in clients:
        c.start()
    for c in clients:
        c.join()
    abandoned = time.monotonic()
    mine = lambda: [p for p in _plans(svc, session["id"]) if p["id"] not in known]   # noqa: E731
    wait_until(lambda: len(mine()) == 4, 10)
    took = wait_until(lambda: all(p["status"] == "cancelled" for p in mine()), 15)
    gone = wait_until(lambda: not _runs(svc), 10)
    print(f"four abandoned plans cancelled {took:.2f} s after their clients left, their runs gone after "
          f"{time.monotonic() - abandoned:.2f} s ({[p['message'] for p in mine()]})")
    assert took < 5.0


def _new_plan(svc, session_id, known: set) -> dict:
    """The one plan job of the session not in ``known``, once it exists."""
    fresh = lambda: [p for p in _plans(svc, session_id) if p["id"] not in known]   # noqa: E731
    wait_until(lambda: len(fresh()) == 1, 10)
    return fresh()[0]


def _post_plan_in_thread(svc, session_id, body, timeout=120) -> tuple[threading.Thread, dict]:
    answer = {}
    thread = threading.Thread(target=lambda: answer.update(r=httpx.post(
        svc.url + API + f"/sessions/{session_id}/plan", json=body, timeout=timeout)))
    thread.start()
    return thread, answer


def test_a_large_plan_runs_as_a_job_with_progress_and_answers_its_request(svc, session):
    known = {p["id"] for p in _plans(svc, session["id"])}
    thread, answer = _post_plan_in_thread(svc, session["id"], {"n": 60, "candidates": 6000, "seed": 2})
    plan = _new_plan(svc, session["id"], known)
    seen = set()
    while thread.is_alive():
        state = svc.client.get(f"/plans/{plan['id']}").json()
        seen.add((state["status"], state["progress"]))
        time.sleep(0.1)
    r = answer["r"]
    assert r.status_code == 200, r.text
    assert len(r.json()["joints_deg"]) == 60 and r.json()["n_existing"] == 120
    assert any(status == "running" and 0 < progress < 100 for status, progress in seen), seen
    final = svc.client.get(f"/plans/{plan['id']}").json()
    assert (final["status"], final["progress"], final["request"]["candidates"]) == ("succeeded", 100.0, 6000)


def test_a_plan_job_keeps_the_job_time_limit(tmp_path, paper_csv, setup_fields):
    s = Service(tmp_path / "limit", job_time_limit_seconds=1)
    try:
        s.start_worker(workers=1)
        ms = s.upload(paper_csv.read_bytes(), name="limited", **setup_fields).json()
        r = s.client.post(f"/sessions/{ms['id']}/plan", json=LARGE, timeout=60)
        assert r.status_code == 503, r.text
        assert r.json()["detail"].endswith("failed: stopped: the time limit of 1 s was reached"), r.text
    finally:
        s.stop()


def test_a_large_plan_without_a_worker_is_a_503_not_a_hang(tmp_path, paper_csv, setup_fields):
    s = Service(tmp_path / "no-worker", stale_seconds=1)
    try:
        ms = s.upload(paper_csv.read_bytes(), name="alone", **setup_fields).json()
        r = s.client.post(f"/sessions/{ms['id']}/plan", json=LARGE, timeout=30)
        assert r.status_code == 503 and r.json()["detail"].startswith("plan: no worker is running"), r.text
        (plan,) = _plans(s, ms["id"])
        assert plan["status"] == "cancelled"
    finally:
        s.stop()


def test_a_stopping_server_cancels_the_plan_its_request_waits_for(tmp_path, paper_csv, setup_fields):
    """SIGTERM while a large plan's request waits: the API is gone within 5 s (it took 11.5 s with
    plans computed in its threads) and the plan job ends cancelled, its run stopped."""
    s = Service(tmp_path / "stop")
    try:
        s.start_worker(workers=1)
        ms = s.upload(paper_csv.read_bytes(), name="stop", **setup_fields).json()
        thread, _ = _post_plan_in_thread(s, ms["id"], LARGE, timeout=60)
        plan = _new_plan(s, ms["id"], set())
        wait_until(lambda: s.client.get(f"/plans/{plan['id']}").json()["status"] == "running", 60)
        s.api.send_signal(signal.SIGTERM)
        start = time.monotonic()
        s.api.wait(timeout=10)
        stopped = time.monotonic() - start
        thread.join(10)
        con = sqlite3.connect(s.data_dir / "armcal.db", timeout=30)
        status = lambda: con.execute("SELECT status FROM plan_job WHERE id = ?", (plan["id"],)).fetchone()[0]  # noqa: E731
        wait_until(lambda: status() == "cancelled", 10)
        con.close()
        wait_until(lambda: not _runs(s), 10)
        print(f"API stopped {stopped:.2f} s after SIGTERM with a plan waiting; the plan job cancelled")
        assert stopped < 5.0
    finally:
        s.stop()


def test_a_plan_job_can_be_cancelled(svc, session):
    known = {p["id"] for p in _plans(svc, session["id"])}
    thread, answer = _post_plan_in_thread(svc, session["id"], LARGE, timeout=60)
    plan = _new_plan(svc, session["id"], known)
    assert svc.client.post(f"/plans/{plan['id']}/cancel").status_code == 200
    thread.join(30)
    assert answer["r"].status_code == 409 and "cancelled" in answer["r"].json()["detail"]
    assert svc.client.post(f"/plans/{plan['id']}/cancel").status_code == 409


def test_a_small_plan_is_answered_inside_its_request(svc, session):
    r = svc.client.post(f"/sessions/{session['id']}/plan", json={"n": 5, "candidates": 500})
    assert r.status_code == 200 and len(r.json()["joints_deg"]) == 5
    assert not [p for p in _plans(svc, session["id"]) if p["request"]["candidates"] == 500]


@pytest.fixture(scope="module")
def model_job(svc, session):
    (job,) = svc.client.post("/jobs", json={"session_id": session["id"], "algorithm": "lm"}).json()
    assert svc.wait_job(job["id"])["status"] == "succeeded"
    return job


def test_a_100000_target_compensate_is_refused_and_a_budgeted_one_leaves_health_fast(svc, model_job):
    """The issue's request: 100,000 targets in 800 KB (compact JSON of a short target, repeated)."""
    worst, answer, took, probe = 0.0, {}, {}, new_connection_client()

    def compensate(body: bytes):
        answer["r"] = httpx.post(svc.url + API + f"/jobs/{model_job['id']}/compensate", content=body, timeout=300,
                                 headers={"Content-Type": "application/json"})

    for n, target in ((100_000, [3, 0, 5]), (10_000, [300, 0, 500])):
        body = json.dumps({"targets": [target] * n}, separators=(",", ":")).encode()
        thread = threading.Thread(target=compensate, args=(body,))
        thread.start()
        started = time.monotonic()
        while thread.is_alive():
            t = time.monotonic()
            assert probe.get(svc.url + API + "/health").status_code == 200
            worst = max(worst, time.monotonic() - t)
            time.sleep(0.1)
        thread.join()
        took[n] = (time.monotonic() - started, len(body))
        r = answer["r"]
        if n == 100_000:
            assert r.status_code == 422, r.text
            (error,) = r.json()["detail"]
            assert error["loc"] == ["body", "targets"] and "at most 10000 items" in error["msg"], error
        else:
            assert r.status_code == 200, r.text
            assert len(r.json()["rows"]) == 10_000
    print(f"compensate: 100,000 targets ({took[100_000][1]} bytes) refused in {took[100_000][0]:.2f} s; "
          f"10,000 answered in {took[10_000][0]:.2f} s; /health meanwhile worst {worst:.3f} s")
    assert worst < 1.0


@pytest.mark.parametrize("field, value", [("time_limit_seconds", True), ("time_limit_seconds", "10"),
                                          ("seed", "1"), ("seed", True), ("test_fraction", "0.3"),
                                          ("session_id", True)])
def test_numbers_are_numbers(svc, session, field, value):
    body = {"session_id": session["id"], "algorithm": "lm", field: value}
    r = svc.client.post("/jobs", json=body)
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["body", field], error


def test_plan_numbers_are_numbers(svc, session):
    for body, field in (({"n": True}, "n"), ({"n": "5"}, "n"), ({"n": 5, "candidates": "500"}, "candidates"),
                        ({"n": 5, "cable_range": ["1", 900]}, "cable_range")):
        r = svc.client.post(f"/sessions/{session['id']}/plan", json=body)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"][:2] == ["body", field], (body, r.text)


def test_one_length_limit_for_the_stored_name(svc, paper_csv, setup_fields):
    content = paper_csv.read_bytes()
    long_file = svc.upload(content, filename="x" * 3996 + ".csv", **setup_fields)
    assert long_file.status_code == 422
    assert long_file.json()["detail"] == "file: the file name has 4000 characters, more than 300; rename the file"
    r = svc.upload(content, filename="y" * 246 + ".csv", **setup_fields)
    assert r.status_code == 201, r.text
    assert r.json()["name"] == "y" * 199 + "…" and r.json()["filename"] == "y" * 246 + ".csv"
    assert svc.upload(content, name="n" * 201, **setup_fields).status_code == 422
    assert svc.upload(content, name="n" * 200, **setup_fields).json()["name"] == "n" * 200


def test_sessions_page_with_a_count_and_their_stats(svc, session):
    everything = svc.client.get("/sessions", params={"limit": 1000}).json()
    assert everything["count"] == len(everything["data"]) >= 2
    second = svc.client.get("/sessions", params={"skip": 1, "limit": 1}).json()
    assert second["count"] == everything["count"] and [s["id"] for s in second["data"]] == [everything["data"][1]["id"]]
    paged = svc.client.get("/sessions/stats", params={"skip": 0, "limit": 1}).json()["data"]
    assert {row["session_id"] for row in paged} <= {everything["data"][0]["id"]}
    stats = {row["session_id"] for row in svc.client.get("/sessions/stats").json()["data"]}
    assert session["id"] in stats


@pytest.mark.parametrize("route, body, field", [
    ("predict", {"joints": [["0", 10, -20, 0, 45, 0]]}, "joints"),
    ("predict", {"joints": [[0, 10, -20, 0, 45, 0]], "tool": [0, 0, "118"]}, "tool"),
    ("compensate", {"targets": [[400, 0, True]]}, "targets"),
    ("compensate", {"targets": [[400, 0, 500]], "damping": "1"}, "damping"),
    ("compensate", {"targets": [[400, 0, 500]], "max_change_deg": True}, "max_change_deg"),
    ("compensate", {"targets": [[400, 0, 500]], "start": ["0", 0, 0, 0, 0, 0]}, "start"),
    ("validate", {"session_id": "1"}, "session_id"),
    ("validate", {"session_id": 1, "keep_frame": "yes"}, "keep_frame"),
])
def test_usage_numbers_are_numbers(svc, session, route, body, field):
    """predict, compensate and validate take numbers as numbers, as POST /jobs does: a string or a
    boolean is a 422 naming the field (checked before the model is loaded: job 1 need not exist)."""
    r = svc.client.post(f"/jobs/1/{route}", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][:2] == ["body", field], r.text


@pytest.mark.parametrize("path, body, field", [
    ("/programs", {"csv": "q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0\n", "format": "rapid", "dwell": "2"}, "dwell"),
    ("/iso9283/plan", {"cycles": "30"}, "cycles"),
    ("/iso9283/plan", {"floor": True}, "floor"),
])
def test_robot_side_numbers_are_numbers(svc, path, body, field):
    r = svc.client.post(path, json=body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][:2] == ["body", field], r.text
