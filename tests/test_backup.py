"""``maglev-lab backup DIR`` (app/backup.py): a copy taken while answers are being written is a whole
database, with the key that makes its students' cookies and codes valid (docs/deploy.md §1)."""

from __future__ import annotations

import sqlite3
import stat
import threading

import pytest

from app.progress import ProgressStore
from maglev import cli


def _answer(store: ProgressStore, n: int) -> None:
    store.record(student_id=f"s{n % 7}", student_name=f"Aluno {n % 7}", session=None, worksheet="w", digest=None,
                 step="p", question=f"q{n}", kind="number", answer=str(n), feedback={"correct": True, "points": 1},
                 expected=1.0, max_points=1, attempt=1, lang="pt")


def test_a_backup_taken_while_students_answer_is_a_whole_database_with_its_key(tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'maglev-progress.db'}"
    store = ProgressStore(url, spool=None)
    key = tmp_path / "maglev-progress.key"
    key.write_bytes(b"k" * 32)  # as app/security.py keeps it beside the database
    stop = threading.Event()
    written = [0]

    def students() -> None:
        while not stop.is_set():
            _answer(store, written[0])
            written[0] += 1

    for n in range(50):
        _answer(store, 10_000 + n)
    t = threading.Thread(target=students)
    t.start()
    try:
        assert cli.main(["backup", str(tmp_path / "copias"), "--database", url]) == 0
    finally:
        stop.set()
        t.join()
        store.close()
    out = capsys.readouterr().out.split()
    db = next(p for p in out if p.endswith(".db"))
    assert any(p.endswith(".key") for p in out)
    con = sqlite3.connect(db)
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        copied = con.execute("SELECT count(*) FROM answers").fetchone()[0]
    finally:
        con.close()
    assert 50 <= copied <= 50 + written[0]  # every answer committed before the copy, none half-written
    assert written[0] > 0  # the students did write while it copied
    assert stat.S_IMODE((tmp_path / "copias" / db.rsplit("/", 1)[-1]).stat().st_mode) == 0o600
    assert (tmp_path / "copias" / out[out.index(db) + 1].rsplit("/", 1)[-1]).read_bytes() == b"k" * 32


def test_a_backup_never_overwrites_and_says_why_it_cannot_copy(tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'p.db'}"
    ProgressStore(url, spool=None).close()
    from app.backup import BackupError, backup

    backup(url, tmp_path / "c", stamp="x")
    with pytest.raises(BackupError, match="já existe"):
        backup(url, tmp_path / "c", stamp="x")
    with pytest.raises(BackupError, match="pg_dump"):
        backup("postgresql://u:p@h/db", tmp_path / "c")
    assert cli.main(["backup", str(tmp_path / "c"), "--database", f"sqlite:///{tmp_path / 'nada.db'}"]) == 1
    assert "não existe" in capsys.readouterr().err
