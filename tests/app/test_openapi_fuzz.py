"""Schemathesis over the OpenAPI schema of a live server: no request gets a 5xx.

The server runs without a worker (fuzzed jobs stay queued, costing no CPU); the event
stream of a queued job never ends, so that one operation is left to test_jobs.py.
"""
import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402

from .conftest import API, Service  # noqa: E402


@pytest.fixture(scope="module")
def fuzz_service(tmp_path_factory, paper_csv, setup_fields):
    svc = Service(tmp_path_factory.mktemp("fuzz"), upload_max_bytes=50_000)
    assert svc.upload(paper_csv.read_bytes(), name="fuzz", **setup_fields).status_code == 201
    yield svc
    svc.stop()


@pytest.fixture(scope="module")
def api_schema(fuzz_service):
    schema = schemathesis.openapi.from_url(fuzz_service.url + API + "/openapi.json")
    return schema.exclude(path_regex=r"/events$")


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors(case):
    response = case.call(timeout=30)
    case.validate_response(response, checks=[not_a_server_error])
