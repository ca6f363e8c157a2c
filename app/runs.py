"""What each kind of job runs: a calibration or a pose plan, prepared from its row.

:func:`app.jobs.execute` claims the row, calls the kind's ``prepare(db, id)`` (which raises,
e.g. :class:`calib_core.runspec.SpecError` for a stored specification this version no longer
accepts: the job then fails with that text), runs ``Work.run(progress)`` in a child process and
stores its payload with ``Work.store`` in the transaction that ends the job.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sqlalchemy import update
from sqlalchemy.orm import Session

from calib_core.calibrate import run_calibration
from calib_core.jsonable import jsonable
from calib_core.use.model_file import ModelFileError, model_document
from calib_core.models.parameters import to_display
from calib_core.planning.optimal_poses import PlanSetup, plan_poses

from . import crud
from .core.config import get_settings
from .lifecycle import JobTable
from .models import CalibratedModelFile, CalibrationJob, CalibrationResult, MeasurementSession, PlanJob
from .spec_rows import job_spec, session_setup

Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class Work:
    """A prepared run: ``run(progress) -> payload`` (in the child process; the payload pickles),
    ``store(db, payload)`` (in the worker, with the final UPDATE), the time limit in seconds, and
    the message of a run that raised ``ValueError`` (its input cannot be run: ``'failed'`` for a
    calibration, ``'refused'`` for a plan, which the plan route answers as a 422)."""

    run: Callable[[Progress], dict]
    store: Callable[[Session, dict], None]
    limit: float
    refused_message: str = "failed"


@dataclass(frozen=True)
class Kind:
    table: JobTable
    prepare: Callable[[Session, int], Work]


def _limit(row) -> float:
    return row.time_limit_seconds or get_settings().job_time_limit_seconds


def parameter_table(run) -> list[dict]:
    """Every parameter of the final model (identified or not): nominal, estimate, std; mm and deg."""
    params, result = run.prepared.model.params, run.calibrator.result_
    mask = run.prepared.model.mask
    rows = []
    for i, name in enumerate(params.names):
        nominal, unit = to_display(params.nominal[i], params.units[i])
        estimate, _ = to_display(result.values[i], params.units[i])
        std = to_display(result.std[i], params.units[i])[0]
        rows.append({"name": name, "group": params.groups[i], "unit": unit, "nominal": float(nominal),
                     "estimate": float(estimate), "std": jsonable(float(std)),
                     "identified": bool(mask[i])})
    return rows


def stored_model(run) -> dict:
    """The run's model file row's fields; a method whose prediction cannot be saved keeps the reason."""
    try:
        return {"data": model_document(run), "error": None}
    except ModelFileError as exc:
        return {"data": None, "error": str(exc)}


def calibration_work(db: Session, job_id: int) -> Work:
    """The job's run specification, data and robot (raises on a specification this version refuses)."""
    job = db.get(CalibrationJob, job_id)
    ms = job.session
    spec = job_spec(job)
    dataset, robot = crud.dataset_of(db, session=ms), crud.robot_model(ms.robot)

    def run(progress: Progress) -> dict:
        done = run_calibration(dataset, robot, spec, progress=progress)
        after = done.metrics["after"]
        return {"result": {"data": jsonable(done.to_dict(points=True)), "model_table": parameter_table(done),
                           "test_rmse": jsonable(after["test"]["rmse"]),
                           "train_rmse": jsonable(after["train"]["rmse"]),
                           "fit_seconds": float(done.calibrator.result_.fit_seconds)},
                "model": stored_model(done)}

    def store(db: Session, payload: dict) -> None:
        db.add(CalibrationResult(job_id=job_id, **payload["result"]))
        db.add(CalibratedModelFile(job_id=job_id, **payload["model"]))

    return Work(run, store, _limit(job))


def plan_setup(ms: MeasurementSession, request: dict) -> PlanSetup:
    """The session's setup with the plan request's floor, cable range, limits and model."""
    return PlanSetup(measurement=ms.measurement, setup=session_setup(ms), floor=request["floor"],
                     cable_range=tuple(request["cable_range"]), limit_share=request["limit_share"],
                     model=request["model"])


def plan_work(db: Session, plan_id: int) -> Work:
    """The plan request against its session's poses and robot."""
    plan = db.get(PlanJob, plan_id)
    ms, request = db.get(MeasurementSession, plan.session_id), dict(plan.request)
    dataset, robot, setup = crud.dataset_of(db, session=ms), crud.robot_model(ms.robot), plan_setup(ms, request)

    def run(progress: Progress) -> dict:
        return plan_poses(robot, setup, request["n"], existing=dataset, seed=request["seed"],
                          n_candidates=request["candidates"], criterion=request["criterion"],
                          progress=progress).to_dict()

    def store(db: Session, payload: dict) -> None:
        db.execute(update(PlanJob).where(PlanJob.id == plan_id).values(result=payload))

    return Work(run, store, _limit(plan), refused_message="refused")


KINDS = {"calibration": Kind(CalibrationJob, calibration_work), "plan": Kind(PlanJob, plan_work)}
