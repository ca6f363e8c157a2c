"""ARMCAL_API_TOKEN: every /api/v1 call but /health needs the token, as a Bearer header (scripts)
or as the dashboard's URL-encoded ``armcal_token`` cookie."""
from urllib.parse import quote

import httpx
import pytest

from .conftest import API, Service

TOKEN = "lab token/+=1"


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    svc = Service(tmp_path_factory.mktemp("guarded"), api_token=TOKEN)
    yield svc
    svc.stop()


def _get(svc, path, **kwargs) -> httpx.Response:
    return httpx.get(svc.url + API + path, timeout=10, **kwargs)


def test_health_is_open_and_the_rest_needs_the_token(guarded):
    assert _get(guarded, "/health").status_code == 200
    r = _get(guarded, "/sessions")
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert r.json()["detail"].startswith("authorization:")
    assert _get(guarded, "/algorithms", headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert _get(guarded, "/sessions", headers={"Authorization": TOKEN}).status_code == 401   # no "Bearer "


def test_bearer_header_and_cookie_are_accepted(guarded, paper_csv, setup_fields):
    assert _get(guarded, "/sessions", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200
    assert _get(guarded, "/sessions", cookies={"armcal_token": quote(TOKEN)}).status_code == 200
    assert _get(guarded, "/sessions", cookies={"armcal_token": quote("lab token")}).status_code == 401
    r = httpx.post(guarded.url + API + "/sessions", files={"file": ("p.csv", paper_csv.read_bytes())},
                   data={"robot": "irb120", **setup_fields}, cookies={"armcal_token": quote(TOKEN)}, timeout=30)
    assert r.status_code == 201, r.text
    unauthorised = httpx.delete(guarded.url + API + f"/sessions/{r.json()['id']}", timeout=10)
    assert unauthorised.status_code == 401
    assert _get(guarded, f"/sessions/{r.json()['id']}", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200
