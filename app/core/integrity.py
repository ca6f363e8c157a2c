"""Storage you can trust: a database error stops writes until a check passes; a WAL deleted
under the running server is noticed before a write is acknowledged into it.

SQLite in WAL mode keeps its ``-wal`` and ``-shm`` files open. If they are deleted (or replaced)
while the server runs, the open connections keep writing into the deleted file: every write
still "succeeds", and is gone at the next start. So each connection remembers the identity
(inode) of the database's three files when it opens, and compares it with the files on disk
when it is checked out of the pool and before each commit. A connection whose files changed is
a *ghost*: the first one found copies its committed pages into the database file while the new
WAL is still empty (``PRAGMA wal_checkpoint(TRUNCATE)``; nothing acknowledged is lost), the pool
replaces it, and the fault is reported. A commit on a ghost raises :class:`StorageFault`.

In the API process (``Integrity.enforcing``) a reported fault refuses every write with a 503
until :meth:`Integrity.check` passes: a fresh connection reads, ``PRAGMA quick_check`` says ok and
the schema is there. The check also runs every ``integrity_check_seconds``, so ``/health``
reports a corrupt file without a request having to fail first.
"""
from __future__ import annotations

import logging
import os
import sqlite3
import threading
import time
from datetime import datetime, timezone

log = logging.getLogger("armcal.integrity")

WAL_HEADER = 32              # bytes: a WAL file shorter than this holds no frame


class StorageFault(Exception):
    """Nothing was written: the database is suspect; ``str`` is the ``detail``."""


def file_identity(path: str) -> tuple:
    """(inode of the database, its -wal, its -shm); None for a file that is not there."""
    out = []
    for name in (path, f"{path}-wal", f"{path}-shm"):
        try:
            st = os.stat(name)
            out.append((st.st_dev, st.st_ino))
        except FileNotFoundError:
            out.append(None)
    return tuple(out)


def rescue_ghost(dbapi_connection: sqlite3.Connection, path: str) -> str:
    """Copy what a ghost connection's deleted WAL holds into the database file, if no connection
    has written a new WAL yet (then the deleted one is the only copy of those commits)."""
    try:
        size = os.path.getsize(f"{path}-wal")
    except FileNotFoundError:
        size = 0
    if size >= WAL_HEADER:
        return "the WAL on disk has been written since; the deleted one is not copied back"
    try:
        busy, _, _ = dbapi_connection.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
    except sqlite3.Error as exc:
        return f"its commits could not be copied into the database file ({exc})"
    return ("its committed pages were copied into the database file" if not busy
            else "a reader kept its commits from being copied completely")


class Integrity:
    """This process's view of the database: a fault (reason and time) and the last check."""

    def __init__(self):
        self.fault: str | None = None
        self.fault_at: datetime | None = None
        self.last_check: tuple[float, str] | None = None
        self.enforcing = False
        self._seen: set = set()
        self._lock = threading.Lock()
        self._wake = threading.Event()

    def report(self, reason: str) -> None:
        with self._lock:
            if self.fault is None:
                log.error("database fault: %s; writes are refused until an integrity check passes", reason)
                self.fault, self.fault_at = reason, datetime.now(timezone.utc)
        self._wake.set()

    def files_changed(self, path: str, old: tuple, new: tuple, outcome: str) -> None:
        """A ghost connection was found (reported once per change of the files)."""
        if (old, new) in self._seen:
            return
        self._seen.add((old, new))
        self.report(f"the database's files ({path}, -wal, -shm) were deleted or replaced while open; {outcome}")

    def refusal(self) -> str | None:
        """The 503 ``detail`` for a write while a fault stands, else None."""
        fault = self.fault
        if fault is None:
            return None
        return (f"database: writes are refused since {self.fault_at:%H:%M:%S} UTC: {fault}; they resume once an "
                "integrity check passes (every 2 s); nothing was written")

    def status(self) -> str:
        """``ok``, or the fault and the last failed check, for ``/health``."""
        problems = [] if self.fault is None else [f"{self.fault} (writes refused until an integrity check passes)"]
        if self.last_check is not None and self.last_check[1] not in ("ok", self.fault):
            problems.append(f"integrity check: {self.last_check[1]}")
        return "error: " + "; ".join(problems) if problems else "ok"

    def check(self, url: str, check_query) -> str:
        """Run the check; ``'ok'`` clears the fault. ``check_query`` is used for other databases."""
        result = sqlite_check(url.split("///", 1)[1]) if url.startswith("sqlite") else check_query()
        with self._lock:
            self.last_check = (time.monotonic(), result)
            if result == "ok" and self.fault is not None:
                log.warning("database check passed: writes are accepted again (the fault was: %s)", self.fault)
                self.fault = self.fault_at = None
        if result != "ok":
            self.report(result)
        return result

    def run_checks(self, url: str, check_query, period: float, stop: threading.Event) -> None:
        """Check now, then every ``period`` s, and every 2 s while a fault stands (a thread's body)."""
        while not stop.is_set():
            try:
                self.check(url, check_query)
            except Exception as exc:  # noqa: BLE001 - reported
                self.report(f"the integrity check failed: {exc}")
            self._wake.clear()
            self._wake.wait(2.0 if self.fault is not None else period)


def sqlite_check(path: str) -> str:
    """``'ok'``, or what is wrong: a fresh connection reads the schema version and ``PRAGMA
    quick_check`` (O(size of the file): run on a schedule, not per request) finds no damage."""
    try:
        con = sqlite3.connect(f"file:{path}?mode=rw", uri=True, timeout=5.0)
    except sqlite3.Error as exc:
        return f"the database file cannot be opened: {exc}"
    try:
        problems = [row[0] for row in con.execute("PRAGMA quick_check(5)")]
        if problems != ["ok"]:
            return f"corrupt: quick_check found {'; '.join(problems)}"
        if con.execute("SELECT count(*) FROM sqlite_master WHERE name = 'alembic_version'").fetchone()[0] != 1:
            return "the database has no schema (alembic_version is missing): was the file replaced?"
        return "ok"
    except sqlite3.OperationalError as exc:
        if "locked" in str(exc) or "busy" in str(exc):
            return "ok"                     # no evidence of damage; the lock probe reports busy
        return f"unreadable: {exc}"
    except sqlite3.DatabaseError as exc:
        return f"corrupt: {exc}"
    finally:
        con.close()


GUARD = Integrity()
