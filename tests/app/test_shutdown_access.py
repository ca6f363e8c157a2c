"""Shutdown and access (issue 12): SIGTERM with an open stream, orphaned run processes, a dead
worker's job, binding without a token, a body read before the token check, security headers."""
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from .conftest import API, REPO, Service, alive, children, free_port, wait_until


@pytest.fixture
def svc(tmp_path, paper_csv, setup_fields):
    s = Service(tmp_path / "svc")
    s.session = s.upload(paper_csv.read_bytes(), name="s", **setup_fields).json()
    yield s
    s.stop()


def test_sigterm_closes_streams_and_stops_the_api_within_5_s(svc):
    (job,) = svc.client.post("/jobs", json={"session_id": svc.session["id"], "algorithm": "lm"}).json()
    opened = threading.Event()

    def follow():          # no worker: the job stays queued, the stream stays open
        try:
            with httpx.stream("GET", f"{svc.url}{API}/jobs/{job['id']}/events", timeout=60) as r:
                for _ in r.iter_lines():
                    opened.set()
        except httpx.HTTPError:
            pass

    threading.Thread(target=follow, daemon=True).start()
    assert opened.wait(10)
    svc.api.send_signal(signal.SIGTERM)
    start = time.monotonic()
    svc.api.wait(timeout=5)
    print(f"API stopped {time.monotonic() - start:.2f} s after SIGTERM with a stream open")


def test_runs_stop_with_their_worker_and_a_dead_workers_job_is_recovered_within_10_s(svc):
    """SIGKILL of the consumer alone: its worker processes and their runs end too; a second
    worker re-queues and finishes the job within 10 s."""
    consumer = svc.start_worker(workers=1)
    (job,) = svc.client.post("/jobs", json={"session_id": svc.session["id"], "algorithm": "ga",
                                            "options": {"generations": 1500, "surrogate": False}}).json()
    wait_until(lambda: svc.client.get(f"/jobs/{job['id']}").json()["status"] == "running", 60)
    workers = children(consumer.pid)
    wait_until(lambda: any(children(w) for w in workers), 10)          # the run's process is forked
    runs = [c for w in workers for c in children(w)]
    assert workers and runs, (workers, runs)
    survivor = svc.start_worker(workers=1)
    time.sleep(1.0)                              # the survivor is up (its recovery loop running)
    os.kill(consumer.pid, signal.SIGKILL)        # the consumer only, not its process group
    consumer.wait(timeout=10)
    gone = wait_until(lambda: not any(alive(p) for p in workers + runs), 5)
    recovered = wait_until(lambda: svc.client.get(f"/jobs/{job['id']}").json()["attempts"] == 2, 10)
    print(f"worker processes and runs gone {gone:.2f} s after the consumer's SIGKILL; "
          f"job re-run after {recovered:.2f} s")
    done = svc.wait_job(job["id"], timeout=120)
    assert done["status"] == "succeeded" and done["attempts"] == 2
    assert survivor.poll() is None


def test_a_silent_remote_worker_job_is_recovered_by_heartbeat(svc):
    """A job 'running' on another host whose heartbeat stopped is re-queued within 10 s."""
    import sqlite3
    (job,) = svc.client.post("/jobs", json={"session_id": svc.session["id"], "algorithm": "lm"}).json()
    con = sqlite3.connect(svc.data_dir / "armcal.db", timeout=30)
    con.execute("UPDATE calibration_job SET status='running', attempts=1, worker='elsewhere:1', "
                "heartbeat_at=datetime('now') WHERE id=?", (job["id"],))
    con.commit()
    con.close()
    svc.start_worker(workers=1)
    took = wait_until(lambda: svc.client.get(f"/jobs/{job['id']}").json()["status"] == "succeeded", 30)
    assert took < 10.0 + 5.0, took          # stale after 8 s, recovery every 1 s, then the run
    assert svc.client.get(f"/jobs/{job['id']}").json()["attempts"] == 2
    print(f"remote worker's job recovered and finished {took:.2f} s after its last heartbeat")


def _serve(tmp_path, *args, **env):
    return subprocess.run([sys.executable, "-m", "app.cli", "serve", "--workers", "0", "--port", str(free_port()),
                           "--data-dir", str(tmp_path), *args], cwd=REPO, capture_output=True, text=True,
                          timeout=60, env={**os.environ, **env})


def test_non_loopback_bind_without_token_is_refused(tmp_path):
    done = _serve(tmp_path, "--host", "0.0.0.0")
    assert done.returncode == 2
    assert "--host 0.0.0.0 is reachable from other machines and no ARMCAL_API_TOKEN is set" in done.stderr


def test_non_loopback_bind_with_insecure_starts(tmp_path):
    s = Service(tmp_path / "open", "--host", "0.0.0.0", "--insecure")
    try:
        assert httpx.get(s.url + API + "/health").status_code == 200
    finally:
        s.stop()


@pytest.fixture(scope="module")
def locked(tmp_path_factory):
    s = Service(tmp_path_factory.mktemp("token"), api_token="s3cret", upload_max_bytes=100_000)
    yield s
    s.stop()


def _raw(url: str, head: bytes) -> bytes:
    """Send only the request head (the announced body never follows) and read the whole answer:
    its head, then as many body bytes as its Content-Length says (they may come in later reads)."""
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=10) as sock:
        sock.sendall(head)
        reply = b""
        while b"\r\n\r\n" not in reply:
            chunk = sock.recv(65536)
            if not chunk:
                return reply
            reply += chunk
        headers, _, body = reply.partition(b"\r\n\r\n")
        length = next((int(line.split(b":", 1)[1]) for line in headers.split(b"\r\n")
                       if line.lower().startswith(b"content-length:")), 0)
        while len(body) < length:
            chunk = sock.recv(65536)
            if not chunk:
                break
            body += chunk
        return reply[:len(headers) + 4] + body


def test_unauthenticated_body_is_refused_before_it_is_read(locked):
    """A 500 MiB upload without a token: 401 after the headers, the body never read or spooled."""
    tmp = Path(os.environ.get("TMPDIR", "/tmp"))
    before = sum(f.stat().st_size for f in tmp.glob("tmp*") if f.is_file())
    head = (b"POST /api/v1/sessions HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
            b"Content-Length: 524288000\r\n\r\n")
    reply = _raw(locked.url, head)                # answered without waiting for the body
    assert reply.startswith(b"HTTP/1.1 401"), reply[:200]
    assert b"a valid 'Bearer <token>' is needed" in reply
    after = sum(f.stat().st_size for f in tmp.glob("tmp*") if f.is_file())
    assert after - before < 10_000_000


def test_oversized_body_refused_from_its_length(locked):
    head = (b"POST /api/v1/sessions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer s3cret\r\n"
            b"Content-Type: multipart/form-data; boundary=b\r\nContent-Length: 524288000\r\n\r\n")
    reply = _raw(locked.url, head)
    assert reply.startswith(b"HTTP/1.1 413") and b"file: larger than the upload limit of 100000 bytes" in reply


def test_oversized_streamed_body_refused_while_it_streams(locked):
    """No Content-Length (chunked): the count stops the body at the limit."""
    def chunks():
        for _ in range(100):
            yield b"q" * 65536
    r = httpx.post(locked.url + API + "/jobs", content=chunks(), timeout=30,
                   headers={"Authorization": "Bearer s3cret", "Content-Type": "application/json"})
    assert r.status_code == 413 and r.json()["detail"] == "body: larger than the limit of 1048576 bytes"


@pytest.mark.parametrize("path, status", [("/", 200), ("/sessions/1", 200), ("/static/js/common.js", 200),
                                          ("/static/vendor/plotly-strict.min.js", 200), (API + "/health", 200),
                                          (API + "/sessions", 401), (API + "/nope", 401), ("/nope", 404),
                                          ("/docs", 200), (API + "/openapi.json", 200)])
def test_security_headers_on_every_response(locked, path, status):
    r = httpx.get(locked.url + path)
    assert r.status_code == status
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["x-frame-options"] == "DENY"
    assert r.headers["referrer-policy"] == "same-origin"        # see app/middleware.py: the origin check
    assert len(r.headers["x-request-id"]) == 12
    csp = r.headers["content-security-policy"]
    assert "frame-ancestors 'none'" in csp and "object-src 'none'" in csp
    if path != "/docs":
        assert "script-src 'self';" in csp and "unsafe-eval" not in csp
