"""All routers under /api/v1."""
from fastapi import APIRouter, Depends

from .deps import require_token
from .routes import algorithms, compare, jobs, models, robots, sessions, utils

api_router = APIRouter()
api_router.include_router(utils.router)
for module in (robots, sessions, jobs, compare, algorithms, models):
    api_router.include_router(module.router, dependencies=[Depends(require_token)])
from .routes import planning  # noqa: E402  (campaign planning and simulation truth, issue 14)
api_router.include_router(planning.router, dependencies=[Depends(require_token)])
from .routes import iso9283, programs  # noqa: E402  (robot programs and ISO 9283, issue 24)
for module in (programs, iso9283):
    api_router.include_router(module.router, dependencies=[Depends(require_token)])
