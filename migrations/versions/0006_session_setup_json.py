"""The session's setup in one JSON column: ``measurement_session.setup`` replaces the columns
``anchor``, ``tool`` (mm, or null), ``fix_anchor``, ``fix_tool`` and ``fit_offset``, so a new
field of :class:`calib_core.runspec.Setup` needs no column and no migration.

Upgrade copies each row's five values into ``setup``; downgrade copies them back (a key the
row lacks takes the field's default) and reports, through :func:`would_lose`, the sessions
whose setup holds fields the five columns cannot keep (a later field at its default loses nothing).

Revision ID: 0006
Revises: 0005
"""
from dataclasses import fields

import sqlalchemy as sa
from alembic import op

from calib_core.runspec import Setup

revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None

DEFAULTS = {"anchor": None, "fix_anchor": False, "tool": None, "fix_tool": False, "fit_offset": True}
FLAGS = ("fix_anchor", "fix_tool", "fit_offset")
LATER_DEFAULTS = {f.name: f.default for f in fields(Setup) if f.name not in DEFAULTS}   # lost only when set


def _sessions(*names: str) -> sa.Table:
    types = {"id": sa.Integer(), "setup": sa.JSON(), "anchor": sa.JSON(), "tool": sa.JSON()}
    return sa.table("measurement_session", *(sa.column(n, types.get(n, sa.Boolean())) for n in names))


def _batch():
    """Alter the table (SQLite: a copy, which keeps the table's AUTOINCREMENT of 0002)."""
    return op.batch_alter_table('measurement_session', table_kwargs={"sqlite_autoincrement": True})


def upgrade() -> None:
    # plain ALTER TABLE (SQLite >= 3.35 too): the table keeps its place in the file; the server
    # default '{}' (every field's default) lets SQLite add the column NOT NULL
    op.add_column('measurement_session', sa.Column('setup', sa.JSON(), nullable=False, server_default='{}'))
    conn = op.get_bind()
    old = _sessions("id", *DEFAULTS)
    new = _sessions("id", "setup")
    for row in conn.execute(sa.select(old)).mappings().all():
        conn.execute(new.update().where(new.c.id == row["id"]).values(setup={k: row[k] for k in DEFAULTS}))
    for name in DEFAULTS:
        op.drop_column('measurement_session', name)


def would_lose(conn) -> list[str]:
    """The sessions whose setup has a field besides the five columns :func:`downgrade` restores,
    other than a later Setup field at its default."""
    setups = _sessions("setup")
    n = sum(any(key not in DEFAULTS and (key not in LATER_DEFAULTS or value != LATER_DEFAULTS[key])
                for key, value in setup.items()) for (setup,) in conn.execute(sa.select(setups.c.setup)))
    return [f"{n} sessions' setup fields besides {', '.join(DEFAULTS)} (measurement_session.setup)"] if n else []


def downgrade() -> None:
    with _batch() as batch_op:
        batch_op.add_column(sa.Column('anchor', sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column('tool', sa.JSON(), nullable=True))
        for name in FLAGS:
            batch_op.add_column(sa.Column(name, sa.Boolean(), nullable=True))
    conn = op.get_bind()
    old = _sessions("id", *DEFAULTS)
    new = _sessions("id", "setup")
    for row in conn.execute(sa.select(new)).mappings().all():
        conn.execute(old.update().where(old.c.id == row["id"])
                     .values({k: row["setup"].get(k, default) for k, default in DEFAULTS.items()}))
    with _batch() as batch_op:
        for name in FLAGS:
            batch_op.alter_column(name, existing_type=sa.Boolean(), nullable=False)
        batch_op.drop_column('setup')
