"""schemathesis against the service's own OpenAPI: no request the schema admits makes the service fail (5xx).

Run by tests/test_app_schemathesis.py in a pytest process of its own (see there why).
"""

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.specs.openapi.checks import response_schema_conformance  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402

from app.main import create_app  # noqa: E402
from app.settings import Settings  # noqa: E402

app = create_app(Settings(api_max_duration=0.2), live_lab=False)
schema = schemathesis.openapi.from_asgi("/openapi.json", app)


@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_request_breaks_the_service(case):
    # the REST runs go through a pool of niced processes (app/compute.py): the first one starts them, which
    # on a loaded 2-core machine took over the 10 s default of schemathesis's response timeout
    case.call_and_validate(checks=[not_a_server_error, response_schema_conformance], timeout=180)
