"""Dependencies shared by the routers."""
from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Header, HTTPException, Path
from sqlalchemy.orm import Session

from ..core.config import Settings, get_settings
from ..core.db import get_db

MAX_ID = 2**62
SessionDep = Annotated[Session, Depends(get_db)]
IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def require_token(settings: SettingsDep, authorization: Annotated[str | None, Header()] = None) -> None:
    """With ``ARMCAL_API_TOKEN`` set, require ``Authorization: Bearer <token>``."""
    if settings.api_token and authorization != f"Bearer {settings.api_token}":
        raise HTTPException(status_code=401, detail="authorization: a valid 'Bearer <token>' is needed",
                            headers={"WWW-Authenticate": "Bearer"})
