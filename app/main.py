"""The FastAPI application: REST under /api/v1, OpenAPI at /docs and /redoc.

The docs pages load Swagger UI and ReDoc from the installed ``fastapi-offline`` package
(under /static-offline-docs), not from a CDN: lab PCs are often offline.
"""
from __future__ import annotations

import threading
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi_offline import FastAPIOffline
from sqlalchemy import text

from . import crud, errors, pages
from calib_core.methods import REGISTRY

from .api.main import api_router
from .api.routes.algorithms import describe
from .core.config import get_settings
from .core.db import session_factory
from .core.integrity import GUARD
from .middleware import Guard

API_PREFIX = "/api/v1"


def _select_one() -> str:
    with session_factory()() as db:
        db.execute(text("SELECT 1"))
    return "ok"


@asynccontextmanager
async def lifespan(_app: FastAPI):
    with session_factory()() as db:
        crud.sync_builtin_robots(db)
    for key in REGISTRY:          # import the methods now, not on the first page visit
        describe(key)
    settings = get_settings()
    GUARD.enforcing = True        # this process answers writes: a database fault refuses them
    stop = threading.Event()
    threading.Thread(target=GUARD.run_checks, name="integrity", daemon=True,
                     args=(settings.database_url, _select_one, settings.integrity_check_seconds, stop)).start()
    yield
    stop.set()


def create_app() -> FastAPI:
    """The app; the schema must be at head (``armcal db upgrade``; ``armcal serve`` does it)."""
    application = FastAPIOffline(title="ArmCal", summary="Robot arm kinematic calibration service",
                                 version="0.1.0", openapi_url=f"{API_PREFIX}/openapi.json",
                                 docs_url="/docs", redoc_url="/redoc", lifespan=lifespan)
    application.include_router(api_router, prefix=API_PREFIX)
    pages.mount(application)
    errors.install(application)
    application.add_middleware(Guard)
    return application


app = create_app()
