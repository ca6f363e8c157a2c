"""ISO 9283 over HTTP: the test plan (``POST /iso9283/plan``) and the report of a measured campaign
(``POST /iso9283/report``, JSON with the figures, or the printable HTML). The maths is
``calib_core`` (iso9283_plan, iso9283, iso9283_html)."""
from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, File, Form, HTTPException, UploadFile
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field

from calib_core.robot.campaign_program import read_campaign, write_program
from calib_core.models.frames import frame_from_xyzabc, parse_frame
from calib_core.io.errors import DatasetError
from calib_core.robot.iso9283 import iso_report, read_measurements
from calib_core.robot.iso9283_html import report_html
from calib_core.robot.iso9283_plan import PLANES, plan_iso
from calib_core.robot.programs import LANGUAGES, CampaignOptions

from ... import iso9283_plots
from ...schemas import Integer, Number
from ..deps import MAX_ID, SessionDep
from .models import loaded_model
from .programs import robot_or_404

router = APIRouter(prefix="/iso9283", tags=["iso 9283"])


class PlanIn(BaseModel):
    """The ISO 9283 test to plan (lengths mm, angles deg)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"example": {"robot": "irb120", "tcp": [0, 0, 118]}})

    robot: str = Field("irb120", max_length=200, description="robot id or key")
    cube_size: Number | None = Field(None, gt=0, le=10_000, description="edge of the cube; default the largest")
    plane: Literal[tuple(PLANES)] = "C1-C2-C7-C8"
    cycles: Integer = Field(30, ge=2, le=1000)
    tcp: list[Number] | None = Field(None, min_length=3, max_length=6,
                                    description="the test tool X,Y,Z[,A,B,C] in the flange frame")
    orientation: list[Number] | None = Field(None, min_length=3, max_length=3,
                                            description="held tool orientation A,B,C (ZYX); default tool down")
    limit_share: Number = Field(0.95, gt=0, le=1)
    floor: Number = Field(80.0, ge=-5000, le=5000)
    format: Literal["json", "csv", "rapid", "urscript", "krl"] = "json"
    approach: Number = Field(0.0, ge=0, le=30)
    dwell: Number = Field(2.0, ge=0, le=600)
    speed: str | None = Field(None, max_length=40)
    tool: str | None = Field(None, max_length=40)
    wobj: str | None = Field(None, max_length=40)


@router.post("/plan")
async def iso_plan(db: SessionDep, body: PlanIn) -> Response:
    """The ISO cube (checked inside the joint limits with the orientation held), P1-P5 and the
    cycles as joint angles: JSON (with the plan table as ``csv``), the table, or a program."""
    robot = robot_or_404(db, body.robot)
    if body.tcp is not None and len(body.tcp) not in (3, 6):
        raise HTTPException(status_code=422, detail="tcp: expected X,Y,Z or X,Y,Z,A,B,C")
    tcp = None if body.tcp is None else frame_from_xyzabc(body.tcp)
    orientation = None if body.orientation is None else frame_from_xyzabc([0, 0, 0, *body.orientation])[:3, :3]
    try:
        plan = await run_in_threadpool(plan_iso, robot, tcp=tcp, orientation=orientation, size=body.cube_size,
                                       plane=body.plane, cycles=body.cycles, limit_share=body.limit_share,
                                       floor=body.floor)
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    table = plan.to_csv()
    if body.format == "json":
        return JSONResponse({**plan.to_dict(), "csv": table})
    if body.format == "csv":
        return Response(table, media_type="text/csv",
                        headers={"Content-Disposition": f'attachment; filename="iso9283-{robot.key}.csv"'})
    language = LANGUAGES[body.format]
    try:
        text = write_program(language, read_campaign(table, robot), robot, CampaignOptions(
            speed=body.speed, dwell=body.dwell, tool=body.tool, wobj=body.wobj, name="ArmCalIso9283",
            source=f"ISO 9283 plan of {robot.key}"), body.approach)
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    return Response(text, media_type="text/plain; charset=utf-8", headers={
        "Content-Disposition": f'attachment; filename="iso9283-{robot.key}{language.SUFFIX}"'})


async def _measurements(upload: UploadFile, field: str, n_joints: int):
    try:
        text = (await upload.read()).decode("utf-8-sig")
    except UnicodeDecodeError:
        raise HTTPException(status_code=422, detail=f"{field}: not UTF-8 text") from None
    try:
        return read_measurements(text, n_joints)
    except DatasetError as exc:
        raise HTTPException(status_code=422, detail=f"{field}: {exc}") from None


@router.post("/report")
async def iso_report_route(
    db: SessionDep,
    measurements: Annotated[UploadFile, File(description="CSV: pose, cycle, x_c, y_c, z_c, x, y, z [, a_c, b_c, c_c, "
                                                         "a, b, c] [, q1..q6] (mm, deg, base frame)")],
    after: Annotated[UploadFile | None, File(description="the same campaign with compensated commands")] = None,
    job_id: Annotated[int | None, Form(ge=1, le=MAX_ID, description="a job whose model predicts the compensated "
                                                                     "campaign (needs q1..q6)")] = None,
    tcp: Annotated[str | None, Form(max_length=200, description="measured tool X,Y,Z[,A,B,C] for the model")] = None,
    format: Annotated[Literal["json", "html"], Form()] = "json",
    title: Annotated[str, Form(max_length=200)] = "",
) -> Response:
    """AP_p, AP_x/y/z, RP_l (and AP_a/b/c, RP_a/b/c with orientation) per pose, before and after
    compensation: ``report`` and the ``figures`` (plotly JSON), or the printable HTML report."""
    model = loaded_model(db, job_id)[1] if job_id is not None else None
    nj = model.robot.n_joints if model is not None else 6
    before = await _measurements(measurements, "measurements", nj)
    second = await _measurements(after, "after", nj) if after is not None and after.filename else None
    try:
        frame = None if not tcp else parse_frame(tcp, "tcp")
        report = await run_in_threadpool(iso_report, before, model=model, after=second, tcp=frame)
    except ValueError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    if job_id is not None:
        report["model"]["job_id"] = job_id
    if format == "html":
        name = title or (measurements.filename or "measurements")
        return HTMLResponse(report_html(report, title=name), headers={
            "Content-Disposition": 'attachment; filename="iso9283-report.html"'})
    return JSONResponse({"report": report, "figures": iso9283_plots.iso_figures(report)})

