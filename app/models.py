"""Database tables (SQLAlchemy 2.0 typed models); Alembic owns the schema."""
from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Optional

from sqlalchemy import JSON, ForeignKey, Index, MetaData, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship, validates

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

JOB_STATES = ("queued", "running", "succeeded", "failed", "cancelled")
FINAL_STATES = ("succeeded", "failed", "cancelled")
NAME_MAX = 200                  # a stored session name, from the form or the file name
FILENAME_MAX = 300


def utcnow() -> datetime:
    return datetime.now(timezone.utc).replace(tzinfo=None)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Robot(Base):
    """A robot model file: shipped (``builtin``) or a user's."""

    __tablename__ = "robot"
    __table_args__ = {"sqlite_autoincrement": True}   # ids are never reused (they are in URLs)

    id: Mapped[int] = mapped_column(primary_key=True)
    key: Mapped[str] = mapped_column(String(64), unique=True)
    name: Mapped[str] = mapped_column(String(200))
    builtin: Mapped[bool] = mapped_column(default=False)
    spec: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    sessions: Mapped[list[MeasurementSession]] = relationship(back_populates="robot")


class MeasurementSession(Base):
    """One uploaded data set with the setup guesses its runs use."""

    __tablename__ = "measurement_session"
    __table_args__ = {"sqlite_autoincrement": True}

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(NAME_MAX))
    robot_id: Mapped[int] = mapped_column(ForeignKey("robot.id"), index=True)
    measurement: Mapped[str] = mapped_column(String(16))
    n_samples: Mapped[int]
    n_joints: Mapped[int]
    has_split: Mapped[bool] = mapped_column(default=False)
    n_test: Mapped[Optional[int]]                     # test rows of the file's split column
    n_parameters: Mapped[Optional[int]]               # candidates to identify with this setup
    filename: Mapped[Optional[str]] = mapped_column(String(FILENAME_MAX))
    setup: Mapped[dict[str, Any]] = mapped_column(default=dict, server_default="{}")   # spec_rows.setup_row; {}: defaults
    targets: Mapped[Optional[list[Any]]]              # names of the targets side by side in values; null: one
    created_at: Mapped[datetime] = mapped_column(default=utcnow, index=True)

    robot: Mapped[Robot] = relationship(back_populates="sessions")
    samples: Mapped[list[Sample]] = relationship(back_populates="session", cascade="all, delete-orphan",
                                                 passive_deletes=True, order_by="Sample.index")
    jobs: Mapped[list[CalibrationJob]] = relationship(back_populates="session", cascade="all, delete-orphan",
                                                      passive_deletes=True)

    @validates("name", "filename")
    def _bounded(self, key: str, value: str | None) -> str | None:
        """One length limit whatever the source (form, file name, demo): the columns' own."""
        limit = NAME_MAX if key == "name" else FILENAME_MAX
        if value is not None and len(value) > limit:
            raise ValueError(f"{key}: {len(value)} characters, more than {limit}")
        return value


class Sample(Base):
    """One pose: joint angles [rad] and the measurement [mm], internal units: ``L``, ``x, y, z``
    per target (the session's ``targets`` order), or a pose's ``x, y, z`` and its rotation matrix
    row-major (unitless, ``crud.STORED_ORIENTATION_WEIGHT``)."""

    __tablename__ = "sample"
    __table_args__ = (UniqueConstraint("session_id", "index"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("measurement_session.id", ondelete="CASCADE"))
    index: Mapped[int]
    joints: Mapped[list[Any]]
    values: Mapped[list[Any]]
    split: Mapped[Optional[str]] = mapped_column(String(8))

    session: Mapped[MeasurementSession] = relationship(back_populates="samples")


class JobLifecycle:
    """The columns of a job's life, shared by every kind of job; only :mod:`app.lifecycle` writes
    ``status``, ``worker``, ``attempts``, ``heartbeat_at`` and the times after the submit."""

    status: Mapped[str] = mapped_column(String(16), default="queued")
    progress: Mapped[float] = mapped_column(default=0.0)
    message: Mapped[str] = mapped_column(Text, default="")
    error: Mapped[Optional[str]] = mapped_column(Text)
    attempts: Mapped[int] = mapped_column(default=0)
    cancel_requested: Mapped[bool] = mapped_column(default=False)
    worker: Mapped[Optional[str]] = mapped_column(String(200))
    heartbeat_at: Mapped[Optional[datetime]]
    time_limit_seconds: Mapped[Optional[float]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[Optional[datetime]]
    finished_at: Mapped[Optional[datetime]]


class CalibrationJob(JobLifecycle, Base):
    """One method run on one session; this row is the truth about the job's state."""

    __tablename__ = "calibration_job"
    __table_args__ = (Index("ix_calibration_job_status", "status"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("measurement_session.id", ondelete="CASCADE"),
                                            index=True)
    algorithm: Mapped[str] = mapped_column(String(32))
    options: Mapped[dict[str, Any]] = mapped_column(default=dict)
    spec: Mapped[Optional[dict[str, Any]]]            # the RunSpec it runs (null: older rows)
    seed: Mapped[int] = mapped_column(default=0)
    test_fraction: Mapped[float] = mapped_column(default=0.2)

    session: Mapped[MeasurementSession] = relationship(back_populates="jobs")
    result: Mapped[Optional[CalibrationResult]] = relationship(back_populates="job", cascade="all, delete-orphan",
                                                               passive_deletes=True)
    events: Mapped[list[JobEvent]] = relationship(back_populates="job", cascade="all, delete-orphan",
                                                  passive_deletes=True, order_by="JobEvent.id")


class PlanJob(JobLifecycle, Base):
    """A pose plan for a session too large to compute inside a request (``POST /sessions/{id}/plan``):
    ``request`` is the plan request, ``result`` the plan once it succeeded."""

    __tablename__ = "plan_job"
    __table_args__ = (Index("ix_plan_job_status", "status"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("measurement_session.id", ondelete="CASCADE"),
                                            index=True)
    request: Mapped[dict[str, Any]]
    result: Mapped[Optional[dict[str, Any]]]


class WorkerProcess(Base):
    """A running worker (``armcal worker``, one consumer): it beats every second while it runs."""

    __tablename__ = "worker"

    id: Mapped[str] = mapped_column(String(200), primary_key=True)      # host:pid of the consumer
    processes: Mapped[int]
    started_at: Mapped[datetime] = mapped_column(default=utcnow)
    beat_at: Mapped[datetime] = mapped_column(default=utcnow)


class JobEvent(Base):
    """A progress or state event; its id is the Server-Sent Event id (increasing)."""

    __tablename__ = "job_event"

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("calibration_job.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(16))   # 'progress' | 'state'
    status: Mapped[str] = mapped_column(String(16))
    progress: Mapped[float]
    message: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    job: Mapped[CalibrationJob] = relationship(back_populates="events")


class CalibrationResult(Base):
    """What a succeeded job produced: ``data`` is the ``armcal calibrate --json`` object."""

    __tablename__ = "calibration_result"

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("calibration_job.id", ondelete="CASCADE"), unique=True)
    test_rmse: Mapped[Optional[float]]
    train_rmse: Mapped[Optional[float]]
    fit_seconds: Mapped[float]
    data: Mapped[dict[str, Any]]
    model_table: Mapped[list[Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    job: Mapped[CalibrationJob] = relationship(back_populates="result")


class CalibratedModelFile(Base):
    """A succeeded job's calibrated model file (``calib_core.use.model_file``), or why there is none."""

    __tablename__ = "calibrated_model"

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("calibration_job.id", ondelete="CASCADE"), unique=True)
    data: Mapped[Optional[dict[str, Any]]]
    error: Mapped[Optional[str]] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Validation(Base):
    """A job's calibrated model scored on a measurement session (``calib_core.use.validate``)."""

    __tablename__ = "validation"
    __table_args__ = {"sqlite_autoincrement": True}

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("calibration_job.id", ondelete="CASCADE"), index=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("measurement_session.id", ondelete="CASCADE"))
    rmse: Mapped[Optional[float]]
    data: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
