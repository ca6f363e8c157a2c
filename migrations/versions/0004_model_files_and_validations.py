"""Calibrated model files (one per succeeded job) and validations of a job's model on a session.

Revision ID: 0004
Revises: 0003
"""
from alembic import op
import sqlalchemy as sa

revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('calibrated_model',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('job_id', sa.Integer(), nullable=False),
    sa.Column('data', sa.JSON(), nullable=True),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.ForeignKeyConstraint(['job_id'], ['calibration_job.id'], name=op.f('fk_calibrated_model_job_id_calibration_job'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_calibrated_model')),
    sa.UniqueConstraint('job_id', name=op.f('uq_calibrated_model_job_id'))
    )
    op.create_table('validation',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('job_id', sa.Integer(), nullable=False),
    sa.Column('session_id', sa.Integer(), nullable=False),
    sa.Column('rmse', sa.Double(), nullable=True),
    sa.Column('data', sa.JSON(), nullable=False),
    sa.Column('created_at', sa.DateTime(), nullable=False),
    sa.ForeignKeyConstraint(['job_id'], ['calibration_job.id'], name=op.f('fk_validation_job_id_calibration_job'), ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['session_id'], ['measurement_session.id'], name=op.f('fk_validation_session_id_measurement_session'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_validation')),
    sqlite_autoincrement=True,
    )
    with op.batch_alter_table('validation', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_validation_job_id'), ['job_id'], unique=False)


def would_lose(conn) -> list[str]:
    """What :func:`downgrade` deletes: every stored model file and validation."""
    lost = []
    for table, what in (("calibrated_model", "model file(s) of succeeded jobs"), ("validation", "validation(s)")):
        n = conn.exec_driver_sql(f"SELECT count(*) FROM {table}").scalar()
        if n:
            lost.append(f"{n} {what} (table {table})")
    return lost


def downgrade() -> None:
    with op.batch_alter_table('validation', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_validation_job_id'))
    op.drop_table('validation')
    op.drop_table('calibrated_model')
