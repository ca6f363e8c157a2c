"""Robot programs over HTTP: a campaign table as a program (``POST /programs``) and a program
filtered through a job's calibrated model (``POST /jobs/{id}/filter``). The maths is
``calib_core`` (campaign_program, program_filter, robot_programs)."""
from __future__ import annotations

import re
from pathlib import PurePath
from typing import Annotated, Literal

from fastapi import APIRouter, File, Form, HTTPException, UploadFile
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field

from calib_core.robot.campaign_program import read_campaign, write_program
from calib_core.models.frames import parse_frame
from calib_core.io.errors import DatasetError
from calib_core.robot.program_filter import FilterOptions, decode, filter_program
from calib_core.robot.programs import LANGUAGES, CampaignOptions, language_for
from calib_core.models.robots import RobotModelError

from ... import crud
from ...schemas import Number
from ..deps import IdPath, SessionDep
from .models import loaded_model

router = APIRouter(tags=["robot programs"])
Language = Literal["rapid", "urscript", "krl"]


class ProgramIn(BaseModel):
    """A campaign table (CSV with q1..q6: a plan, the ISO 9283 plan or compensated commands) and
    how the program moves."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"example": {
        "csv": "q1,q2,q3,q4,q5,q6\n0,10,20,0,45,0\n", "format": "rapid", "approach": 2.0}})

    csv: str = Field(max_length=5_000_000)
    format: Language
    robot: str = Field("irb120", max_length=200, description="robot id or key")
    angle_unit: Literal["deg", "rad"] = "deg"
    approach: Number = Field(0.0, ge=0, le=30, description="approach each pose from this many degrees below")
    dwell: Number = Field(2.0, ge=0, le=600, description="seconds at each pose for the tracker reading")
    speed: str | None = Field(None, max_length=40,
                              description="RAPID speeddata name, URScript deg/s, KRL percent")
    tool: str | None = Field(None, max_length=40, description="RAPID tooldata / KRL $TOOL")
    wobj: str | None = Field(None, max_length=40, description="RAPID wobjdata / KRL $BASE")
    name: str = Field("ArmCalCampaign", max_length=24)


def robot_or_404(db, ref: str):
    robot = crud.get_robot(db, ref=ref)
    if robot is None:
        raise HTTPException(status_code=404, detail=f"robot: no robot {ref!r}")
    try:
        return crud.robot_model(robot)
    except RobotModelError as exc:
        raise HTTPException(status_code=422, detail=f"robot: {exc}") from None


@router.post("/programs", response_class=Response)
def campaign_program(db: SessionDep, body: ProgramIn) -> Response:
    """The campaign as a RAPID module, URScript or KRL .src (a download): joint moves, an
    optional approach, a dwell and a comment naming each pose."""
    robot = robot_or_404(db, body.robot)
    language = LANGUAGES[body.format]
    try:
        table = read_campaign(body.csv, robot, body.angle_unit)
        text = write_program(language, table, robot, CampaignOptions(
            speed=body.speed, dwell=body.dwell, tool=body.tool, wobj=body.wobj, name=body.name), body.approach)
    except DatasetError as exc:
        raise HTTPException(status_code=422, detail=f"csv: {exc}") from None
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    return Response(text, media_type="text/plain; charset=utf-8", headers={
        "Content-Disposition": f'attachment; filename="{body.name}{language.SUFFIX}"'})


def _frame_field(text: str | None, name: str):
    if text is None or not text.strip():
        return None
    try:
        return parse_frame(text, name)
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None


@router.post("/jobs/{job_id}/filter")
async def filter_job_program(
    db: SessionDep, job_id: IdPath,
    file: Annotated[UploadFile, File(description="RAPID (.mod .prg .sys), URScript (.script) or KRL (.src .dat)")],
    format: Annotated[Language | None, Form(description="default: from the file name's extension")] = None,
    tcp: Annotated[str | None, Form(description="the controller's tool X,Y,Z[,A,B,C] in the flange frame "
                                               "(mm, deg); default the model's calibrated tool point",
                                    max_length=200)] = None,
    frame: Annotated[str | None, Form(description="the work object / base of the targets X,Y,Z[,A,B,C] in the "
                                                 "robot base frame", max_length=200)] = None,
    threshold_mm: Annotated[float, Form(gt=0, le=1e4)] = 2.0,
    threshold_deg: Annotated[float, Form(gt=0, le=180)] = 0.5,
    limit_margin_deg: Annotated[float, Form(ge=0, le=90)] = 2.0,
    branch: Annotated[Literal["program", "nearest"], Form()] = "program",
    download: Annotated[bool, Form(description="answer with the filtered file itself")] = False,
) -> Response:
    """The program with each Cartesian target rewritten so that the nominal controller drives the
    calibrated tool onto it (``calib_core.robot.program_filter``), and the summary: each target's
    correction and flags. Everything else in the file is byte-identical."""
    _, model = loaded_model(db, job_id)
    name = re.sub(r"[^A-Za-z0-9._-]", "_", PurePath(file.filename or "program").name) or "program"
    try:
        language = language_for(format, name)
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    text, encoding = decode(await file.read())
    options = FilterOptions(tcp=_frame_field(tcp, "tcp"), frame=_frame_field(frame, "frame"),
                            threshold_mm=threshold_mm, threshold_deg=threshold_deg,
                            limit_margin_deg=limit_margin_deg, branch=branch)
    try:
        result = await run_in_threadpool(filter_program, model, text, language, options)
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=f"file: {exc}") from None
    stem, suffix = PurePath(name).stem, PurePath(name).suffix or language.SUFFIX
    out_name = f"{stem}-filtered{suffix}"
    if download:
        return Response(result.text.encode(encoding), media_type="text/plain",
                        headers={"Content-Disposition": f'attachment; filename="{out_name}"'})
    return JSONResponse({"filename": out_name, "encoding": encoding, "program": result.text,
                         "summary": result.to_dict()})
