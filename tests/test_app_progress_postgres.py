"""The progress store on PostgreSQL (a throw-away cluster from the machine's PostgreSQL binaries).

Skipped when there is no PostgreSQL (initdb/pg_ctl), no psycopg, or no way to run it as a non-root user.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

pytestmark = pytest.mark.services  # a PostgreSQL cluster of its own

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "pabst-5-malha-interna"


@pytest.fixture(scope="module")
def pg_url():
    from tests.pgcluster import pg_cluster  # skips when there is no PostgreSQL

    with pg_cluster() as pg:
        yield pg.url


def test_answers_survive_a_restart_on_postgres(pg_url):
    from app.main import create_app
    from app.routes.worksheets import library
    from app.settings import Settings

    def app():
        return create_app(Settings(database_url=pg_url, instructor_token="t0ken-of-postgres-tests", labs=LABS), live_lab=False)

    exp = library(Settings(labs=LABS)).get(WS).expected("planta", "gvi")
    a1 = app()
    assert a1.state.progress.backend == "postgresql"
    c = TestClient(a1)
    body = {"step": "planta", "question": "gvi", "name": "Ana"}
    assert c.post(f"/api/worksheets/{WS}/answers", json=body | {"answer": str(exp)}).json()["feedback"]["correct"]
    assert not c.post(f"/api/worksheets/{WS}/answers", json=body | {"answer": "1"}).json()["feedback"]["correct"]
    cookies = dict(c.cookies)
    a1.state.progress.close()

    a2 = app()
    c2 = TestClient(a2, cookies=cookies)
    mine = c2.get(f"/api/worksheets/{WS}/answers").json()["answers"]
    assert [(x["attempt"], x["correct"]) for x in mine] == [(1, True), (2, False)]
    csv = c2.get("/api/instructor/grades.csv", headers={"Authorization": "Bearer t0ken-of-postgres-tests"}).text
    assert f"{WS}," in csv and ",Ana,planta,gvi,2,yes," in csv
    a2.state.progress.close()
