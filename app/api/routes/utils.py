"""Health of the API, its database and its queue backend."""
from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from sqlalchemy import text

from ...schemas import Health
from ..deps import SessionDep, SettingsDep

router = APIRouter(tags=["health"])


def _version() -> str:
    try:
        return version("armcal")
    except PackageNotFoundError:
        return "unknown"


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(db: SessionDep, settings: SettingsDep):
    try:
        db.execute(text("SELECT 1"))
        database = "ok"
    except Exception as exc:  # noqa: BLE001 - reported, not raised
        database = f"error: {exc}"
    body = Health(status="ok" if database == "ok" else "error", database=database, queue=settings.queue,
                  version=_version())
    return JSONResponse(body.model_dump(), status_code=200 if database == "ok" else 503)
