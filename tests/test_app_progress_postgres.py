"""The progress store on PostgreSQL (a throw-away cluster from the machine's PostgreSQL binaries).

Skipped when there is no PostgreSQL (initdb/pg_ctl), no psycopg, or no way to run it as a non-root user.
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.conftest import free_port

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "pabst-5-malha-interna"


def _bin(name: str) -> str | None:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found[-1] if found else shutil.which(name)


@pytest.fixture(scope="module")
def pg_url():
    pytest.importorskip("psycopg", reason="psycopg is not installed (pip install '.[postgres]')")
    initdb, pg_ctl = _bin("initdb"), _bin("pg_ctl")
    if not initdb or not pg_ctl:
        pytest.skip("no PostgreSQL binaries")
    run_as: list[str] = []
    if os.geteuid() == 0:  # PostgreSQL refuses to run as root
        if shutil.which("runuser") is None:
            pytest.skip("root without runuser")
        try:
            import pwd

            pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("no postgres user to run the server as")
        run_as = ["runuser", "-u", "postgres", "--"]
    d = Path(tempfile.mkdtemp(prefix="maglev-pg-"))  # not under pytest's root-only tmp: postgres must enter it
    if run_as:
        shutil.chown(d, "postgres")
    data, port = d / "data", free_port()
    opts = f"-p {port} -k {d} -c listen_addresses=127.0.0.1 -c fsync=on"
    try:
        subprocess.run(run_as + [initdb, "-D", str(data), "-A", "trust", "-U", "maglev"], check=True,
                       capture_output=True, timeout=60)
        subprocess.run(run_as + [pg_ctl, "-D", str(data), "-o", opts, "-l", str(d / "log"), "-w", "start"],
                       check=True, capture_output=True, timeout=60)
    except (subprocess.SubprocessError, OSError) as exc:
        shutil.rmtree(d, ignore_errors=True)
        pytest.skip(f"could not start a PostgreSQL cluster: {exc}")
    try:
        yield f"postgresql://maglev@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run(run_as + [pg_ctl, "-D", str(data), "-m", "fast", "-w", "stop"], capture_output=True,
                       timeout=60)
        shutil.rmtree(d, ignore_errors=True)


def test_answers_survive_a_restart_on_postgres(pg_url):
    from app.main import create_app
    from app.routes.worksheets import library
    from app.settings import Settings

    def app():
        return create_app(Settings(database_url=pg_url, instructor_token="t", labs=LABS), live_lab=False)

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
    csv = c2.get("/api/instructor/grades.csv", headers={"Authorization": "Bearer t"}).text
    assert f"{WS}," in csv and ",Ana,planta,gvi,2,yes," in csv
    a2.state.progress.close()
