"""Campaign planning and simulation truth: ``POST /sessions/{id}/plan``, ``GET /jobs/{id}/truth``."""
from __future__ import annotations

from typing import Literal

import numpy as np
from fastapi import APIRouter, HTTPException
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field, field_validator

from calib_core.plan_cli import poses_csv
from calib_core.planning import DEFAULT_CABLE_RANGE, PlanSetup, plan_poses
from calib_core.simulate import find_simulation, truth_comparison

from ... import crud, plots
from ..deps import IdPath, SessionDep
from .jobs import finished_result
from .sessions import get_session_or_404

router = APIRouter(tags=["planning"])


class PlanRequest(BaseModel):
    """What to plan: ``n`` poses added to the session's poses (lengths mm, base frame)."""

    model_config = ConfigDict(extra="forbid")

    n: int = Field(ge=1, le=500, description="number of new poses")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="candidate poses and restarts")
    floor: float = Field(80.0, ge=-5000, le=5000, description="lowest tool height, mm")
    cable_range: tuple[float, float] = Field(DEFAULT_CABLE_RANGE, description="shortest, longest cable, mm")
    limit_share: float = Field(0.9, gt=0, le=1, description="share of each joint range used")
    criterion: Literal["D", "A"] = Field("D", description="D-optimality (= O1) or A-optimality")
    model: Literal["geometric", "physical"] = Field(
        "physical", description="the fit the plan is for: physical (phys, em: also gravity compliance and "
                                "joint harmonics) or geometric (lm and the other geometric methods)")
    candidates: int = Field(3000, ge=100, le=20000, description="random feasible candidate poses")
    format: Literal["json", "csv"] = "json"

    @field_validator("cable_range")
    @classmethod
    def _range(cls, value):
        if not 0 <= value[0] < value[1] <= 100_000:
            raise ValueError("expected 0 <= shortest < longest <= 100000 mm")
        return value


@router.post("/sessions/{session_id}/plan")
def plan_session(db: SessionDep, session_id: IdPath, body: PlanRequest) -> Response:
    """``n`` more poses for the session (D- or A-optimal with its poses), and the observability
    indices of the session plus the plan against the session plus as many random poses.

    ``format=csv`` returns the poses as ``q1..qn`` in degrees (a download)."""
    ms = get_session_or_404(db, session_id)
    dataset = crud.dataset_of(db, session=ms)
    robot = crud.robot_model(ms.robot)
    setup = PlanSetup(measurement=ms.measurement, anchor=None if ms.anchor is None else tuple(ms.anchor),
                      tool=None if ms.tool is None else tuple(ms.tool), floor=body.floor,
                      cable_range=tuple(body.cable_range), limit_share=body.limit_share,
                      fit_anchor=not ms.fix_anchor, fit_tool=not ms.fix_tool, fit_offset=ms.fit_offset,
                      model=body.model)
    try:
        plan = plan_poses(robot, setup, body.n, existing=dataset, seed=body.seed,
                          n_candidates=body.candidates, criterion=body.criterion)
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    if body.format == "csv":
        return Response(poses_csv(np.degrees(plan.joints)), media_type="text/csv",
                        headers={"Content-Disposition":
                                 f'attachment; filename="session{session_id}-plan{body.n}.csv"'})
    return JSONResponse({"session_id": session_id, "criterion": body.criterion, "model": body.model,
                         **plan.to_dict()})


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
    return JSONResponse(crud.jsonable(comparison))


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
