"""The job state machine: every change of a job row's state is one conditional UPDATE here.

::

    queued --claim--> running --finish--> succeeded | failed | cancelled
    queued --cancel--> cancelled            running --requeue--> queued (its worker died or stopped)
    running --beat / progress / cancel request--> running

A running job's owner is ``(worker, attempt)``, set by the claim; every later transition names
the state and the owner it expects in its WHERE clause, and its row count (RETURNING) says
whether it happened. So of two actors (a worker and a recovery pass, two workers handed the same
id, a cancel and a claim) exactly one wins, on SQLite and PostgreSQL alike, and a superseded
owner's heartbeat, progress or result changes nothing. Each function commits (``recover``
once, after its loop). Both kinds of job (:class:`CalibrationJob`, :class:`PlanJob`) share the
lifecycle columns (:class:`app.models.JobLifecycle`); a calibration job also gets its events.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from .models import FINAL_STATES, CalibrationJob, JobEvent, PlanJob, utcnow

JobTable = type[CalibrationJob] | type[PlanJob]


@dataclass(frozen=True)
class Owner:
    """Who runs a claimed job: the worker id (``host:pid``) and the attempt it claimed."""

    worker: str
    attempt: int


def _event(db: Session, table: JobTable, job_id: int, kind: str, status: str, progress: float,
           message: str) -> None:
    if table is CalibrationJob:
        db.add(JobEvent(job_id=job_id, kind=kind, status=status, progress=progress, message=message))


def _owned(table: JobTable, job_id: int, owner: Owner):
    return (table.id == job_id, table.status == "running", table.worker == owner.worker,
            table.attempts == owner.attempt)


def claim(db: Session, table: JobTable, job_id: int, worker: str) -> Owner | None:
    """queued -> running for ``worker``; None when the job is not queued (taken, cancelled, gone).

    A queued job whose cancel was requested before it started ends ``cancelled`` here.
    """
    now = utcnow()
    row = db.execute(update(table).where(table.id == job_id, table.status == "queued",
                                         table.cancel_requested.is_(False))
                     .values(status="running", progress=0.0, message="running", error=None,
                             attempts=table.attempts + 1, worker=worker, started_at=now, heartbeat_at=now)
                     .returning(table.attempts)).first()
    if row is None:
        db.rollback()
        _finish_unstarted_cancel(db, table, job_id)
        return None
    _event(db, table, job_id, "state", "running", 0.0, f"running (attempt {row.attempts})")
    db.commit()
    return Owner(worker, row.attempts)


def _finish_unstarted_cancel(db: Session, table: JobTable, job_id: int) -> None:
    message = "cancelled before it started"
    row = db.execute(update(table).where(table.id == job_id, table.status == "queued",
                                         table.cancel_requested.is_(True))
                     .values(status="cancelled", message=message, finished_at=utcnow())
                     .returning(table.progress)).first()
    if row is not None:
        _event(db, table, job_id, "state", "cancelled", row.progress, message)
    db.commit()


def verdict(db: Session, table: JobTable, job_id: int, owner: Owner) -> str:
    """What the owner should do: ``'run'`` (still ours), ``'cancel'`` (a cancel was requested),
    ``'lost'`` (another owner has it, or it ended or was re-queued) or ``'deleted'``."""
    row = db.execute(select(table.status, table.worker, table.attempts, table.cancel_requested)
                     .where(table.id == job_id)).first()
    if row is None:
        return "deleted"
    if (row.status, row.worker, row.attempts) != ("running", owner.worker, owner.attempt):
        return "lost"
    return "cancel" if row.cancel_requested else "run"


def beat(db: Session, table: JobTable, job_id: int, owner: Owner) -> str:
    """Refresh the heartbeat if ``owner`` still runs the job; returns :func:`verdict`'s answer."""
    row = db.execute(update(table).where(*_owned(table, job_id, owner)).values(heartbeat_at=utcnow())
                     .returning(table.cancel_requested)).first()
    db.commit()
    if row is None:
        return verdict(db, table, job_id, owner)
    return "cancel" if row.cancel_requested else "run"


def progress(db: Session, table: JobTable, job_id: int, owner: Owner, percent: float, message: str) -> str:
    """Record progress (0-100) and a message with a progress event, if ``owner`` still runs the
    job and no cancel is pending; returns :func:`verdict`'s answer."""
    row = db.execute(update(table).where(*_owned(table, job_id, owner), table.cancel_requested.is_(False))
                     .values(progress=percent, message=message, heartbeat_at=utcnow())
                     .returning(table.id)).first()
    if row is None:
        db.rollback()
        return verdict(db, table, job_id, owner)
    _event(db, table, job_id, "progress", "running", percent, message)
    db.commit()
    return "run"


def _finish(db: Session, table: JobTable, job_id: int, owner: Owner, status: str, message: str,
            error: str | None) -> bool:
    values = {"status": status, "message": message, "error": error, "finished_at": utcnow()}
    if status == "succeeded":
        values["progress"] = 100.0
    row = db.execute(update(table).where(*_owned(table, job_id, owner)).values(**values)
                     .returning(table.progress)).first()
    if row is None:
        return False
    _event(db, table, job_id, "state", status, row.progress, message)
    return True


def finish(db: Session, table: JobTable, job_id: int, owner: Owner, status: str, message: str,
           error: str | None = None, store: Callable[[Session], None] | None = None) -> bool:
    """running -> ``status`` (a final state) for its owner, with ``store(db)`` (the result rows)
    in the same transaction; False (nothing written) when the job is no longer the owner's.
    An exception from ``store`` rolls everything back and propagates."""
    if status not in FINAL_STATES:
        raise ValueError(f"status: {status!r} is not a final state")
    try:
        if not _finish(db, table, job_id, owner, status, message, error):
            db.rollback()
            return False
        if store is not None:
            store(db)
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return True


def _requeue(db: Session, table: JobTable, job_id: int, owner: Owner, message: str, count_attempt: bool) -> bool:
    values = {"status": "queued", "progress": 0.0, "message": message}
    if not count_attempt:
        values["attempts"] = owner.attempt - 1
    row = db.execute(update(table).where(*_owned(table, job_id, owner)).values(**values)
                     .returning(table.id)).first()
    if row is None:
        return False
    _event(db, table, job_id, "state", "queued", 0.0, message)
    return True


def requeue(db: Session, table: JobTable, job_id: int, owner: Owner, message: str,
            count_attempt: bool = True) -> bool:
    """running -> queued (the caller hands the id to the queue); ``count_attempt=False`` for a run
    cut short by a worker stop, which is not the job's fault."""
    done = _requeue(db, table, job_id, owner, message, count_attempt)
    db.commit() if done else db.rollback()
    return done


def cancel(db: Session, table: JobTable, job_id: int) -> tuple[bool, str | None]:
    """Cancel a job; returns (changed, status): (True, 'cancelled') when it was queued and ended
    now, (True, 'running') when it runs and its owner was asked to stop (within about a second),
    (False, its final state) when it had one already, (False, None) when there is no such job.
    No read-then-write: a claim racing the cancel either loses (the job ends cancelled, never
    run) or wins (the running job gets the cancel request)."""
    status = None
    for _ in range(3):          # a re-queue between the two updates sends us round again
        row = db.execute(update(table).where(table.id == job_id, table.status == "queued")
                         .values(status="cancelled", cancel_requested=True, message="cancelled",
                                 finished_at=utcnow())
                         .returning(table.progress)).first()
        if row is not None:
            _event(db, table, job_id, "state", "cancelled", row.progress, "cancelled")
            db.commit()
            return True, "cancelled"
        row = db.execute(update(table).where(table.id == job_id, table.status == "running")
                         .values(cancel_requested=True).returning(table.id)).first()
        if row is not None:
            db.commit()
            return True, "running"
        status = db.scalar(select(table.status).where(table.id == job_id))
        db.rollback()
        if status is None or status in FINAL_STATES:
            return False, status
    return False, status


def recover(db: Session, table: JobTable, is_dead: Callable[[str | None, datetime | None], bool],
            max_attempts: int) -> tuple[list[int], list[int]]:
    """Re-queue (while attempts remain) or fail every running job whose worker ``is_dead(worker,
    heartbeat_at)``; one transaction, committed once at the end. Returns (re-queued, failed) ids."""
    rows = db.execute(select(table.id, table.worker, table.attempts, table.heartbeat_at)
                      .where(table.status == "running").with_for_update(skip_locked=True)).all()
    requeued, failed = [], []
    for row in rows:
        if not is_dead(row.worker, row.heartbeat_at):
            continue
        owner = Owner(row.worker, row.attempts)
        if row.attempts < max_attempts:
            if _requeue(db, table, row.id, owner, f"re-queued: the worker {row.worker} died during attempt "
                                                  f"{row.attempts}", count_attempt=True):
                requeued.append(row.id)
        elif _finish(db, table, row.id, owner, "failed", "failed",
                     f"the worker {row.worker} died while running it, {row.attempts} of {max_attempts} "
                     "attempts used"):
            failed.append(row.id)
    db.commit()
    return requeued, failed
