"""Real parts: uvicorn and Huey consumer subprocesses on a SQLite file in a temporary folder."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
API = "/api/v1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]



def poll_job(client: httpx.Client, job_id: int, done, timeout: float = 60, interval: float = 0.05,
             explain=lambda: "") -> dict:
    """``GET /jobs/{id}`` until ``done(job)``; TimeoutError with the last state and ``explain()``."""
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/jobs/{job_id}").json()
        if done(job):
            return job
        if time.monotonic() > deadline:
            raise TimeoutError(f"job {job_id} not there after {timeout} s: {job}\n{explain()}")
        time.sleep(interval)

def new_connection_client(timeout: float = 10) -> httpx.Client:
    """A client that opens a new TCP connection for every request (no keep-alive): latencies of
    "a new client" without the cost of building an httpx client (its SSL context) each time."""
    return httpx.Client(timeout=timeout, limits=httpx.Limits(max_keepalive_connections=0))


def children(pid: int) -> list[int]:
    """Direct child pids of ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rpartition(")")[2].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def descendants(pid: int) -> list[int]:
    """Every process below ``pid``."""
    out = []
    for child in children(pid):
        out += [child, *descendants(child)]
    return out


def alive(pid: int) -> bool:
    """The process runs (a zombie, killed and not yet reaped, does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] not in ("Z", "X")


def wait_until(predicate, timeout: float, step: float = 0.05) -> float:
    """Seconds until ``predicate()`` holds; TimeoutError after ``timeout``."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if predicate():
            return time.monotonic() - start
        time.sleep(step)
    raise TimeoutError(f"not within {timeout} s")


class Service:
    """``armcal serve --workers 0`` (API only) plus ``armcal worker`` processes, all real."""

    def __init__(self, data_dir: Path, *serve_args: str, **env):
        self.data_dir = data_dir
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "ARMCAL_DATA_DIR": str(data_dir), "ARMCAL_SSE_KEEPALIVE_SECONDS": "1",
                    **{f"ARMCAL_{k.upper()}": str(v) for k, v in env.items()}}
        self.workers: list[subprocess.Popen] = []
        self.logs: list[Path] = []
        for attempt in range(3):        # the free port may be taken by another test before we bind it
            self.api = self._spawn("serve", "--port", str(self.port), "--workers", "0", *serve_args)
            try:
                self.wait_healthy()
                break
            except RuntimeError as exc:
                if "address already in use" not in str(exc) or attempt == 2:
                    raise
                self.port = free_port()
                self.url = f"http://127.0.0.1:{self.port}"
                self.logs.pop()                 # the next serve-0.log replaces it
        self.client = httpx.Client(base_url=self.url + API, timeout=30)

    def _spawn(self, *args) -> subprocess.Popen:
        log = self.data_dir / f"{args[0]}-{len(self.logs)}.log"
        self.logs.append(log)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        return subprocess.Popen([sys.executable, "-m", "app.cli", *args], cwd=REPO, env=self.env,
                                stdout=log.open("wb"), stderr=subprocess.STDOUT, start_new_session=True)

    def wait_healthy(self, timeout: float = 60) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.api.poll() is not None:
                raise RuntimeError(f"the API exited: {self.logs[0].read_text()[-3000:]}")
            try:
                r = httpx.get(f"{self.url}{API}/health", timeout=2)
                if r.status_code == 200 or (r.status_code == 503 and r.json().get("storage", "ok") != "ok"):
                    return                      # up (a full disk is the API's to report)
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise TimeoutError("the API did not become healthy")

    def start_worker(self, workers: int = 1) -> subprocess.Popen:
        proc = self._spawn("worker", "--workers", str(workers))
        self.workers.append(proc)
        return proc

    def kill_worker(self, proc: subprocess.Popen) -> None:
        """SIGKILL the consumer and its worker processes (its process group)."""
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)

    def stop(self) -> None:
        self.client.close()
        for proc in [*self.workers, self.api]:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in [*self.workers, self.api]:
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)

    # helpers for the tests

    def upload(self, content: bytes, filename: str = "data.csv", **fields) -> httpx.Response:
        data = {"robot": "irb120", **{k: str(v).lower() if isinstance(v, bool) else str(v)
                                       for k, v in fields.items()}}
        return self.client.post("/sessions", files={"file": (filename, content)}, data=data)

    def wait_job(self, job_id: int, states=("succeeded", "failed", "cancelled"), timeout: float = 60) -> dict:
        return poll_job(self.client, job_id, lambda job: job["status"] in states, timeout)


def read_sse(response: httpx.Response) -> list[dict]:
    """Parse a finished event stream into [{"id", "event", "data"}], comments as {"comment"}."""
    events, current = [], {}
    for line in response.iter_lines():
        if not line:
            if current:
                events.append(current)
            current = {}
        elif line.startswith(":"):
            events.append({"comment": line[1:].strip()})
        else:
            key, _, value = line.partition(":")
            current[key] = value.strip()
    if current:
        events.append(current)
    for e in events:
        if "data" in e:
            e["data"] = json.loads(e["data"])
        if "id" in e:
            e["id"] = int(e["id"])
    return events


@pytest.fixture(scope="session")
def paper():
    from calib_core.simulate.session import simulate
    return simulate("paper", seed=0)


@pytest.fixture(scope="session")
def paper_csv(paper, tmp_path_factory) -> Path:
    from calib_core.io.writer import write_csv
    path = tmp_path_factory.mktemp("data") / "paper.csv"
    write_csv(paper[0], path)
    return path


@pytest.fixture(scope="session")
def setup_fields(paper) -> dict:
    opts = paper[1].run_spec
    return {"anchor": ",".join(str(float(v)) for v in opts.setup.anchor),
            "tool": ",".join(str(float(v)) for v in opts.setup.tool)}


@pytest.fixture(scope="session")
def service(tmp_path_factory):
    svc = Service(tmp_path_factory.mktemp("service"), upload_max_bytes=200_000)
    svc.start_worker(workers=2)
    yield svc
    svc.stop()


@pytest.fixture(scope="session")
def paper_session(service, paper_csv, setup_fields) -> dict:
    r = service.upload(paper_csv.read_bytes(), filename="paper.csv", name="paper", **setup_fields)
    assert r.status_code == 201, r.text
    return r.json()
