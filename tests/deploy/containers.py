"""Running the images of ``bash .ci/image`` with compose on this machine's dockerd, for the tests
in test_containers.py and test_containers_scale.py.

Needs dockerd, a compose client (``docker compose`` or Debian's ``docker-compose``) and the images
(``bash .ci/image``; ``.ci/run`` does all that). Without them the tests skip, except under CI
(``CI=true`` or ``ARMCAL_REQUIRE_SERVICES=1``), where they fail.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import time
import uuid

import httpx
import pytest

from tests.app.conftest import API, REPO, free_port, poll_job

IMAGE = os.environ.get("ARMCAL_IMAGE", "armcal:latest")
POSTGRES_IMAGE = os.environ.get("ARMCAL_POSTGRES_IMAGE", "armcal-postgres:latest")
REDIS_IMAGE = os.environ.get("ARMCAL_REDIS_IMAGE", "armcal-redis:latest")
BASE = ("docker-compose.yml",)
SCALE = ("docker-compose.yml", "docker-compose.scale.yml")


def required() -> bool:
    return os.environ.get("CI", "").lower() == "true" or os.environ.get("ARMCAL_REQUIRE_SERVICES") == "1"


def missing(reason: str):
    if required():
        pytest.fail(f"container tests required (CI / ARMCAL_REQUIRE_SERVICES=1) but {reason}", pytrace=False)
    pytest.skip(reason)


def compose_client() -> list[str]:
    if shutil.which("docker") is None:
        missing("no docker client: `apt-get install docker.io` (or run .ci/run)")
    if subprocess.run(["docker", "info"], capture_output=True, timeout=60).returncode != 0:
        missing("dockerd does not answer (`docker info`): start it (.ci/run does)")
    if subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=60).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    missing("no compose client (`docker compose` plugin or docker-compose)")


def require_images(*tags: str) -> None:
    absent = [t for t in tags if subprocess.run(["docker", "image", "inspect", t], capture_output=True,
                                                timeout=60).returncode != 0]
    if absent:
        missing(f"images not built: {', '.join(absent)} (run `bash .ci/image`)")


class Compose:
    """One compose project (unique name) from ``files``; the API published on a free 127.0.0.1 port."""

    def __init__(self, client: list[str], files: tuple[str, ...], **env: str):
        self.client = client
        self.project = f"armcaltest{uuid.uuid4().hex[:10]}"
        self.files = [a for f in files for a in ("-f", f)]
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}{API}"
        base = {k: v for k, v in os.environ.items() if not k.startswith(("ARMCAL_", "COMPOSE_", "POSTGRES_"))}
        self.env = {**base, "ARMCAL_IMAGE": IMAGE, "ARMCAL_BIND": "127.0.0.1", "ARMCAL_PORT": str(self.port),
                    **env}
        self.http = httpx.Client(base_url=self.url, timeout=30)
        self.timings: list[tuple[str, float]] = []     # (compose command, seconds), printed at close

    def run(self, *args: str, timeout: float = 240, check: bool = True) -> subprocess.CompletedProcess:
        started = time.monotonic()
        r = subprocess.run([*self.client, "-p", self.project, *self.files, *args], cwd=REPO, env=self.env,
                           capture_output=True, text=True, timeout=timeout)
        step = " ".join(a for a in args[:3] if a not in ("-d", "-T", "-t"))
        self.timings.append((step, time.monotonic() - started))
        if check and r.returncode != 0:
            raise AssertionError(f"compose {' '.join(args)} failed ({r.returncode}):\n{r.stderr[-3000:]}\n"
                                 f"{self.logs()}")
        return r

    def logs(self) -> str:
        r = subprocess.run([*self.client, "-p", self.project, *self.files, "logs", "--no-color", "--tail", "40"],
                           cwd=REPO, env=self.env, capture_output=True, text=True, timeout=60)
        return r.stdout[-6000:]

    def up(self, *args: str) -> None:
        self.run("up", "-d", "--no-build", *args)
        self.wait_healthy()

    def down(self, *args: str) -> None:
        self.run("down", "-t", "10", *args)

    def containers(self, service: str) -> list[str]:
        return self.run("ps", "-q", service).stdout.split()

    def psql(self, sql: str) -> list[list[str]]:
        """Rows of a query in the project's PostgreSQL (the postgres container, local trust)."""
        r = self.run("exec", "-T", "postgres", "psql", "-X", "-U", "armcal", "-d", "armcal", "-tAF", "|",
                     "-c", sql)
        return [line.split("|") for line in r.stdout.splitlines() if line]

    def wait_healthy(self, timeout: float = 90) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                r = self.http.get("/health", timeout=3)
                if r.status_code == 200:
                    return r.json()
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        raise AssertionError(f"{self.url}/health not healthy after {timeout} s\n{self.logs()}")

    def wait_job(self, job_id: int, states=("succeeded", "failed", "cancelled"), timeout: float = 120) -> dict:
        return poll_job(self.http, job_id, lambda job: job["status"] in states, timeout, 0.1, self.logs)

    def wait_running(self, job_id: int, timeout: float = 120) -> dict:
        """Until the job runs and has reported progress."""
        def started(job):
            assert job["status"] in ("queued", "running"), job
            return job["status"] == "running" and job["progress"] > 0
        return poll_job(self.http, job_id, started, timeout, explain=self.logs)

    def upload(self, path, **fields) -> dict:
        r = self.http.post("/sessions", files={"file": (path.name, path.read_bytes())},
                           data={"robot": "irb120", **fields})
        assert r.status_code == 201, r.text
        return r.json()

    def close(self) -> None:
        self.http.close()
        self.run("down", "-v", "-t", "5", "--remove-orphans", check=False, timeout=180)
        print(f"\ncompose {self.project} seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in self.timings
                                                                 if k.split()[0] not in ("ps", "exec")))


def assert_no_root(compose: Compose, *services: str) -> None:
    """Every process of the services' containers, as the host sees them (``docker top``), not uid 0."""
    for service in services:
        ids = compose.containers(service)
        assert ids, f"no {service} container"
        for cid in ids:
            top = subprocess.run(["docker", "top", cid, "-eo", "uid,pid,args"], capture_output=True, text=True,
                                 timeout=60, check=True).stdout.splitlines()[1:]
            uids = {line.split()[0] for line in top}
            assert top and "0" not in uids and "root" not in uids, (service, top)
            user = subprocess.run(["docker", "inspect", "-f", "{{.Config.User}}", cid], capture_output=True,
                                  text=True, timeout=60, check=True).stdout.strip()
            assert user and user.split(":")[0] not in ("root", "0"), (service, user)
