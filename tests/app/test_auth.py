"""ARMCAL_API_TOKEN: every /api/v1 call but /health and /login needs the token, as a Bearer header
(scripts, compared as UTF-8 bytes) or as the session cookie that POST /login sets (HttpOnly,
SameSite=Strict, Path=/, Secure over https); a change by cookie must come from this origin."""
from urllib.parse import quote

import httpx
import pytest

from app.auth import session_value

from .conftest import API, Service

TOKEN = "lab tökén/+=1 µm"          # not ASCII: it must work over Authorization as UTF-8


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    svc = Service(tmp_path_factory.mktemp("guarded"), api_token=TOKEN)
    yield svc
    svc.stop()


def _get(svc, path, **kwargs) -> httpx.Response:
    return httpx.get(svc.url + API + path, timeout=10, **kwargs)


def _bearer(token: str, encoding: str = "utf-8") -> dict:
    return {"Authorization": b"Bearer " + token.encode(encoding)}


def test_health_and_login_are_open_and_the_rest_needs_the_token(guarded):
    assert _get(guarded, "/health").status_code == 200
    r = _get(guarded, "/sessions")
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert r.json()["detail"].startswith("authorization:")
    assert _get(guarded, "/algorithms", headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert _get(guarded, "/sessions", headers={"Authorization": TOKEN.encode()}).status_code == 401   # no "Bearer "


def test_a_utf8_bearer_token_is_accepted_and_latin1_bytes_are_not(guarded):
    assert _get(guarded, "/sessions", headers=_bearer(TOKEN)).status_code == 200
    assert _get(guarded, "/sessions", headers=_bearer(TOKEN.replace("µ", "u"), "latin-1")).status_code == 401
    assert _get(guarded, "/sessions", headers=_bearer(TOKEN, "latin-1")).status_code == 401


def test_login_sets_an_httponly_strict_cookie_that_is_not_the_token(guarded):
    wrong = httpx.post(guarded.url + API + "/login", data={"token": "nope"})
    assert wrong.status_code == 401 and "set-cookie" not in wrong.headers
    r = httpx.post(guarded.url + API + "/login", data={"token": TOKEN})
    assert r.status_code == 204, r.text
    cookie = r.headers["set-cookie"]
    assert cookie == f"armcal_session={session_value(TOKEN)}; HttpOnly; SameSite=Strict; Path=/"
    assert TOKEN not in cookie and "Secure" not in cookie                     # plain http here
    https = httpx.post(guarded.url + API + "/login", data={"token": TOKEN}, headers={"X-Forwarded-Proto": "https"})
    assert https.headers["set-cookie"].endswith("; Secure")                   # behind a TLS proxy
    session = {"armcal_session": session_value(TOKEN)}
    assert _get(guarded, "/sessions", cookies=session).status_code == 200
    assert _get(guarded, "/sessions", cookies={"armcal_session": session_value("another token")}).status_code == 401
    assert _get(guarded, "/sessions", cookies={"armcal_session": quote(TOKEN)}).status_code == 401   # the token itself
    assert _get(guarded, "/sessions", cookies={"armcal_token": quote(TOKEN)}).status_code == 401     # the old cookie
    out = httpx.post(guarded.url + API + "/logout", headers={"Origin": guarded.url})
    assert out.status_code == 204 and "Max-Age=0" in out.headers["set-cookie"]


def test_a_change_by_cookie_needs_this_origin(guarded, paper_csv, setup_fields):
    session = {"armcal_session": session_value(TOKEN)}
    upload = dict(files={"file": ("p.csv", paper_csv.read_bytes())}, data={"robot": "irb120", **setup_fields},
                  cookies=session, timeout=30)
    own = httpx.post(guarded.url + API + "/sessions", headers={"Origin": guarded.url}, **upload)
    assert own.status_code == 201, own.text
    ms = own.json()["id"]
    port = int(guarded.url.rsplit(":", 1)[1])
    for origin in ({"Origin": f"http://127.0.0.1:{port + 1}"}, {"Origin": "null"},
                   {"Referer": f"http://127.0.0.1:{port + 1}/attack.html"}, {}):
        r = httpx.post(guarded.url + API + "/sessions", headers=origin, **upload)
        assert r.status_code == 403 and r.json()["detail"].startswith("origin:"), (origin, r.text)
        r = httpx.delete(guarded.url + API + f"/sessions/{ms}", headers=origin, cookies=session)
        assert r.status_code == 403, (origin, r.text)
    referer = httpx.delete(guarded.url + API + f"/sessions/{ms}", cookies=session,
                           headers={"Referer": guarded.url + f"/sessions/{ms}"})
    assert referer.status_code == 200
    # a script with the Bearer token is not a browser page: no origin needed
    r = httpx.post(guarded.url + API + "/sessions", headers={**_bearer(TOKEN), "Origin": "http://elsewhere"},
                   files={"file": ("p.csv", paper_csv.read_bytes())}, data={"robot": "irb120", **setup_fields},
                   timeout=30)
    assert r.status_code == 201, r.text
    n = _get(guarded, "/sessions", headers=_bearer(TOKEN)).json()["count"]
    assert n == 1                                   # the first was deleted, the refused ones never stored
