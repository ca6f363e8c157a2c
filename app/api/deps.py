"""Dependencies shared by the routers."""
from __future__ import annotations

import hmac
from typing import Annotated
from urllib.parse import unquote

from fastapi import Cookie, Depends, Header, HTTPException, Path
from sqlalchemy.orm import Session

from ..core.config import Settings, get_settings
from ..core.db import get_db

MAX_ID = 2**62
SessionDep = Annotated[Session, Depends(get_db)]
IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


TOKEN_COOKIE = "armcal_token"


def require_token(settings: SettingsDep, authorization: Annotated[str | None, Header()] = None,
                  cookie_token: Annotated[str | None, Cookie(alias=TOKEN_COOKIE)] = None) -> None:
    """With ``ARMCAL_API_TOKEN`` set, require ``Authorization: Bearer <token>`` (scripts) or the
    dashboard's ``armcal_token`` cookie (URL-encoded, set by the page as SameSite=Strict, so
    EventSource streams and download links carry it too)."""
    if not settings.api_token:
        return
    given = [unquote(cookie_token)] if cookie_token else []
    if authorization and authorization.startswith("Bearer "):
        given.append(authorization.removeprefix("Bearer "))
    if not any(hmac.compare_digest(g.encode(), settings.api_token.encode()) for g in given):
        raise HTTPException(status_code=401, detail="authorization: a valid 'Bearer <token>' is needed",
                            headers={"WWW-Authenticate": "Bearer"})
