"""The Huey queue: it carries only ``(kind, id)`` of jobs; the job tables are the truth.

``SqliteHuey`` in the data directory by default, ``RedisHuey`` with ``ARMCAL_QUEUE=redis``.
Nothing is built at import: :func:`get_queue` builds the process's queue on first use (the API's
``QueueDep``, the worker, the demo), so importing the app opens no queue file or Redis
connection, and the job code receives ``enqueue`` as an argument instead of importing it.
"""
from __future__ import annotations

import logging
from functools import lru_cache

from huey import Huey, RedisHuey, SqliteHuey

from calib_core.methods import algorithm_keys, calibrator_class

from . import jobs
from .core.config import Settings, get_settings

log = logging.getLogger("armcal.queue")


def make_huey(settings: Settings) -> Huey:
    if settings.queue == "redis":
        return RedisHuey(settings.queue_name, url=settings.redis_url, results=False, utc=True)
    # no fsync per message: a submit would wait for the disk (0.9 s median under load); a message
    # lost in an OS crash is harmless, the job row stays 'queued' and a worker start re-sends it
    return SqliteHuey(settings.queue_name, filename=str(settings.queue_file), results=False, utc=True,
                      fsync=False)


def _import_methods() -> None:
    """Each worker process imports the methods when it starts, not between a job's claim and its
    run (seconds on a busy host, during which a cancel would wait)."""
    for key in algorithm_keys():
        try:
            calibrator_class(key)
        except ImportError as exc:
            log.warning("method %s cannot be imported: %s", key, exc)


class JobQueue:
    """One Huey with the one task, ``run_job(kind, id)``, which runs :func:`app.jobs.execute`."""

    def __init__(self, huey: Huey):
        self.huey = huey

        def run_job(kind: str, job_id: int) -> None:
            jobs.execute(kind, job_id, self.enqueue)

        run_job.__module__ = __name__
        self._task = huey.task(name="run_job")(run_job)
        huey.on_startup()(_import_methods)

    def enqueue(self, kind: str, job_id: int) -> None:
        """Hand a job to the workers (its row must be 'queued'; a duplicate does nothing)."""
        self._task(kind, job_id)


@lru_cache
def get_queue() -> JobQueue:
    """The process's queue, built on first use from the settings."""
    return JobQueue(make_huey(get_settings()))
