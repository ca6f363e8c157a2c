"""``docker stop`` sends SIGTERM to the container's first process, the consumer: the running job
finishes (within ARMCAL_SHUTDOWN_SECONDS), no new one starts, the worker exits cleanly."""
import os
import signal
import time

import pytest

from tests.app.conftest import Service, children
from tests.app.test_recovery import SLOW, _wait_running


@pytest.fixture
def svc(tmp_path):
    s = Service(tmp_path, shutdown_seconds=60)
    yield s
    s.stop()


def test_sigterm_lets_the_running_job_finish(svc, paper_csv, setup_fields):
    ms = svc.upload(paper_csv.read_bytes(), name="graceful", **setup_fields).json()
    (slow,) = svc.client.post("/jobs", json={"session_id": ms["id"], **SLOW}).json()
    (later,) = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
    worker = svc.start_worker(workers=1)
    _wait_running(svc, slow["id"])
    os.kill(worker.pid, signal.SIGTERM)                 # the consumer only, as docker does
    assert worker.wait(timeout=60) == 0
    done = svc.client.get(f"/jobs/{slow['id']}").json()
    assert done["status"] == "succeeded" and done["attempts"] == 1
    assert svc.client.get(f"/jobs/{later['id']}").json()["status"] == "queued"   # not started, not lost

    svc.start_worker(workers=1)                         # the next worker takes it
    assert svc.wait_job(later["id"])["status"] == "succeeded"


# About 12 s: SLOW's 3 s once ended before the signal on a loaded CI host (the first progress the
# test saw was written late, near the end), and a job that has ended is not interrupted.
LONG = {"algorithm": "ekf", "options": {"n_passes": 1000}}


def test_sigint_interrupts_and_the_job_is_requeued(svc, paper_csv, setup_fields):
    """Ctrl-C stops at once; the interrupted job goes back to the queue, the attempt not counted."""
    ms = svc.upload(paper_csv.read_bytes(), name="interrupt", **setup_fields).json()
    (slow,) = svc.client.post("/jobs", json={"session_id": ms["id"], **LONG}).json()
    worker = svc.start_worker(workers=1)
    _wait_running(svc, slow["id"])
    started = time.monotonic()
    os.killpg(worker.pid, signal.SIGINT)                # Ctrl-C in a terminal: the process group
    worker.wait(timeout=30)
    assert time.monotonic() - started < 10
    job = svc.client.get(f"/jobs/{slow['id']}").json()
    # re-queued (attempt not counted); or, when the stopping process had taken it once more,
    # 'running' by a dead process, which the next worker's recovery re-queues
    assert job["status"] in ("queued", "running") and job["attempts"] <= 1, job
    svc.start_worker(workers=1)                         # the next worker runs it
    done = svc.wait_job(slow["id"], timeout=90)
    assert done["status"] == "succeeded" and done["attempts"] <= 2, done
    events = svc.client.get(f"/jobs/{slow['id']}/events")
    assert "stopped during attempt 1" in events.text


def test_a_worker_process_that_misses_the_interrupt_is_stopped_anyway(svc, paper_csv, setup_fields):
    """A worker process that cannot take Ctrl-C (here stopped with SIGSTOP; in life one the consumer
    restarted at that moment, before its handler was set) is killed after a short grace: the
    consumer's exit does not wait for the run, and the job, left running by a dead process, is
    re-queued by the next worker and finishes."""
    ms = svc.upload(paper_csv.read_bytes(), name="straggler", **setup_fields).json()
    (slow,) = svc.client.post("/jobs", json={"session_id": ms["id"], **LONG}).json()
    worker = svc.start_worker(workers=1)
    _wait_running(svc, slow["id"])
    running = [pid for pid in children(worker.pid) if children(pid)]     # the process that forked the run
    assert len(running) == 1
    os.kill(running[0], signal.SIGSTOP)
    started = time.monotonic()
    os.killpg(worker.pid, signal.SIGINT)
    worker.wait(timeout=30)
    assert time.monotonic() - started < 10
    assert svc.client.get(f"/jobs/{slow['id']}").json()["status"] in ("queued", "running")
    svc.start_worker(workers=1)
    done = svc.wait_job(slow["id"], timeout=120)
    assert done["status"] == "succeeded", done
