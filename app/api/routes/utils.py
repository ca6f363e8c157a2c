"""Health of the API, its database (lock probe, integrity), storage and workers."""
from __future__ import annotations

import socket
import sqlite3
import time
from datetime import timedelta
from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from sqlalchemy import text
from sqlalchemy.exc import DatabaseError

from ... import crud, supervisor
from ...schemas import Health
from ...core.db import session_factory
from ...core.integrity import GUARD
from ...core.storage import storage_status
from ...errors import database_problem
from ..deps import SettingsDep

router = APIRouter(tags=["health"])


def _version() -> str:
    try:
        return version("armcal")
    except PackageNotFoundError:
        return "unknown"


def _database_status(settings) -> str:
    """'ok', 'busy: ...' (a writer holds the lock past a short wait) or 'error: ...'.

    On SQLite a write lock is tried (``BEGIN IMMEDIATE``, then rolled back; nothing is written)
    with a 1 s timeout on its own connection, so /health answers quickly and says "busy" while
    uploads would wait for the lock."""
    try:
        if settings.database_url.startswith("sqlite"):
            path = settings.database_url.split("///", 1)[1]
            con = sqlite3.connect(path, timeout=1.0, isolation_level=None)
            try:
                con.execute("BEGIN IMMEDIATE")
                con.execute("ROLLBACK")
            finally:
                con.close()
        else:
            with session_factory()() as db:
                db.execute(text("SELECT 1"))
        return "ok"
    except sqlite3.OperationalError as exc:
        return f"busy: {exc}" if "locked" in str(exc) or "busy" in str(exc) else f"error: {exc}"
    except Exception as exc:  # noqa: BLE001 - reported, not raised
        return f"error: {database_problem(exc) or exc}"


_last_probe: list = [0.0, "ok"]          # (monotonic time, status): one lock probe per second at most


def _database_status_cached(settings) -> str:
    now = time.monotonic()
    if now - _last_probe[0] >= 1.0:
        _last_probe[:] = [now, _database_status(settings)]
    return _last_probe[1]


def _workers_status(settings) -> tuple[bool, str]:
    """(healthy, text): the worker ``armcal serve`` supervises (healthy unless it is down, or silent
    for ``worker_silent_seconds`` after its first minute), else the workers beating now
    (informational: an API without its own worker is healthy without one)."""
    silent = settings.worker_silent_seconds
    with session_factory()() as db:
        live = crud.live_workers(db, within=timedelta(seconds=silent))
    beating = {w.id for w in live}
    supervised = supervisor.status()
    if supervised is not None:
        healthy, text = supervised
        me = f"{socket.gethostname()}:{supervisor.current_pid()}"
        if healthy and me not in beating:
            if supervisor.uptime() > 60:
                return False, f"stalled: {text}, but no heartbeat for {silent:g} s"
            return True, f"starting: {text}"
        return healthy, ("ok: " if healthy else "down: ") + text
    if not live:
        return True, f"none: no worker has reported within {silent:g} s"
    return True, f"ok: {len(live)} worker(s) with {sum(w.processes for w in live)} process(es)"


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(settings: SettingsDep):
    """``ok`` (200) or ``error`` (503) with the database's state (``ok``, ``busy: ...``, ``error:
    ...``: the lock probe, and the scheduled integrity check, whose failure or a database error
    refuses writes), the storage's (``ok`` or ``full: ...`` below ``ARMCAL_MIN_FREE_BYTES``) and
    the workers' (under ``armcal serve``: its worker, restarted when it dies)."""
    database = _database_status_cached(settings)
    if database.startswith("error"):
        GUARD.report(database.removeprefix("error: "))
    integrity = GUARD.status()
    if database == "ok" and integrity != "ok":
        database = integrity
    storage = storage_status(settings)
    try:
        workers_ok, workers = _workers_status(settings)
    except Exception as exc:  # noqa: BLE001 - reported, not raised
        problem = database_problem(exc)
        if problem is None and isinstance(exc, DatabaseError):      # damaged, not busy: a fault
            GUARD.report(f"{type(exc.orig).__name__}: {exc.orig}")
            database = GUARD.status()
        workers_ok, workers = False, f"unknown: {problem or str(getattr(exc, 'orig', exc))[:200]}"
    healthy = database == "ok" and storage == "ok" and workers_ok
    body = Health(status="ok" if healthy else "error", database=database, storage=storage, workers=workers,
                  queue=settings.queue, version=_version())
    return JSONResponse(body.model_dump(), status_code=200 if healthy else 503)
