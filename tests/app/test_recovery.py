"""A worker killed with SIGKILL mid-job: the next worker re-queues the job once, then fails it."""
import threading
import time

import httpx
import pytest

from .conftest import Service, poll_job, read_sse

# a slow enough run of a method that reports progress (EKF, several passes: a few seconds)
SLOW = {"algorithm": "ekf", "options": {"n_passes": 300}}   # about 3 s: still running when a test signals it


@pytest.fixture(scope="module")
def svc(tmp_path_factory):
    s = Service(tmp_path_factory.mktemp("recovery"), max_attempts=2)
    yield s
    s.stop()


def _wait_running(svc, job_id, attempt=1, timeout=60):
    """Until the job runs its ``attempt`` and has reported progress."""
    def started(job):
        assert job["status"] in ("queued", "running"), job
        return job["status"] == "running" and job["attempts"] == attempt and job["progress"] > 0
    return poll_job(svc.client, job_id, started, timeout)


def test_killed_worker_job_requeued_then_failed(svc, paper_csv, setup_fields):
    ms = svc.upload(paper_csv.read_bytes(), name="recovery", **setup_fields).json()
    (slow,) = svc.client.post("/jobs", json={"session_id": ms["id"], **SLOW}).json()
    (quick,) = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()

    # the stream waits on a queued job with keep-alive comments (1 s here) and no events
    collected = []

    def listen():
        with httpx.Client(base_url=svc.client.base_url, timeout=60) as client:
            with client.stream("GET", f"/jobs/{slow['id']}/events") as r:
                collected.extend(read_sse(r))

    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    time.sleep(1.5)

    worker = svc.start_worker(workers=1)
    first = _wait_running(svc, slow["id"])
    assert first["attempts"] == 1
    svc.kill_worker(worker)
    assert svc.client.get(f"/jobs/{slow['id']}").json()["status"] == "running"   # as the dead worker left it

    worker = svc.start_worker(workers=1)
    _wait_running(svc, slow["id"], attempt=2)
    svc.kill_worker(worker)

    svc.start_worker(workers=1)
    failed = svc.wait_job(slow["id"])
    assert failed["status"] == "failed" and "died" in failed["error"] and "2 of 2" in failed["error"]
    assert svc.wait_job(quick["id"])["status"] == "succeeded"       # the other job is not lost
    assert svc.client.get(f"/sessions/{ms['id']}").json()["n_samples"] == 120

    listener.join(timeout=30)
    assert any(e.get("comment") == "keep-alive" for e in collected)
    states = [e["data"]["message"] for e in collected if e.get("event") == "state"]
    assert states[0] == "queued" and states[-1] == "failed"
    assert any(m.startswith("re-queued") for m in states)
    ids = [e["id"] for e in collected if "id" in e]
    assert ids == sorted(ids)


def test_running_job_cancelled(svc, paper_csv, setup_fields):
    ms = svc.upload(paper_csv.read_bytes(), name="cancel", **setup_fields).json()
    (job,) = svc.client.post("/jobs", json={"session_id": ms["id"], **SLOW}).json()
    _wait_running(svc, job["id"])
    r = svc.client.post(f"/jobs/{job['id']}/cancel")
    assert r.status_code == 200
    done = svc.wait_job(job["id"])
    assert done["status"] == "cancelled" and done["error"] is None
