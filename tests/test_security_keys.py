"""The signing key survives a restart (the image test found the students of a re-created container new).

Replayed: a student id signed by one run is refused by the next when the key is per process; with the
answers in SQLite and no secret or token set, the key is kept beside the database file."""

from __future__ import annotations

import os
import subprocess
import sys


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
    assert key.stat().st_mode & 0o777 == 0o600  # the key file is the service's alone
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
