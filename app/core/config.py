"""Service settings from the environment (prefix ``ARMCAL_``) or a ``.env`` file."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """One place for every knob of the API and the worker.

    Attributes
    ----------
    data_dir : Path
        Where the SQLite database and the SQLite queue live.
    database_url : str
        Any SQLAlchemy URL; default ``sqlite:///<data_dir>/armcal.db`` (WAL on).
    queue : {'sqlite', 'redis'}
        Huey backend: ``SqliteHuey`` in ``<data_dir>/queue.db`` or ``RedisHuey`` at ``redis_url``.
    queue_name : str
        The Huey queue's name (its Redis keys); one per database when several share a Redis.
    workers : int
        Worker processes of ``armcal worker`` (and of ``armcal serve``).
    upload_max_bytes : int
        Largest accepted measurement file.
    api_token : str or None
        When set, every ``/api/v1`` call except ``/health`` and ``/login`` needs ``Authorization:
        Bearer <token>`` or the dashboard's session cookie (set by ``POST /login``).
    max_attempts : int
        Runs of a job whose worker died before it is failed.
    shutdown_seconds : float
        On SIGTERM a worker takes no new job and waits this long for its running jobs, then
        interrupts them (they are re-queued at the next worker start). Give a container a longer
        stop grace period than this.
    migrate_on_start : bool
        ``armcal serve`` and ``armcal worker`` apply migrations first; off when a separate step
        (``armcal db upgrade``, the compose ``migrate`` service) does it.
    alembic_config : Path or None
        ``alembic.ini`` (its ``migrations/`` beside it); default: the source checkout's, else the
        current directory's (the container image's ``/app``).
    heartbeat_seconds, stale_seconds : float
        A running job's heartbeat period; a job silent for ``stale_seconds`` counts as dead.
    sse_keepalive_seconds, sse_poll_seconds : float
        Keep-alive comment period and database poll period of the event stream.
    job_time_limit_seconds : float
        Longest run of one job (a request may ask for less); then the run is stopped and the job
        fails naming the limit.
    cancel_grace_seconds : float
        After a cancel (or the time limit) a run that does not stop on its own within this long
        is killed; with the 0.2 s poll a cancel takes effect within about 1 s for every method.
    request_max_bytes : int
        Largest JSON request body (an upload may be ``upload_max_bytes`` plus form fields).
    db_pool_size, db_max_overflow, db_pool_timeout : int, int, float
        Connection pool of the API: sized for the threadpool (40 requests at a time) plus
        headroom; a request that waits ``db_pool_timeout`` for a connection gets a 503.
    db_busy_seconds : float
        How long a request waits for a database lock (SQLite) before a 503 ``database: busy``.
    min_free_bytes : int
        Uploads and job submits are refused with 503 when the data directory's disk has less
        free space; ``/health`` reports it.
    allow_insecure : bool
        Allow ``armcal serve`` on a non-loopback address without ``api_token`` (``--insecure``).
    max_connections : int
        Open connections ``armcal serve`` keeps at most (lowered to fit the open files limit): at
        the cap a new client closes the one waiting longest for its request head; when all are
        busy it gets a 503.
    header_timeout_seconds, read_timeout_seconds : float
        A connection must send its request head within the first, and while it sends a body, some
        data every second; otherwise it is closed.
    integrity_check_seconds : float
        Period of the database check (``PRAGMA quick_check`` on SQLite) whose result ``/health``
        reports; after a database error it runs every 2 s until it passes, and writes are refused
        (503) meanwhile.
    plan_inline_max : int
        A plan with ``n * candidates`` up to this runs inside the request; a larger one runs as a
        plan job on a worker (time limit, cancelled when its request is abandoned).
    """

    model_config = SettingsConfigDict(env_prefix="ARMCAL_", env_file=".env", extra="ignore")

    data_dir: Path = Path("armcal-data")
    database_url: str = ""
    queue: Literal["sqlite", "redis"] = "sqlite"
    redis_url: str = "redis://localhost:6379/0"
    queue_name: str = "armcal"
    workers: int = 2
    upload_max_bytes: int = 10 * 1024 * 1024
    api_token: str | None = None
    max_attempts: int = 2
    shutdown_seconds: float = 600.0
    migrate_on_start: bool = True
    alembic_config: Path | None = None
    heartbeat_seconds: float = 2.0
    stale_seconds: float = 8.0
    sse_keepalive_seconds: float = 15.0
    sse_poll_seconds: float = 0.25
    job_time_limit_seconds: float = 3600.0
    cancel_grace_seconds: float = 0.8
    request_max_bytes: int = 1024 * 1024
    db_pool_size: int = 40
    db_max_overflow: int = 20
    db_pool_timeout: float = 5.0
    db_busy_seconds: float = 5.0
    min_free_bytes: int = 50 * 1024 * 1024
    allow_insecure: bool = False
    max_connections: int = 1000
    header_timeout_seconds: float = 10.0
    read_timeout_seconds: float = 30.0
    integrity_check_seconds: float = 300.0
    plan_inline_max: int = 5000

    @model_validator(mode="after")
    def _default_database(self) -> "Settings":
        if not self.database_url:
            self.database_url = f"sqlite:///{(self.data_dir / 'armcal.db').resolve()}"
        return self

    @property
    def worker_silent_seconds(self) -> float:
        """A worker (``armcal worker`` beats every second) silent this long is gone: 3 x ``stale_seconds``."""
        return 3 * self.stale_seconds

    @property
    def queue_file(self) -> Path:
        return (self.data_dir / "queue.db").resolve()


@lru_cache
def get_settings() -> Settings:
    """The process's settings; ``get_settings.cache_clear()`` after changing the environment."""
    settings = Settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    return settings
