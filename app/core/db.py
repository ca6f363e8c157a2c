"""Engine and sessions; SQLite gets WAL, a busy timeout, foreign keys and the ghost-WAL checks of
:mod:`app.core.integrity`."""
from __future__ import annotations

import os
from collections.abc import Iterator
from functools import lru_cache

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.exc import DisconnectionError
from sqlalchemy.orm import Session, sessionmaker

from .config import get_settings
from .integrity import GUARD, StorageFault, file_identity, rescue_ghost


def make_engine(url: str, busy_seconds: float = 30.0, pool_size: int = 40, max_overflow: int = 20,
                pool_timeout: float = 5.0) -> Engine:
    """An engine whose pool fits the API's threadpool (40) plus streams' short polls; a request
    that cannot get a connection within ``pool_timeout`` raises (and gets a 503), not a hang."""
    pool = {"pool_size": pool_size, "max_overflow": max_overflow, "pool_timeout": pool_timeout}
    if not url.startswith("sqlite"):
        return create_engine(url, pool_pre_ping=True, **pool)
    engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": busy_seconds}, **pool)
    busy_ms = int(busy_seconds * 1000)
    path = engine.url.database

    @event.listens_for(engine, "connect")
    def _pragmas(dbapi_connection, record):
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA busy_timeout={busy_ms}")
        cursor.execute("SELECT count(*) FROM sqlite_master").fetchone()      # opens the -wal and -shm
        cursor.close()
        record.info["files"] = file_identity(path)

    @event.listens_for(engine, "checkout")
    def _not_a_ghost(dbapi_connection, record, _proxy):
        """A connection whose -wal or -shm was deleted or replaced is never used (app.core.integrity)."""
        now = file_identity(path)
        if record.info.get("files") != now:
            outcome = rescue_ghost(dbapi_connection, path)
            GUARD.files_changed(path, record.info.get("files"), now, outcome)
            raise DisconnectionError(f"the database's files changed under this connection: {outcome}")

    @event.listens_for(engine, "commit")
    def _commit_to_the_files_on_disk(conn):
        if conn.info.get("files") != file_identity(path):
            raise StorageFault("database: its -wal or -shm file was deleted or replaced during this "
                               "transaction; nothing was written, retry")
        if GUARD.enforcing and GUARD.fault is not None:
            raise StorageFault(GUARD.refusal())

    return engine


@lru_cache
def get_engine() -> Engine:
    """The process's engine. The API waits ``db_busy_seconds`` for a lock (then 503); a worker
    (``ARMCAL_ROLE=worker``) waits 30 s, since its writes retry rather than answer a user."""
    s = get_settings()
    busy = 30.0 if os.environ.get("ARMCAL_ROLE") == "worker" else s.db_busy_seconds
    return make_engine(s.database_url, busy, s.db_pool_size, s.db_max_overflow, s.db_pool_timeout)


@lru_cache
def session_factory() -> sessionmaker[Session]:
    return sessionmaker(get_engine(), expire_on_commit=False)


def get_db() -> Iterator[Session]:
    with session_factory()() as session:
        yield session
