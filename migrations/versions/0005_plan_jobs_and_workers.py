"""Plan jobs (large pose plans run by a worker) and the workers' heartbeat table.

``plan_job`` has the same lifecycle columns as ``calibration_job`` (:class:`app.models.JobLifecycle`);
``worker`` has one row per running ``armcal worker`` that beats every second, so ``/health`` can
say whether a worker is alive.

Revision ID: 0005
Revises: 0004
"""
import sqlalchemy as sa
from alembic import op

revision = '0005'
down_revision = '0004'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('plan_job',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('session_id', sa.Integer(), nullable=False),
    sa.Column('request', sa.JSON(), nullable=False),
    sa.Column('result', sa.JSON(), nullable=True),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('progress', sa.Double(), nullable=False),
    sa.Column('message', sa.Text(), nullable=False),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('attempts', sa.Integer(), nullable=False),
    sa.Column('cancel_requested', sa.Boolean(), nullable=False),
    sa.Column('worker', sa.String(length=200), nullable=True),
    sa.Column('heartbeat_at', sa.DateTime(), nullable=True),
    sa.Column('time_limit_seconds', sa.Double(), nullable=True),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.Column('started_at', sa.DateTime(), nullable=True),
    sa.Column('finished_at', sa.DateTime(), nullable=True),
    sa.ForeignKeyConstraint(['session_id'], ['measurement_session.id'], name=op.f('fk_plan_job_session_id_measurement_session'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_plan_job')),
    sqlite_autoincrement=True,
    )
    with op.batch_alter_table('plan_job', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_plan_job_session_id'), ['session_id'], unique=False)
        batch_op.create_index('ix_plan_job_status', ['status'], unique=False)
    op.create_table('worker',
    sa.Column('id', sa.String(length=200), nullable=False),
    sa.Column('processes', sa.Integer(), nullable=False),
    sa.Column('started_at', sa.DateTime(), nullable=False),
    sa.Column('beat_at', sa.DateTime(), nullable=False),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_worker')),
    )


def would_lose(conn) -> list[str]:
    """What :func:`downgrade` deletes: the stored plans (the worker rows are only heartbeats)."""
    n = conn.exec_driver_sql("SELECT count(*) FROM plan_job").scalar()
    return [f"{n} plan job(s) with their plans (table plan_job)"] if n else []


def downgrade() -> None:
    op.drop_table('worker')
    with op.batch_alter_table('plan_job', schema=None) as batch_op:
        batch_op.drop_index('ix_plan_job_status')
        batch_op.drop_index(batch_op.f('ix_plan_job_session_id'))
    op.drop_table('plan_job')
