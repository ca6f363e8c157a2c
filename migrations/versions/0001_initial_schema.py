"""Initial schema: robot, measurement_session, sample, calibration_job, job_event, calibration_result.

Revision ID: 0001
Revises: 
Create Date: 2026-12-13 12:27:19.489416
"""
from alembic import op
import sqlalchemy as sa


revision = '0001'
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('robot',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('key', sa.String(length=64), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('builtin', sa.Boolean(), nullable=False),
    sa.Column('spec', sa.JSON(), nullable=False),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_robot')),
    sa.UniqueConstraint('key', name=op.f('uq_robot_key'))
    )
    op.create_table('measurement_session',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('robot_id', sa.Integer(), nullable=False),
    sa.Column('measurement', sa.String(length=16), nullable=False),
    sa.Column('n_samples', sa.Integer(), nullable=False),
    sa.Column('n_joints', sa.Integer(), nullable=False),
    sa.Column('has_split', sa.Boolean(), nullable=False),
    sa.Column('filename', sa.String(length=300), nullable=True),
    sa.Column('anchor', sa.JSON(), nullable=True),
    sa.Column('tool', sa.JSON(), nullable=True),
    sa.Column('fix_anchor', sa.Boolean(), nullable=False),
    sa.Column('fix_tool', sa.Boolean(), nullable=False),
    sa.Column('fit_offset', sa.Boolean(), nullable=False),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.ForeignKeyConstraint(['robot_id'], ['robot.id'], name=op.f('fk_measurement_session_robot_id_robot')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_measurement_session'))
    )
    with op.batch_alter_table('measurement_session', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_measurement_session_created_at'), ['created_at'], unique=False)
        batch_op.create_index(batch_op.f('ix_measurement_session_robot_id'), ['robot_id'], unique=False)

    op.create_table('calibration_job',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('session_id', sa.Integer(), nullable=False),
    sa.Column('algorithm', sa.String(length=32), nullable=False),
    sa.Column('options', sa.JSON(), nullable=False),
    sa.Column('seed', sa.Integer(), nullable=False),
    sa.Column('test_fraction', sa.Double(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('progress', sa.Double(), nullable=False),
    sa.Column('message', sa.Text(), nullable=False),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('attempts', sa.Integer(), nullable=False),
    sa.Column('cancel_requested', sa.Boolean(), nullable=False),
    sa.Column('worker', sa.String(length=200), nullable=True),
    sa.Column('heartbeat_at', sa.DateTime(), nullable=True),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.Column('started_at', sa.DateTime(), nullable=True),
    sa.Column('finished_at', sa.DateTime(), nullable=True),
    sa.ForeignKeyConstraint(['session_id'], ['measurement_session.id'], name=op.f('fk_calibration_job_session_id_measurement_session'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_calibration_job'))
    )
    with op.batch_alter_table('calibration_job', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_calibration_job_session_id'), ['session_id'], unique=False)
        batch_op.create_index('ix_calibration_job_status', ['status'], unique=False)

    op.create_table('sample',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('session_id', sa.Integer(), nullable=False),
    sa.Column('index', sa.Integer(), nullable=False),
    sa.Column('joints', sa.JSON(), nullable=False),
    sa.Column('values', sa.JSON(), nullable=False),
    sa.Column('split', sa.String(length=8), nullable=True),
    sa.ForeignKeyConstraint(['session_id'], ['measurement_session.id'], name=op.f('fk_sample_session_id_measurement_session'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_sample')),
    sa.UniqueConstraint('session_id', 'index', name=op.f('uq_sample_session_id'))
    )
    op.create_table('calibration_result',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('job_id', sa.Integer(), nullable=False),
    sa.Column('test_rmse', sa.Double(), nullable=True),
    sa.Column('train_rmse', sa.Double(), nullable=True),
    sa.Column('fit_seconds', sa.Double(), nullable=False),
    sa.Column('data', sa.JSON(), nullable=False),
    sa.Column('model_table', sa.JSON(), nullable=False),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.ForeignKeyConstraint(['job_id'], ['calibration_job.id'], name=op.f('fk_calibration_result_job_id_calibration_job'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_calibration_result')),
    sa.UniqueConstraint('job_id', name=op.f('uq_calibration_result_job_id'))
    )
    op.create_table('job_event',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('job_id', sa.Integer(), nullable=False),
    sa.Column('kind', sa.String(length=16), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('progress', sa.Double(), nullable=False),
    sa.Column('message', sa.Text(), nullable=False),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.ForeignKeyConstraint(['job_id'], ['calibration_job.id'], name=op.f('fk_job_event_job_id_calibration_job'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_job_event'))
    )
    with op.batch_alter_table('job_event', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_job_event_job_id'), ['job_id'], unique=False)



def would_lose(conn) -> list[str]:
    """What :func:`downgrade` deletes: every row of every table (the shipped robots come back)."""
    counts = {"user robot(s)": "SELECT count(*) FROM robot WHERE NOT builtin"}
    for table in ("measurement_session", "sample", "calibration_job", "job_event", "calibration_result"):
        counts[f"row(s) of {table}"] = f"SELECT count(*) FROM {table}"
    return [f"{n} {what}" for what, query in counts.items() if (n := conn.exec_driver_sql(query).scalar())]


def downgrade() -> None:
    with op.batch_alter_table('job_event', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_job_event_job_id'))

    op.drop_table('job_event')
    op.drop_table('calibration_result')
    op.drop_table('sample')
    with op.batch_alter_table('calibration_job', schema=None) as batch_op:
        batch_op.drop_index('ix_calibration_job_status')
        batch_op.drop_index(batch_op.f('ix_calibration_job_session_id'))

    op.drop_table('calibration_job')
    with op.batch_alter_table('measurement_session', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_measurement_session_robot_id'))
        batch_op.drop_index(batch_op.f('ix_measurement_session_created_at'))

    op.drop_table('measurement_session')
    op.drop_table('robot')
