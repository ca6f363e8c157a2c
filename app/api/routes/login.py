"""The dashboard's login: the form posts the token, the answer sets the session cookie (app.auth)."""
from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import APIRouter, Form, HTTPException, Request, Response

from ...auth import cookie_header, logout_header
from ..deps import SettingsDep

router = APIRouter(tags=["login"])


@router.post("/login", status_code=204, response_class=Response)
def login(request: Request, settings: SettingsDep,
          token: Annotated[str, Form(max_length=4096, description="the server's ARMCAL_API_TOKEN")]) -> Response:
    """Check the token; 204 with ``Set-Cookie: armcal_session=...; HttpOnly; SameSite=Strict; Path=/``
    (``Secure`` over https), or 401. A server without a token needs no login (204, no cookie)."""
    if not settings.api_token:
        return Response(status_code=204)
    if not hmac.compare_digest(token.encode("utf-8"), settings.api_token.encode("utf-8")):
        raise HTTPException(status_code=401, detail="token: not accepted by this server")
    return Response(status_code=204, headers={"Set-Cookie": cookie_header(settings.api_token,
                                                                          request.url.scheme == "https")})


@router.post("/logout", status_code=204, response_class=Response)
def logout(request: Request) -> Response:
    """Remove the session cookie."""
    return Response(status_code=204, headers={"Set-Cookie": logout_header(request.url.scheme == "https")})
