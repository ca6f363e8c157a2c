"""Each job stores its validated run specification and its time limit.

``calibration_job.spec`` is the :class:`calib_core.runspec.RunSpec` the job runs (setup copied
from its session at submit, split, method and checked options); ``time_limit_seconds`` the
longest it may run. ``measurement_session.n_test`` / ``n_parameters`` (test rows of the file's
split, parameters its setup identifies) let a submit refuse a split that leaves too few training
rows. Rows from before keep a null spec and run from their columns as before; sessions with a
split column get ``n_test`` counted from their samples.

Revision ID: 0003
Revises: 0002
"""
import sqlalchemy as sa
from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("calibration_job") as batch:
        batch.add_column(sa.Column("spec", sa.JSON(), nullable=True))
        batch.add_column(sa.Column("time_limit_seconds", sa.Double(), nullable=True))
    with op.batch_alter_table("measurement_session") as batch:
        batch.add_column(sa.Column("n_test", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("n_parameters", sa.Integer(), nullable=True))
    # sessions from before (or after a downgrade) with a split column get their test count back,
    # so that a submit can check the training rows; n_parameters needs the model: it stays null
    op.execute("UPDATE measurement_session SET n_test = (SELECT count(*) FROM sample WHERE "
               "sample.session_id = measurement_session.id AND sample.split = 'test') WHERE has_split")


def would_lose(conn) -> list[str]:
    """What :func:`downgrade` deletes: the jobs' stored run specifications and time limits, the
    sessions' counts (``n_test`` comes back on upgrade, ``n_parameters`` does not)."""
    lost = []
    for table, column, what in (("calibration_job", "spec", "jobs' run specifications"),
                                ("calibration_job", "time_limit_seconds", "jobs' time limits"),
                                ("measurement_session", "n_parameters", "sessions' parameter counts")):
        n = conn.exec_driver_sql(f"SELECT count(*) FROM {table} WHERE {column} IS NOT NULL").scalar()
        if n:
            lost.append(f"{n} {what} ({table}.{column})")
    return lost


def downgrade() -> None:
    with op.batch_alter_table("measurement_session") as batch:
        batch.drop_column("n_parameters")
        batch.drop_column("n_test")
    with op.batch_alter_table("calibration_job") as batch:
        batch.drop_column("time_limit_seconds")
        batch.drop_column("spec")
