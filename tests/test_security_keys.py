"""The signing key survives a restart (the image test found the students of a re-created container new).

Replayed: a student id signed by one run is refused by the next when the key is per process; with the
answers in SQLite and no secret or token set, the key is kept beside the database file."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

# the fast tier (`make check`) leaves this module out: ~19 s of servers, processes or long runs
pytestmark = pytest.mark.slow


def _student_id_then_valid(db, env_extra=None) -> tuple[str, str]:
    """In two fresh processes (two runs of the service): one signs a student id, the other checks it."""
    env = {**os.environ, "MAGLEV_DATABASE_URL": f"sqlite:///{db}", **(env_extra or {})}
    env.pop("MAGLEV_SECRET", None)
    env.pop("MAGLEV_INSTRUCTOR_TOKEN", None)
    code = ("from app import security; from app.settings import Settings; import sys; "
            "o = security.configure(Settings()); "
            "print(o, security.new_student_id() if len(sys.argv) < 2 else security.student_valid(sys.argv[1]))")
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    origin, sid = first.stdout.split()
    second = subprocess.run([sys.executable, "-c", code, sid], env=env, capture_output=True, text=True, check=True)
    return origin, second.stdout.split()[1]


def test_a_student_id_verifies_after_a_restart_on_the_same_database(tmp_path):
    db = tmp_path / "progress.db"
    origin, valid = _student_id_then_valid(db)
    key = tmp_path / "progress.key"
    assert origin == str(key) and valid == "True"
    assert key.stat().st_mode & 0o777 == 0o640  # the service's group reads it (any uid of group 0), others never
    assert len(key.read_text().strip()) == 64


def test_another_database_is_another_key(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    env = {**os.environ}
    env.pop("MAGLEV_SECRET", None)
    env.pop("MAGLEV_INSTRUCTOR_TOKEN", None)
    code = ("from app import security; from app.settings import Settings; security.configure(Settings()); "
            "print(security.new_student_id())")
    ids = []
    for d in ("a", "b"):
        env["MAGLEV_DATABASE_URL"] = f"sqlite:///{tmp_path / d / 'p.db'}"
        ids.append(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                  check=True).stdout.strip())
    check = "from app import security; from app.settings import Settings; import sys; security.configure(Settings()); print(security.student_valid(sys.argv[1]))"
    out = subprocess.run([sys.executable, "-c", check, ids[0]], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"  # b's key does not verify a's ids


def test_a_folder_it_cannot_write_falls_back_to_a_key_of_this_run(tmp_path):
    origin, valid = _student_id_then_valid(tmp_path / "missing" / "p.db")  # no such folder: cannot keep it
    assert origin == "random" and valid == "False"


# -- a new instructor token never makes the students new -------------------------------------
_SIGN = ("from app import security; from app.settings import Settings; import sys; "
         "o = security.configure(Settings()); "
         "print(o, security.new_student_id() if len(sys.argv) < 2 else security.student_valid(sys.argv[1]))")


def _run(db_url, token, *args):
    env = {**os.environ, "MAGLEV_DATABASE_URL": db_url}
    env.pop("MAGLEV_SECRET", None)
    env.pop("MAGLEV_INSTRUCTOR_TOKEN", None)
    if token:
        env["MAGLEV_INSTRUCTOR_TOKEN"] = token
    out = subprocess.run([sys.executable, "-c", _SIGN, *args], env=env, capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_adding_then_changing_the_instructor_token_keeps_every_student(tmp_path):
    url = f"sqlite:///{tmp_path / 'p.db'}"
    _, sid = _run(url, None)  # the class starts with no token
    assert _run(url, "um-token-longo-de-verdade", sid)[1] == "True"  # the admin adds one
    origin, valid = _run(url, "outro-token-longo-de-verdade", sid)  # and changes it
    assert valid == "True" and origin == str(tmp_path / "p.key")


def test_a_deployment_signed_by_its_token_keeps_its_students_after_the_upgrade(tmp_path):
    """Earlier releases derived the key from the token: the kept key is made from it, then the token may change."""
    import hashlib

    from app import security

    token = "token-da-escola-2026"
    security._master = hashlib.sha256(b"maglev-token-derived-v1\0" + token.encode()).digest()  # the old release
    old_id = security.new_student_id()
    url = f"sqlite:///{tmp_path / 'p.db'}"
    assert _run(url, token, old_id)[1] == "True"
    assert (tmp_path / "p.key").read_text().startswith("m1:")
    assert _run(url, "um-token-novo-e-longo", old_id)[1] == "True"
    security._master = None


def test_a_key_file_from_a_tokenless_start_yields_to_the_token_that_signed_the_class(tmp_path):
    """A key file made before the admin set a token, then an old release that signed every student with the
    token: the key that signed the class's latest students wins once, and is kept."""
    import hashlib
    import sqlite3

    from app import security

    url = f"sqlite:///{tmp_path / 'p.db'}"
    _run(url, None)  # the key file of a tokenless first start
    random_text = (tmp_path / "p.key").read_text()
    token = "token-da-escola-2026"
    security._master = hashlib.sha256(b"maglev-token-derived-v1\0" + token.encode()).digest()
    ids = [security.new_student_id() for _ in range(3)]
    security._master = None
    with sqlite3.connect(tmp_path / "p.db") as c:
        c.execute("CREATE TABLE students (id TEXT PRIMARY KEY, name TEXT, created_at REAL, updated_at REAL)")
        c.executemany("INSERT INTO students VALUES (?, 'x', 0, ?)", [(i, n) for n, i in enumerate(ids)])
    assert _run(url, token, ids[0])[1] == "True"
    assert (tmp_path / "p.key").read_text() != random_text
    assert _run(url, "um-token-novo-e-longo", ids[2])[1] == "True"
    assert _run(url, None, ids[1])[1] == "True"


@pytest.mark.services  # a PostgreSQL cluster of its own
def test_replicas_on_postgres_share_one_key_whatever_their_tokens():
    from tests.pgcluster import pg_cluster  # skips when there is no PostgreSQL

    with pg_cluster() as pg:
        origin, sid = _run(pg.url, "token-da-replica-a-2026")
        assert origin == "database"
        assert _run(pg.url, "token-da-replica-a-2026", sid)[1] == "True"  # another replica, same token
        assert _run(pg.url, "um-token-novo-e-longo", sid)[1] == "True"  # the token rotated


@pytest.mark.services  # a PostgreSQL cluster of its own
def test_replicas_starting_together_on_an_empty_postgres_agree_on_the_key():
    """Two replicas at once on a new database both make the key's table: under the lock, one key for both."""
    from tests.pgcluster import pg_cluster  # skips when there is no PostgreSQL

    code = ("from app import security; from app.settings import Settings; "
            "o = security.configure(Settings()); print(o, security._master.hex())")
    with pg_cluster() as pg:
        env = {**os.environ, "MAGLEV_DATABASE_URL": pg.url}
        env.pop("MAGLEV_SECRET", None)
        env.pop("MAGLEV_INSTRUCTOR_TOKEN", None)
        procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
                 for _ in range(4)]
        outs = [p.communicate(timeout=120)[0].split() for p in procs]
        assert all(o[0] == "database" for o in outs) and len({o[1] for o in outs}) == 1, outs
