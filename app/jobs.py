"""Running one job in a worker process, and finding jobs whose worker died.

The job row is the truth and :mod:`app.lifecycle` its only writer. :func:`execute` claims a
queued job; everything after the claim runs under ``try/finally``, so the job always reaches a
final state with its reason: a stored specification this version refuses, a failed fork, a
store error and a crashed run all end it ``failed`` naming the cause. The fit runs in a forked
child that the worker supervises (heartbeat, cancel, time limit) and kills when it must stop.
Only a killed worker leaves a job ``running``; :func:`recover` repairs that (every second while a
worker runs: the dead worker's pid is gone on this host, or its heartbeat is older than
``stale_seconds`` elsewhere).
"""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import logging
import os
import pickle
import select
import signal
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import select as sql_select
from sqlalchemy.exc import OperationalError

from . import lifecycle
from .core.config import get_settings
from .core.db import get_engine, session_factory
from .lifecycle import JobTable, Owner
from .models import utcnow
from .runs import KINDS, Work

log = logging.getLogger("armcal.jobs")

WORKER_ID = f"{socket.gethostname()}:{{pid}}"
Requeue = Callable[[str, int], None]          # hands (kind, id) to the queue


class JobStopped(Exception):
    """Cancelled by the user, the job (its session) was deleted or taken over, or its time limit passed."""


class TimeLimit(JobStopped):
    """The job ran longer than its time limit."""


class ForkFailed(Exception):
    """The run's child process could not be started (``fork`` failed: no memory, too many processes)."""


@dataclass(frozen=True)
class Outcome:
    """How a run ended: the final ``status``, its ``message`` and ``error``, the run's ``payload``."""

    status: str
    message: str
    error: str | None = None
    payload: dict | None = None


def worker_id() -> str:
    return WORKER_ID.format(pid=os.getpid())


def _is_busy(exc: OperationalError) -> bool:
    text = str(exc.orig).lower()
    return "locked" in text or "busy" in text


def _retrying(write, attempts: int = 4, pause: float = 0.5):
    """Run ``write()`` again while the database is busy (locked); re-raise after ``attempts``."""
    for attempt in range(attempts):
        try:
            return write()
        except OperationalError as exc:
            if attempt == attempts - 1 or not _is_busy(exc):
                raise
            log.warning("database busy, retrying a write (%d/%d): %s", attempt + 1, attempts, exc.orig)
            time.sleep(pause * (attempt + 1))


def _stop_for(verdict: str) -> JobStopped | None:
    return {"run": None, "cancel": JobStopped("cancelled"), "deleted": JobStopped("the job was deleted"),
            "lost": JobStopped("the job was taken over by another worker")}[verdict]


class ProgressWriter:
    """The run's ``progress(fraction, message)``: throttled progress events, cancel checks.

    Every method reports progress from its inner loops, so raising here stops it cooperatively:
    on cancel, on delete, when another worker owns the job now and past ``deadline``
    (monotonic). A write that finds the database busy is retried, and a progress event that
    still cannot be written is skipped, never the job.
    """

    def __init__(self, table: JobTable, job_id: int, owner: Owner, min_interval: float = 0.25,
                 deadline: float = float("inf"), limit_seconds: float | None = None):
        self.table, self.job_id, self.owner = table, job_id, owner
        self.min_interval = min_interval
        self.last_write = 0.0
        self.percent = 0.0
        self.deadline = deadline
        self.limit_seconds = limit_seconds
        self.last_check = 0.0

    def _past_deadline(self, now: float) -> None:
        if now > self.deadline:
            raise TimeLimit(f"stopped: the time limit of {self.limit_seconds:g} s was reached")

    def __call__(self, fraction: float, message: str) -> None:
        now = time.monotonic()
        self._past_deadline(now)
        self.percent = max(self.percent, 100.0 * fraction)
        if now - self.last_write < self.min_interval and fraction < 1.0:
            return
        self.last_write = now
        try:
            verdict = _retrying(lambda: self._write(message))
        except OperationalError as exc:
            log.warning("job %d: progress not written (database busy): %s", self.job_id, exc.orig)
            return
        stop = _stop_for(verdict)
        if stop is not None:
            raise stop

    def check(self) -> None:
        """The stop check of inner loops that report no progress (the fit reaches it through
        ``calib_core.methods.base.check_stop``): the deadline at once, the job's row at most
        every ``min_interval``."""
        now = time.monotonic()
        self._past_deadline(now)
        if now - self.last_check < self.min_interval:
            return
        self.last_check = now
        try:
            with session_factory()() as db:
                verdict = lifecycle.verdict(db, self.table, self.job_id, self.owner)
        except OperationalError:
            return
        stop = _stop_for(verdict)
        if stop is not None:
            raise stop

    def _write(self, message: str) -> str:
        with session_factory()() as db:
            return lifecycle.progress(db, self.table, self.job_id, self.owner, round(self.percent, 2), message)


def set_parent_death_signal(sig: int = signal.SIGKILL) -> None:
    """Linux: this process gets ``sig`` when the thread that forked it ends (with its process),
    so no run outlives its worker and no worker outlives ``armcal serve``."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(1, int(sig), 0, 0, 0)          # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _reason(exc: BaseException) -> str:
    """A failure's text for the job's ``error``: a ValueError's message, else ``Type: message``
    (the driver's error for a database one, without the SQL)."""
    exc = getattr(exc, "orig", None) or exc
    return (str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}") or type(exc).__name__


def _run_in_child(table: JobTable, job_id: int, owner: Owner, work: Work, write_fd: int) -> None:
    """The child's whole life: run, then send the :class:`Outcome` and exit."""
    try:
        get_engine().dispose(close=False)        # the parent's connections are not ours to use
        progress = ProgressWriter(table, job_id, owner, deadline=time.monotonic() + work.limit,
                                  limit_seconds=work.limit)
        outcome = Outcome("succeeded", "done", None, work.run(progress))
    except TimeLimit as exc:
        outcome = Outcome("failed", "failed", str(exc))
    except JobStopped as exc:
        outcome = Outcome("cancelled", str(exc))
    except ValueError as exc:        # the input cannot be run (a method's or the planner's refusal)
        outcome = Outcome("failed", work.refused_message, _reason(exc))
    except Exception as exc:  # noqa: BLE001 - any failure of the method ends the job with its reason
        outcome = Outcome("failed", "failed", _reason(exc))
    with os.fdopen(write_fd, "wb") as out:
        pickle.dump(outcome, out)


def _fork_run(table: JobTable, job_id: int, owner: Owner, work: Work) -> tuple[int, int]:
    """Start the run's child process; returns (pid, read end of its outcome pipe)."""
    read_fd, write_fd = os.pipe()
    try:
        pid = os.fork()
    except OSError as exc:
        os.close(read_fd)
        os.close(write_fd)
        raise ForkFailed(f"the run's process could not be started: {exc}") from exc
    if pid == 0:                                   # the child
        os.close(read_fd)
        code = 0
        try:
            set_parent_death_signal()
            # the parent decides what a stop means (finish, or kill and re-queue); the child dies
            # with it in any case (parent-death signal)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            _run_in_child(table, job_id, owner, work, write_fd)
        except BaseException:  # noqa: BLE001 - the child must never return into the worker's code
            code = 1
        finally:
            os._exit(code)
    os.close(write_fd)
    return pid, read_fd


def _supervise(table: JobTable, job_id: int, owner: Owner, pid: int, read_fd: int, limit: float) -> Outcome | None:
    """Wait for the child's outcome while beating the heartbeat and watching cancel and the limit.

    A child that does not stop within ``cancel_grace_seconds`` of a cancel (or of its time limit)
    is killed: every method stops within about 2 s whether or not its loops check in. When
    another worker owns the job now (this one was declared dead and the job re-queued), the
    child is killed at once and None returned: the new owner's run is the one that counts.
    """
    settings = get_settings()
    started = time.monotonic()
    chunks, stop, stop_at = [], None, None
    next_beat = next_poll = 0.0
    try:
        while True:
            ready, _, _ = select.select([read_fd], [], [], 0.1)
            if ready:
                chunk = os.read(read_fd, 1 << 20)
                if not chunk:
                    break
                chunks.append(chunk)
                continue
            now = time.monotonic()
            if stop is None and now >= next_poll:
                next_poll = now + 0.2
                beating = now >= next_beat
                with _interrupts_held():
                    state = _poll(table, job_id, owner, beat=beating)
                if beating:
                    next_beat = now + settings.heartbeat_seconds
                if state == "lost":
                    log.warning("job %d: another worker owns it now; this run (attempt %d) is stopped",
                                job_id, owner.attempt)
                    _kill(pid)
                    return None
                if state in ("deleted", "cancel"):
                    stop = Outcome("cancelled", "the job was deleted" if state == "deleted" else "cancelled")
                    stop_at = now + settings.cancel_grace_seconds
            if stop is None and now - started > limit + settings.cancel_grace_seconds:
                stop, stop_at = Outcome("failed", "failed", f"stopped: the time limit of {limit:g} s was reached"), now
            if stop is not None and now >= stop_at:
                _kill(pid)
                return stop
    finally:
        os.close(read_fd)
    _, status = os.waitpid(pid, 0)
    if chunks:
        return pickle.loads(b"".join(chunks))
    how = f"signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else f"exit code {os.WEXITSTATUS(status)}"
    return Outcome("failed", "failed", f"the run's process ended without a result ({how}; out of memory?)")


@contextlib.contextmanager
def _interrupts_held():
    """SIGINT waits until a database call is done: an interrupt (Ctrl-C, a timed-out graceful stop)
    then lands between calls, and re-queueing the job finds a clean connection."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _poll(table: JobTable, job_id: int, owner: Owner, beat: bool) -> str:
    """:func:`lifecycle.verdict`, with ``beat`` also the heartbeat (owner only); a database
    that stays busy reads as 'run' (the next poll tries again)."""
    def poll():
        with session_factory()() as db:
            return (lifecycle.beat if beat else lifecycle.verdict)(db, table, job_id, owner)
    try:
        return _retrying(poll, attempts=2)
    except OperationalError:
        return "run"


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass


def execute(kind: str, job_id: int, requeue: Requeue) -> None:
    """Run a job of ``kind`` (``'calibration'`` or ``'plan'``) to a final state: the task body.

    ``requeue(kind, id)`` hands a job back to the queue (a run cut short by a worker stop).
    """
    table, prepare = KINDS[kind].table, KINDS[kind].prepare
    with session_factory()() as db:
        owner = lifecycle.claim(db, table, job_id, worker_id())
    if owner is None:
        return
    outcome, store = None, None
    try:
        with session_factory()() as db:
            work = prepare(db, job_id)
        store = work.store
        pid, read_fd = _fork_run(table, job_id, owner, work)
        try:
            outcome = _supervise(table, job_id, owner, pid, read_fd, work.limit)
        except BaseException:
            _kill(pid)
            raise
    except ForkFailed as exc:
        log.error("job %s %d: %s", kind, job_id, exc)
        outcome = Outcome("failed", "failed", str(exc))
    except Exception as exc:  # noqa: BLE001 - e.g. a SpecError: the job ends failed with the text
        log.warning("job %s %d: failed before its run: %s", kind, job_id, _reason(exc))
        outcome = Outcome("failed", "failed", _reason(exc))
    except BaseException:       # the worker is stopping now (SIGINT, or a graceful stop timed out)
        with _interrupts_held():
            _requeue_interrupted(table, kind, job_id, owner, requeue)
        raise
    finally:
        if outcome is not None:
            _store(table, job_id, owner, outcome, store)


def _store(table: JobTable, job_id: int, owner: Owner, outcome: Outcome, store) -> None:
    """End the job with ``outcome`` (its payload stored in the same transaction). When storing
    fails for another reason than a busy database, the job fails naming that reason; when not
    even that can be written, this worker process exits, so that recovery re-queues the job."""
    def write(o: Outcome, keep: bool):
        keep_payload = (lambda db: store(db, o.payload)) if keep and o.payload is not None else None
        with session_factory()() as db:
            return lifecycle.finish(db, table, job_id, owner, o.status, o.message, o.error, store=keep_payload)
    try:
        if not _retrying(lambda: write(outcome, True)):
            log.warning("job %d: its outcome (%s) is not stored: the job is no longer this worker's "
                        "(attempt %d)", job_id, outcome.status, owner.attempt)
        return
    except Exception as exc:  # noqa: BLE001 - the job must still end
        log.exception("job %d: its outcome (%s) could not be stored", job_id, outcome.status)
        failure = Outcome("failed", "failed", f"the outcome could not be stored: {_reason(exc)}")
    for attempt in range(10):
        try:
            write(failure, False)
            return
        except Exception as exc:  # noqa: BLE001 - retried, then the process exits
            log.warning("job %d: its failure could not be stored (%d/10): %s", job_id, attempt + 1, exc)
            time.sleep(1.0 + attempt)
    log.error("job %d: nothing can be stored; this worker process exits so that the job is recovered", job_id)
    os._exit(75)


def _requeue_interrupted(table: JobTable, kind: str, job_id: int, owner: Owner, requeue: Requeue) -> None:
    """A run cut short by a worker stop is not a failure: queue it again, the attempt not counted."""
    message = f"re-queued: the worker {owner.worker} stopped during attempt {owner.attempt}"
    with session_factory()() as db:
        if lifecycle.requeue(db, table, job_id, owner, message, count_attempt=False):
            requeue(kind, job_id)


def _pid_alive(pid: int) -> bool:
    """True for a running process; a zombie (killed, not reaped by its new parent) is dead."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = open(f"/proc/{pid}/stat").read()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[0] not in ("Z", "X")


def worker_is_dead(worker: str | None, heartbeat_at: datetime | None, stale_after: timedelta) -> bool:
    """The worker is a gone process on this host, or its heartbeat is older than ``stale_after``."""
    host, _, pid = (worker or ":").rpartition(":")
    if host == socket.gethostname() and pid.isdigit():
        return int(pid) == os.getpid() or not _pid_alive(int(pid))
    return heartbeat_at is None or utcnow() - heartbeat_at > stale_after


def requeue_waiting(enqueue: Requeue) -> list[tuple[str, int]]:
    """Hand every 'queued' job to the queue again (at worker start).

    The job table is the truth: a queued job whose message was lost (a worker stopped between
    taking the message and claiming the job, a deleted queue file, a flushed Redis) runs anyway.
    A job that still has its message gets a second one, which is harmless: the claim is
    conditional, the extra message finds the job taken and does nothing.
    """
    waiting = []
    with session_factory()() as db:
        for kind, k in KINDS.items():
            waiting += [(kind, i) for i in db.scalars(sql_select(k.table.id).where(k.table.status == "queued")
                                                      .order_by(k.table.id))]
    for kind, job_id in waiting:
        enqueue(kind, job_id)
    return waiting


def recover(enqueue: Requeue) -> list[tuple[str, int]]:
    """Re-queue (while attempts remain) or fail every 'running' job whose worker died; returns
    the re-queued (kind, id) pairs, each handed to ``enqueue``."""
    settings = get_settings()
    stale = timedelta(seconds=settings.stale_seconds)
    requeued = []
    for kind, k in KINDS.items():
        with session_factory()() as db:
            ids, _ = lifecycle.recover(db, k.table, lambda w, beat: worker_is_dead(w, beat, stale),
                                       settings.max_attempts)
        requeued += [(kind, i) for i in ids]
    for kind, job_id in requeued:
        enqueue(kind, job_id)
    return requeued
