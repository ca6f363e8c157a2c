"""All routers under /api/v1 (the token is checked by app.middleware.Guard, before any body is read)."""
from fastapi import APIRouter

from .routes import algorithms, compare, jobs, login, models, planning, robots, sessions, utils

api_router = APIRouter()
for module in (utils, login, robots, sessions, jobs, compare, algorithms, models, planning):
    api_router.include_router(module.router)
