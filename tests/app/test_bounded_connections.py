"""Every connection bounded (issue 20): 20,000 half-sent request heads neither exhaust the
server's file descriptors nor flood its log, and /health answers a new client within 1 s; a
half-sent head and a stalled body are closed after their timeouts; when every connection is busy
a new one gets a JSON 503."""
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

from .conftest import API, Service, new_connection_client

HALF_OPEN = Path(__file__).with_name("half_open.py")


PROBE = new_connection_client()


def _health_seconds(svc) -> float:
    """Seconds a new client (a new connection) waits for /health."""
    start = time.monotonic()
    r = PROBE.get(svc.url + API + "/health")
    assert r.status_code == 200, r.text
    return time.monotonic() - start


def _server_lines(log: Path) -> list[str]:
    """The log without the access lines of our own /health probes."""
    return [line for line in log.read_text(errors="replace").splitlines() if "GET /api/v1/health" not in line]


def test_20000_half_open_connections_leave_health_answering(tmp_path):
    svc = Service(tmp_path / "flood")
    try:
        before = len(_server_lines(svc.logs[0]))
        port = svc.url.rsplit(":", 1)[1]
        attackers = [subprocess.Popen([sys.executable, str(HALF_OPEN), "127.0.0.1", port, "10000", "90"],
                                      stdout=subprocess.PIPE, text=True) for _ in range(2)]
        reports, during = [], []

        def read(proc):
            reports.append(proc.stdout.readline().strip())

        readers = [threading.Thread(target=read, args=(p,)) for p in attackers]
        for t in readers:
            t.start()
        try:
            while any(t.is_alive() for t in readers):
                during.append(_health_seconds(svc))
                time.sleep(0.25)
            assert all(r.startswith("10000 half-sent heads") for r in reports), reports
            after = [_health_seconds(svc) for _ in range(10)]
            fds = len(os.listdir(f"/proc/{svc.api.pid}/fd"))
            lines = _server_lines(svc.logs[0])[before:]
        finally:
            for proc in attackers:
                proc.kill()
                proc.wait()
        print(f"20,000 half-open connections ({reports}): /health during the flood worst {max(during):.2f} s "
              f"(median {sorted(during)[len(during) // 2]:.2f} s, {len(during)} probes), with the flood held "
              f"worst {max(after):.3f} s; API fds {fds}; {len(lines)} log lines")
        assert max(after) < 1.0, after
        assert fds < 1000 + 200, fds                   # the cap (1000 connections) and the reserve
        assert len(lines) <= 6, lines                  # one line when the burst starts, one summary
        assert not any("Too many open files" in line for line in lines)
        assert any("burst over" in line for line in _server_lines(svc.logs[0])) or \
            any("the cap is reached" in line for line in lines)
    finally:
        svc.stop()


def _closed_within(sock: socket.socket, seconds: float) -> float:
    """Seconds until the server closes ``sock`` (recv gives b'' or a reset)."""
    sock.settimeout(seconds)
    start = time.monotonic()
    try:
        data = sock.recv(65536)
    except ConnectionResetError:
        data = b""
    assert data == b"", data[:200]
    return time.monotonic() - start


def test_a_half_sent_head_and_a_stalled_body_are_closed(tmp_path):
    svc = Service(tmp_path / "timeouts", header_timeout_seconds=1, read_timeout_seconds=1)
    try:
        host, port = svc.url.removeprefix("http://").split(":")
        with socket.create_connection((host, int(port))) as head:
            head.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n")
            took_head = _closed_within(head, 5)
        with socket.create_connection((host, int(port))) as body:
            body.sendall(b"POST /api/v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                         b"Content-Length: 1000\r\n\r\n{\"session_id\": ")
            took_body = _closed_within(body, 5)
        assert 0.9 < took_head < 3.5 and 0.9 < took_body < 3.5, (took_head, took_body)
        assert _health_seconds(svc) < 1.0
        print(f"half-sent head closed after {took_head:.2f} s, stalled body after {took_body:.2f} s (limits 1 s)")
    finally:
        svc.stop()


def test_when_every_connection_is_busy_a_new_one_gets_a_json_503(tmp_path, paper_csv, setup_fields):
    svc = Service(tmp_path / "busy", max_connections=16)
    streams = []
    try:
        ms = svc.upload(paper_csv.read_bytes(), name="busy", **setup_fields).json()
        (job,) = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()   # no worker
        svc.client.close()                      # its idle keep-alive connection would be the one closed
        host, port = svc.url.removeprefix("http://").split(":")
        for _ in range(16):                     # event streams of a queued job: busy until it ends
            sock = socket.create_connection((host, int(port)))
            sock.sendall(f"GET {API}/jobs/{job['id']}/events HTTP/1.1\r\nHost: x\r\n\r\n".encode())
            assert sock.recv(4096).startswith(b"HTTP/1.1 200"), "the stream started"
            streams.append(sock)
        r = httpx.get(svc.url + API + "/health", timeout=10)
        assert r.status_code == 503 and r.json() == {"detail": "server: every connection is busy; retry shortly"}
        assert r.headers["retry-after"] == "1"
        streams.pop().close()
        time.sleep(0.5)
        assert httpx.get(svc.url + API + "/health", timeout=10).status_code == 200
    finally:
        for sock in streams:
            sock.close()
        svc.stop()
