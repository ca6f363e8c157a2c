"""Load on the real service at 127.0.0.1: ``armcal serve --workers 0`` plus ``armcal worker --workers 2``.

``CLIENTS`` threads (default 20) run a mixed workload for ``SECONDS`` (default 60): reads of every
resource, uploads, job submits (bounded: at most ``MAX_IN_FLIGHT`` unfinished jobs, so the queue
cannot grow without end), live event streams followed to their end, results and comparisons.
Then it waits for every submitted job and prints: requests, 5xx (must be 0), p50/p95/p99 per
endpoint (target p99 < 1 s), jobs submitted and finished (must be equal) and jobs run more than
once (must be 0, from the job table's state events).

    python benchmarks/bench_load.py [--clients 20] [--seconds 60] [--seed 0]
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
MAX_IN_FLIGHT = 8


def free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Stats:
    def __init__(self):
        self.lock = threading.Lock()
        self.latency = defaultdict(list)
        self.status = defaultdict(int)
        self.errors: list[str] = []

    def record(self, name: str, seconds: float, status: int, detail: str = "") -> None:
        with self.lock:
            self.latency[name].append(seconds)
            self.status[status] += 1
            if status >= 500:
                self.errors.append(f"{name}: {status} {detail[:200]}")


def timed(stats: Stats, name: str, call):
    start = time.perf_counter()
    try:
        r = call()
    except httpx.HTTPError as exc:
        stats.record(name, time.perf_counter() - start, 599, f"{type(exc).__name__}: {exc}")
        return None
    stats.record(name, time.perf_counter() - start, r.status_code, r.text if r.status_code >= 500 else "")
    return r


def client_loop(url: str, stop: float, stats: Stats, state: dict, seed: int) -> None:
    rng = random.Random(seed)
    session_id, csv = state["session_id"], state["csv"]
    with httpx.Client(base_url=url + "/api/v1", timeout=30) as c:
        while time.monotonic() < stop:
            roll = rng.random()
            jobs = state["jobs"]
            job_id = rng.choice(jobs) if jobs else None
            if roll < 0.10:
                timed(stats, "GET /health", lambda: c.get("/health"))
            elif roll < 0.22:
                timed(stats, "GET /sessions", lambda: c.get("/sessions", params={"limit": 20}))
            elif roll < 0.30:
                timed(stats, "GET /sessions/{id}/samples", lambda: c.get(f"/sessions/{session_id}/samples",
                                                                         params={"limit": 100}))
            elif roll < 0.36:
                timed(stats, "GET /sessions/stats", lambda: c.get("/sessions/stats"))
            elif roll < 0.48:
                timed(stats, "GET /jobs", lambda: c.get("/jobs", params={"limit": 20}))
            elif roll < 0.58 and job_id:
                timed(stats, "GET /jobs/{id}", lambda: c.get(f"/jobs/{job_id}"))
            elif roll < 0.64:
                timed(stats, "GET /algorithms", lambda: c.get("/algorithms"))
            elif roll < 0.70 and len(jobs) >= 2:
                ids = ",".join(map(str, rng.sample(jobs, 2)))
                timed(stats, "GET /compare", lambda: c.get("/compare", params={"job_ids": ids}))
            elif roll < 0.76 and job_id:
                timed(stats, "GET /jobs/{id}/result", lambda: c.get(f"/jobs/{job_id}/result", params={"points": False}))
            elif roll < 0.86:
                with state["lock"]:
                    if state["in_flight"] >= MAX_IN_FLIGHT:
                        continue
                    state["in_flight"] += 1
                key = rng.choice(["lm", "lm", "ekf", "ukf"])
                options = {"lm": {"max_iter": 30}, "ekf": {"n_passes": 2}, "ukf": {"n_passes": 1}}[key]
                r = timed(stats, "POST /jobs", lambda: c.post("/jobs", json={"session_id": session_id,
                                                                           "algorithm": key, "options": options}))
                if r is not None and r.status_code == 201:
                    new = r.json()[0]["id"]
                    with state["lock"]:
                        state["jobs"].append(new)
                        state["submitted"].append(new)
                    # follow its event stream to the end (the browser's job page does this)
                    start = time.perf_counter()
                    try:
                        with c.stream("GET", f"/jobs/{new}/events") as s:
                            stats.record("GET /jobs/{id}/events (open)", time.perf_counter() - start, s.status_code)
                            for _ in s.iter_lines():
                                pass
                    except httpx.HTTPError as exc:
                        stats.record("GET /jobs/{id}/events (open)", time.perf_counter() - start, 599, str(exc))
                with state["lock"]:
                    state["in_flight"] -= 1
            elif roll < 0.90:
                timed(stats, "POST /sessions", lambda: c.post("/sessions", files={"file": ("load.csv", csv)},
                                                              data={"robot": "irb120", "name": "load",
                                                                    "anchor": state["anchor"], "tool": state["tool"]}))
            else:
                timed(stats, "GET /sessions/{id}", lambda: c.get(f"/sessions/{session_id}"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from calib_core.io.writer import write_csv
    from calib_core.simulate.session import simulate

    data_dir = Path(tempfile.mkdtemp(prefix="armcal-load-"))
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    env = {**os.environ, "ARMCAL_DATA_DIR": str(data_dir), "ARMCAL_WORKERS": "2"}
    logs = [open(data_dir / f"{n}.log", "wb") for n in ("api", "worker")]
    api = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--workers", "0"],
                           cwd=REPO, env=env, stdout=logs[0], stderr=subprocess.STDOUT, start_new_session=True)
    worker = None
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(url + "/api/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline or api.poll() is not None:
                raise RuntimeError("the API did not start; see " + str(data_dir / "api.log"))
            time.sleep(0.1)
        worker = subprocess.Popen([sys.executable, "-m", "app.cli", "worker", "--workers", "2"], cwd=REPO, env=env,
                                  stdout=logs[1], stderr=subprocess.STDOUT, start_new_session=True)
        dataset, truth = simulate("paper", seed=args.seed)
        csv_path = data_dir / "paper.csv"
        write_csv(dataset, csv_path)
        opts = truth.run_spec
        state = {"csv": csv_path.read_bytes(), "anchor": ",".join(str(float(v)) for v in opts.setup.anchor),
                 "tool": ",".join(str(float(v)) for v in opts.setup.tool), "jobs": [], "submitted": [],
                 "in_flight": 0, "lock": threading.Lock()}
        r = httpx.post(url + "/api/v1/sessions", files={"file": ("paper.csv", state["csv"])},
                       data={"robot": "irb120", "name": "load", "anchor": state["anchor"], "tool": state["tool"]})
        r.raise_for_status()
        state["session_id"] = r.json()["id"]

        stats = Stats()
        stop = time.monotonic() + args.seconds
        threads = [threading.Thread(target=client_loop, args=(url, stop, stats, state, args.seed * 1000 + i))
                   for i in range(args.clients)]
        started = time.monotonic()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        elapsed = time.monotonic() - started

        submitted = list(state["submitted"])
        final = {}
        wait_until = time.monotonic() + 300
        with httpx.Client(base_url=url + "/api/v1", timeout=30) as c:
            for job_id in submitted:
                while time.monotonic() < wait_until:
                    job = c.get(f"/jobs/{job_id}").json()
                    if job["status"] in ("succeeded", "failed", "cancelled"):
                        final[job_id] = job
                        break
                    time.sleep(0.1)
        con = sqlite3.connect(data_dir / "armcal.db")
        runs = dict(con.execute("SELECT job_id, COUNT(*) FROM job_event WHERE kind='state' AND message LIKE "
                                "'running%' GROUP BY job_id").fetchall())
        results = con.execute("SELECT COUNT(*) FROM calibration_result").fetchone()[0]
        con.close()
    finally:
        for proc in (worker, api):
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in (worker, api):
            if proc is not None:
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)

    total = sum(stats.status.values())
    n5xx = sum(n for s, n in stats.status.items() if s >= 500)
    print(f"load: {args.clients} clients, {elapsed:.1f} s, 2 workers, 127.0.0.1 (data in {data_dir})")
    print(f"requests {total} ({total / elapsed:.1f}/s); status counts {dict(sorted(stats.status.items()))}; "
          f"5xx {n5xx}")
    print(f"{'endpoint':<34}{'n':>7}{'p50 ms':>9}{'p95 ms':>9}{'p99 ms':>9}{'max ms':>9}")
    worst = 0.0
    for name in sorted(stats.latency):
        t = np.array(stats.latency[name]) * 1000
        p50, p95, p99 = np.percentile(t, [50, 95, 99])
        worst = max(worst, p99)
        print(f"{name:<34}{len(t):>7}{p50:>9.1f}{p95:>9.1f}{p99:>9.1f}{t.max():>9.1f}")
    succeeded = sum(1 for j in final.values() if j["status"] == "succeeded")
    twice = sorted(j for j, n in runs.items() if n > 1 and j in final)
    print(f"jobs submitted {len(submitted)}, finished {len(final)} (succeeded {succeeded}), "
          f"results stored {results}, run more than once {len(twice)}{' ' + str(twice) if twice else ''}")
    for e in stats.errors[:10]:
        print("5xx:", e)
    ok = n5xx == 0 and worst < 1000 and len(final) == len(submitted) == succeeded and not twice
    print("targets (5xx 0, p99 < 1 s everywhere, all jobs finished, none twice):", "met" if ok else "NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
