"""Who may call the API: the token as a Bearer header (scripts), or the dashboard's session cookie.

The dashboard's login form posts the token to ``POST /api/v1/login``; the answer sets the cookie
``armcal_session`` (``HttpOnly``, ``SameSite=Strict``, ``Path=/``, ``Secure`` over https). Its
value is derived from the token (an HMAC), never the token itself, and page scripts cannot read
it. SameSite does not separate ports of one host, so a page on another port of 127.0.0.1 would
still have the browser attach the cookie: every unsafe request (POST, PUT, PATCH, DELETE) that is
not authenticated by a Bearer header must therefore come from this origin (``Origin``, else
``Referer``, naming the host of the request). Tokens compare as UTF-8 bytes, in constant time.
"""
from __future__ import annotations

import hashlib
import hmac
from urllib.parse import urlsplit

SESSION_COOKIE = "armcal_session"
UNSAFE_METHODS = {"POST", "PUT", "PATCH", "DELETE"}


def session_value(token: str) -> str:
    """The cookie's value for ``token``: a keyed hash, so the cookie does not carry the token."""
    return hmac.new(token.encode("utf-8"), b"armcal dashboard session", hashlib.sha256).hexdigest()


def bearer_ok(headers: dict[bytes, bytes], token: str) -> bool:
    """``Authorization: Bearer <token>`` with the token's UTF-8 bytes."""
    auth = headers.get(b"authorization", b"")
    return auth.startswith(b"Bearer ") and hmac.compare_digest(auth[len(b"Bearer "):], token.encode("utf-8"))


def cookie_ok(headers: dict[bytes, bytes], token: str) -> bool:
    """The ``armcal_session`` cookie is the one :func:`session_value` gives for ``token``."""
    expected = session_value(token).encode()
    for part in headers.get(b"cookie", b"").split(b";"):
        name, _, value = part.strip().partition(b"=")
        if name == SESSION_COOKIE.encode() and hmac.compare_digest(value, expected):
            return True
    return False


def cookie_header(token: str, secure: bool) -> str:
    """``Set-Cookie`` for a session that lasts while the browser runs."""
    return (f"{SESSION_COOKIE}={session_value(token)}; HttpOnly; SameSite=Strict; Path=/"
            + ("; Secure" if secure else ""))


def logout_header(secure: bool) -> str:
    return f"{SESSION_COOKIE}=; Max-Age=0; HttpOnly; SameSite=Strict; Path=/" + ("; Secure" if secure else "")


def origin_verdict(headers: dict[bytes, bytes]) -> bool | None:
    """True when ``Origin`` (else ``Referer``) names the request's ``Host``, False when it names
    another (or is ``null``), None when the request carries neither (a script, not a browser)."""
    host = headers.get(b"host", b"").decode("latin-1").lower()
    for name in (b"origin", b"referer"):
        value = headers.get(name)
        if value is not None:
            netloc = urlsplit(value.decode("latin-1")).netloc.lower()
            return bool(host) and netloc == host
    return None
