"""Alembic owns the schema: upgrade, downgrade, and the models match the migrations."""
import subprocess
import sys

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect

from app.core import migrate
from app.models import Base

from .conftest import REPO

TABLES = {"robot", "measurement_session", "sample", "calibration_job", "job_event", "calibration_result"}


def _tables(url):
    engine = create_engine(url)
    try:
        return set(inspect(engine).get_table_names()) - {"alembic_version"}
    finally:
        engine.dispose()


def test_upgrade_downgrade_upgrade(tmp_path):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    migrate.upgrade("head", url=url)
    assert _tables(url) == TABLES
    engine = create_engine(url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata)
    engine.dispose()
    assert diff == []
    migrate.downgrade("base", url=url)
    assert _tables(url) == set()
    migrate.upgrade("head", url=url)
    assert _tables(url) == TABLES


def test_named_constraints(tmp_path):
    url = f"sqlite:///{tmp_path / 'n.db'}"
    migrate.upgrade("head", url=url)
    engine = create_engine(url)
    fks = inspect(engine).get_foreign_keys("sample")
    engine.dispose()
    assert fks[0]["name"] == "fk_sample_session_id_measurement_session"


def test_cli_db_upgrade_and_downgrade(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "app.cli", "db", *args, "--data-dir", str(tmp_path)],
                              cwd=REPO, capture_output=True, text=True, timeout=60)

    assert cli("upgrade").returncode == 0
    url = f"sqlite:///{tmp_path / 'armcal.db'}"
    assert _tables(url) == TABLES
    assert cli("downgrade", "base").returncode == 0
    assert _tables(url) == set()
