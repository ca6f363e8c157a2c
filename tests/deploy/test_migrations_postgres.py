"""Alembic on PostgreSQL: upgrade, the models match the migrations, downgrade, upgrade again."""
import subprocess
import sys

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect

from app.core import migrate
from app.models import Base
from tests.app.conftest import REPO
from tests.app.test_migrations import TABLES, _tables, check_setup_round_trip, check_targets_round_trip


def test_upgrade_downgrade_upgrade_postgres(servers):
    url = servers.new_database()
    migrate.upgrade("head", url=url)
    assert _tables(url) == TABLES
    engine = create_engine(url)
    with engine.connect() as conn:
        assert conn.dialect.name == "postgresql"
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata)
        fks = inspect(conn).get_foreign_keys("sample")
    engine.dispose()
    assert diff == []
    assert fks[0]["name"] == "fk_sample_session_id_measurement_session"
    migrate.downgrade("base", url=url)
    assert _tables(url) == set()
    migrate.upgrade("head", url=url)
    assert _tables(url) == TABLES


def test_cli_db_upgrade_from_settings(servers, tmp_path):
    """``armcal db upgrade|downgrade`` with only ARMCAL_DATABASE_URL pointing at PostgreSQL."""
    url = servers.new_database()
    env = {"ARMCAL_DATABASE_URL": url, "ARMCAL_DATA_DIR": str(tmp_path)}

    def cli(*args):
        import os
        return subprocess.run([sys.executable, "-m", "app.cli", "db", *args], cwd=REPO,
                              env={**os.environ, **env}, capture_output=True, text=True, timeout=60)

    up = cli("upgrade")
    assert up.returncode == 0, up.stderr
    assert _tables(url) == TABLES
    assert cli("upgrade").returncode == 0          # at head: nothing to do
    down = cli("downgrade", "base")
    assert down.returncode == 0, down.stderr
    assert _tables(url) == set()
    assert not (tmp_path / "armcal.db").exists()   # nothing went to SQLite


def test_concurrent_upgrades_serialised(servers):
    """Several workers starting together on an empty database: one migrates, the others wait."""
    import os
    url = servers.new_database()
    env = {**os.environ, "ARMCAL_DATABASE_URL": url}
    procs = [subprocess.Popen([sys.executable, "-m", "app.cli", "db", "upgrade"], cwd=REPO, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(3)]
    results = [(p.wait(timeout=60), p.stderr.read()) for p in procs]
    assert all(rc == 0 for rc, _ in results), results
    assert _tables(url) == TABLES


def test_0006_keeps_every_sessions_setup_both_ways_postgres(servers):
    check_setup_round_trip(servers.new_database())


def test_0007_adds_the_sessions_targets_and_its_downgrade_says_what_goes_postgres(servers):
    check_targets_round_trip(servers.new_database())
