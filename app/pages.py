"""The dashboard's pages (``frontend/``, no build step) and its static files, plotly.js included.

Page addresses are shared as links, keep them: ``/`` sessions, ``/sessions/{id}``, ``/jobs/{id}``,
``/jobs/{id}/compensate``, ``/compare?job_ids=1,2,3``, ``/iso9283?job_id=1``. Each page is one HTML file whose ES module reads the id from the URL and
talks to ``/api/v1``. plotly.js is Plotly's strict bundle vendored in ``frontend/vendor/`` (no CDN:
the dashboard works on a lab network without internet). The strict bundle draws WebGL traces
without generated functions, so it runs under the CSP's ``script-src 'self'`` (no ``unsafe-eval``);
the plotly package's own ``plotly.min.js`` does not (regl's compiled shaders call ``new Function``).
"""
from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, FastAPI, HTTPException
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from .api.deps import IdPath

FRONTEND = Path(__file__).resolve().parents[1] / "frontend"
PLOTLY_JS = FRONTEND / "vendor" / "plotly-strict.min.js"   # its version: frontend/vendor/README.md

router = APIRouter(include_in_schema=False)


def _page(name: str) -> FileResponse:
    return FileResponse(FRONTEND / name, media_type="text/html", headers={"Cache-Control": "no-cache"})


@router.get("/")
def sessions_page() -> FileResponse:
    return _page("index.html")


@router.get("/sessions/{session_id}")
def session_page(session_id: IdPath) -> FileResponse:
    return _page("session.html")


@router.get("/jobs/{job_id}")
def job_page(job_id: IdPath) -> FileResponse:
    return _page("job.html")


@router.get("/jobs/{job_id}/compensate")
def compensate_page(job_id: IdPath) -> FileResponse:
    return _page("compensate.html")


@router.get("/iso9283")
def iso9283_page() -> FileResponse:
    return _page("iso9283.html")


@router.get("/compare")
def compare_page() -> FileResponse:
    return _page("compare.html")


@router.get("/static/vendor/plotly-strict.min.js")
def plotly_js() -> FileResponse:
    if not PLOTLY_JS.is_file():
        raise HTTPException(status_code=404, detail=f"plotly.js: not found at {PLOTLY_JS}")
    return FileResponse(PLOTLY_JS, media_type="text/javascript",
                        headers={"Cache-Control": "public, max-age=86400"})


@router.get("/favicon.ico")
def favicon() -> FileResponse:
    return FileResponse(FRONTEND / "favicon.svg", media_type="image/svg+xml")


def mount(app: FastAPI) -> None:
    """Add the pages and ``/static`` (the frontend folder) to the app."""
    app.include_router(router)
    app.mount("/static", StaticFiles(directory=FRONTEND), name="static")
