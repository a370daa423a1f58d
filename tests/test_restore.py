"""A backup restored as docs/deploy.md says gives the class back: every answer, and every student still
theirs ("a restore that is tested"; "a lost key forgets every student").

SQLite: ``maglev-lab backup DIR``, then the docs' restore (the copy as ``maglev-progress.db``, the key as
``maglev-progress.key``, no old ``-wal``/``-shm``) into an empty folder. PostgreSQL: the docs' ``pg_dump -Fc``
and ``pg_restore`` into a new database. Each service run is its own process, as a restarted container is.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from tests.test_security_keys import _run  # one fresh process: configure the key, sign or check a student id

# the fast tier (`make check`) leaves this module out: ~12 s of servers, processes or long runs
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent

#: the answer a student gives, in a fresh process on ``MAGLEV_DATABASE_URL``
_ANSWER = ("from app.progress import ProgressStore; from app.settings import Settings; import sys; "
           "s = ProgressStore(Settings().database_url, spool=None); "
           "[s.record(student_id=sys.argv[1], student_name='Aluna Restaurada', session=None, worksheet='w', digest=None,"
           " step='p', question=f'q{n}', kind='number', answer=str(n), feedback={'correct': True, 'points': 1},"
           " expected=1.0, max_points=1, attempt=1, lang='pt') for n in range(5)]; s.close()")


def _env(url: str) -> dict:
    env = {**os.environ, "MAGLEV_DATABASE_URL": url, "PYTHONPATH": str(ROOT)}
    env.pop("MAGLEV_SECRET", None)
    env.pop("MAGLEV_INSTRUCTOR_TOKEN", None)
    return env


def _answers(url: str, sid: str) -> None:
    subprocess.run([sys.executable, "-c", _ANSWER, sid], env=_env(url), check=True, capture_output=True, timeout=120)


def test_sqlite_backup_restored_as_the_docs_say_keeps_every_student(tmp_path):
    live = tmp_path / "data"
    live.mkdir()
    url = f"sqlite:///{live / 'maglev-progress.db'}"
    origin, sid = _run(url, None)
    assert origin.endswith("maglev-progress.key")
    _answers(url, sid)
    r = subprocess.run([sys.executable, "-m", "maglev.cli", "backup", str(tmp_path / "copias")], env=_env(url),
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    copies = sorted((tmp_path / "copias").iterdir())
    db_copy = next(p for p in copies if p.suffix == ".db")
    key_copy = next(p for p in copies if p.suffix == ".key")
    shutil.rmtree(live)  # the disk is lost

    # the docs' restore: the copy as maglev-progress.db, the key as maglev-progress.key, no old -wal/-shm
    new = tmp_path / "data-restaurada"
    new.mkdir()
    shutil.copy(db_copy, new / "maglev-progress.db")
    shutil.copy(key_copy, new / "maglev-progress.key")
    url2 = f"sqlite:///{new / 'maglev-progress.db'}"
    assert _run(url2, None, sid)[1] == "True", "the restored key does not recognize the student"
    con = sqlite3.connect(new / "maglev-progress.db")
    try:
        assert con.execute("SELECT count(*) FROM answers WHERE student_id = ?", (sid,)).fetchone()[0] == 5
    finally:
        con.close()

    # without its key, the same database forgets every student (the docs' warning)
    bare = tmp_path / "sem-chave"
    bare.mkdir()
    shutil.copy(db_copy, bare / "maglev-progress.db")
    assert _run(f"sqlite:///{bare / 'maglev-progress.db'}", None, sid)[1] == "False"


@pytest.mark.services  # a PostgreSQL cluster of its own
def test_postgres_dump_restored_as_the_docs_say_keeps_every_student():
    from tests.pgcluster import _bin, pg_cluster  # skips when there is no PostgreSQL

    with pg_cluster() as pg:
        origin, sid = _run(pg.url, None)
        assert origin == "database"  # the key is a row of the database: pg_dump takes it
        _answers(pg.url, sid)
        dump = pg.dir / "maglev.dump"
        subprocess.run(pg.run_as + [_bin("pg_dump"), "-Fc", "-f", str(dump), pg.url], check=True,
                       capture_output=True, timeout=120)
        import psycopg

        with psycopg.connect(pg.url, autocommit=True) as c:
            c.execute("CREATE DATABASE restaurada")
        url2 = pg.url.rsplit("/", 1)[0] + "/restaurada"
        subprocess.run(pg.run_as + [_bin("pg_restore"), "--no-owner", "-d", url2, str(dump)], check=True,
                       capture_output=True, timeout=120)
        assert _run(url2, None, sid)[1] == "True", "the restored database does not recognize the student"
        with psycopg.connect(url2) as c:
            n = c.execute("SELECT count(*) FROM answers WHERE student_id = %s", (sid,)).fetchone()[0]
        assert n == 5
