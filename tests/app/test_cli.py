"""``armcal serve --demo`` queues every method on the simulated session; ``--help`` lists the commands."""
import subprocess
import sys

import httpx

from calib_core.algorithms import algorithm_keys

from .conftest import API, REPO, Service


def test_help_lists_service_commands():
    out = subprocess.run([sys.executable, "-m", "app.cli", "--help"], cwd=REPO, capture_output=True,
                         text=True, check=True).stdout
    for command in ("calibrate", "serve", "worker", "db"):
        assert command in out


def test_serve_demo(tmp_path):
    svc = Service(tmp_path, "--demo")           # API only: the demo's jobs stay queued
    try:
        sessions = svc.client.get("/sessions").json()
        assert sessions["count"] == 1 and sessions["data"][0]["n_samples"] == 120
        jobs = svc.client.get("/jobs", params={"limit": 100}).json()
        assert sorted(j["algorithm"] for j in jobs["data"]) == sorted(algorithm_keys())
        assert {j["status"] for j in jobs["data"]} == {"queued"}
        assert httpx.get(svc.url + API + "/health").status_code == 200
    finally:
        svc.stop()
    again = Service(tmp_path, "--demo")         # a second start on the same data: nothing added
    try:
        assert again.client.get("/sessions").json()["count"] == 1
        assert again.client.get("/jobs", params={"limit": 100}).json()["count"] == len(algorithm_keys())
    finally:
        again.stop()
