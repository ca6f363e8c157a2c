"""Calibration jobs: create (one per algorithm), list, cancel, live events, result, exports, plots."""
from __future__ import annotations

import asyncio
import json
import math
import time
from typing import Annotated, Literal

from fastapi import APIRouter, Header, HTTPException, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response, StreamingResponse
from sqlalchemy import select

from calib_core.methods import algorithm_keys
from calib_core.methods.base import check_options
from calib_core.methods.constraints import OptionError
from calib_core.io.checks import readings_text
from calib_core.io.dataset import READINGS_PER_TARGET
from calib_core.runspec import Checks, Identify, Method, RunSpec, SpecError, Split

from ... import crud, export, lifecycle, plots, target_plots
from ...core.config import Settings
from ...core.storage import check_free_space
from ...core.db import session_factory
from ...models import FINAL_STATES, CalibrationJob, JobEvent, MeasurementSession
from ...schemas import JobCreate, JobPublic, JobsPublic
from ...spec_rows import session_setup
from ..deps import MAX_ID, IdPath, QueueDep, SessionDep, SettingsDep
from .models import model_export_response

router = APIRouter(prefix="/jobs", tags=["jobs"])


def get_job_or_404(db, job_id: int) -> CalibrationJob:
    job = db.get(CalibrationJob, job_id)
    if job is None:
        raise HTTPException(status_code=404, detail=f"job: no job {job_id}")
    return job


def finished_result(db, job_id: int):
    """The job's result, or 409 naming the job's state (and failure reason)."""
    job = get_job_or_404(db, job_id)
    if job.status != "succeeded" or job.result is None:
        reason = f": {job.error}" if job.error else ""
        raise HTTPException(status_code=409, detail=f"job: job {job_id} is {job.status}{reason}; "
                                                    "a result exists once it has succeeded")
    return job, job.result


def _algorithms(job_in: JobCreate) -> list[str]:
    known = algorithm_keys()
    given = [x is not None for x in (job_in.algorithm, job_in.algorithms)]
    if sum(given) != 1:
        raise HTTPException(status_code=422, detail="algorithm: give exactly one of 'algorithm' and 'algorithms'")
    keys = ([job_in.algorithm] if job_in.algorithm is not None
            else known if job_in.algorithms == "all" else list(job_in.algorithms))
    if not keys:
        raise HTTPException(status_code=422, detail="algorithms: the list is empty")
    for key in keys:
        if key not in known:
            raise HTTPException(status_code=422, detail=f"algorithm: unknown {key!r}; known: {', '.join(known)}")
    if len(set(keys)) != len(keys):
        raise HTTPException(status_code=422, detail="algorithms: a key is repeated")
    return keys


def _options(job_in: JobCreate, keys: list[str]) -> dict[str, dict]:
    """Options per algorithm (with several algorithms, ``options`` is keyed by algorithm)."""
    if len(keys) == 1 and job_in.algorithm is not None:
        return {keys[0]: job_in.options}
    extra = set(job_in.options) - set(keys)
    if extra:
        raise HTTPException(status_code=422, detail=f"options: with several algorithms, options are keyed "
                                                    f"by algorithm; {sorted(extra)} not among them")
    return {key: job_in.options.get(key, {}) for key in keys}


def run_specs(job_in: JobCreate, ms: MeasurementSession, keys: list[str]) -> list[RunSpec]:
    """One validated run specification per algorithm: the session's setup, the body's split and
    method; 422 naming the field (``options.lm.max_iter: expected an int in [1, 100000] ...``)."""
    options = _options(job_in, keys)
    setup = session_setup(ms)
    try:
        identify = Identify.parse({"drop_near_degenerate": job_in.drop_near_degenerate})
        checks = Checks.parse(job_in.checks or {})
    except SpecError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    specs = []
    for key in keys:
        where = f"options.{key}" if job_in.algorithm is None else "options"
        try:
            split = Split.parse({"seed": job_in.seed, "test_fraction": job_in.test_fraction})
            split.fraction_for(ms.has_split)
            if not isinstance(options[key], dict):
                raise SpecError(f"{where}: expected an object")
            method = Method(key, check_options(key, options[key], prefix=where))
        except (SpecError, OptionError) as exc:
            raise HTTPException(status_code=422, detail=str(exc)) from None
        specs.append(RunSpec(setup, split, method, identify, checks))
    if ms.has_split:            # a session from before n_test was stored may not know it
        n_train = None if ms.n_test is None else ms.n_samples - ms.n_test
    else:
        n_train = ms.n_samples - math.ceil(specs[0].split.fraction_for(False) * ms.n_samples)
    dim = READINGS_PER_TARGET.get(ms.measurement, 1) * len(ms.targets or [None])   # readings per row
    if n_train is not None and ms.n_parameters is not None and n_train * dim < ms.n_parameters:
        raise HTTPException(status_code=422, detail=(
            f"test_fraction: leaves {readings_text(n_train, dim, 'training rows')} of {ms.n_samples}, "
            f"fewer readings than the {ms.n_parameters} parameters to identify; give a smaller test_fraction"))
    return specs


@router.post("", response_model=list[JobPublic], status_code=201)
def create_jobs(db: SessionDep, settings: SettingsDep, queue: QueueDep, job_in: JobCreate) -> list[CalibrationJob]:
    """Queue one job per algorithm (``"algorithms": "all"`` queues every method)."""
    keys = _algorithms(job_in)
    ms = db.get(MeasurementSession, job_in.session_id)
    if ms is None:
        raise HTTPException(status_code=404, detail=f"session_id: no session {job_in.session_id}")
    specs = run_specs(job_in, ms, keys)
    check_free_space(settings)
    limit = min(job_in.time_limit_seconds or settings.job_time_limit_seconds, settings.job_time_limit_seconds)
    jobs = crud.create_jobs(db, session=ms, specs=specs, time_limit_seconds=limit)
    for job in jobs:
        queue.enqueue("calibration", job.id)
    return jobs


@router.get("", response_model=JobsPublic)
def read_jobs(db: SessionDep, session_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
              status: Literal["queued", "running", "succeeded", "failed", "cancelled"] | None = None,
              skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
              limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> JobsPublic:
    """Jobs, newest first."""
    rows, count = crud.list_jobs(db, session_id=session_id, status=status, skip=skip, limit=limit)
    return JobsPublic(data=[JobPublic.model_validate(j) for j in rows], count=count)


@router.get("/{job_id}", response_model=JobPublic)
def read_job(db: SessionDep, job_id: IdPath) -> CalibrationJob:
    return get_job_or_404(db, job_id)


def cancelled(db, table: lifecycle.JobTable, job_id: int, field: str, noun: str):
    """Cancel (:func:`app.lifecycle.cancel`) and return the row; 404 / 409 (``"job: job 7 is
    succeeded already"``) when there is none or it had ended."""
    changed, status = lifecycle.cancel(db, table, job_id)
    if status is None:
        raise HTTPException(status_code=404, detail=f"{field}: no {noun} {job_id}")
    if not changed:
        raise HTTPException(status_code=409, detail=f"{field}: {noun} {job_id} is {status} already")
    db.expire_all()
    return db.get(table, job_id)


@router.post("/{job_id}/cancel", response_model=JobPublic)
def cancel_job(db: SessionDep, job_id: IdPath) -> CalibrationJob:
    """A queued job is cancelled at once; a running one within about a second (its worker stops it)."""
    return cancelled(db, CalibrationJob, job_id, "job", "job")


def _elapsed(at, started) -> float | None:
    """Seconds of the run when an event was written (both on the server's clock), None before it started."""
    if at is None or started is None or at < started:
        return None
    return round((at - started).total_seconds(), 3)


def _new_events(job_id: int, after: int):
    with session_factory()() as db:
        status, started = db.execute(select(CalibrationJob.status, CalibrationJob.started_at)
                                     .where(CalibrationJob.id == job_id)).first() or (None, None)
        events = db.scalars(select(JobEvent).where(JobEvent.job_id == job_id, JobEvent.id > after)
                            .order_by(JobEvent.id)).all()
        return status, [(e.id, e.kind, e.status, e.progress, e.message, _elapsed(e.created_at, started))
                        for e in events]


def _sse(event_id: int, kind: str, data: dict) -> str:
    return f"id: {event_id}\nevent: {kind}\ndata: {json.dumps(data)}\n\n"


async def _stream(request: Request, job_id: int, after: int, settings: Settings):
    last_write = time.monotonic()
    yield "retry: 1000\n\n"
    while not await request.is_disconnected():
        status, events = await run_in_threadpool(_new_events, job_id, after)
        for event_id, kind, state, progress, message, elapsed in events:
            yield _sse(event_id, kind, {"job_id": job_id, "status": state, "progress": progress,
                                        "message": message, "elapsed_seconds": elapsed})
            after, last_write = event_id, time.monotonic()
            if kind == "state" and state in FINAL_STATES:
                return
        if status is None or (status in FINAL_STATES and not events):
            return
        if time.monotonic() - last_write >= settings.sse_keepalive_seconds:
            yield ": keep-alive\n\n"
            last_write = time.monotonic()
        await asyncio.sleep(settings.sse_poll_seconds)


@router.get("/{job_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "events 'state' and 'progress'; the stream ends after the final state"}})
def job_events(request: Request, settings: SettingsDep, job_id: IdPath,
               last_event_id: Annotated[int | None, Header(alias="Last-Event-ID", ge=0, le=MAX_ID)] = None,
               after: Annotated[int | None, Query(ge=0, le=MAX_ID, description="resume after this event id")] = None):
    """Server-Sent Events: every state change and progress report, ids increasing; resumable.

    The stream holds no database connection: each poll takes one from the pool and gives it
    back, so open streams cannot starve other requests."""
    with session_factory()() as db:
        get_job_or_404(db, job_id)
    start = max(last_event_id or 0, after or 0)
    return StreamingResponse(_stream(request, job_id, start, settings), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


@router.get("/{job_id}/result")
def job_result(db: SessionDep, job_id: IdPath,
               points: Annotated[bool, Query(description="include the per-point errors (``points``)")] = True,
               ) -> JSONResponse:
    """The ``armcal calibrate --json`` object plus ``points``, ``identifiability`` and ``extra``."""
    _, result = finished_result(db, job_id)
    if points:
        return JSONResponse(result.data)
    return JSONResponse({k: v for k, v in result.data.items() if k != "points"})


@router.get("/{job_id}/export")
def job_export(db: SessionDep, job_id: IdPath,
               format: Literal["json", "csv", "urdf", "dh-csv", "model"] = "json") -> Response:
    """The calibrated geometry: ``json`` a robot model file with the estimates and the parameter
    table, ``csv`` that table; ``urdf``, ``dh-csv`` and ``model`` (the ArmCal model file with any
    non-geometric part) from the stored model file (each says what a geometric export leaves out)."""
    if format in ("urdf", "dh-csv", "model"):
        return model_export_response(db, job_id, format)
    job, result = finished_result(db, job_id)
    if format == "csv":
        return Response(export.parameters_csv(result.model_table), media_type="text/csv",
                        headers={"Content-Disposition": f'attachment; filename="job{job_id}-model.csv"'})
    return JSONResponse(export.calibrated_model(job, result))


@router.get("/{job_id}/residuals.csv")
def job_residuals(db: SessionDep, job_id: IdPath) -> Response:
    """Per-point errors (mm) before and after calibration, train and test."""
    _, result = finished_result(db, job_id)
    return Response(export.residuals_csv(result.data["points"]), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="job{job_id}-residuals.csv"'})


@router.get("/{job_id}/plots/{kind}")
def job_plot(db: SessionDep, job_id: IdPath, kind: str) -> JSONResponse:
    """A Plotly figure as JSON (``{"data": [...], "layout": {...}}``); kinds in the 404 message."""
    kinds = {**plots.JOB_PLOTS, **target_plots.TARGET_PLOTS, **plots.JOB_POSITION_PLOTS}
    if kind not in kinds:
        raise HTTPException(status_code=404, detail=f"kind: unknown plot {kind!r}; known: {', '.join(kinds)}")
    job, result = finished_result(db, job_id)
    try:
        if kind in plots.JOB_POSITION_PLOTS:
            return JSONResponse(plots.JOB_POSITION_PLOTS[kind](job, result,
                                                           crud.workspace_points(db, job.id, job.session_id)))
        return JSONResponse(kinds[kind](job, result))
    except plots.NoData as exc:
        raise HTTPException(status_code=404, detail=f"kind: {exc}") from None
