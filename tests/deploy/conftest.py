"""PostgreSQL + Redis for the deployment tests: a fresh database per test session, dropped after.

The servers come from ``ARMCAL_TEST_POSTGRES_URL`` (a role that may create databases) and
``ARMCAL_TEST_REDIS_URL``; ``eval "$(bash .ci/services)"`` starts both on 127.0.0.1 and prints
them. Without them these tests skip, unless ``ARMCAL_REQUIRE_SERVICES=1`` (CI): then they fail.
"""
from __future__ import annotations

import os
import time
import uuid
from dataclasses import dataclass, field

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.exc import DBAPIError
from sqlalchemy.engine import make_url

from tests.app.conftest import Service, paper, paper_csv, paper_session, setup_fields  # noqa: F401

POSTGRES_ENV, REDIS_ENV = "ARMCAL_TEST_POSTGRES_URL", "ARMCAL_TEST_REDIS_URL"


def _drop_database(conn, name: str, seconds: float = 15.0) -> None:
    """DROP DATABASE ... WITH (FORCE). Right after a test's writes an autovacuum worker (a
    superuser process this role may not terminate) can still be in the database: retry."""
    deadline = time.monotonic() + seconds
    while True:
        try:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
            return
        except DBAPIError as exc:
            if "pg_signal_backend" not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(0.2)


@dataclass
class Servers:
    """The servers, and the databases and queue names made for this test session."""

    postgres_url: str
    redis_url: str
    tag: str = field(default_factory=lambda: uuid.uuid4().hex[:8])
    databases: list[str] = field(default_factory=list)
    queues: list[str] = field(default_factory=list)

    def _admin(self):
        return create_engine(make_url(self.postgres_url), isolation_level="AUTOCOMMIT")

    def new_database(self) -> str:
        """A new empty database on the server; its URL."""
        name = f"armcal_test_{self.tag}_{len(self.databases)}"
        engine = self._admin()
        with engine.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        engine.dispose()
        self.databases.append(name)
        return make_url(self.postgres_url).set(database=name).render_as_string(hide_password=False)

    def new_queue(self) -> str:
        """A Huey queue name no other test (or run) uses (letters and digits: Huey drops the rest)."""
        name = f"armcaltest{self.tag}q{len(self.queues)}"
        self.queues.append(name)
        return name

    def service(self, tmp_path, **settings) -> Service:
        """``Service`` (tests/app) on a new database and a new Redis queue."""
        return Service(tmp_path, database_url=self.new_database(), queue="redis",
                       redis_url=self.redis_url, queue_name=self.new_queue(), **settings)

    def cleanup(self) -> None:
        engine = self._admin()
        with engine.connect() as conn:
            for name in self.databases:
                _drop_database(conn, name)
        engine.dispose()
        import redis
        client = redis.Redis.from_url(self.redis_url)
        for name in self.queues:
            for key in client.scan_iter(match=f"huey.*.{name}"):
                client.delete(key)
        client.close()


def _require_services() -> tuple[str, str]:
    postgres_url, redis_url = os.environ.get(POSTGRES_ENV), os.environ.get(REDIS_ENV)
    if postgres_url and redis_url:
        return postgres_url, redis_url
    reason = (f"{POSTGRES_ENV} and {REDIS_ENV} are not set: start the servers with "
              f"'eval \"$(bash .ci/services)\"'")
    if os.environ.get("ARMCAL_REQUIRE_SERVICES") == "1":
        pytest.fail(f"ARMCAL_REQUIRE_SERVICES=1 but {reason}", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def servers():
    postgres_url, redis_url = _require_services()
    required = os.environ.get("ARMCAL_REQUIRE_SERVICES") == "1"
    for module, package in (("psycopg", "psycopg[binary]"), ("redis", "redis")):
        try:
            __import__(module)
        except ImportError:
            (pytest.fail if required else pytest.skip)(f"{module} is not installed (pip install '{package}')")
    s = Servers(postgres_url, redis_url)
    try:
        engine = s._admin()
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        engine.dispose()
        import redis
        redis.Redis.from_url(redis_url).ping()
    except Exception as exc:  # noqa: BLE001 - the reason is the point
        if os.environ.get("ARMCAL_REQUIRE_SERVICES") == "1":
            pytest.fail(f"the servers do not answer: {exc}", pytrace=False)
        pytest.skip(f"the servers do not answer: {exc}")
    yield s
    s.cleanup()


@pytest.fixture(scope="session")
def service(servers, tmp_path_factory):
    """The tests/app ``service`` fixture, on PostgreSQL + RedisHuey (two worker processes)."""
    svc = servers.service(tmp_path_factory.mktemp("pg-service"), upload_max_bytes=200_000)
    svc.start_worker(workers=2)
    yield svc
    svc.stop()
