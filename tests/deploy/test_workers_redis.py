"""Two worker processes (two consumers, as on two hosts) on RedisHuey + PostgreSQL drain 20 jobs.

Every job is handed to the queue twice in a row (as a re-queue racing the original message would),
so the two workers take the same id at the same moment: each must still run exactly once, none
be lost.
"""
import subprocess
import sys
import time
from collections import Counter

import pytest
from sqlalchemy import create_engine, text

from tests.app.conftest import REPO

N_JOBS = 20


@pytest.fixture
def svc(servers, tmp_path):
    s = servers.service(tmp_path)
    yield s
    s.stop()


def _queue_size(svc) -> int:
    from huey import RedisHuey
    huey = RedisHuey(svc.env["ARMCAL_QUEUE_NAME"], url=svc.env["ARMCAL_REDIS_URL"])
    try:
        return huey.storage.queue_size()
    finally:
        huey.storage.conn.close()


def test_two_workers_drain_jobs_once_each(svc, paper_csv, setup_fields):
    ms = svc.upload(paper_csv.read_bytes(), name="drain", **setup_fields).json()
    ids = []
    for seed in range(N_JOBS):
        r = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm", "seed": seed})
        assert r.status_code == 201, r.text
        ids += [j["id"] for j in r.json()]
    # the queue anew: every id twice in a row
    script = (f"from app.queue import get_queue\nq = get_queue()\nq.huey.flush()\n"
              f"for i in {ids}: q.enqueue('calibration', i); q.enqueue('calibration', i)")
    subprocess.run([sys.executable, "-c", script], cwd=REPO, env=svc.env, check=True, timeout=60)
    assert _queue_size(svc) == 2 * N_JOBS

    workers = [svc.start_worker(workers=1), svc.start_worker(workers=1)]
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        jobs = svc.client.get("/jobs", params={"session_id": ms["id"], "limit": 1000}).json()["data"]
        if all(j["status"] in ("succeeded", "failed", "cancelled") for j in jobs) and _queue_size(svc) == 0:
            break
        assert all(w.poll() is None for w in workers), "a worker exited"
        time.sleep(0.1)
    else:
        raise TimeoutError([(j["id"], j["status"]) for j in jobs])

    engine = create_engine(svc.env["ARMCAL_DATABASE_URL"])
    with engine.connect() as conn:
        rows = conn.execute(text("SELECT id, status, attempts, worker FROM calibration_job ORDER BY id")).all()
        running_events = Counter(conn.execute(text(
            "SELECT job_id FROM job_event WHERE kind = 'state' AND status = 'running'")).scalars())
        final_events = Counter(conn.execute(text(
            "SELECT job_id FROM job_event WHERE kind = 'state' AND status IN ('succeeded', 'failed')"
        )).scalars())
        results = Counter(conn.execute(text("SELECT job_id FROM calibration_result")).scalars())
    engine.dispose()

    assert [r.id for r in rows] == sorted(ids) and len(ids) == N_JOBS          # none lost
    assert {r.status for r in rows} == {"succeeded"}
    assert [r.attempts for r in rows] == [1] * N_JOBS                          # none run twice
    assert running_events == Counter({i: 1 for i in ids})
    assert final_events == Counter({i: 1 for i in ids})
    assert results == Counter({i: 1 for i in ids})
    by_worker = Counter(r.worker for r in rows)
    assert len(by_worker) == 2, by_worker                                     # both took part
    assert all(w.poll() is None for w in workers)
