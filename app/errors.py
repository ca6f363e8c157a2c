"""Errors the service answers as JSON ``{"detail": ...}`` instead of a plain-text 500.

A busy database (a lock held longer than ``db_busy_seconds``, or no free pooled connection)
and a full disk are 503 with ``Retry-After``: nothing was written, the client may retry. Any
other database error (``disk I/O error``, ``database disk image is malformed``) is a 503 too and
a fault (:mod:`app.core.integrity`): writes are refused until an integrity check passes. A
request body nested too deeply is a 422; a 422 whose input holds NaN or Infinity serialises (the
values are shown as text). A bad upload form's 422 is one line naming each field and the values
it allows, not pydantic's list. Anything else is a JSON 500 (see :class:`app.middleware.Guard`).
"""
from __future__ import annotations

import errno
import logging

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DatabaseError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout

from calib_core.jsonable import jsonable

from .core.integrity import GUARD, StorageFault
from .core.storage import StorageFull

log = logging.getLogger("armcal.api")
RETRY = {"Retry-After": "5"}


def database_problem(exc: BaseException) -> str | None:
    """The ``detail`` for a database that is busy or out of space, None for other errors."""
    text = str(getattr(exc, "orig", exc)).lower()
    if "locked" in text or "busy" in text:
        return "database: busy (another writer holds the lock); nothing was written, retry shortly"
    if "full" in text or "no space" in text or getattr(getattr(exc, "orig", None), "errno", None) == errno.ENOSPC:
        return "storage: the disk holding the database is full; nothing was written"
    if "could not connect" in text or "connection refused" in text or "unable to open" in text:
        return f"database: unavailable ({str(getattr(exc, 'orig', exc))[:200]})"
    return None


def _request_id(request: Request) -> str:
    return getattr(request.state, "request_id", "-")


def _safe(value):
    """JSON-able, with NaN / Infinity as strings (a 422 echoing them must still serialise)."""
    if isinstance(value, float) and value != value or value in (float("inf"), float("-inf")):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_safe(v) for v in value]
    return value


def _shown(value) -> str:
    shown = repr(value)
    return shown if len(shown) <= 200 else shown[:197] + "..."


def form_message(errors: list[dict]) -> str:
    """One message for a bad upload form: each field, what was wrong and the values it allows."""
    lines = []
    for e in errors:
        field = ".".join(str(p) for p in e.get("loc", ())[1:]) or "form"
        ctx = e.get("ctx") or {}
        if e.get("type") == "literal_error":
            lines.append(f"{field}: got {_shown(e.get('input'))}; allowed: {ctx.get('expected')}")
        elif e.get("type") == "bool_parsing":
            lines.append(f"{field}: got {_shown(e.get('input'))}; allowed: true or false")
        else:
            lines.append(f"{field}: {e.get('msg')} (got {_shown(e.get('input'))})")
    return "; ".join(lines)


def install(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        if request.headers.get("content-type", "").startswith(("multipart/form-data",
                                                               "application/x-www-form-urlencoded")):
            return JSONResponse({"detail": form_message(exc.errors())}, status_code=422)
        errors = []
        for e in exc.errors():
            e = dict(e)
            e.pop("ctx", None)
            e["input"] = _shown(e.get("input"))
            errors.append(_safe(jsonable(jsonable_encoder(e, custom_encoder={bytes: repr}))))
        return JSONResponse({"detail": errors}, status_code=422)

    @app.exception_handler(DatabaseError)
    async def _database(request: Request, exc: DatabaseError):
        detail = database_problem(exc) if isinstance(exc, OperationalError) else None
        if detail is None:
            log.error("request %s: database error", _request_id(request), exc_info=exc)
            reason = f"{type(exc.orig).__name__}: {str(exc.orig)[:200]}"
            GUARD.report(reason)
            detail = f"database: {reason}; nothing was written, and writes are refused until an integrity check passes"
        return JSONResponse({"detail": detail}, status_code=503, headers=RETRY)

    @app.exception_handler(StorageFault)
    async def _fault(_request: Request, exc: StorageFault):
        return JSONResponse({"detail": str(exc)}, status_code=503, headers=RETRY)

    @app.exception_handler(PoolTimeout)
    async def _pool(_request: Request, _exc: PoolTimeout):
        return JSONResponse({"detail": "database: every pooled connection is busy; retry shortly"},
                            status_code=503, headers=RETRY)

    @app.exception_handler(StorageFull)
    async def _full(_request: Request, exc: StorageFull):
        return JSONResponse({"detail": str(exc)}, status_code=503, headers=RETRY)

    @app.exception_handler(OSError)
    async def _os(request: Request, exc: OSError):
        if exc.errno == errno.ENOSPC:
            return JSONResponse({"detail": "storage: the disk is full; nothing was written"},
                                status_code=503, headers=RETRY)
        log.error("request %s: OS error", _request_id(request), exc_info=exc)
        return JSONResponse({"detail": f"server: {type(exc).__name__}: {exc.strerror or exc} (request "
                                       f"{_request_id(request)})"}, status_code=500)

    @app.exception_handler(RecursionError)
    async def _deep(_request: Request, _exc: RecursionError):
        return JSONResponse({"detail": "body: nested too deeply"}, status_code=422)
