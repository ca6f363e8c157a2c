"""``armcal worker``: the Huey consumer with process workers (the fits are CPU-bound), a recovery
pass every second and this worker's heartbeat in the ``worker`` table (``/health`` reads it)."""
from __future__ import annotations

import logging
import os
import signal
import threading
import time

from . import crud, jobs
from .core.config import get_settings
from .core.db import get_engine, session_factory
from .queue import JobQueue

log = logging.getLogger("armcal.worker")


def _recover_often(queue: JobQueue, processes: int, stop: threading.Event, period: float = 1.0) -> None:
    """Every ``period`` s: this worker's heartbeat, then recovery: a dead worker's job is
    re-queued within ``stale_seconds`` (another host) or about a second (this host: its pid is gone)."""
    me = jobs.worker_id()
    while not stop.wait(period):
        try:
            with session_factory()() as db:
                crud.record_worker_beat(db, worker=me, processes=processes)
            jobs.recover(queue.enqueue)
        except Exception as exc:  # noqa: BLE001 - a busy database now is retried next period
            log.warning("recovery pass failed: %s", exc)
    try:
        with session_factory()() as db:
            crud.remove_worker(db, worker=me)
    except Exception as exc:  # noqa: BLE001 - its heartbeat goes stale instead
        log.warning("the worker's row could not be removed: %s", exc)


def run_worker(workers: int, queue: JobQueue) -> None:
    """Recover jobs left running by a dead worker, re-send queued ones, then consume until stopped.

    SIGTERM (``docker stop``, systemd, Kubernetes) is the graceful stop: no new job is taken and
    running jobs may finish for ``shutdown_seconds``, then they are interrupted (and re-queued
    by the next worker's recovery). SIGINT interrupts at once.
    """
    requeued = jobs.recover(queue.enqueue)
    if requeued:
        log.warning("re-queued jobs left running by a dead worker: %s", requeued)
    waiting = jobs.requeue_waiting(queue.enqueue)
    if waiting:
        log.info("handed %d queued job(s) to the queue again (duplicates are skipped)", len(waiting))
    get_engine().dispose()          # the forked worker processes open their own connections
    # every process forked from here on (workers, scheduler, runs) dies with its parent, even
    # when the consumer is killed with SIGKILL: no orphan keeps computing or holding a job
    os.register_at_fork(after_in_child=lambda: jobs.set_parent_death_signal(signal.SIGKILL))
    consumer = queue.huey.create_consumer(workers=workers, worker_type="process", initial_delay=0.05,
                                          backoff=1.1, max_delay=0.25, check_worker_health=True,
                                          graceful_signal="TERM",
                                          shutdown_timeout=get_settings().shutdown_seconds)
    stop = threading.Event()
    recovery = threading.Thread(target=_recover_often, args=(queue, workers, stop), daemon=True, name="recover")
    # started after the consumer forked its workers (in consumer.start): a thread is not forked
    original_start = consumer.start

    def start_then_recover():
        original_start()
        recovery.start()

    consumer.start = start_then_recover
    try:
        consumer.run()
    finally:
        stop.set()
        _stop_stragglers([proc for _, proc in consumer.worker_threads])
        if recovery.is_alive():
            recovery.join(timeout=5)


STRAGGLER_SECONDS = 2.0     # a worker process still running when the consumer stops: SIGINT, then SIGKILL


def _stop_stragglers(procs: list, grace: float = STRAGGLER_SECONDS) -> None:
    """Interrupt the worker processes still alive when the consumer has stopped (its own interrupt
    can be lost: a worker it restarted at that moment had no handler yet), then kill those that do
    not end within ``grace`` s, so the consumer's exit never waits for a run to finish. A killed
    run's job stays 'running' by a dead process, which the next worker's recovery re-queues."""
    alive = [p for p in procs if p.is_alive()]
    for proc in alive:
        try:
            os.kill(proc.pid, signal.SIGINT)
        except OSError:
            pass
    deadline = time.monotonic() + grace
    for proc in alive:
        proc.join(max(deadline - time.monotonic(), 0))
    for proc in alive:
        if proc.is_alive():
            log.warning("worker process %d did not stop on an interrupt; killed", proc.pid)
            proc.kill()
            proc.join(1)
