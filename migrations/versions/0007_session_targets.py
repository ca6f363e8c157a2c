"""The targets of a session: ``measurement_session.targets``, the names of the K targets
(reflectors) whose positions sit side by side in each sample's ``values`` (3 K numbers, mm), or
null for one unnamed target (and for cable and pose sessions).

Downgrade drops the column; :func:`would_lose` reports the sessions with several targets, whose
rows the older version cannot read.

Revision ID: 0007
Revises: 0006
"""
import sqlalchemy as sa
from alembic import op

revision = '0007'
down_revision = '0006'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column('measurement_session', sa.Column('targets', sa.JSON(), nullable=True))


def would_lose(conn) -> list[str]:
    """The sessions that name their targets (measurement_session.targets)."""
    sessions = sa.table("measurement_session", sa.column("targets", sa.JSON()))
    n = sum(targets is not None for (targets,) in conn.execute(sa.select(sessions.c.targets)))
    return [f"{n} sessions' target names (measurement_session.targets)"] if n else []


def downgrade() -> None:
    with op.batch_alter_table('measurement_session', table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        batch_op.drop_column('targets')
