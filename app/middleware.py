"""ASGI middleware: the token, the origin of unsafe requests, refused writes after a database
fault and body limits, all checked before the body is read; security headers; a request id.

Everything runs before FastAPI parses a body, so an unauthenticated, foreign or oversized
request is answered (401 / 403 / 413 / 503) without its body being read, let alone spooled to
the temporary directory. Every response carries ``X-Request-ID``; an exception no handler
answers becomes a JSON 500 naming that id, and the log line with its traceback names it too.
"""
from __future__ import annotations

import json
import logging
import uuid

from .auth import UNSAFE_METHODS, bearer_ok, cookie_ok, origin_verdict
from .core.config import get_settings
from .core.integrity import GUARD

log = logging.getLogger("armcal.api")

API_PREFIX = "/api/v1"
LOGIN_PATHS = {f"{API_PREFIX}/login", f"{API_PREFIX}/logout"}
OPEN_PATHS = {f"{API_PREFIX}/health", f"{API_PREFIX}/openapi.json", *LOGIN_PATHS}   # the schema is public
FORM_OVERHEAD = 64 * 1024        # form fields and multipart framing around the file

# plotly.js injects <style> elements and sets style attributes: 'unsafe-inline' styles only;
# scripts only from this origin (no inline script, no eval), no framing, no plugins.
CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
       "font-src 'self' data:; connect-src 'self'; object-src 'none'; base-uri 'none'; "
       "frame-ancestors 'none'; form-action 'self'")
# /docs and /redoc load Swagger UI and ReDoc from this origin (fastapi-offline) and start them
# with an inline script; ReDoc runs its search in a blob: worker. Nothing from another host.
DOCS_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline'; worker-src 'self' blob:; "
            "style-src 'self' 'unsafe-inline'; img-src 'self' data:; "
            "connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'")
# same-origin, not no-referrer: under no-referrer a browser sends "Origin: null" even on the
# dashboard's own POSTs, and the origin check could not tell them from a foreign page's
SECURITY_HEADERS = [(b"x-content-type-options", b"nosniff"), (b"x-frame-options", b"DENY"),
                    (b"referrer-policy", b"same-origin"), (b"cross-origin-opener-policy", b"same-origin")]


async def _answer(send, status: int, detail: str, extra: list | None = None) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close"), *SECURITY_HEADERS,
                            (b"content-security-policy", CSP.encode()), *(extra or [])]})
    await send({"type": "http.response.body", "body": body})


class Guard:
    """Token, origin, write refusal and size checks before the body is read; headers on every response."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        request_id = uuid.uuid4().hex[:12]
        scope.setdefault("state", {})["request_id"] = request_id
        started = False

        async def send_once(message):
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self._guarded(scope, receive, send_once, request_id)
        except Exception as exc:  # noqa: BLE001 - every 500 is JSON, with the id in the log
            log.error("request %s: %s %s failed", request_id, scope["method"], scope["path"], exc_info=exc)
            if not started:
                await _answer(send, 500, f"server: internal error (request {request_id}); the server log has "
                                         "the details", [(b"x-request-id", request_id.encode())])

    async def _guarded(self, scope, receive, send, request_id: str):
        path, method = scope["path"], scope["method"]
        csp = (DOCS_CSP if path in ("/docs", "/redoc") or path.startswith("/docs/") else CSP).encode()
        extra = [(b"x-request-id", request_id.encode())]

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), *SECURITY_HEADERS,
                                                  (b"content-security-policy", csp), *extra]}
            await send(message)

        settings = get_settings()
        headers = dict(scope.get("headers", []))
        if path.startswith(API_PREFIX):
            token = settings.api_token
            bearer = bool(token) and bearer_ok(headers, token)
            cookie = bool(token) and not bearer and cookie_ok(headers, token)
            if token and path not in OPEN_PATHS and not (bearer or cookie):
                return await _answer(send, 401, "authorization: a valid 'Bearer <token>' is needed (or log in "
                                                "on the dashboard)", [(b"www-authenticate", b"Bearer"), *extra])
            if method in UNSAFE_METHODS and not bearer:
                origin = origin_verdict(headers)
                if origin is False or (origin is None and cookie):
                    return await _answer(send, 403, "origin: a request that changes data must come from this "
                                                    "server's own pages (Origin or Referer naming this host) or "
                                                    "carry 'Authorization: Bearer <token>'", extra)
            refusal = GUARD.refusal() if GUARD.enforcing and method in UNSAFE_METHODS else None
            if refusal is not None and path not in LOGIN_PATHS:
                return await _answer(send, 503, refusal, [(b"retry-after", b"5"), *extra])
        if method in ("GET", "HEAD", "OPTIONS", "DELETE"):
            return await self.app(scope, receive, send_with_headers)
        limit = settings.request_max_bytes
        too_large_detail = f"body: larger than the limit of {limit} bytes"
        if path == f"{API_PREFIX}/sessions":
            limit = settings.upload_max_bytes + FORM_OVERHEAD
            too_large_detail = f"file: larger than the upload limit of {settings.upload_max_bytes} bytes"
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            return await _answer(send, 413, too_large_detail, extra)
        seen, too_large, answered = 0, False, False

        async def counting_receive():
            nonlocal seen, too_large
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    too_large = True
                    raise BodyTooLarge(limit)
            return message

        async def tracking_send(message):
            # the body parser turns our exception into a 400: answer the 413 instead
            nonlocal answered
            if too_large:
                if not answered:
                    answered = True
                    await _answer(send, 413, too_large_detail, extra)
                return
            answered = answered or message["type"] == "http.response.start"
            await send_with_headers(message)

        try:
            await self.app(scope, counting_receive, tracking_send)
        except BodyTooLarge:
            if not answered:
                answered = True
                await _answer(send, 413, too_large_detail, extra)


class BodyTooLarge(Exception):
    def __init__(self, limit: int):
        super().__init__(limit)
        self.limit = limit
