"""The scale override for real (docker-compose.scale.yml) on the PostgreSQL and Redis images that
``bash .ci/image`` builds from Debian's packages: two worker containers drain 20 jobs, each handed to
the queue twice, and run each exactly once. Helpers: tests/deploy/containers.py.
"""
from __future__ import annotations

import secrets
import time
from collections import Counter

import pytest

from tests.deploy.containers import (IMAGE, POSTGRES_IMAGE, REDIS_IMAGE, SCALE, Compose, assert_no_root,
                                     compose_client, require_images)

pytestmark = pytest.mark.timeout(400)
N_JOBS = 20


@pytest.fixture(scope="module")
def scale():
    client = compose_client()
    require_images(IMAGE, POSTGRES_IMAGE, REDIS_IMAGE)
    compose = Compose(client, SCALE, POSTGRES_IMAGE=POSTGRES_IMAGE, REDIS_IMAGE=REDIS_IMAGE,
                      POSTGRES_PASSWORD=secrets.token_hex(12), ARMCAL_WORKERS="1")
    try:
        compose.up("--scale", "worker=2")
        yield compose
    finally:
        compose.close()


def test_scale_two_worker_containers_drain_jobs_once_each(scale, paper_csv, setup_fields):
    health = scale.wait_healthy()
    assert health["queue"] == "redis" and health["database"] == "ok"
    assert_no_root(scale, "api", "worker", "postgres", "redis")
    workers = scale.containers("worker")
    assert len(workers) == 2
    scale.run("stop", "worker")                             # queue everything first, then let both race
    ms = scale.upload(paper_csv, name="drain", **setup_fields)
    ids = []
    for seed in range(N_JOBS):
        r = scale.http.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm", "seed": seed})
        assert r.status_code == 201, r.text
        ids += [j["id"] for j in r.json()]
    # every id handed to the queue a second time (as a re-queue racing the original message would)
    scale.run("exec", "-T", "api", "python", "-c",
              f"from app.queue import get_queue\nfor i in {ids}: get_queue().enqueue('calibration', i)")
    scale.run("start", "worker")
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        jobs = scale.http.get("/jobs", params={"session_id": ms["id"], "limit": 1000}).json()["data"]
        if all(j["status"] in ("succeeded", "failed", "cancelled") for j in jobs):
            break
        time.sleep(0.3)
    else:
        raise AssertionError(f"{[(j['id'], j['status']) for j in jobs]}\n{scale.logs()}")

    rows = scale.psql(f"SELECT id, status, attempts, worker FROM calibration_job WHERE session_id = {ms['id']} "
                      "ORDER BY id")
    assert [int(r[0]) for r in rows] == sorted(ids) and len(ids) == N_JOBS          # none lost
    assert {r[1] for r in rows} == {"succeeded"}
    assert [int(r[2]) for r in rows] == [1] * N_JOBS                                 # none run twice
    ran = Counter(int(r[0]) for r in scale.psql(
        "SELECT job_id FROM job_event WHERE kind = 'state' AND status = 'running'"))
    finished = Counter(int(r[0]) for r in scale.psql(
        "SELECT job_id FROM job_event WHERE kind = 'state' AND status IN ('succeeded', 'failed')"))
    results = Counter(int(r[0]) for r in scale.psql("SELECT job_id FROM calibration_result"))
    assert ran == finished == results == Counter({i: 1 for i in ids})
    hosts = Counter(r[3].rpartition(":")[0] for r in rows)
    assert len(hosts) == 2, hosts                                                   # both containers took part
    assert set(scale.containers("worker")) == set(workers)
