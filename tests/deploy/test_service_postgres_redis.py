"""The service's end-to-end tests (tests/app/test_jobs.py) a second time, on PostgreSQL + RedisHuey.

The test functions are imported, not copied: here the ``service`` fixture (tests/deploy/conftest.py)
is an API and two worker processes on a fresh PostgreSQL database and a Redis queue. Only the
health check differs (it names the queue).
"""
import httpx

from tests.app import test_jobs
from tests.app.test_jobs import lm_job  # noqa: F401  (the module's fixture)

globals().update({name: getattr(test_jobs, name) for name in dir(test_jobs)
                  if name.startswith("test_") and name != "test_health"})


def test_health(service):
    h = httpx.get(service.url + "/api/v1/health").json()
    assert h == {"status": "ok", "database": "ok", "storage": "ok", "queue": "redis", "version": h["version"],
                 "workers": "ok: 1 worker(s) with 2 process(es)"}


def test_rows_are_on_postgresql(service, lm_job):  # noqa: F811
    """The jobs really are in the PostgreSQL database the service was given."""
    from sqlalchemy import create_engine, text

    service.wait_job(lm_job["id"])
    url = service.env["ARMCAL_DATABASE_URL"]
    assert url.startswith("postgresql+psycopg://")
    engine = create_engine(url)
    with engine.connect() as conn:
        status = conn.execute(text("SELECT status FROM calibration_job WHERE id = :id"),
                              {"id": lm_job["id"]}).scalar_one()
        assert conn.dialect.name == "postgresql"
    engine.dispose()
    assert status == "succeeded"
