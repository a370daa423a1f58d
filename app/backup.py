"""``maglev-lab backup DIR``: a consistent copy of what the service keeps, taken while it runs.

What a restore needs, all of it (docs/deploy.md §1 "Cópia de segurança"):

- the SQLite database, copied with SQLite's own online backup (a page-by-page copy under its locks), so a
  copy taken while students answer is a database as of one moment; copying the file with ``cp`` while the
  service runs can miss what is still in its ``-wal`` file;
- the key beside it (``x.db`` -> ``x.key``, app/security.py): the students' browser cookies and personal
  codes are signed with it; a database restored without its key has every student arrive as a new one;
- the answer spool, when it holds answers the database did not take yet.

PostgreSQL is copied by its own tool (``pg_dump``): this command says so and copies nothing.
"""

from __future__ import annotations

import shutil
import sqlite3
import time
from pathlib import Path

from app.progress import default_spool, sqlite_file


class BackupError(ValueError):
    """Nothing to copy, or nowhere to copy it (one line, Portuguese / English)."""


def backup(database_url: str, dest: Path, answer_spool: Path | None = None, stamp: str | None = None) -> list[Path]:
    """Copy the database, its key and a non-empty spool into the folder ``dest`` (made if missing); returns
    the files written, named ``<name>-<stamp>.<ext>`` (``stamp``: local time, ``20261224-0415``)."""
    db = sqlite_file(database_url)
    if db is None:
        raise BackupError("o banco é PostgreSQL: copie-o com pg_dump (ex.: pg_dump -Fc -f maglev.dump URL) / "
                          "the database is PostgreSQL: copy it with pg_dump")
    if not db.is_file():
        raise BackupError(f"{db}: não existe (MAGLEV_DATABASE_URL aponta para outro lugar?) / does not exist")
    stamp = stamp or time.strftime("%Y%m%d-%H%M")
    dest.mkdir(parents=True, exist_ok=True)
    out = dest / f"{db.stem}-{stamp}{db.suffix or '.db'}"
    if out.exists():
        raise BackupError(f"{out}: já existe; nada foi sobrescrito / already exists; nothing was overwritten")
    src = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30)
    try:
        copy = sqlite3.connect(out)
        try:
            src.backup(copy)  # SQLite's online backup: the database as of one moment, the WAL included
        finally:
            copy.close()
    finally:
        src.close()
    written = [out]
    for extra, suffix in ((db.with_name(db.stem + ".key"), ".key"),
                          (Path(answer_spool) if answer_spool else default_spool(database_url), ".spool.jsonl")):
        if extra.is_file() and extra.stat().st_size > 0:
            target = dest / f"{db.stem}-{stamp}{suffix}"
            shutil.copy2(extra, target)
            target.chmod(0o600)  # the key signs every student's cookie: as private as where it came from
            written.append(target)
    out.chmod(0o600)  # answers and names of students
    return written
