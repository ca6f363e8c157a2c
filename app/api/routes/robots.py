"""Robot models: the shipped ones and users' model files."""
from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query
from sqlalchemy import func, select

from calib_core.models.robots import RobotModelError, parse_robot

from ... import crud
from ...models import Robot
from ...schemas import RobotCreate, RobotPublic, RobotsPublic
from ..deps import MAX_ID, SessionDep

router = APIRouter(prefix="/robots", tags=["robots"])


@router.get("", response_model=RobotsPublic)
def read_robots(db: SessionDep, skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
                limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> RobotsPublic:
    count = db.scalar(select(func.count()).select_from(Robot))
    rows = db.scalars(select(Robot).order_by(Robot.id).offset(skip).limit(limit)).all()
    return RobotsPublic(data=[RobotPublic.model_validate(r) for r in rows], count=count)


@router.post("", response_model=RobotPublic, status_code=201)
def create_robot(db: SessionDep, robot_in: RobotCreate) -> Robot:
    """Store a robot model file (validated by ``calib_core.models.robots.parse_robot``)."""
    try:
        model = parse_robot(robot_in.model_dump(exclude_none=True))
    except RobotModelError as exc:
        raise HTTPException(status_code=422, detail=f"robot: {exc}") from None
    except (TypeError, OverflowError) as exc:      # e.g. an integer too large for a float
        raise HTTPException(status_code=422, detail=f"robot: a value is not a usable number ({exc})") from None
    if crud.get_robot(db, ref=model.key) is not None:
        raise HTTPException(status_code=409, detail=f"key: a robot {model.key!r} exists already")
    return crud.create_robot(db, model=model)


@router.get("/{robot_ref}", response_model=RobotPublic)
def read_robot(db: SessionDep, robot_ref: str) -> Robot:
    """A robot by id or key (``irb120``)."""
    robot = crud.get_robot(db, ref=robot_ref)
    if robot is None:
        raise HTTPException(status_code=404, detail=f"robot: no robot {robot_ref!r}")
    return robot
