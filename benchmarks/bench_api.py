"""Service latency figures (printed, not asserted): run ``python benchmarks/bench_api.py``.

* p50/p95 of ``GET /sessions`` and ``GET /jobs/{id}/result`` with 1,000 stored sessions;
* the time from ``POST /jobs`` (lm, 120 points) to the final Server-Sent Event.

A real ``armcal serve`` (API and one worker process) on a SQLite file in a temporary folder.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

from calib_core.runspec import Setup
import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _store_sessions(data_dir: Path, n: int) -> None:
    """``n`` copies of the simulated 'paper' session, written straight to the database."""
    os.environ["ARMCAL_DATA_DIR"] = str(data_dir)
    from app import crud
    from app.core import migrate
    from app.core.db import session_factory
    from calib_core.simulate.session import simulate

    migrate.upgrade()
    dataset, truth = simulate("paper", seed=0)
    with session_factory()() as db:
        crud.sync_builtin_robots(db)
        robot = crud.get_robot(db, ref="irb120")
        for i in range(n):
            crud.create_session(db, name=f"bench {i}", robot=robot, dataset=dataset, filename=None,
                                setup=Setup(anchor=tuple(truth.run_spec.setup.anchor),
                                            tool=tuple(truth.run_spec.setup.tool)))


def _percentiles(client: httpx.Client, path: str, n: int) -> tuple[float, float]:
    times = []
    for _ in range(n):
        start = time.perf_counter()
        r = client.get(path)
        times.append(time.perf_counter() - start)
        r.raise_for_status()
    return tuple(1000 * np.percentile(times, [50, 95]))


def _job_to_final_event(client: httpx.Client, session_id: int) -> float:
    start = time.perf_counter()
    (job,) = client.post("/jobs", json={"session_id": session_id, "algorithm": "lm"}).json()
    with client.stream("GET", f"/jobs/{job['id']}/events") as r:
        for line in r.iter_lines():
            if line.startswith("data:") and any(s in line for s in ('"succeeded"', '"failed"', '"cancelled"')):
                break
    return time.perf_counter() - start


def main(n_sessions: int = 1000, n_requests: int = 200, n_jobs: int = 10) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = Path(tmp)
        start = time.perf_counter()
        _store_sessions(data_dir, n_sessions)
        print(f"stored {n_sessions} sessions x 120 samples in {time.perf_counter() - start:.1f} s")
        port = _port()
        env = {**os.environ, "ARMCAL_DATA_DIR": str(data_dir)}
        server = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--workers", "1"],
                                  cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        try:
            client = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=30)
            for _ in range(600):
                try:
                    if client.get("/health").status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.1)
            session_id = client.get("/sessions", params={"limit": 1}).json()["data"][0]["id"]
            _job_to_final_event(client, session_id)           # warm-up: the worker imports the method
            times = [_job_to_final_event(client, session_id) for _ in range(n_jobs)]
            job_id = client.get("/jobs", params={"limit": 1}).json()["data"][0]["id"]
            p50, p95 = _percentiles(client, "/sessions", n_requests)
            print(f"GET /sessions (100 of {n_sessions}): p50 {p50:.1f} ms, p95 {p95:.1f} ms")
            p50, p95 = _percentiles(client, f"/jobs/{job_id}/result", n_requests)
            print(f"GET /jobs/{{id}}/result (120 points): p50 {p50:.1f} ms, p95 {p95:.1f} ms")
            print(f"POST /jobs (lm, 120 points) -> final SSE event: median {np.median(times):.3f} s, "
                  f"max {max(times):.3f} s over {n_jobs} jobs")
        finally:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=30)


if __name__ == "__main__":
    main()
