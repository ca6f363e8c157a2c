"""Measurement sessions: upload (validated before anything is stored), list, samples, delete."""
from __future__ import annotations

import math
from typing import Annotated, Literal

from fastapi import APIRouter, File, Form, HTTPException, Query, UploadFile
from sqlalchemy import select

from ... import crud
from ...models import MeasurementSession, Robot
from ...schemas import SamplePublic, SamplesPublic, SessionPublic, SessionsPublic
from ...uploads import UploadError, parse_triple, read_upload
from ..deps import MAX_ID, IdPath, SessionDep, SettingsDep

router = APIRouter(prefix="/sessions", tags=["sessions"])


def session_public(ms: MeasurementSession) -> SessionPublic:
    return SessionPublic.model_validate({**{c: getattr(ms, c) for c in SessionPublic.model_fields
                                            if c != "robot_key"}, "robot_key": ms.robot.key})


def get_session_or_404(db, session_id: int) -> MeasurementSession:
    ms = db.get(MeasurementSession, session_id)
    if ms is None:
        raise HTTPException(status_code=404, detail=f"session: no session {session_id}")
    return ms


async def _read_limited(file: UploadFile, limit: int) -> bytes:
    content = await file.read(limit + 1)
    if len(content) > limit:
        raise HTTPException(status_code=413, detail=f"file: larger than the upload limit of {limit} bytes")
    return content


@router.post("", response_model=SessionPublic, status_code=201)
async def create_session(
    db: SessionDep, settings: SettingsDep,
    file: Annotated[UploadFile, File(description="CSV (q1..q6, L or x,y,z, optional split) or JSON")],
    robot: Annotated[str, Form(description="robot id or key, e.g. irb120")],
    name: Annotated[str | None, Form(max_length=200)] = None,
    measurement: Annotated[Literal["cable", "position"] | None, Form(description="default: from the columns")] = None,
    angle_unit: Annotated[Literal["deg", "rad"] | None, Form(description="default deg (JSON: its own)")] = None,
    length_unit: Annotated[Literal["mm", "m"] | None, Form(description="default mm (JSON: its own)")] = None,
    anchor: Annotated[str | None, Form(description="cable exit point 'x,y,z' in mm, base frame")] = None,
    tool: Annotated[str | None, Form(description="tool point 'x,y,z' in mm, flange frame")] = None,
    fix_anchor: Annotated[bool, Form()] = False,
    fix_tool: Annotated[bool, Form()] = False,
    fit_offset: Annotated[bool, Form(description="fit the cable's zero offset")] = True,
) -> SessionPublic:
    """Upload a measurement file; it is checked completely before one row is written."""
    robot_row = crud.get_robot(db, ref=robot)
    if robot_row is None:
        known = ", ".join(db.scalars(select(Robot.key).order_by(Robot.key)))
        raise HTTPException(status_code=422, detail=f"robot: unknown robot {robot!r}; known: {known}")
    content = await _read_limited(file, settings.upload_max_bytes)
    try:
        anchor_v, tool_v = parse_triple("anchor", anchor), parse_triple("tool", tool)
        dataset = read_upload(content, filename=file.filename, robot=crud.robot_model(robot_row),
                              measurement=measurement, angle_unit=angle_unit, length_unit=length_unit,
                              anchor=anchor_v, tool=tool_v, fix_anchor=fix_anchor, fix_tool=fix_tool,
                              fit_offset=fit_offset)
    except UploadError as exc:
        raise HTTPException(status_code=422, detail=str(exc)) from None
    ms = crud.create_session(db, name=name or file.filename or "session", robot=robot_row, dataset=dataset,
                             filename=file.filename, anchor=anchor_v, tool=tool_v, fix_anchor=fix_anchor,
                             fix_tool=fix_tool, fit_offset=fit_offset)
    return session_public(ms)


@router.get("", response_model=SessionsPublic)
def read_sessions(db: SessionDep, skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
                  limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> SessionsPublic:
    """Sessions, newest first."""
    rows, count = crud.list_sessions(db, skip=skip, limit=limit)
    return SessionsPublic(data=[session_public(ms) for ms in rows], count=count)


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


@router.delete("/{session_id}")
def delete_session(db: SessionDep, session_id: IdPath) -> dict:
    """Delete the session with its samples, jobs and results (one transaction)."""
    ms = get_session_or_404(db, session_id)
    n_jobs = len(ms.jobs)
    crud.delete_session(db, session=ms)
    return {"message": f"session {session_id} deleted with {n_jobs} job(s)"}
