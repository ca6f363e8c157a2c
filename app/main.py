"""The FastAPI application: REST under /api/v1, OpenAPI at /docs."""
from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI

from . import crud, pages
from .api.main import api_router
from .core.db import session_factory

API_PREFIX = "/api/v1"


@asynccontextmanager
async def lifespan(_app: FastAPI):
    with session_factory()() as db:
        crud.sync_builtin_robots(db)
    yield


def create_app() -> FastAPI:
    """The app; the schema must be at head (``armcal db upgrade``; ``armcal serve`` does it)."""
    application = FastAPI(title="ArmCal", summary="Robot arm kinematic calibration service",
                          version="0.1.0", openapi_url=f"{API_PREFIX}/openapi.json", docs_url="/docs",
                          lifespan=lifespan)
    application.include_router(api_router, prefix=API_PREFIX)
    pages.mount(application)
    return application


app = create_app()
