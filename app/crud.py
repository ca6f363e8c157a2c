"""Database operations; keyword-only arguments, the caller owns the transaction unless told."""
from __future__ import annotations

from datetime import timedelta

import numpy as np

from sqlalchemy import delete, func, insert, select, update
from sqlalchemy.orm import Session, joinedload

from calib_core.io.dataset import ORIENTATION_SCALE, Dataset
from calib_core.jsonable import jsonable
from calib_core.use.model_file import CalibratedModel
from calib_core.models.robots import RobotModel, list_robots, load_robot, parse_robot
from calib_core.runspec import RunSpec, Setup

from .models import (CalibratedModelFile, CalibrationJob, JobEvent, MeasurementSession, Robot, Sample, WorkerProcess,
                     utcnow)
from .spec_rows import job_columns, setup_row

# --- robots ----------------------------------------------------------------------------------


def sync_builtin_robots(db: Session) -> None:
    """Insert the shipped robot models that the table does not hold yet (idempotent)."""
    have = set(db.scalars(select(Robot.key)))
    for key in list_robots():
        if key not in have:
            model = load_robot(key)
            db.add(Robot(key=key, name=model.name, builtin=True, spec=jsonable(model.to_dict())))
    db.commit()


def get_robot(db: Session, *, ref: str | int) -> Robot | None:
    """A robot by id (digits) or key."""
    text = str(ref).strip()
    if text.isascii() and text.isdigit():
        return db.get(Robot, int(text)) if int(text) <= 2**62 else None
    return db.scalar(select(Robot).where(Robot.key == text))


def create_robot(db: Session, *, model: RobotModel) -> Robot:
    robot = Robot(key=model.key, name=model.name, builtin=False, spec=jsonable(model.to_dict()))
    db.add(robot)
    db.commit()
    return robot


def robot_model(robot: Robot) -> RobotModel:
    return parse_robot(robot.spec)


# --- sessions --------------------------------------------------------------------------------


# a pose row's orientation weight as stored: the plain rotation matrix (the run sets its own weight)
STORED_ORIENTATION_WEIGHT = 1.0 / ORIENTATION_SCALE


def create_session(db: Session, *, name: str, robot: Robot, dataset: Dataset, filename: str | None,
                   setup: Setup, n_parameters: int | None = None) -> MeasurementSession:
    """The session (with its target names) and all its samples in one transaction (committed
    here); pose rows are stored at ``STORED_ORIENTATION_WEIGHT``."""
    n_test = None if dataset.split is None else int(np.count_nonzero(dataset.split == "test"))
    ms = MeasurementSession(name=name, robot_id=robot.id, measurement=dataset.measurement,
                            n_samples=len(dataset), n_joints=dataset.n_joints,
                            has_split=dataset.split is not None, n_test=n_test, n_parameters=n_parameters,
                            filename=filename, setup=setup_row(setup),
                            targets=None if dataset.targets is None else list(dataset.targets))
    dataset = dataset.with_orientation_weight(STORED_ORIENTATION_WEIGHT)
    db.add(ms)
    db.flush()
    split = [None] * len(dataset) if dataset.split is None else dataset.split.tolist()
    rows = [{"session_id": ms.id, "index": i, "joints": q, "values": m, "split": s}
            for i, (q, m, s) in enumerate(zip(dataset.joints.tolist(), dataset.measurements.tolist(), split))]
    db.execute(insert(Sample), rows)
    db.commit()
    return ms


def dataset_of(db: Session, *, session: MeasurementSession) -> Dataset:
    """The session's samples as a Dataset (rad, mm), in upload order, with its targets (a pose
    session at ``STORED_ORIENTATION_WEIGHT``)."""
    rows = db.execute(select(Sample.joints, Sample.values, Sample.split)
                      .where(Sample.session_id == session.id).order_by(Sample.index)).all()
    split = None if not session.has_split else np.array([r.split for r in rows])
    return Dataset(np.array([r.joints for r in rows], dtype=float),
                   np.array([r.values for r in rows], dtype=float), session.measurement, split,
                   targets=session.targets, orientation_weight=STORED_ORIENTATION_WEIGHT)


def session_order(query):
    """Newest first: the order of the sessions list and its pages."""
    return query.order_by(MeasurementSession.created_at.desc(), MeasurementSession.id.desc())


def list_sessions(db: Session, *, skip: int, limit: int) -> tuple[list[MeasurementSession], int]:
    """One page of the sessions (newest first) and the count of all."""
    count = db.scalar(select(func.count()).select_from(MeasurementSession))
    rows = db.scalars(session_order(select(MeasurementSession).options(joinedload(MeasurementSession.robot)))
                      .offset(skip).limit(limit)).all()
    return list(rows), count


def list_samples(db: Session, *, session_id: int, skip: int, limit: int) -> tuple[list[Sample], int]:
    count = db.scalar(select(func.count()).select_from(Sample).where(Sample.session_id == session_id))
    rows = db.scalars(select(Sample).where(Sample.session_id == session_id).order_by(Sample.index)
                      .offset(skip).limit(limit)).all()
    return list(rows), count


def delete_session(db: Session, *, session: MeasurementSession) -> None:
    """The session with its samples, jobs, events and results (database cascades), in one transaction."""
    db.delete(session)
    db.commit()


# --- jobs ------------------------------------------------------------------------------------


def add_event(db: Session, *, job: CalibrationJob, kind: str, message: str) -> JobEvent:
    event = JobEvent(job_id=job.id, kind=kind, status=job.status, progress=job.progress, message=message)
    db.add(event)
    return event


def create_jobs(db: Session, *, session: MeasurementSession, specs: list[RunSpec],
                time_limit_seconds: float | None = None) -> list[CalibrationJob]:
    """Queued jobs, one per run specification, each with its 'queued' state event (committed here).

    The row holds the spec and its mirror columns (:func:`spec_rows.job_columns`).
    """
    jobs = [CalibrationJob(session_id=session.id, **job_columns(spec, session.has_split),
                           time_limit_seconds=time_limit_seconds, status="queued", progress=0.0,
                           message="queued") for spec in specs]
    db.add_all(jobs)
    db.flush()
    for job in jobs:
        add_event(db, job=job, kind="state", message="queued")
    db.commit()
    return jobs


def list_jobs(db: Session, *, session_id: int | None, status: str | None, skip: int,
              limit: int) -> tuple[list[CalibrationJob], int]:
    query = select(CalibrationJob)
    if session_id is not None:
        query = query.where(CalibrationJob.session_id == session_id)
    if status is not None:
        query = query.where(CalibrationJob.status == status)
    count = db.scalar(select(func.count()).select_from(query.subquery()))
    rows = db.scalars(query.order_by(CalibrationJob.id.desc()).offset(skip).limit(limit)).all()
    return list(rows), count


# --- workers ---------------------------------------------------------------------------------


def record_worker_beat(db: Session, *, worker: str, processes: int) -> None:
    """This worker is alive now (committed); rows silent for an hour are dropped."""
    now = utcnow()
    if db.execute(update(WorkerProcess).where(WorkerProcess.id == worker).values(beat_at=now,
                                                                              processes=processes)).rowcount == 0:
        db.add(WorkerProcess(id=worker, processes=processes, started_at=now, beat_at=now))
    db.execute(delete(WorkerProcess).where(WorkerProcess.beat_at < now - timedelta(hours=1)))
    db.commit()


def remove_worker(db: Session, *, worker: str) -> None:
    db.execute(delete(WorkerProcess).where(WorkerProcess.id == worker))
    db.commit()


def live_workers(db: Session, *, within: timedelta) -> list[WorkerProcess]:
    """Workers whose heartbeat is younger than ``within``."""
    return list(db.scalars(select(WorkerProcess).where(WorkerProcess.beat_at >= utcnow() - within)
                           .order_by(WorkerProcess.id)))


def workspace_points(db: Session, job_id: int, session_id: int) -> np.ndarray | None:
    """The calibrated tool points (N, 3) mm, base frame, of a session's poses (in row order)
    through the geometry of a job's stored model file; None when the job stored none."""
    row = db.scalar(select(CalibratedModelFile).where(CalibratedModelFile.job_id == job_id))
    if row is None or row.data is None:
        return None
    joints = db.scalars(select(Sample.joints).where(Sample.session_id == session_id).order_by(Sample.index)).all()
    return CalibratedModel(row.data).tool_positions_geometric(np.array(joints, dtype=float))
