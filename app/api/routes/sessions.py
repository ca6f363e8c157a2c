"""Measurement sessions: upload (validated before anything is stored), list, samples, delete."""
from __future__ import annotations

import io
import math
from typing import Annotated, Literal

import numpy as np
from fastapi import APIRouter, File, Form, HTTPException, Query, UploadFile
from fastapi.responses import JSONResponse, Response
from sqlalchemy import func, select

from calib_core.io.writer import write_csv
from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.measurement import build_model

from ... import crud, session_plots
from ...models import FILENAME_MAX, NAME_MAX, CalibrationJob, CalibrationResult, MeasurementSession, Robot, Sample
from ...schemas import SamplePublic, SamplesPublic, SessionPublic, SessionsPublic
from ...spec_rows import session_setup, setup_row
from ...core.storage import check_free_space
from ...uploads import UploadError, parse_setup, read_upload
from ..deps import MAX_ID, IdPath, SessionDep, SettingsDep

router = APIRouter(prefix="/sessions", tags=["sessions"])


def session_public(ms: MeasurementSession) -> SessionPublic:
    """The session's columns with its setup's fields (those SessionPublic declares)."""
    columns = {c: getattr(ms, c) for c in SessionPublic.model_fields if c in MeasurementSession.__table__.columns}
    return SessionPublic.model_validate({**columns, **setup_row(session_setup(ms)), "robot_key": ms.robot.key})


def get_session_or_404(db, session_id: int) -> MeasurementSession:
    ms = db.get(MeasurementSession, session_id)
    if ms is None:
        raise HTTPException(status_code=404, detail=f"session: no session {session_id}")
    return ms


def _default_name(filename: str | None) -> str:
    """The session's name when the form gives none: the file name, shortened to the one limit."""
    name = filename or "session"
    return name if len(name) <= NAME_MAX else name[:NAME_MAX - 1] + "…"


def _read_limited(file: UploadFile, limit: int) -> bytes:
    file.file.seek(0)
    content = file.file.read(limit + 1)
    if len(content) > limit:
        raise HTTPException(status_code=413, detail=f"file: larger than the upload limit of {limit} bytes")
    return content


@router.post("", response_model=SessionPublic, status_code=201)
def create_session(
    db: SessionDep, settings: SettingsDep,
    file: Annotated[UploadFile | None, File(description="CSV (q1..q6, L or x,y,z, optional split; several targets: "
                                                        "q1..q6, target, x, y, z; poses: q1..q6, x, y, z, "
                                                        "qw, qx, qy, qz or rx, ry, rz) or JSON")] = None,
    robot: Annotated[str | None, Form(description="robot id or key, e.g. irb120 (irb120_mdh, modified DH, "
                                                   "for laser-tracker data of an IRB120)", max_length=200)] = None,
    name: Annotated[str | None, Form(max_length=NAME_MAX)] = None,
    measurement: Annotated[Literal["cable", "position", "pose"] | None,
                           Form(description="default: from the columns")] = None,
    angle_unit: Annotated[Literal["deg", "rad"] | None, Form(description="default deg (JSON: its own)")] = None,
    length_unit: Annotated[Literal["mm", "m"] | None, Form(description="default mm (JSON: its own)")] = None,
    anchor: Annotated[str | None, Form(description="cable exit point 'x,y,z' in mm, base frame", max_length=200)] = None,
    tool: Annotated[str | None, Form(description="tool point 'x,y,z' in mm, flange frame", max_length=200)] = None,
    tools: Annotated[list[str] | None, Form(description="tool point per target 'NAME=x,y,z' in mm, flange frame "
                                                        "(repeat the field; a target without one is guessed "
                                                        "from the data)", max_length=64)] = None,
    orientation_weight: Annotated[str | None, Form(description="pose data: mm per degree of orientation "
                                                               "residual, or 'auto' (default)", max_length=64)] = None,
    fix_anchor: Annotated[bool, Form()] = False,
    fix_tool: Annotated[bool, Form()] = False,
    fit_offset: Annotated[bool, Form(description="fit the cable's zero offset")] = True,
    units_intended: Annotated[bool, Form(description="accept values that look like other units "
                                                     "(e.g. all angles within +-pi in degrees)")] = False,
) -> SessionPublic:
    """Upload a measurement file; it is checked completely before one row is written.

    A plain ``def``: FastAPI runs it in the threadpool, so parsing a large file and writing its
    rows never block the event loop (other requests, ``/health``, the event streams).
    ``file`` and ``robot`` are required; without them the 422 names the field (and the robots)."""
    known = ", ".join(db.scalars(select(Robot.key).order_by(Robot.key)))
    if file is None:
        raise HTTPException(status_code=422, detail="file: missing form field; upload the measurement file "
                                                    "(CSV or JSON) as 'file'")
    if robot is None:
        raise HTTPException(status_code=422, detail=f"robot: missing form field; give a robot key or id, one of "
                                                    f"{known} (irb120_mdh: modified DH, for laser-tracker data "
                                                    "of an IRB120)")
    if file.filename is not None and len(file.filename) > FILENAME_MAX:
        raise HTTPException(status_code=422, detail=f"file: the file name has {len(file.filename)} characters, "
                                                    f"more than {FILENAME_MAX}; rename the file")
    robot_row = crud.get_robot(db, ref=robot)
    if robot_row is None:
        raise HTTPException(status_code=422, detail=f"robot: unknown robot {robot!r}; known: {known}")
    content = _read_limited(file, settings.upload_max_bytes)
    try:
        setup = parse_setup({"anchor": anchor, "tool": tool, "fix_anchor": fix_anchor, "fix_tool": fix_tool,
                             "fit_offset": fit_offset, "tools": [t for t in tools or () if t.strip()],
                             "orientation_weight": orientation_weight or None})
        checked = read_upload(content, filename=file.filename, robot=crud.robot_model(robot_row),
                              measurement=measurement, angle_unit=angle_unit, length_unit=length_unit,
                              setup=setup, units_intended=units_intended)
    except UploadError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    check_free_space(settings)
    ms = crud.create_session(db, name=name or _default_name(file.filename), robot=robot_row,
                             dataset=checked.dataset, filename=file.filename, setup=checked.setup,
                             n_parameters=checked.n_parameters)
    return session_public(ms)


@router.get("", response_model=SessionsPublic)
def read_sessions(db: SessionDep, skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
                  limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> SessionsPublic:
    """Sessions, newest first."""
    rows, count = crud.list_sessions(db, skip=skip, limit=limit)
    return SessionsPublic(data=[session_public(ms) for ms in rows], count=count)


@router.get("/stats")
def read_session_stats(db: SessionDep, skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
                       limit: Annotated[int | None, Query(ge=1, le=1000)] = None) -> dict:
    """Per session: jobs by state and the best run so far (lowest test RMSE, mm; train RMSE when
    a run has no test points). ``{"data": [{"session_id", "n_jobs", "n_succeeded", "n_failed",
    "n_active", "best_job_id", "best_algorithm", "best_rmse", "best_split"}]}``. With ``skip`` /
    ``limit``: the sessions of that page of ``GET /sessions`` (newest first) only."""
    page = select(MeasurementSession.id)
    if limit is not None:
        page = crud.session_order(page).offset(skip).limit(limit)
    counts: dict[int, dict] = {}
    for session_id, status, n in db.execute(select(CalibrationJob.session_id, CalibrationJob.status, func.count())
                                            .where(CalibrationJob.session_id.in_(page.scalar_subquery()))
                                            .group_by(CalibrationJob.session_id, CalibrationJob.status)):
        row = counts.setdefault(session_id, {"session_id": session_id, "n_jobs": 0, "n_succeeded": 0,
                                             "n_failed": 0, "n_active": 0, "best_job_id": None,
                                             "best_algorithm": None, "best_rmse": None, "best_split": None})
        row["n_jobs"] += n
        key = {"succeeded": "n_succeeded", "failed": "n_failed", "queued": "n_active", "running": "n_active"}
        if status in key:
            row[key[status]] += n
    results = db.execute(select(CalibrationJob.session_id, CalibrationJob.id, CalibrationJob.algorithm,
                                CalibrationResult.test_rmse, CalibrationResult.train_rmse)
                         .join(CalibrationResult, CalibrationResult.job_id == CalibrationJob.id)
                         .where(CalibrationJob.session_id.in_(page.scalar_subquery())))
    for session_id, job_id, algorithm, test_rmse, train_rmse in results:
        value, split = (test_rmse, "test") if test_rmse is not None else (train_rmse, "train")
        row = counts.get(session_id)
        if row is None or value is None:
            continue
        if row["best_rmse"] is None or value < row["best_rmse"]:
            row.update(best_job_id=job_id, best_algorithm=algorithm, best_rmse=value, best_split=split)
    return {"data": sorted(counts.values(), key=lambda r: r["session_id"])}


@router.get("/{session_id}", response_model=SessionPublic)
def read_session(db: SessionDep, session_id: IdPath) -> SessionPublic:
    return session_public(get_session_or_404(db, session_id))


@router.get("/{session_id}/samples", response_model=SamplesPublic)
def read_samples(db: SessionDep, session_id: IdPath, skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
                 limit: Annotated[int, Query(ge=1, le=100000)] = 1000) -> SamplesPublic:
    """Poses in upload order: joint angles in degrees, measurements in mm."""
    get_session_or_404(db, session_id)
    rows, count = crud.list_samples(db, session_id=session_id, skip=skip, limit=limit)
    data = [SamplePublic(index=s.index, q=[math.degrees(v) for v in s.joints], values=s.values, split=s.split)
            for s in rows]
    return SamplesPublic(data=data, count=count)


@router.get("/{session_id}/data.csv", response_class=Response)
def download_session(db: SessionDep, session_id: IdPath) -> Response:
    """The session's data as the CSV the upload reads back (deg, mm): one row per pose, the long
    layout (``q1..q6, target, x, y, z``) for several targets, ``x, y, z, qw, qx, qy, qz`` for poses;
    ``split`` when the file had one."""
    ms = get_session_or_404(db, session_id)
    out = io.StringIO()
    write_csv(crud.dataset_of(db, session=ms), out)
    return Response(out.getvalue(), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="session{session_id}.csv"'})


@router.delete("/{session_id}")
def delete_session(db: SessionDep, session_id: IdPath) -> dict:
    """Delete the session with its samples, jobs and results (one transaction). Refused (409)
    while any of its jobs is queued or running: cancel them or let them finish first."""
    ms = get_session_or_404(db, session_id)
    unfinished = sorted(j.id for j in ms.jobs if j.status in ("queued", "running"))
    if unfinished:
        raise HTTPException(status_code=409, detail=(
            f"session: session {session_id} has {len(unfinished)} unfinished job(s) "
            f"({', '.join(map(str, unfinished))}); cancel them or wait until they end, then delete"))
    n_jobs = len(ms.jobs)
    crud.delete_session(db, session=ms)
    return {"message": f"session {session_id} deleted with {n_jobs} job(s)"}


def _session_arrays(db, ms: MeasurementSession):
    rows = db.execute(select(Sample.joints, Sample.values, Sample.split).where(Sample.session_id == ms.id)
                      .order_by(Sample.index)).all()
    joints = np.array([r.joints for r in rows], dtype=float).reshape(len(rows), ms.n_joints)
    values = np.array([r.values for r in rows], dtype=float).reshape(len(rows), -1)
    split = [r.split for r in rows] if ms.has_split else None
    return joints, values, split


def _nominal_points(ms: MeasurementSession, joints: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Target points (N, K, 3) mm in the base frame of the nominal model with the session's tool
    guess: one target's (else the robot file's tool point), or every target's, those without a
    guess guessed from the data as a run's start model does (``build_model``)."""
    robot = crud.robot_model(ms.robot)
    setup = session_setup(ms)
    if ms.targets is None:
        tools = np.asarray(setup.tool if setup.tool is not None else robot.tool, dtype=float)[None]
    else:
        tools = build_model(robot, ms.measurement, joints, values, tool=setup.tool_guess(), targets=ms.targets).tools
    return forward_tools(Chain.from_robot(robot), robot.parameter_vector, joints, tools)[1]


def _range(values: np.ndarray) -> dict:
    return {"min": float(values.min()), "max": float(values.max())} if len(values) else {"min": None, "max": None}


@router.get("/{session_id}/summary")
def read_session_summary(db: SessionDep, session_id: IdPath) -> dict:
    """Points and split (``null`` counts: the split is drawn per job from its ``test_fraction``),
    joint ranges [deg], measurement ranges [mm] (``x[NAME]`` per target; a pose's position),
    nominal tool point ranges [mm] (``x[NAME]`` per target), jobs by state."""
    ms = get_session_or_404(db, session_id)
    joints, values, split = _session_arrays(db, ms)
    degrees = np.degrees(joints)
    point_labels = [f"{c}[{t}]" for t in ms.targets for c in "xyz"] if ms.targets else ["x", "y", "z"]
    labels = ["L"] if ms.measurement == "cable" else point_labels
    xyz = _nominal_points(ms, joints, values).reshape(len(joints), -1) if len(joints) else np.zeros((0, 3))
    jobs = dict(db.execute(select(CalibrationJob.status, func.count()).where(CalibrationJob.session_id == ms.id)
                           .group_by(CalibrationJob.status)).all())
    return {
        "session": session_public(ms).model_dump(mode="json"),
        "n_points": len(joints),
        "split": {"train": None if split is None else split.count("train"),
                  "test": None if split is None else split.count("test"), "from_file": split is not None},
        "joints_deg": [{"name": f"q{j + 1}", "unit": "deg", **_range(degrees[:, j])} for j in range(ms.n_joints)],
        "measurements_mm": [{"name": name, "unit": "mm", **_range(values[:, c])} for c, name in enumerate(labels)],
        "tool_points_mm": [{"name": name, "unit": "mm", **_range(xyz[:, c])} for c, name in enumerate(point_labels)],
        "jobs": jobs,
    }


SESSION_PLOTS = ("positions", "measurements")


@router.get("/{session_id}/plots/{kind}")
def session_plot(db: SessionDep, session_id: IdPath, kind: str) -> JSONResponse:
    """A Plotly figure: ``positions`` (3-D scatter of the nominal points of every target, coloured
    by the cable length, the split or the target) or ``measurements`` (cable length, x/y/z of every
    target, or a pose's position and orientation rx/ry/rz in degrees, per point)."""
    if kind not in SESSION_PLOTS:
        raise HTTPException(status_code=404, detail=f"kind: unknown plot {kind!r}; known: {', '.join(SESSION_PLOTS)}")
    ms = get_session_or_404(db, session_id)
    dataset = crud.dataset_of(db, session=ms)
    split = None if dataset.split is None else list(dataset.split)
    if kind == "positions":
        points = _nominal_points(ms, dataset.joints, dataset.measurements)
        what = "cable length" if ms.measurement == "cable" else ("target" if ms.targets else
                                                                 "split" if split else "points")
        fig = session_plots.session_positions(f"nominal tool positions (base frame), coloured by {what}", points,
                                              split, dataset.measurements, ms.measurement, ms.targets)
    else:
        title = {"cable": "cable length per point", "pose": "measured pose per point"}.get(
            ms.measurement, "measured position per point")
        fig = session_plots.session_measurements(title, dataset)
    return JSONResponse(fig)
