"""Campaign planning and simulation truth: ``POST /sessions/{id}/plan``, ``GET /jobs/{id}/truth``."""
from __future__ import annotations

import asyncio
import logging
import time
from datetime import datetime, timedelta
from typing import Annotated, Literal

import numpy as np
from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field, field_validator
from sqlalchemy import func, select

from calib_core.jsonable import jsonable
from calib_core.cli.plan import poses_csv
from calib_core.planning.optimal_poses import DEFAULT_CABLE_RANGE, plan_poses
from calib_core.simulate.truth import find_simulation, truth_comparison

from ... import crud, lifecycle, plots
from ...core.db import session_factory
from ...models import FINAL_STATES, PlanJob
from ...runs import plan_setup
from ...schemas import Integer, Number
from ..deps import MAX_ID, IdPath, QueueDep, SessionDep, SettingsDep
from .jobs import cancelled, finished_result
from .sessions import get_session_or_404

router = APIRouter(tags=["planning"])
log = logging.getLogger("armcal.api")


class PlanRequest(BaseModel):
    """What to plan: ``n`` poses added to the session's poses (lengths mm, base frame)."""

    model_config = ConfigDict(extra="forbid")

    n: Integer = Field(ge=1, le=500, description="number of new poses")
    seed: Integer = Field(0, ge=0, le=2**31 - 1, description="candidate poses and restarts")
    floor: Number = Field(80.0, ge=-5000, le=5000, description="lowest tool height, mm")
    cable_range: tuple[Number, Number] = Field(DEFAULT_CABLE_RANGE, description="shortest, longest cable, mm")
    limit_share: Number = Field(0.9, gt=0, le=1, description="share of each joint range used")
    criterion: Literal["D", "A"] = Field("D", description="D-optimality (= O1) or A-optimality")
    model: Literal["geometric", "physical"] = Field(
        "physical", description="the fit the plan is for: physical (phys, em: also gravity compliance and "
                                "joint harmonics) or geometric (lm and the other geometric methods)")
    candidates: Integer = Field(3000, ge=100, le=20000, description="random feasible candidate poses")
    format: Literal["json", "csv"] = "json"

    @field_validator("cable_range")
    @classmethod
    def _range(cls, value):
        if not 0 <= value[0] < value[1] <= 100_000:
            raise ValueError("expected 0 <= shortest < longest <= 100000 mm")
        return value


class PlanJobPublic(BaseModel):
    """A plan job (a plan too large to compute inside its request); ``progress`` is 0-100."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    session_id: int
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    progress: float
    message: str
    error: str | None
    attempts: int
    request: dict
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class PlanJobsPublic(BaseModel):
    data: list[PlanJobPublic]
    count: int


def _plan_answer(session_id: int, body: PlanRequest, plan: dict) -> Response:
    if body.format == "csv":
        return Response(poses_csv(np.array(plan["joints_deg"], dtype=float)), media_type="text/csv",
                        headers={"Content-Disposition":
                                 f'attachment; filename="session{session_id}-plan{body.n}.csv"'})
    return JSONResponse({"session_id": session_id, "criterion": body.criterion, "model": body.model, **plan})


def _request_of(body: PlanRequest) -> dict:
    return body.model_dump(mode="json", exclude={"format"})


def _plan_inline(session_id: int, body: PlanRequest) -> dict:
    """A small plan, computed here (in the threadpool)."""
    with session_factory()() as db:
        ms = get_session_or_404(db, session_id)
        dataset, robot = crud.dataset_of(db, session=ms), crud.robot_model(ms.robot)
        setup = plan_setup(ms, _request_of(body))
    try:
        return plan_poses(robot, setup, body.n, existing=dataset, seed=body.seed, n_candidates=body.candidates,
                          criterion=body.criterion).to_dict()
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None


def _create_plan_job(session_id: int, body: PlanRequest, limit: float) -> int:
    with session_factory()() as db:
        get_session_or_404(db, session_id)
        plan = PlanJob(session_id=session_id, request=_request_of(body), time_limit_seconds=limit,
                       status="queued", message="queued")
        db.add(plan)
        db.commit()
        return plan.id


def _plan_state(plan_id: int, stale_seconds: float | None = None) -> tuple[PlanJob | None, bool]:
    """The plan job, and (with ``stale_seconds``) whether any worker has beaten that recently."""
    with session_factory()() as db:
        plan = db.get(PlanJob, plan_id)
        workers = stale_seconds is None or bool(crud.live_workers(db, within=timedelta(seconds=stale_seconds)))
        return plan, workers


def _cancel_plan(plan_id: int) -> None:
    with session_factory()() as db:
        lifecycle.cancel(db, PlanJob, plan_id)


@router.post("/sessions/{session_id}/plan")
async def plan_session(request: Request, settings: SettingsDep, queue: QueueDep, session_id: IdPath,
                       body: PlanRequest) -> Response:
    """``n`` more poses for the session (D- or A-optimal with its poses), and the observability
    indices of the session plus the plan against the session plus as many random poses.

    ``format=csv`` returns the poses as ``q1..qn`` in degrees (a download). A plan with ``n x
    candidates`` above ``ARMCAL_PLAN_INLINE_MAX`` runs as a plan job on a worker (listed by
    ``GET /plans``, with its progress): this request waits for it without holding a thread, and a
    client that goes away (or a server that stops) cancels it. The job time limit applies."""
    if body.n * body.candidates <= settings.plan_inline_max:
        return _plan_answer(session_id, body, await run_in_threadpool(_plan_inline, session_id, body))
    plan_id = await run_in_threadpool(_create_plan_job, session_id, body, settings.job_time_limit_seconds)
    queue.enqueue("plan", plan_id)
    final, started = False, time.monotonic()
    try:
        while True:
            await asyncio.sleep(0.25)
            if await request.is_disconnected():
                log.info("plan job %d: its client went away; cancelling it", plan_id)
                await run_in_threadpool(_cancel_plan, plan_id)
                final = True
                return Response(status_code=499)
            silent = settings.worker_silent_seconds
            plan, workers = await run_in_threadpool(
                _plan_state, plan_id, silent if time.monotonic() - started > silent else None)
            if plan is None:
                raise HTTPException(status_code=404, detail=f"session: session {session_id} was deleted")
            if plan.status in FINAL_STATES:
                final = True
                break
            if plan.status == "queued" and not workers:
                raise HTTPException(status_code=503, headers={"Retry-After": "30"}, detail=(
                    f"plan: no worker is running to compute a plan this large (n x candidates = "
                    f"{body.n * body.candidates} > {settings.plan_inline_max}); start `armcal worker` or plan "
                    "fewer poses or candidates"))
    finally:
        if not final:                   # cancelled (server stop) or failed while waiting
            _cancel_plan(plan_id)
    if plan.status == "succeeded":
        return _plan_answer(session_id, body, plan.result)
    if plan.message == "refused":
        raise HTTPException(status_code=422, detail=plan.error)
    raise HTTPException(status_code=503 if plan.status == "failed" else 409,
                        detail=f"plan: plan job {plan_id} {plan.status}: {plan.error or plan.message}")


@router.get("/plans", response_model=PlanJobsPublic)
def read_plans(db: SessionDep, session_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
               skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
               limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> PlanJobsPublic:
    """Plan jobs, newest first."""
    query = select(PlanJob)
    if session_id is not None:
        query = query.where(PlanJob.session_id == session_id)
    count = db.scalar(select(func.count()).select_from(query.subquery()))
    rows = db.scalars(query.order_by(PlanJob.id.desc()).offset(skip).limit(limit)).all()
    return PlanJobsPublic(data=[PlanJobPublic.model_validate(p) for p in rows], count=count)


@router.get("/plans/{plan_id}", response_model=PlanJobPublic)
def read_plan(db: SessionDep, plan_id: IdPath) -> PlanJob:
    plan = db.get(PlanJob, plan_id)
    if plan is None:
        raise HTTPException(status_code=404, detail=f"plan: no plan job {plan_id}")
    return plan


@router.post("/plans/{plan_id}/cancel", response_model=PlanJobPublic)
def cancel_plan(db: SessionDep, plan_id: IdPath) -> PlanJob:
    """A queued plan job is cancelled at once, a running one within about a second."""
    return cancelled(db, PlanJob, plan_id, "plan", "plan job")


@router.get("/sessions/{session_id}/simulation")
def session_simulation(db: SessionDep, session_id: IdPath) -> dict:
    """Whether the session is a simulated one with a known truth (``armcal simulate`` file or the
    demo, verified by regenerating its joints): ``{"simulated", "preset", "seed"}``."""
    ms = get_session_or_404(db, session_id)
    truth = find_simulation(crud.dataset_of(db, session=ms).joints, ms.filename, ms.name)
    return {"simulated": truth is not None, "preset": truth.preset if truth else None,
            "seed": truth.seed if truth else None}


def _truth(db, job_id: int):
    job, result = finished_result(db, job_id)
    ms = job.session
    dataset = crud.dataset_of(db, session=ms)
    truth = find_simulation(dataset.joints, ms.filename, ms.name)
    if truth is None:
        raise HTTPException(status_code=404, detail=f"truth: session {ms.id} is not a simulated session "
                                                    "(armcal simulate file or demo) with a known truth")
    comparison = truth_comparison(truth, crud.robot_model(ms.robot), result.model_table, dataset.joints)
    return job, comparison


@router.get("/jobs/{job_id}/truth")
def job_truth(db: SessionDep, job_id: IdPath) -> JSONResponse:
    """For a simulated session: each comparable parameter's estimate against the truth, and the
    tool-point distance of the nominal and calibrated geometry from the true one (mm)."""
    _, comparison = _truth(db, job_id)
    return JSONResponse(jsonable(comparison))


@router.get("/jobs/{job_id}/truth/plot")
def job_truth_plot(db: SessionDep, job_id: IdPath) -> JSONResponse:
    """A Plotly figure of estimate minus truth ± 1 sd."""
    job, comparison = _truth(db, job_id)
    title = (f"job {job.id} ({job.algorithm}): estimate − truth ± 1 sd "
             f"({comparison['preset']} seed {comparison['seed']})")
    try:
        return JSONResponse(plots.truth_parameters(title, comparison["parameters"]))
    except plots.NoData as exc:
        raise HTTPException(status_code=404, detail=f"truth: {exc}") from None
