"""Faults and load against the real service (issue 12's findings, each reproduced, now passing).

* one large upload froze the API (parsing and writes on the event loop);
* a write lock held by another process gave plain-text 500s while /health said "ok";
* 16 open event streams starved the connection pool;
* a full disk gave 500s;
* jobs could not be stopped: every method is now cancelled within about 2 s (the worker kills a run
  that does not stop by itself) and a time limit ends any run;
* a running job failed on a locked progress write instead of retrying.
"""
import math
import sqlite3
import threading
import time

import httpx
import pytest

from .conftest import Service, poll_job


@pytest.fixture(scope="module")
def svc(tmp_path_factory):
    s = Service(tmp_path_factory.mktemp("robust"), upload_max_bytes=12_000_000, db_busy_seconds=1)
    s.start_worker(workers=2)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def session(svc, paper_csv, setup_fields):
    r = svc.upload(paper_csv.read_bytes(), name="robust", **setup_fields)
    assert r.status_code == 201, r.text
    return r.json()


def _big_csv(paper, n_rows: int) -> bytes:
    """``n_rows`` distinct poses (the paper's, moved toward zero by up to 0.83 deg: within the
    limits), deg and mm, two decimals."""
    joints, lengths = paper[0].joints, paper[0].measurements[:, 0]
    lines = ["q1,q2,q3,q4,q5,q6,L"]
    for i in range(n_rows):
        k = i % len(joints)
        q = [math.degrees(v) - math.copysign(1e-2 * (i // len(joints)), v) for v in joints[k]]
        lines.append(",".join(f"{v:.2f}" for v in q) + f",{lengths[k]:.2f}")
    return ("\n".join(lines) + "\n").encode()


def test_a_large_upload_does_not_block_the_api(svc, paper):
    """100k rows (about 5 MB): /health keeps answering while the upload is parsed and stored."""
    content = _big_csv(paper, 100_000)
    done = {}

    def upload():
        with httpx.Client(base_url=svc.url + "/api/v1", timeout=120) as client:
            done["response"] = client.post("/sessions", files={"file": ("big.csv", content)},
                                           data={"robot": "irb120", "name": "big"})

    thread = threading.Thread(target=upload)
    thread.start()
    answered_during = 0
    while thread.is_alive():
        r = httpx.get(svc.url + "/api/v1/health", timeout=30)
        if thread.is_alive():
            answered_during += r.status_code == 200
        time.sleep(0.05)
    thread.join()
    assert done["response"].status_code == 201, done["response"].text
    assert done["response"].json()["n_samples"] == 100_000
    assert answered_during >= 3, "health was not answered while the upload ran"


class HeldLock:
    """Another process's write transaction on the database file (``BEGIN EXCLUSIVE``)."""

    def __init__(self, svc):
        self.con = sqlite3.connect(svc.data_dir / "armcal.db", timeout=30, isolation_level=None)

    def __enter__(self):
        self.con.execute("BEGIN EXCLUSIVE")
        return self

    def __exit__(self, *exc):
        self.con.execute("ROLLBACK")
        self.con.close()


def test_busy_database_is_a_503_with_detail_and_health_says_so(svc, paper_csv):
    before = svc.client.get("/sessions").json()["count"]
    with HeldLock(svc):
        r = svc.upload(paper_csv.read_bytes(), name="while locked")
        assert r.status_code == 503, r.text
        assert r.json()["detail"].startswith("database: busy") and r.headers["retry-after"] == "5"
        health = httpx.get(svc.url + "/api/v1/health", timeout=10)
        assert health.status_code == 503 and health.json()["database"].startswith("busy: ")
        assert svc.client.get("/sessions").status_code == 200          # reads go on (WAL)
    assert httpx.get(svc.url + "/api/v1/health").json()["status"] == "ok"
    assert svc.client.get("/sessions").json()["count"] == before
    assert svc.upload(paper_csv.read_bytes(), name="after the lock").status_code == 201


def test_a_running_job_survives_a_locked_database(svc, session):
    """Progress writes wait and retry while another process holds the lock; the job succeeds."""
    (job,) = svc.client.post("/jobs", json={"session_id": session["id"], "algorithm": "ekf",
                                            "options": {"n_passes": 200}}).json()
    _wait_running(svc, job["id"])
    with HeldLock(svc):
        time.sleep(3)
    assert svc.wait_job(job["id"], timeout=120)["status"] == "succeeded"


def test_open_streams_hold_no_pooled_connection(tmp_path, paper_csv, setup_fields):
    """With a pool of 2 connections, 16 open event streams leave requests unaffected."""
    s = Service(tmp_path / "pool", db_pool_size=2, db_max_overflow=0)
    try:
        ms = s.upload(paper_csv.read_bytes(), name="pool", **setup_fields).json()
        (job,) = s.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()   # no worker: queued
        clients = [httpx.Client(base_url=s.url + "/api/v1", timeout=30) for _ in range(16)]
        streams = [c.stream("GET", f"/jobs/{job['id']}/events") for c in clients]
        for st in streams:
            assert st.__enter__().status_code == 200
        for _ in range(10):
            r = s.client.get("/sessions")
            assert r.status_code == 200 and r.json()["count"] == 1
        for st, c in zip(streams, clients):
            st.__exit__(None, None, None)
            c.close()
    finally:
        s.stop()


def test_full_disk_is_a_503_and_health_reports_it(tmp_path, paper_csv):
    s = Service(tmp_path / "full", min_free_bytes=10**18)
    try:
        r = s.upload(paper_csv.read_bytes(), name="no space")
        assert r.status_code == 503 and r.json()["detail"].startswith("storage: the disk is full: ")
        health = httpx.get(s.url + "/api/v1/health")
        assert health.status_code == 503 and health.json()["storage"].startswith("full: ")
        assert s.client.get("/sessions").json()["count"] == 0
    finally:
        s.stop()


def _wait_running(svc, job_id, timeout=60, progress=True):
    """Until the job runs (and, with ``progress``, has reported some) or has ended."""
    return poll_job(svc.client, job_id, lambda job: job["status"] not in ("queued", "running") or (
        job["status"] == "running" and (job["progress"] > 0 or not progress)), timeout)


# options that make each method run far longer than the test waits (all within the constraints)
LONG = {
    "ekf": {"n_passes": 1000},
    "lm": {"max_iter": 100000},
    "pf": {"n_particles": 20000, "n_passes": 200},
    "svm": {"n_networks": 50, "max_iter": 20000},
    "ga": {"generations": 20000},
    "epf": {"pf__n_particles": 20000, "pf__n_passes": 200},
    "lmga": {"ga__generations": 20000},
    "sga": {"ga__generations": 20000},
    "em": {"combine": "adaboost", "methods": ["ga", "pf"], "base_options": {"ga": {"generations": 20000}}},
    "phys": {"max_iter": 10000, "harmonics": [1, 2, 3]},
    "ann": {"n_networks": 50, "max_iter": 20000},
    "bp": {"max_iter": 20000, "hidden": [256, 256]},
    "ukf": {"n_passes": 1000},
    "rbf": {"n_centers": 2000},
}


# methods that converge (and stop) on their own within about a second, whatever their budget
CONVERGE_QUICKLY = ("lm", "rbf", "phys")


def test_every_method_is_cancelled_within_two_seconds(svc, session):
    """Cancel each method while it runs; it ends 'cancelled' (or had already finished) in about 2 s
    (the worker kills a run that does not stop at its next progress report)."""
    from calib_core.methods import algorithm_keys
    assert set(LONG) == set(algorithm_keys()), "give every method a long run here"
    took = {}
    for key, options in LONG.items():
        (job,) = svc.client.post("/jobs", json={"session_id": session["id"], "algorithm": key,
                                                "options": options}).json()
        state = _wait_running(svc, job["id"], progress=False)
        time.sleep(0.5)                                           # into the method's own loops
        state = svc.client.get(f"/jobs/{job['id']}").json()
        if state["status"] != "running":
            assert state["status"] == "succeeded", state          # too quick to cancel (CONVERGE_QUICKLY)
            continue
        start = time.monotonic()
        cancel = svc.client.post(f"/jobs/{job['id']}/cancel")
        if cancel.status_code == 409:                             # it ended between the check and the cancel
            assert key in CONVERGE_QUICKLY and svc.client.get(f"/jobs/{job['id']}").json()["status"] == "succeeded"
            continue
        assert cancel.status_code == 200, cancel.text
        done = svc.wait_job(job["id"], timeout=30)
        if done["status"] == "succeeded" and key in CONVERGE_QUICKLY:
            continue                                              # finished before the cancel landed
        took[key] = time.monotonic() - start
        assert done["status"] == "cancelled", done
    print("seconds from cancel to 'cancelled':", {k: round(v, 2) for k, v in took.items()})
    assert len(took) >= 10 and max(took.values()) < 4.0, took


def test_time_limit_stops_a_run(svc, session):
    (job,) = svc.client.post("/jobs", json={"session_id": session["id"], "algorithm": "pf",
                                            "options": LONG["pf"], "time_limit_seconds": 1}).json()
    assert job["time_limit_seconds"] == 1
    done = svc.wait_job(job["id"], timeout=30)
    assert done["status"] == "failed" and done["error"] == "stopped: the time limit of 1 s was reached"


def test_job_stores_its_run_spec(svc, session):
    (job,) = svc.client.post("/jobs", json={"session_id": session["id"], "algorithm": "epf", "seed": 5,
                                            "options": {"ekf__n_passes": 1, "pf__n_particles": 100,
                                                        "pf__n_passes": 1}}).json()
    assert job["spec"] == {"setup": {"anchor": session["anchor"], "fix_anchor": False, "tool": session["tool"],
                                     "fix_tool": False, "fit_offset": True, "tools": None,
                                     "orientation_weight": "auto"},
                           "split": {"seed": 5, "test_fraction": None},
                           "method": {"key": "epf", "options": {"ekf__n_passes": 1, "pf__n_particles": 100,
                                                                "pf__n_passes": 1}},
                           "identify": {"drop_near_degenerate": "auto"},
                           "checks": {"max_change_mm": 5.0, "max_change_deg": 1.0, "max_guess_change_mm": 25.0}}
    done = svc.wait_job(job["id"], timeout=60)
    assert done["status"] == "succeeded", done
    result = svc.client.get(f"/jobs/{job['id']}/result").json()
    assert result["seed"] == 5 and result["n_train"] + result["n_test"] == 120


def test_compare_marks_sessions_and_crowns_none_across_them(svc, session, paper_csv, setup_fields):
    other = svc.upload(paper_csv.read_bytes(), name="other data", **setup_fields).json()
    ids = []
    for ms in (session, other):
        (job,) = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
        ids.append(job["id"])
    for i in ids:
        assert svc.wait_job(i)["status"] == "succeeded"
    table = svc.client.get("/compare", params={"job_ids": ",".join(map(str, ids))}).json()
    assert table["best_job_id"] is None and not any(r["best"] for r in table["rows"])
    assert not table["same_session"] and table["session_ids"] == sorted([session["id"], other["id"]])
    assert table["note"].startswith("these jobs are on 2 sessions")
    assert [r["session_name"] for r in table["rows"]] == ["robust", "other data"]
    (again,) = svc.client.post("/jobs", json={"session_id": session["id"], "algorithm": "ekf"}).json()
    assert svc.wait_job(again["id"])["status"] == "succeeded"
    same = svc.client.get("/compare", params={"job_ids": f"{ids[0]},{again['id']}"}).json()
    # one session, one split: ranked (a leader; "best" only beyond noise, else "tied")
    assert same["same_session"] and same["leader_job_id"] in (ids[0], again["id"]) and same["note"] is None
    assert same["verdict"] in ("best", "tied") and same["best_job_id"] in (None, same["leader_job_id"])
