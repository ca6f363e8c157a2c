"""The job state machine and the job code (app.lifecycle, app.jobs) on a real SQLite file in this
process: a job always ends with its reason (a stored spec this version refuses, a failed fork, a
store error), a cancel racing a claim, a superseded owner's heartbeat, progress and result, and
one commit per recovery pass (issue 20)."""
from __future__ import annotations

import errno
import os
import threading
from datetime import timedelta

import pytest
from sqlalchemy import event, select, text

from app import crud, jobs, lifecycle
from app.core import config, db as core_db, migrate
from app.lifecycle import Owner
from app.models import CalibrationJob, CalibrationResult, JobEvent, MeasurementSession, utcnow
from app.spec_rows import session_setup
from calib_core.runspec import Method, RunSpec, Split


@pytest.fixture
def store(tmp_path, monkeypatch, paper):
    """A migrated database in ``tmp_path``, this process's settings and engine pointing at it,
    and ``new_job(spec=None)`` that stores a queued lm job on the paper session."""
    monkeypatch.setenv("ARMCAL_DATA_DIR", str(tmp_path))
    for cached in (config.get_settings, core_db.get_engine, core_db.session_factory):
        cached.cache_clear()
    migrate.upgrade()
    dataset, truth = paper
    opts = truth.run_spec
    with core_db.session_factory()() as db:
        crud.sync_builtin_robots(db)
        ms = crud.create_session(db, name="paper", robot=crud.get_robot(db, ref="irb120"), dataset=dataset,
                                 filename=None, setup=opts.setup)
        session_id = ms.id

    def new_job(options=None) -> int:
        with core_db.session_factory()() as db:
            ms = db.get(MeasurementSession, session_id)
            spec = RunSpec(session_setup(ms), Split(seed=0), Method("lm", options or {"max_iter": 5}))
            return crud.create_jobs(db, session=ms, specs=[spec])[0].id

    yield new_job
    core_db.get_engine().dispose()
    for cached in (config.get_settings, core_db.get_engine, core_db.session_factory):
        cached.cache_clear()


def _row(job_id: int) -> CalibrationJob:
    with core_db.session_factory()() as db:
        return db.get(CalibrationJob, job_id)


def _no_requeue(kind, job_id):
    raise AssertionError(f"nothing should be re-queued here ({kind} {job_id})")


def test_a_stored_spec_this_version_refuses_fails_the_job_with_the_spec_error(store):
    """The option a newer version no longer knows: the job ends failed naming it (it stayed
    'running' forever when the claim was committed before the spec was parsed)."""
    job_id = store()
    with core_db.session_factory()() as db:
        job = db.get(CalibrationJob, job_id)
        job.spec = {**job.spec, "method": {"key": "lm", "options": {"max_iterations": 5}}}
        db.commit()
    jobs.execute("calibration", job_id, _no_requeue)
    job = _row(job_id)
    assert (job.status, job.attempts) == ("failed", 1)
    assert "unknown option(s) ['max_iterations'] for lm" in job.error, job.error
    with core_db.session_factory()() as db:
        states = db.scalars(select(JobEvent.status).where(JobEvent.job_id == job_id, JobEvent.kind == "state")).all()
    assert states == ["queued", "running", "failed"]


def test_a_failed_fork_fails_the_job(store, monkeypatch):
    """fork() refused by the system (EAGAIN: too many processes): failed with the reason, not
    'running' until a recovery pass calls it a dead worker."""
    job_id = store()

    def no_fork():
        raise BlockingIOError(errno.EAGAIN, os.strerror(errno.EAGAIN))

    monkeypatch.setattr(os, "fork", no_fork)
    jobs.execute("calibration", job_id, _no_requeue)
    job = _row(job_id)
    assert job.status == "failed"
    assert job.error.startswith("the run's process could not be started: [Errno 11]"), job.error


def test_a_store_error_fails_the_job_with_the_reason(store):
    """The result cannot be written (here a trigger refuses it, as a constraint or a damaged
    table would): the job ends failed naming why, without a half-written result."""
    job_id = store()
    with core_db.get_engine().begin() as conn:
        conn.execute(text("CREATE TRIGGER refuse BEFORE INSERT ON calibration_result "
                          "BEGIN SELECT RAISE(ABORT, 'result refused by the database'); END"))
    jobs.execute("calibration", job_id, _no_requeue)
    job = _row(job_id)
    assert job.status == "failed", (job.status, job.error)
    assert job.error == "the outcome could not be stored: IntegrityError: result refused by the database"
    with core_db.session_factory()() as db:
        assert db.scalar(select(CalibrationResult).where(CalibrationResult.job_id == job_id)) is None


def _cancel_with_a_claim_after_its_first_statement(job_id: int) -> tuple[tuple, Owner | None]:
    """Run ``lifecycle.cancel`` and start a claim by another worker right after the cancel's first
    SQL statement on the job: the interleaving where a read-then-write cancel loses the race."""
    claimed, racer = {}, []

    def claim():
        with core_db.session_factory()() as db:
            claimed["owner"] = lifecycle.claim(db, CalibrationJob, job_id, "racer:1")

    def after_statement(_conn, _cursor, statement, *_args):
        if not racer and "calibration_job" in statement:
            racer.append(threading.Thread(target=claim))
            racer[0].start()
            racer[0].join(0.5)              # it waits for our write lock, or has claimed meanwhile

    with core_db.session_factory()() as db:
        conn = db.connection()
        event.listen(conn, "after_cursor_execute", after_statement)
        outcome = lifecycle.cancel(db, CalibrationJob, job_id)
    racer[0].join(30)
    return outcome, claimed["owner"]


def test_a_cancel_racing_a_claim_never_leaves_a_claimed_job_cancelled(store):
    job_id = store()
    outcome, owner = _cancel_with_a_claim_after_its_first_statement(job_id)
    job = _row(job_id)
    if owner is None:                        # the cancel won: cancelled, never run
        assert (outcome, job.status, job.attempts) == ((True, "cancelled"), "cancelled", 0)
    else:                                    # the claim won: it runs, and its owner is asked to stop
        assert (outcome, job.status, job.cancel_requested) == ((True, "running"), "running", True)
    # and the other order: a claimed job gets a cancel request, never a 'cancelled' under its owner
    other = store()
    with core_db.session_factory()() as db:
        owner = lifecycle.claim(db, CalibrationJob, other, "w:1")
        assert lifecycle.cancel(db, CalibrationJob, other) == (True, "running")
        assert lifecycle.beat(db, CalibrationJob, other, owner) == "cancel"
        assert lifecycle.claim(db, CalibrationJob, other, "w:2") is None
    assert _row(other).status == "running"


def test_a_superseded_owner_cannot_beat_progress_or_finish(store):
    job_id = store()
    with core_db.session_factory()() as db:
        first = lifecycle.claim(db, CalibrationJob, job_id, "host-a:1")
        requeued, failed = lifecycle.recover(db, CalibrationJob, lambda worker, _beat: worker == "host-a:1", 2)
        assert (requeued, failed) == ([job_id], [])
        second = lifecycle.claim(db, CalibrationJob, job_id, "host-b:2")
        assert second == Owner("host-b:2", 2)
        beat_at = db.scalar(select(CalibrationJob.heartbeat_at).where(CalibrationJob.id == job_id))

        assert lifecycle.beat(db, CalibrationJob, job_id, first) == "lost"
        assert lifecycle.progress(db, CalibrationJob, job_id, first, 50.0, "old run") == "lost"
        assert not lifecycle.finish(db, CalibrationJob, job_id, first, "succeeded", "done",
                                    store=lambda s: s.add(CalibrationResult(job_id=job_id, fit_seconds=1.0,
                                                                            data={}, model_table=[])))
        db.expire_all()
        job = db.get(CalibrationJob, job_id)
        assert (job.status, job.worker, job.attempts, job.progress, job.heartbeat_at) == \
            ("running", "host-b:2", 2, 0.0, beat_at)
        assert db.scalar(select(CalibrationResult).where(CalibrationResult.job_id == job_id)) is None
        assert "old run" not in db.scalars(select(JobEvent.message).where(JobEvent.job_id == job_id)).all()

        assert lifecycle.beat(db, CalibrationJob, job_id, second) == "run"
        assert lifecycle.finish(db, CalibrationJob, job_id, second, "succeeded", "done")
    assert _row(job_id).status == "succeeded"


def test_recover_commits_once_for_all_the_dead_jobs(store):
    """Re-queue one job and fail another (its attempts used up) in one transaction."""
    again, spent = store(), store()
    with core_db.session_factory()() as db:
        lifecycle.claim(db, CalibrationJob, again, "gone:1")
        lifecycle.claim(db, CalibrationJob, spent, "gone:1")
        db.execute(text("UPDATE calibration_job SET attempts = 2 WHERE id = :id"), {"id": spent})
        db.commit()
    commits = []
    engine = core_db.get_engine()

    def count(conn):
        commits.append(conn)

    event.listen(engine, "commit", count)
    try:
        with core_db.session_factory()() as db:
            result = lifecycle.recover(db, CalibrationJob, lambda worker, _beat: True, max_attempts=2)
    finally:
        event.remove(engine, "commit", count)
    assert result == ([again], [spent]) and len(commits) == 1
    assert (_row(again).status, _row(spent).status) == ("queued", "failed")
    assert "2 of 2 attempts used" in _row(spent).error


def test_a_dead_workers_job_is_found_by_pid_here_and_by_heartbeat_elsewhere():
    stale = timedelta(seconds=8)
    assert jobs.worker_is_dead(f"{jobs.socket.gethostname()}:999999999", utcnow(), stale)
    assert not jobs.worker_is_dead(f"{jobs.socket.gethostname()}:1", None, stale)          # init runs
    assert not jobs.worker_is_dead("elsewhere:1", utcnow(), stale)
    assert jobs.worker_is_dead("elsewhere:1", utcnow() - timedelta(seconds=9), stale)


def test_the_job_code_imports_no_queue_and_importing_the_app_builds_none(tmp_path):
    """The queue is injected into the job code (no jobs <-> worker import cycle) and built on first
    use, not at import (no queue file appears)."""
    import subprocess
    import sys

    from .conftest import REPO
    code = ("import os, sys\nimport app.jobs, app.lifecycle, app.runs\n"
            "assert not {'app.queue', 'app.worker'} & set(sys.modules), sorted(m for m in sys.modules if m.startswith('app'))\n"
            "import app.main\nfrom app.queue import get_queue\n"
            "assert get_queue.cache_info().currsize == 0\n"
            "assert not os.path.exists(os.path.join(os.environ['ARMCAL_DATA_DIR'], 'queue.db'))\n")
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=120,
                   env={**os.environ, "ARMCAL_DATA_DIR": str(tmp_path)})
