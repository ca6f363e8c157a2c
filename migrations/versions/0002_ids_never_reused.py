"""Ids of robots, sessions and jobs are never reused after a delete (SQLite AUTOINCREMENT).

Without it SQLite hands the id of a deleted last row to the next insert, so a shared link
``/sessions/7`` could open another session. PostgreSQL sequences never reuse ids: no change there.

Revision ID: 0002
Revises: 0001
"""
from alembic import op

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None

TABLES = ("robot", "measurement_session", "calibration_job")


def _recreate(autoincrement: bool) -> None:
    if op.get_bind().dialect.name != "sqlite":
        return
    for table in TABLES:
        # batch mode copies the rows into a new table; env.py turns foreign keys off meanwhile
        with op.batch_alter_table(table, recreate="always", table_kwargs={"sqlite_autoincrement": autoincrement}):
            pass


def would_lose(conn) -> list[str]:
    """Nothing: the downgrade copies every row (only ids of deleted rows may be reused again)."""
    return []


def upgrade() -> None:
    _recreate(True)


def downgrade() -> None:
    _recreate(False)
