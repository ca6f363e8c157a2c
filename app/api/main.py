"""All routers under /api/v1 (the token is checked by app.middleware.Guard, before any body is read)."""
from fastapi import APIRouter

from .routes import (algorithms, compare, iso9283, jobs, login, models, planning, programs, robots, sessions,
                     utils)

api_router = APIRouter()
for module in (utils, login, robots, sessions, jobs, compare, algorithms, models, planning, programs, iso9283):
    api_router.include_router(module.router)
