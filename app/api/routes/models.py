"""Using a job's calibrated model: download, predict, compensate, validate on another session;
upload templates. The maths is ``calib_core`` (model_file, export, compensate, validate)."""
from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import JSONResponse, Response
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict
from sqlalchemy import func, select

from calib_core.use.compensate import compensate, read_table
from calib_core.use.export import export as export_model
from calib_core.use.export import export_summary
from calib_core.io.errors import DatasetError
from calib_core.use.model_file import CalibratedModel
from calib_core.use.validate import validate

from ... import crud, export, plots
from ...models import CalibratedModelFile, CalibrationJob, MeasurementSession, Validation
from ...schemas import Integer, Number
from ..deps import MAX_ID, IdPath, SessionDep

router = APIRouter(tags=["models"])

MAX_ROWS = 100_000
COMPENSATE_MAX_ROWS = 10_000      # each target is an iterative solve: the row budget of one request


def finished_result(db, job_id: int):
    """The succeeded job and its result, else 404 / 409 naming the job's state."""
    job = db.get(CalibrationJob, job_id)
    if job is None:
        raise HTTPException(status_code=404, detail=f"job: no job {job_id}")
    if job.status != "succeeded" or job.result is None:
        reason = f": {job.error}" if job.error else ""
        raise HTTPException(status_code=409, detail=f"job: job {job_id} is {job.status}{reason}; "
                                                    "a model exists once it has succeeded")
    return job, job.result


def stored_document(db, job_id: int) -> tuple[Any, dict]:
    """The job and its model file document, or 409/404 naming why there is none."""
    job, _ = finished_result(db, job_id)
    row = db.scalar(select(CalibratedModelFile).where(CalibratedModelFile.job_id == job_id))
    if row is None:
        raise HTTPException(status_code=404, detail=f"model: job {job_id} has no stored model file (it finished "
                                                    "before ArmCal kept model files); run it again")
    if row.data is None:
        raise HTTPException(status_code=409, detail=f"model: job {job_id}'s model could not be saved: {row.error}")
    return job, row.data


def loaded_model(db, job_id: int) -> tuple[Any, CalibratedModel]:
    job, doc = stored_document(db, job_id)
    return job, CalibratedModel(doc)


@router.get("/jobs/{job_id}/model")
def job_model(db: SessionDep, job_id: IdPath) -> JSONResponse:
    """The calibrated model file (``calib_core.use.model_file``): geometry, setup and any non-geometric part."""
    job, doc = stored_document(db, job_id)
    return JSONResponse(export.model_download(job, doc),
                        headers={"Content-Disposition": f'attachment; filename="job{job_id}-model.json"'})


def model_export_response(db, job_id: int, fmt: str) -> Response:
    """``/jobs/{id}/export?format=urdf|dh-csv|model`` (the job router's export delegates here)."""
    _, model = loaded_model(db, job_id)
    text = export_model(model, "json" if fmt == "model" else fmt)
    media, ext = export.MODEL_FORMATS[fmt]
    name = f"job{job_id}-model.{ext}" if fmt == "model" else f"job{job_id}.{ext}"
    return Response(text, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"'})


@router.get("/jobs/{job_id}/export-geometry")
def job_export_geometry(db: SessionDep, job_id: IdPath) -> dict:
    """What the URDF and DH table hold: ``source`` ('method', 'fitted', 'lm' or 'geometric part'), the
    ``note`` they carry, and the test RMSE (mm) of that geometry beside the whole method's and lm's
    (``test_rmse``: export, method, lm, fitted), the training RMSE that chose it (``train_rmse``)."""
    _, model = loaded_model(db, job_id)
    return export_summary(model)


Rows = Annotated[list[list[Number]], Field(max_length=MAX_ROWS)]
Tool = Annotated[list[Number], Field(min_length=3, max_length=3)] | None
TOOL_HELP = ("another tool point (x, y, z mm in the flange frame): predicted from what transfers "
             "(the answer's 'transfer' says what)")
# checked while the list is validated: a longer one stops there, before its rows are converted
CompensateRows = Annotated[list[list[Number]], Field(max_length=COMPENSATE_MAX_ROWS)]


class PredictIn(BaseModel):
    """Joint angles, one row per pose (``q1..qn``), or the same as CSV text."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"example": {"joints": [[0, 10, -20, 0, 45, 0]]}})

    joints: Rows | None = None
    csv: str | None = Field(default=None, max_length=20_000_000)
    angle_unit: Literal["deg", "rad"] = "deg"
    tool: Tool = Field(default=None, description=TOOL_HELP)


class CompensateIn(BaseModel):
    """Target points (x, y, z in the robot base frame) and optional nominal joint solutions."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"example": {
        "targets": [[400.0, 0.0, 500.0]], "joints": [[0, 10, -20, 0, 45, 0]]}})

    targets: CompensateRows | None = None
    joints: CompensateRows | None = None
    csv: str | None = Field(default=None, max_length=20_000_000,
                            description="CSV text with x,y,z and optional q1..q6 instead of the arrays")
    angle_unit: Literal["deg", "rad"] = "deg"
    length_unit: Literal["mm", "m"] = "mm"
    damping: Number = Field(default=1.0, gt=0, le=1000, description="damped least squares lambda [mm]")
    start: list[Number] | None = Field(default=None, max_length=64, description=(
        "without nominal solutions: the pose (angle_unit) the nominal inverse kinematics starts from and "
        "prefers; default the zero pose"))
    max_change_deg: Number = Field(default=1.0, gt=0, le=360, description="flag a change from nominal above this [deg]")
    nominal_tolerance_mm: Number = Field(default=3.0, gt=0, le=1e4, description=(
        "flag a nominal solution whose nominal tool point misses its target by more [mm]"))
    tool: Tool = Field(default=None, description=TOOL_HELP)


def _array(rows, name: str, width: int, scale: float):
    bad = next((i for i, r in enumerate(rows or []) if len(r) != width), None)
    if bad is not None:
        raise HTTPException(status_code=422, detail=f"{name}[{bad}]: expected {width} numbers per row")
    with np.errstate(over="ignore"):
        a = np.asarray(rows, dtype=float).reshape(-1, width) * scale
    if not np.all(np.isfinite(a)):
        raise HTTPException(status_code=422, detail=f"{name}: must be finite numbers")
    if len(a) == 0:
        raise HTTPException(status_code=422, detail=f"{name}: give at least one row")
    return a


def _user_error(exc: Exception) -> HTTPException:
    return HTTPException(status_code=422, detail=str(exc))


@router.post("/jobs/{job_id}/predict")
def job_predict(db: SessionDep, job_id: IdPath, body: PredictIn) -> JSONResponse:
    """Calibrated tool points (mm, robot base frame) for joint angles (at most 100,000 rows).

    Plain ``def`` routes returning a rendered response: the model, the maths and the JSON encoding
    all run in the threadpool, never on the event loop (``/health`` and streams go on)."""
    _, model = loaded_model(db, job_id)
    nj = model.robot.n_joints
    try:
        if body.csv is not None:
            joints, _ = read_table(body.csv, nj, targets=False, angle_unit=body.angle_unit)
        else:
            joints = _array(body.joints, "joints", nj, np.pi / 180 if body.angle_unit == "deg" else 1.0)
        points = model.tool_positions(joints, body.tool)
    except (DatasetError, ValueError) as exc:
        raise _user_error(exc) from None
    inside = model.in_region(joints)
    return JSONResponse({"frame": "robot base", "unit": "mm", "prediction": model.tool_prediction,
                         "points": points.tolist(), "in_region": None if inside is None else inside.tolist(),
                         "tool": body.tool, "transfer": model.transfer if body.tool is not None else None})



def _within_budget(n: int) -> None:
    if n > COMPENSATE_MAX_ROWS:
        raise HTTPException(status_code=422, detail=f"csv: {n} target rows, more than the {COMPENSATE_MAX_ROWS} one "
                                                    "request may compensate; send them in parts")


@router.post("/jobs/{job_id}/compensate")
def job_compensate(db: SessionDep, job_id: IdPath, body: CompensateIn) -> JSONResponse:
    """Joint commands whose calibrated prediction reaches each target, with the remaining predicted
    error; ``csv`` in the answer is the table the dashboard downloads. At most 10,000 targets per
    request (each is an iterative solve)."""
    _, model = loaded_model(db, job_id)
    nj = model.robot.n_joints
    try:
        if body.csv is not None:
            start, targets = read_table(body.csv, nj, targets=True, angle_unit=body.angle_unit,
                                        length_unit=body.length_unit)
            _within_budget(len(targets))
        else:
            targets = _array(body.targets, "targets", 3, 1000.0 if body.length_unit == "m" else 1.0)
            start = None if body.joints is None else _array(body.joints, "joints", nj,
                                                            np.pi / 180 if body.angle_unit == "deg" else 1.0)
            if start is not None and len(start) != len(targets):
                raise HTTPException(status_code=422, detail=f"joints: {len(start)} rows for {len(targets)} targets")
        start_pose = None
        if body.start is not None:
            if start is not None:
                raise HTTPException(status_code=422, detail="start: the request gives nominal solutions "
                                                            "(joints); start is for the nominal inverse kinematics")
            if len(body.start) != nj:
                raise HTTPException(status_code=422, detail=f"start: expected {nj} joint angles, got {len(body.start)}")
            start_pose = _array([body.start], "start", nj, np.pi / 180 if body.angle_unit == "deg" else 1.0)[0]
        result = compensate(model, targets, start, start_pose=start_pose, damping=body.damping,
                            max_change_deg=body.max_change_deg, nominal_tolerance_mm=body.nominal_tolerance_mm,
                            tool=body.tool)
    except (DatasetError, ValueError) as exc:
        raise _user_error(exc) from None
    return JSONResponse({**result.to_dict(), "csv": result.to_csv(),
                         "transfer": model.transfer if body.tool is not None else None})


class ValidateIn(BaseModel):
    """The session to score the model on, and whether the sensor's set-up is registered on it."""

    model_config = ConfigDict(extra="forbid")

    session_id: Integer = Field(ge=1, le=MAX_ID)
    keep_frame: Annotated[bool, Strict()] = Field(default=False, description=(
        "3-D data: keep the stored tracker frame (default: register it on the session, 6 DoF)"))
    sensor_moved: Annotated[bool, Strict()] = Field(default=False, description=(
        "cable data: register the anchor and cable offset on the session (default: keep them)"))


class ValidationPublic(BaseModel):
    """A validation; ``data`` is the ``armcal validate --json`` object (points left out in lists)."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    job_id: int
    session_id: int
    rmse: float | None
    created_at: datetime
    data: dict[str, Any]


class ValidationsPublic(BaseModel):
    data: list[ValidationPublic]
    count: int


@router.post("/jobs/{job_id}/validate", response_model=ValidationPublic, status_code=201)
def job_validate(db: SessionDep, job_id: IdPath, body: ValidateIn) -> Validation:
    """Score the job's model on another session of the same robot, the tracker frame registered on it
    (or the stored one kept: ``keep_frame``; cable: the anchor registered with ``sensor_moved``), beside
    the nominal robot (``data.baseline``), with ``data.registration`` and ``data.warnings``; stored and listed."""
    job, model = loaded_model(db, job_id)
    ms = db.get(MeasurementSession, body.session_id)
    if ms is None:
        raise HTTPException(status_code=404, detail=f"session_id: no session {body.session_id}")
    if ms.robot.key != job.session.robot.key:
        raise HTTPException(status_code=422, detail=f"session_id: session {ms.id} is robot {ms.robot.key!r}, "
                                                    f"the model is {job.session.robot.key!r}")
    data = crud.dataset_of(db, session=ms)
    try:
        report = validate(model, data, keep_frame=body.keep_frame, sensor_moved=body.sensor_moved,
                          same_session=ms.id == job.session_id)
    except (DatasetError, ValueError) as exc:
        raise HTTPException(status_code=422, detail=f"session_id: {exc}") from None
    row = Validation(job_id=job_id, session_id=ms.id, rmse=report["metrics"]["all"]["rmse"], data=report)
    db.add(row)
    db.commit()
    return row


def _summary(v: Validation) -> ValidationPublic:
    return ValidationPublic(id=v.id, job_id=v.job_id, session_id=v.session_id, rmse=v.rmse,
                            created_at=v.created_at, data={k: x for k, x in v.data.items() if k != "points"})


@router.get("/jobs/{job_id}/validations", response_model=ValidationsPublic)
def job_validations(db: SessionDep, job_id: IdPath,
                    skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
                    limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> ValidationsPublic:
    """The job's validations, newest first, without their per-point lists."""
    finished_result(db, job_id)
    query = select(Validation).where(Validation.job_id == job_id)
    count = db.scalar(select(func.count()).select_from(query.subquery()))
    rows = db.scalars(query.order_by(Validation.id.desc()).offset(skip).limit(limit)).all()
    return ValidationsPublic(data=[_summary(v) for v in rows], count=count)


def _validation(db, job_id: int, validation_id: int) -> Validation:
    v = db.get(Validation, validation_id)
    if v is None or v.job_id != job_id:
        raise HTTPException(status_code=404, detail=f"validation: job {job_id} has no validation {validation_id}")
    return v


@router.get("/jobs/{job_id}/validations/{validation_id}", response_model=ValidationPublic)
def job_validation(db: SessionDep, job_id: IdPath, validation_id: IdPath) -> Validation:
    return _validation(db, job_id, validation_id)


@router.get("/jobs/{job_id}/validations/{validation_id}/plots/{kind}")
def validation_plot(db: SessionDep, job_id: IdPath, validation_id: IdPath, kind: str) -> JSONResponse:
    """Per-point figures of a validation: kinds in the 404 message."""
    kinds = {**plots.VALIDATION_PLOTS, **plots.VALIDATION_POSITION_PLOTS}
    if kind not in kinds:
        raise HTTPException(status_code=404, detail=f"kind: unknown plot {kind!r}; known: {', '.join(kinds)}")
    v = _validation(db, job_id, validation_id)
    try:
        if kind in plots.VALIDATION_POSITION_PLOTS:
            return JSONResponse(plots.VALIDATION_POSITION_PLOTS[kind](
                v, crud.workspace_points(db, v.job_id, v.session_id)))
        return JSONResponse(plots.VALIDATION_PLOTS[kind](v))
    except plots.NoData as exc:
        raise HTTPException(status_code=404, detail=f"kind: {exc}") from None


@router.get("/templates/session.{fmt}")
def session_template(fmt: Literal["csv", "json"],
                     measurement: Literal["cable", "position", "targets", "pose"] = "cable") -> Response:
    """An upload template with the columns and three example rows (mm, deg); ``targets`` (a long
    CSV: one row per pose and target) and ``pose`` (position and quaternion) as CSV only."""
    if fmt == "json" and measurement in ("targets", "pose"):
        raise HTTPException(status_code=422, detail=f"fmt: the {measurement} template is a CSV; ask for session.csv")
    media = "text/csv" if fmt == "csv" else "application/json"
    return Response(export.session_template(measurement, fmt), media_type=media,
                    headers={"Content-Disposition": f'attachment; filename="armcal-{measurement}-template.{fmt}"'})
