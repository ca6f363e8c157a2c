"""``armcal serve`` supervises its worker (issue 20): a killed worker is replaced within seconds
(the log and /health say so) and its job re-run once; the worker and its runs die with a killed
server; an API without a worker says so; a superseded worker stops its run and stops beating."""
import os
import signal
import sqlite3
import time

import httpx

from .conftest import API, Service, alive, children, descendants, poll_job, wait_until

SLOW = {"algorithm": "ekf", "options": {"n_passes": 600}}     # several seconds: still running when killed


def _running(svc, job_id, attempt=1, timeout=90):
    return poll_job(svc.client, job_id, lambda j: j["status"] == "running" and j["attempts"] == attempt
                    and j["progress"] > 0, timeout)


def _worker_of(svc) -> int:
    (worker,) = children(svc.api.pid)
    return worker


def test_a_killed_worker_is_replaced_and_its_job_rerun_once(tmp_path, paper_csv, setup_fields):
    svc = Service(tmp_path / "serve", "--workers", "1", max_attempts=2)
    try:
        ms = svc.upload(paper_csv.read_bytes(), name="supervised", **setup_fields).json()
        (slow,) = svc.client.post("/jobs", json={"session_id": ms["id"], **SLOW}).json()
        _running(svc, slow["id"])
        worker = _worker_of(svc)
        below = descendants(worker)
        assert below, "the worker has its processes and the run"
        os.kill(worker, signal.SIGKILL)
        killed = time.monotonic()
        (quick,) = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
        seen = []
        while time.monotonic() - killed < 15:
            health = httpx.get(svc.url + API + "/health", timeout=5)
            seen.append((health.status_code, health.json()["workers"]))
            now = children(svc.api.pid)
            if now and now != [worker] and health.json()["workers"].startswith(("starting", "ok")):
                break
            time.sleep(0.1)
        replaced = time.monotonic() - killed
        (new_worker,) = children(svc.api.pid)
        assert new_worker != worker and replaced < 5.0, (replaced, seen[-3:])
        assert not any(alive(p) for p in below), "the killed worker's processes and run died with it"
        down = [text for code, text in seen if code == 503]
        assert down and down[0].startswith(f"down: pid {worker} ended (signal SIGKILL)"), seen[:5]
        health = httpx.get(svc.url + API + "/health").json()
        assert "restarted 1 time(s), last: pid" in health["workers"] and "SIGKILL" in health["workers"]
        log = svc.logs[0].read_text()
        assert f"the worker pid {worker} ended (signal SIGKILL)" in log
        print(f"worker replaced {replaced:.2f} s after kill -9; /health meanwhile: {down[0]}")

        done = svc.wait_job(slow["id"], timeout=180)
        assert (done["status"], done["attempts"]) == ("succeeded", 2), done
        assert svc.wait_job(quick["id"], timeout=120)["status"] == "succeeded"
        assert log.count("the worker pid") == 1
    finally:
        svc.stop()


def test_the_worker_and_its_runs_die_with_a_killed_server(tmp_path, paper_csv, setup_fields):
    """kill -9 of serve: nothing it started keeps running (they took jobs from the next server
    before); the next server on the same data re-runs the interrupted job."""
    data = tmp_path / "data"
    first = Service(data, "--workers", "1", max_attempts=2)
    try:
        ms = first.upload(paper_csv.read_bytes(), name="orphans", **setup_fields).json()
        (slow,) = first.client.post("/jobs", json={"session_id": ms["id"], **SLOW}).json()
        _running(first, slow["id"])
        started = descendants(first.api.pid)
        assert len(started) >= 3, started              # worker, its process, the run
        os.kill(first.api.pid, signal.SIGKILL)
        first.api.wait(timeout=10)
        gone = wait_until(lambda: not any(alive(p) for p in started), 5)
        print(f"the worker and its runs ended {gone:.2f} s after kill -9 of serve")
    finally:
        first.stop()
    second = Service(data, "--workers", "1", max_attempts=2)
    try:
        done = second.wait_job(slow["id"], timeout=180)
        assert (done["status"], done["attempts"]) == ("succeeded", 2), done
    finally:
        second.stop()


def test_health_names_a_missing_worker(tmp_path):
    api_only = Service(tmp_path / "api")
    try:
        health = httpx.get(api_only.url + API + "/health").json()
        assert health["status"] == "ok" and health["workers"] == "none: no worker has reported within 24 s"
        worker = api_only.start_worker(workers=2)
        wait_until(lambda: httpx.get(api_only.url + API + "/health").json()["workers"]
                   == "ok: 1 worker(s) with 2 process(es)", 60)
        worker.send_signal(signal.SIGTERM)            # a graceful stop removes its row
        worker.wait(timeout=60)
        assert httpx.get(api_only.url + API + "/health").json()["workers"].startswith("none: ")
    finally:
        api_only.stop()


def test_a_superseded_worker_stops_its_run_and_its_heartbeat(tmp_path, paper_csv, setup_fields):
    """The job is taken over (its worker was declared dead, another claimed it): the old worker's
    supervisor stops beating it and kills its run instead of hiding the new owner's death."""
    svc = Service(tmp_path / "svc", stale_seconds=600)
    try:
        ms = svc.upload(paper_csv.read_bytes(), name="taken over", **setup_fields).json()
        consumer = svc.start_worker(workers=1)
        (job,) = svc.client.post("/jobs", json={"session_id": ms["id"], **SLOW}).json()
        _running(svc, job["id"])
        runs = [c for w in children(consumer.pid) for c in children(w)]
        assert runs
        con = sqlite3.connect(svc.data_dir / "armcal.db", timeout=30)
        worker, attempt = con.execute("SELECT worker, attempts FROM calibration_job WHERE id = ?",
                                      (job["id"],)).fetchone()
        # another host's worker takes it over, as after a recovery pass: attempt 2, its own heartbeat
        con.execute("UPDATE calibration_job SET worker = 'elsewhere:7', attempts = 2, "
                    "heartbeat_at = datetime('now') WHERE id = ? AND worker = ? AND attempts = ?",
                    (job["id"], worker, attempt))
        con.commit()
        (beat,) = con.execute("SELECT heartbeat_at FROM calibration_job WHERE id = ?", (job["id"],)).fetchone()
        stopped = wait_until(lambda: not any(alive(p) for p in runs), 5)
        time.sleep(3.0)                          # more than a heartbeat period (2 s)
        row = con.execute("SELECT status, worker, attempts, heartbeat_at FROM calibration_job WHERE id = ?",
                          (job["id"],)).fetchone()
        con.close()
        assert row == ("running", "elsewhere:7", 2, beat), row
        assert svc.client.get(f"/jobs/{job['id']}/result").status_code == 409
        print(f"the superseded run was killed {stopped:.2f} s after the take-over")
    finally:
        svc.stop()

