"""Class progress: every checked answer of every student, in SQLite (default) or PostgreSQL.

One table ``answers`` keeps each attempt as it was checked (the student's id and chosen name, the
live session, the worksheet/step/question, the answer, the check result) and one table ``students``
the latest name of each student id. SQLite runs in WAL mode with synchronous=FULL: an answer is on
disk when its POST returns, so a restart of the service loses none. The same code runs on
PostgreSQL through ``MAGLEV_DATABASE_URL=postgresql://...`` (SQLAlchemy Core, no ORM).

When the database cannot be reached (down, restarting, locked, a dropped connection: see
:func:`is_unavailable`), a write is not lost: the checked answer (or the student's name) goes to the
*spool*, a JSON-lines file fsynced on every append (``MAGLEV_ANSWER_SPOOL``, default beside the SQLite
file), and the student is told it is queued. A background thread (:meth:`ProgressStore.start`, run
by the app's lifespan) moves the spool into the database in order, every second or so with backoff,
and at start-up. Every answer carries a unique key, stored in ``answer_keys`` in the same transaction
as the answer, so a crash between an insert and the spool's truncation stores nothing twice. Reads
while the database is away raise :class:`StoreUnavailable` (the service answers 503).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import secrets
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import sqlalchemy as sa
from sqlalchemy.dialects import postgresql as pg_dialect, sqlite as sqlite_dialect

from app.security import code_hash, new_student_id, personal_code, public_id
from maglev.memo import Memo

log = logging.getLogger("maglev.progress")

metadata = sa.MetaData()

students = sa.Table(
    "students", metadata,
    sa.Column("id", sa.String(64), primary_key=True),
    sa.Column("name", sa.String(120), nullable=False),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("updated_at", sa.Float, nullable=False),
)

answers = sa.Table(
    "answers", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("student_id", sa.String(64), nullable=False, index=True),
    sa.Column("student_name", sa.String(120), nullable=False),
    sa.Column("session", sa.String(64), nullable=True),
    sa.Column("worksheet", sa.String(120), nullable=False, index=True),
    sa.Column("digest", sa.String(32), nullable=True),  # the worksheet version the answer was checked on
    sa.Column("step", sa.String(120), nullable=False),
    sa.Column("question", sa.String(120), nullable=False),
    sa.Column("kind", sa.String(16), nullable=False),
    sa.Column("answer", sa.Text, nullable=False),
    sa.Column("correct", sa.Boolean, nullable=False),
    sa.Column("valid", sa.Boolean, nullable=False),
    sa.Column("relative_error", sa.Float, nullable=True),
    sa.Column("direction", sa.String(8), nullable=True),
    sa.Column("points", sa.Float, nullable=False),
    sa.Column("max_points", sa.Float, nullable=False),
    sa.Column("attempt", sa.Integer, nullable=False),
    sa.Column("lang", sa.String(4), nullable=False),
    sa.Column("message", sa.Text, nullable=False),
    sa.Column("expected", sa.Text, nullable=True),  # JSON; for the instructor only
    sa.Column("created_at", sa.Float, nullable=False),
    # given after the worksheet's due (added in place to an older database: see _migrate)
    sa.Column("late", sa.Boolean, nullable=False, server_default=sa.false()),
    # JSON: the student's own settings the answer was graded on ({"values": the worksheet's vary draw,
    # "chosen": a question's own settings}), null for the worksheet's reference configuration
    sa.Column("graded_on", sa.Text, nullable=True),
    # when /instructor regraded it against a newer version of its worksheet (digest is then that version's)
    sa.Column("regraded_at", sa.Float, nullable=True),
    # when the instructor reset the student's attempts on its question: the answer stays as
    # history (shown, its points still count) but no longer counts against the question's ``attempts`` limit
    sa.Column("reset_at", sa.Float, nullable=True),
)
sa.Index("ix_answers_question", answers.c.student_id, answers.c.worksheet, answers.c.step, answers.c.question)

# the unique key of every answer stored since the spool exists, written in the answer's transaction:
# a spooled answer whose key is here is already stored (exactly once across crashes and retries)
answer_keys = sa.Table(
    "answer_keys", metadata,
    sa.Column("key", sa.String(64), primary_key=True),
    sa.Column("answer_id", sa.Integer, nullable=False),
    sa.Column("stored_at", sa.Float, nullable=False),
)

# a free-text answer's grade, given by hand in /instructor: one row per (student, worksheet, step, question),
# replaced on a new grade; ``answer_id`` is the answer it graded (a newer answer shows "awaiting grading")
hand_grades = sa.Table(
    "hand_grades", metadata,
    sa.Column("student_id", sa.String(64), primary_key=True),
    sa.Column("worksheet", sa.String(120), primary_key=True),
    sa.Column("step", sa.String(120), primary_key=True),
    sa.Column("question", sa.String(120), primary_key=True),
    sa.Column("answer_id", sa.Integer, nullable=False),
    sa.Column("points", sa.Float, nullable=False),
    sa.Column("max_points", sa.Float, nullable=False),
    sa.Column("comment", sa.Text, nullable=False),
    sa.Column("graded_at", sa.Float, nullable=False),
)

# -- identity without an LMS: personal codes, the class list, merged records -------------------
# New tables, so ``create_all`` makes them in an older database too (no column of an existing table changes).
# A student's personal code, as its hash (app/security.py code_hash): the code itself is derived from the
# id and the generation (app.security.personal_code); a reissue is the next generation, the old hash gone
student_codes = sa.Table(
    "student_codes", metadata,
    sa.Column("student_id", sa.String(64), primary_key=True),
    sa.Column("code_hash", sa.String(64), nullable=False, unique=True),
    sa.Column("generation", sa.Integer, nullable=False),
    sa.Column("issued_at", sa.Float, nullable=False),
)

# the class list the instructor uploaded (MAGLEV_CLASS_MODE=roster): one row per student record
roster = sa.Table(
    "roster", metadata,
    sa.Column("student_id", sa.String(64), primary_key=True),
    sa.Column("name", sa.String(120), nullable=False),
    sa.Column("matricula", sa.String(40), nullable=True, index=True),
    sa.Column("email", sa.String(254), nullable=True),
    sa.Column("position", sa.Integer, nullable=False),  # the row's place in the last uploaded list
    sa.Column("added_at", sa.Float, nullable=False),
    sa.Column("updated_at", sa.Float, nullable=False),
)

# two records the instructor merged: ``from_id`` is gone (its answers are ``into_id``'s); a browser still
# holding the old id is moved to the kept one at its next request
student_merges = sa.Table(
    "student_merges", metadata,
    sa.Column("from_id", sa.String(64), primary_key=True),
    sa.Column("into_id", sa.String(64), nullable=False, index=True),
    sa.Column("merged_at", sa.Float, nullable=False),
)

# one student's later deadline on one worksheet, given by the instructor; the
# deadline that applies to the student is the later of the worksheet's ``due`` and this: see effective_deadline
extensions = sa.Table(
    "extensions", metadata,
    sa.Column("student_id", sa.String(64), primary_key=True),
    sa.Column("worksheet", sa.String(120), primary_key=True),
    sa.Column("due", sa.Float, nullable=False),  # unix time
    sa.Column("granted_at", sa.Float, nullable=False),
)

#: columns added after a database was first made: (table, column, DDL per dialect), added in place
MIGRATIONS = [
    ("answers", "late", {"postgresql": "BOOLEAN NOT NULL DEFAULT false", "sqlite": "BOOLEAN NOT NULL DEFAULT 0"}),
    ("answers", "graded_on", {"postgresql": "TEXT", "sqlite": "TEXT"}),
    ("answers", "regraded_at", {"postgresql": "DOUBLE PRECISION", "sqlite": "FLOAT"}),
    ("answers", "reset_at", {"postgresql": "DOUBLE PRECISION", "sqlite": "FLOAT"}),
]

# the identity columns (the class list's matrícula and e-mail, the student's total on the worksheet and the
# worksheet's points) come last: a spreadsheet built on the earlier columns reads them where they were
CSV_COLUMNS = ["worksheet", "student_id", "student_name", "step", "question", "attempts", "correct", "points",
               "max_points", "last_answer", "first_answered", "last_answered", "late", "hand_graded", "comment",
               "student_values", "worksheet_versions", "matricula", "email", "student_total", "worksheet_max"]


def effective_deadline(due, extended: float | None) -> float | None:
    """The deadline (unix time) that applies to one student on one worksheet: the worksheet's ``due`` (a
    datetime, None: no deadline), or the student's extension (unix time) when that is later. The one rule
    of lateness: an answer is late when it came after this, so an extension, or a due
    moved later in the file, clears the mark of the answers it covers. A worksheet without a due has no
    deadline for anybody (an extension only moves a due later)."""
    if due is None:
        return None
    base = due.timestamp()
    return base if extended is None else max(base, float(extended))


def grading_version(ws) -> str:
    """The version of worksheet ``ws`` its answers are graded on (stored in ``answers.digest``): a hash of what
    can change a grade, not of the file. It covers each question's kind, unit, expected
    answer, tolerances, choices' ids and values, criteria, points and own settings, and the configuration
    (preset, set, a step's set, vary, duration); it leaves out every text (titles, prompts, hints, the
    summary, the steps' Markdown), the due, the attempt limits and what only shapes the lab (open, close,
    locked, paused, reproduce, lab, starter, solution). So a changed deadline or a reworded prompt marks no
    answer ⟲. A key added to the format later counts as grading until it is named here."""
    got = _grading_versions.get(ws.digest)
    if got is None:
        import hashlib

        text = json.dumps(_graded_part(ws.header), sort_keys=True, default=str, separators=(",", ":"))
        got = _grading_versions[ws.digest] = hashlib.sha256(text.encode()).hexdigest()[:16]
        if len(_grading_versions) > 4096:
            _grading_versions.pop(next(iter(_grading_versions)))
    return got


_grading_versions: dict[str, str] = {}  # the file's digest -> its grading version
#: the fields of a worksheet's header that cannot change a stored answer's grade (besides every text)
NOT_GRADED = frozenset({"title", "summary", "source", "section", "due", "opens", "closes", "draft", "order",
                        "attempts", "open", "close", "locked",
                        "paused", "reproduce", "lab", "starter", "solution", "max_length", "do", "prompt", "hints",
                        "explain", "label", "name"})
#: keys added to the format after answers were stored, left out while unset (the old rule), so that a worksheet
#: without them keeps its version and its answers are not all marked ⟲ by an update of the lab
ADDED_LATER = frozenset({"points_per_attempt"})


def _graded_part(v):
    from pydantic import BaseModel

    from maglev.labs.schema import Text, TextList

    if isinstance(v, BaseModel):
        return {k: _graded_part(getattr(v, k)) for k in type(v).model_fields
                if k not in NOT_GRADED and not isinstance(getattr(v, k), (Text, TextList))
                and not (k in ADDED_LATER and getattr(v, k) is None)}
    if isinstance(v, (list, tuple)):
        return [_graded_part(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _graded_part(x) for k, x in v.items()}
    return v


def _iso(t: float | None) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t)) if t else ""


class StoragePathError(ValueError):
    """A setting names a file the service cannot make or write: one line naming the setting, pt and en
    (a database path under a file was a FileExistsError traceback at start)."""


def _sqlite_files(db: Path) -> tuple[Path, Path, Path]:
    """The database file and the two SQLite writes beside it in WAL mode."""
    return db, db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")


def _group_fix(folder: Path) -> str:
    """The command that lets any uid of group 0 write ``folder`` and what is in it (docs/deploy.md)."""
    return f"chgrp -R 0 {folder} && chmod -R g+rwX {folder} && chmod g+s {folder}"


def path_problem(path: str | Path) -> tuple[str, str] | None:
    """Why the service cannot keep a file at ``path`` (Portuguese, English), or None; its folder is made
    here. SQLite writes its journal beside the file, so the folder must be writable, not only the file."""
    p = Path(path).expanduser().resolve()
    if p.is_dir():
        return f"{p} é uma pasta, não um arquivo", f"{p} is a folder, not a file"
    for up in p.parents:  # the nearest one that exists must be a folder
        if up.exists():
            if not up.is_dir():
                return f"{up} é um arquivo, não uma pasta", f"{up} is a file, not a folder"
            break
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        return f"não foi possível criar a pasta {p.parent} ({why})", f"cannot make the folder {p.parent} ({why})"
    who = f"uid {os.getuid()}, gid {os.getgid()}"
    fix = _group_fix(p.parent)
    if not os.access(p.parent, os.W_OK | os.X_OK):
        return (f"a pasta {p.parent} não pode ser gravada por este usuário ({who}); no computador: {fix}",
                f"the folder {p.parent} is not writable by this user ({who}); on the host: {fix}")
    for f in _sqlite_files(p):
        if f.exists() and not os.access(f, os.R_OK | os.W_OK):
            return (f"o arquivo {f} não pode ser lido e gravado ({who}); no computador: {fix}",
                    f"the file {f} cannot be read and written ({who}); on the host: {fix}")
    return None


def group_writable(db: Path) -> None:
    """Make the SQLite file (and its -wal/-shm, which SQLite creates with the file's mode) group-writable: SQLite
    makes them 0644 whatever the umask, so a second uid of group 0 on the same volume got "attempt to write a
    readonly database". The files of an earlier release this uid owns are mended too."""
    try:
        fd = os.open(db, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o664)
        os.close(fd)
    except FileExistsError:
        pass
    except OSError:
        return  # path_problem has said why
    for f in _sqlite_files(db):
        try:
            st = f.stat()
            if st.st_uid == os.geteuid() and st.st_mode & 0o060 != 0o060:
                f.chmod((st.st_mode & 0o7777) | 0o060)
        except OSError:
            pass


def check_storage(database_url: str, answer_spool: str | Path | None = None) -> None:
    """Raise :class:`StoragePathError` when the SQLite file, or an answer spool set explicitly, cannot be
    kept where the settings say (``maglev-lab serve`` turns it into one line and exit status 1)."""
    checks = []
    db = sqlite_file(database_url)
    if db is not None:
        checks.append(("MAGLEV_DATABASE_URL", database_url, db))
    if answer_spool is not None:  # unset, it is beside the SQLite file (checked) or in the working folder
        checks.append(("MAGLEV_ANSWER_SPOOL", str(answer_spool), Path(answer_spool)))
    for name, value, path in checks:
        problem = path_problem(path)
        if problem is not None:
            pt, en = problem
            raise StoragePathError(f"{name}={value}: {pt}; aponte para um arquivo numa pasta que o serviço possa"
                                   f" gravar / {en}; point it at a file in a folder the service can write")


def create_tables(engine: sa.Engine, meta: sa.MetaData, migrate=None) -> None:
    """``meta``'s tables made (and ``migrate(connection)`` run) where missing.

    Replicas starting together on an empty PostgreSQL: each one's create_all checks the catalog, finds no
    table and creates them, and all but the first fail (UniqueViolation on pg_type_typname_nsp_index). In
    one transaction under an advisory lock the others wait for the first's commit, then find the tables. A
    process that does not take the lock (an older replica) can still collide: the tables are then made,
    and a second look finds them."""
    if engine.dialect.name != "postgresql":
        with engine.begin() as c:
            meta.create_all(c)
            if migrate is not None:
                migrate(c)
        return
    for attempt in range(2):
        try:
            with engine.begin() as c:
                c.execute(sa.text("SELECT pg_advisory_xact_lock(:key)"), {"key": TABLES_LOCK_KEY})
                meta.create_all(c)
                if migrate is not None:
                    migrate(c)
            return
        except (sa.exc.IntegrityError, sa.exc.ProgrammingError):
            if attempt:
                raise


def make_engine(url: str) -> sa.Engine:
    """An SQLAlchemy engine; SQLite gets WAL, synchronous=FULL and a busy timeout on every connection."""
    if url.startswith("sqlite"):
        check_storage(url)  # its folder made, or one line naming MAGLEV_DATABASE_URL
        if (db := sqlite_file(url)) is not None:
            group_writable(db)
        eng = sa.create_engine(url, connect_args={"check_same_thread": False, "timeout": 15})

        @sa.event.listens_for(eng, "connect")
        def _pragmas(dbapi_conn, _record):
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=FULL")
            cur.execute("PRAGMA busy_timeout=15000")
            cur.close()
        return eng
    connect_args = {} if "connect_timeout" in url else {"connect_timeout": 5}  # a dead host: fail in 5 s
    return sa.create_engine(postgres_url(url), pool_pre_ping=True, connect_args=connect_args)


def postgres_url(url: str) -> str:
    """``postgres://`` and ``postgresql://`` mean the psycopg 3 driver (the ``postgres`` extra)."""
    for prefix in ("postgres://", "postgresql://"):
        if url.startswith(prefix):
            return "postgresql+psycopg://" + url[len(prefix):]
    return url


UNAVAILABLE = ("banco de dados das respostas indisponível no momento; tente de novo em instantes / "
               "the answers database is unavailable right now; try again shortly")
RETRY_MIN, RETRY_MAX = 1.0, 5.0  # seconds between the background thread's attempts (doubling on failure)
TABLES_LOCK_KEY = 0x6D61676C65763031  # PostgreSQL advisory lock held while the tables are made ("maglev01")


class StoreUnavailable(RuntimeError):
    """The database cannot answer now (a read), or an answer could not be kept at all (the spool's disk
    refused it). The service turns it into a 503 with this one-line message."""

    def __init__(self, message: str = UNAVAILABLE):
        super().__init__(message)


async def progress_unavailable(_request, exc: StoreUnavailable):
    """The app's handler of :class:`StoreUnavailable`: 503, one line, ``Retry-After``."""
    from fastapi.responses import JSONResponse

    return JSONResponse(status_code=503, content={"detail": str(exc)}, headers={"Retry-After": "2"})


UNAVAILABLE_RESPONSE = {503: {"description": "the answers database is unavailable right now (a one-line "
                                      "`detail`, `Retry-After`); answers posted meanwhile are queued, not lost"}}


class Stored(NamedTuple):
    status: str  # "saved": in the database; "queued": in the spool, on its way to the database
    id: int | None  # the answer's row id when saved
    key: str  # the answer's unique key


def is_unavailable(exc: BaseException) -> bool:
    """True for a database that cannot be reached or used right now (server down or restarting, refused
    or dropped connection, pool timeout, SQLite locked or disk I/O): worth keeping the write and retrying.
    False for errors of the statement itself (integrity, programming, data): those are bugs, not outages."""
    if isinstance(exc, (sa.exc.OperationalError, sa.exc.InterfaceError, sa.exc.TimeoutError,
                        sa.exc.DisconnectionError)):
        return True
    return isinstance(exc, sa.exc.DBAPIError) and bool(exc.connection_invalidated)


def _one_line(exc: BaseException) -> str:
    text = str(getattr(exc, "orig", None) or exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:300]


def storage_hint(database_url: str) -> str:
    """For a SQLite folder or file this process cannot write: the folder, this process's uid/gid and the fix
    (the image runs any uid of group 0: docs/deploy.md). Empty when the storage is writable or not SQLite."""
    db = sqlite_file(database_url)
    if db is None:
        return ""
    folder = db.expanduser().resolve().parent
    bad = [p for p in (folder, *_sqlite_files(db)) if p.exists() and not os.access(p, os.W_OK, effective_ids=True)]
    if not folder.exists():
        bad = [folder]
    if not bad:
        return ""
    return (f"{', '.join(map(str, bad))} not writable by uid {os.geteuid()} gid {os.getegid()}: on the host,"
            f" {_group_fix(folder)}"
            f" (or run the container with --user <the folder's owner>)")


def new_key() -> str:
    return secrets.token_urlsafe(18)


def sqlite_file(url: str) -> Path | None:
    """The database file of a ``sqlite:///FILE`` url (None for PostgreSQL or an in-memory database)."""
    if url.startswith("sqlite"):
        db = sa.make_url(url).database
        if db and db != ":memory:" and not db.startswith("file:"):
            return Path(db).expanduser()
    return None


def default_spool(url: str) -> Path:
    """Beside the SQLite file (``x.db`` -> ``x.spool.jsonl``); for PostgreSQL ``./maglev-answer-spool.jsonl``."""
    p = sqlite_file(url)
    return p.with_name(p.stem + ".spool.jsonl") if p is not None else Path("maglev-answer-spool.jsonl")


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:  # pragma: no cover - a platform without directory fds
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class AnswerSpool:
    """Writes the database could not take yet, oldest first: one JSON object a line, fsynced on append.

    Entries are ``{"op": "answer", "key", "row"}`` (a checked answer, as it goes into ``answers``) and
    ``{"op": "student", "id", "name", "t"}`` (a display name). The file is created on the first append
    and removed when the last entry has reached the database; a rewrite goes through a temporary file
    and ``os.replace``, so a crash at any moment leaves either the old or the new list, whole. A line
    the service cannot read (or the database refuses for a reason other than being away) goes to
    ``<spool>.rejected`` with the reason, for the administrator: nothing is dropped silently.
    One service process per spool file; the caller serialises access (one lock).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path).expanduser().resolve()
        self.rejected = self.path.with_name(self.path.name + ".rejected")
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self._fh = None
        self.entries: list[dict] = []
        self._load()

    def _load(self) -> None:
        self._tmp.unlink(missing_ok=True)  # a rewrite that a crash interrupted: the spool itself is whole
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return
        dirty = bool(data) and not data.endswith(b"\n")  # the last append was torn by a crash
        for raw in data.split(b"\n"):
            if not raw.strip():
                continue
            try:
                e = json.loads(raw)
                ok = isinstance(e, dict) and (
                    (e.get("op") == "answer" and isinstance(e.get("key"), str) and isinstance(e.get("row"), dict))
                    or (e.get("op") == "student" and isinstance(e.get("id"), str) and isinstance(e.get("name"), str)))
            except ValueError:
                ok = False
            if not ok:
                self.reject(raw.decode("utf-8", "replace"), "unreadable spool line (a write torn by a crash?)")
                dirty = True
                continue
            self.entries.append(e)
        if dirty:
            self._rewrite(self.entries)
        if self.entries:
            log.warning("%d writes (answers, names) queued in %s from before the start: they go to the database",
                        len(self.entries), self.path)

    def append(self, entry: dict) -> None:
        """Add one entry; on disk (fsynced) when this returns, else OSError and nothing was added."""
        line = (json.dumps(entry, separators=(",", ":"), ensure_ascii=False) + "\n").encode("utf-8")
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            new = not self.path.exists()
            self._fh = open(self.path, "ab")
            if new:
                _fsync_dir(self.path.parent)
        fh = self._fh
        pos = fh.seek(0, os.SEEK_END)
        try:
            fh.write(line)
            fh.flush()
            os.fsync(fh.fileno())
        except OSError:
            self._fh = None
            try:  # leave no half line for the next append to be glued to
                fh.truncate(pos)
                fh.close()
            except OSError:
                pass
            raise
        self.entries.append(entry)

    def drop(self, n: int) -> None:
        """The first ``n`` entries are in the database: rewrite the file without them."""
        rest = self.entries[n:]
        self._rewrite(rest)  # on OSError the file and the list keep them all (replaying is harmless)
        self.entries = rest

    def _rewrite(self, entries: list[dict]) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if not entries:
            if self.path.exists():
                self.path.unlink()
                _fsync_dir(self.path.parent)
            return
        with open(self._tmp, "wb") as f:
            for e in entries:
                f.write((json.dumps(e, separators=(",", ":"), ensure_ascii=False) + "\n").encode("utf-8"))
            f.flush()
            os.fsync(f.fileno())
        os.replace(self._tmp, self.path)
        _fsync_dir(self.path.parent)

    def reject(self, entry: dict | str, reason: str) -> None:
        log.error("spool entry set aside in %s: %s", self.rejected, reason)
        line = json.dumps({"reason": reason, "at": time.time(), "entry": entry}, ensure_ascii=False) + "\n"
        self.rejected.parent.mkdir(parents=True, exist_ok=True)
        with open(self.rejected, "ab") as f:
            f.write(line.encode("utf-8"))
            f.flush()
            os.fsync(f.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class ProgressStore:
    """Answers and students; ``create_all`` on construction (idempotent; retried later if the database is
    away). Writes never fail for an unavailable database: they are queued in the spool (``spool``, default
    :func:`default_spool`). :meth:`start` replays the spool and keeps a thread retrying; :meth:`close` stops it."""

    def __init__(self, url: str, spool: str | Path | None = None):
        self.url = url
        self.engine = make_engine(url)
        self._lock = threading.RLock()  # the spool and the caches
        self._drain_lock = threading.Lock()  # one drain at a time
        self.spool = AnswerSpool(spool or default_spool(url))
        self._names: Memo[str] = Memo(20_000)  # student id -> latest name known (for a write while the database is away)
        self._counts: Memo[int] = Memo(100_000)  # (student, worksheet, step, question) -> attempts in the database
        self._listed: Memo[dict] = Memo(20_000)  # student id -> class list row last read (for the database away)
        self._dues: dict = {}  # worksheet id -> its due as a page last read it from the file (deadline_for)
        self._ready = False
        self._down = False
        self._down_since = 0.0
        self._why_down = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        #: called with (student id, worksheet) once a score may have changed (an answer stored, graded by
        #: hand, regraded): the LTI grade outbox (app/lti/grades.py)
        self.listeners: list = []
        try:
            self._ensure_tables()
        except sa.exc.SQLAlchemyError as exc:
            if not is_unavailable(exc):
                raise
            self._note_down(exc)

    def close(self) -> None:
        self.stop()
        with self._lock:
            self.spool.close()
        self.engine.dispose()

    @property
    def backend(self) -> str:
        return self.engine.dialect.name

    @property
    def queued(self) -> int:
        """Answers in the spool, not yet in the database."""
        with self._lock:
            return sum(1 for e in self.spool.entries if e["op"] == "answer")

    # -- availability -------------------------------------------------------------------------
    def _ensure_tables(self) -> None:
        if self._ready:
            return
        create_tables(self.engine, metadata, _migrate)
        self._ready = True

    def _note_down(self, exc: BaseException) -> None:
        self._why_down = _one_line(exc)
        if "readonly" in self._why_down or "read-only" in self._why_down:
            # SQLite opened the file read-only and keeps it so on a pooled connection: after the admin's chmod
            # the service queued until a restart. Fresh connections see the new modes.
            self.engine.dispose()
        if not self._down:
            self._down = True
            self._down_since = time.time()
            hint = storage_hint(self.url)
            log.warning("progress database unavailable (%s): answers are kept in %s and stored when it is back%s",
                        self._why_down, self.spool.path, f"; {hint}" if hint else "")

    def _note_up(self) -> None:
        self._down = False

    def waiting(self) -> tuple[int, float]:
        """Answers in the spool and the age of the oldest [s] (0 when none)."""
        with self._lock:
            stamps = [float(e["row"].get("created_at") or time.time()) for e in self.spool.entries
                      if e["op"] == "answer"]
        return len(stamps), (max(0.0, time.time() - min(stamps)) if stamps else 0.0)

    @property
    def down(self) -> bool:
        """The database refuses writes now (answers go to the spool)."""
        return self._down

    def problems(self) -> list[str]:
        """What /healthz reports about storage: the database refusing writes, and the
        answers waiting in the spool with the age of the oldest (an empty list when all is stored)."""
        out = []
        n, age = self.waiting()
        if self._down:
            hint = storage_hint(self.url)
            out.append(f"storage: the database refuses writes since {time.time() - self._down_since:.0f} s"
                       f" ({self._why_down}){'; ' + hint if hint else ''}")
        if n:
            out.append(f"storage: {n} answers queued in {self.spool.path}, the oldest {age:.0f} s ago")
        return out

    def _read(self, fn):
        """Run a read; an unavailable database becomes StoreUnavailable (a 503), other errors stay bugs."""
        try:
            self._ensure_tables()
            with self.engine.connect() as c:
                out = fn(c)
        except sa.exc.SQLAlchemyError as exc:
            if not is_unavailable(exc):
                raise
            self._note_down(exc)
            raise StoreUnavailable() from exc
        return out

    def _queue(self, entry: dict) -> None:
        with self._lock:
            try:
                self.spool.append(entry)
            except OSError as exc:
                log.error("could not queue a write in %s: %s", self.spool.path, exc)
                raise StoreUnavailable("a resposta não pôde ser guardada; tente de novo / "
                                       "the answer could not be stored; try again") from exc

    def _queue_busy(self) -> bool:
        with self._lock:
            return bool(self.spool.entries)

    # -- the background retry -------------------------------------------------------------------
    def start(self) -> None:
        """Replay the spool now (what a database outage or a killed service left), then retry in a thread."""
        self.drain()
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._retry_loop, name="progress-spool", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        t, self._thread = self._thread, None
        if t is not None:
            t.join(timeout=15)

    def _retry_loop(self) -> None:
        delay = RETRY_MIN
        while not self._stop.wait(delay):
            try:
                ok = self.drain()
            except Exception:  # noqa: BLE001 - the thread must outlive any surprise; the spool keeps the data
                log.exception("moving the spool into the database failed")
                ok = False
            delay = RETRY_MIN if ok else min(delay * 2, RETRY_MAX)

    def drain(self) -> bool:
        """Move the spool into the database, oldest first, each entry in its own transaction; stops at the
        first sign of an unavailable database. True when the spool is empty afterwards."""
        with self._drain_lock:
            with self._lock:
                batch = list(self.spool.entries)
            if not batch:
                return True
            done = 0
            try:
                self._ensure_tables()
                for e in batch:
                    if self._stop.is_set() and done:
                        break
                    try:
                        self._apply(e)
                    except Exception as exc:  # noqa: BLE001
                        if isinstance(exc, sa.exc.SQLAlchemyError) and is_unavailable(exc):
                            raise
                        with self._lock:  # the database refuses it (or the line is not a row): kept aside
                            self.spool.reject(e, _one_line(exc))
                    done += 1
            except sa.exc.SQLAlchemyError as exc:
                self._note_down(exc)
            finally:
                if done:
                    with self._lock:
                        try:
                            self.spool.drop(done)
                        except OSError as exc:  # the file keeps them; their keys stop a second insert
                            log.error("could not rewrite the spool %s: %s", self.spool.path, exc)
            with self._lock:
                left = len(self.spool.entries)
            if done == len(batch):
                was_down = self._down
                self._note_up()
                (log.warning if was_down else log.info)("%d queued writes (answers, names) stored in the database",
                                                        done)
            return left == 0

    def _apply(self, e: dict) -> None:
        if e["op"] == "student":
            self._upsert_student(e["id"], e["name"], float(e.get("t") or time.time()))
            return
        row = dict(e["row"])
        with self.engine.begin() as c:
            if c.execute(sa.select(answer_keys.c.key).where(answer_keys.c.key == e["key"])).first() is not None:
                return  # stored before a crash or a lost acknowledgement
            into = c.execute(sa.select(student_merges.c.into_id)
                             .where(student_merges.c.from_id == row["student_id"])).scalar()
            if into:  # queued before the instructor merged its record into another one
                row["student_id"] = into
            # the attempt's number as stored: its place among this question's answers in the database
            row["attempt"] = int(c.execute(sa.select(sa.func.count()).select_from(answers).where(
                *self._question_where(row))).scalar() or 0) + 1
            rid = int(c.execute(answers.insert().values(**row)).inserted_primary_key[0])
            c.execute(answer_keys.insert().values(key=e["key"], answer_id=rid, stored_at=time.time()))
        self._count_add((row["student_id"], row["worksheet"], row["step"], row["question"]))
        self._changed(row["student_id"], row["worksheet"])  # a queued answer counts once it is stored

    @staticmethod
    def _question_where(row: dict):
        return (answers.c.student_id == row["student_id"], answers.c.worksheet == row["worksheet"],
                answers.c.step == row["step"], answers.c.question == row["question"])

    def _count_add(self, k: tuple) -> None:
        with self._lock:
            n = self._counts.peek(k)
            if n is not None:
                self._counts.put(k, n + 1)

    # -- students ---------------------------------------------------------------------------
    def _upsert_student(self, student_id: str, name: str, now: float) -> None:
        self._ensure_tables()
        dialect = self.engine.dialect.name
        if dialect in ("postgresql", "sqlite"):
            # one statement: two first requests of a new student at once (on two replicas, too) are an
            # insert and an update, never a conflict
            mod = pg_dialect if dialect == "postgresql" else sqlite_dialect
            ins = mod.insert(students).values(id=student_id, name=name, created_at=now, updated_at=now)
            ins = ins.on_conflict_do_update(index_elements=[students.c.id],
                                            set_={"name": ins.excluded.name, "updated_at": ins.excluded.updated_at})
            with self.engine.begin() as c:
                c.execute(ins)
            return
        for _ in range(2):  # another database: the second insert of two at once becomes an update
            try:
                with self.engine.begin() as c:
                    n = c.execute(students.update().where(students.c.id == student_id)
                                  .values(name=name, updated_at=now)).rowcount
                    if not n:
                        c.execute(students.insert().values(id=student_id, name=name, created_at=now, updated_at=now))
                return
            except sa.exc.IntegrityError:
                continue
        raise RuntimeError(f"could not store the name of student {student_id}")  # pragma: no cover

    def _pending_name(self, student_id: str) -> str | None:
        with self._lock:
            for e in reversed(self.spool.entries):
                if e["op"] == "student" and e["id"] == student_id:
                    return e["name"]
        return None

    def set_student(self, student_id: str, name: str) -> str:
        """Store the student's name: ``"saved"``, or ``"queued"`` while the database is away. The page sends
        the name with every answer: an unchanged one is not written again."""
        now = time.time()
        with self._lock:
            pending, known = self._pending_name(student_id), self._names.peek(student_id)
        if pending is not None and pending == name:
            return "queued"
        if pending is None and known == name:  # saved by this service (or read back from the database)
            return "saved"
        if not self._queue_busy():
            try:
                self._upsert_student(student_id, name, now)
            except sa.exc.SQLAlchemyError as exc:
                if not is_unavailable(exc):
                    raise
                self._note_down(exc)
            else:
                with self._lock:
                    self._names.put(student_id, name)
                return "saved"
        self._queue({"op": "student", "id": student_id, "name": name, "t": now})
        with self._lock:
            self._names.put(student_id, name)
        return "queued"

    def student_name(self, student_id: str) -> str | None:
        """The latest name (a queued one first); while the database is away the last one this service
        saw, else StoreUnavailable."""
        pending = self._pending_name(student_id)
        if pending is not None:
            return pending
        try:
            name = self._read(lambda c: c.execute(sa.select(students.c.name)
                                                  .where(students.c.id == student_id)).scalar())
        except StoreUnavailable:
            with self._lock:
                name = self._names.peek(student_id)
            if name:
                return name
            raise
        if name:
            with self._lock:
                self._names.put(student_id, name)
        return name

    # -- answers ----------------------------------------------------------------------------
    def attempts(self, student_id: str, worksheet: str, step: str, question: str) -> int:
        """Answers given so far to one question: those in the database plus those queued. While the database
        is away, the count this service last saw (0 if none): it only picks the hint shown, and the stored
        attempt number is recounted when the answer reaches the database."""
        k = (student_id, worksheet, step, question)
        q = sa.select(sa.func.count()).select_from(answers).where(
            answers.c.student_id == student_id, answers.c.worksheet == worksheet,
            answers.c.step == step, answers.c.question == question)
        try:
            n = self._read(lambda c: int(c.execute(q).scalar() or 0))
            with self._lock:
                self._counts.put(k, n)
        except StoreUnavailable:
            with self._lock:
                n = self._counts.peek(k, 0)
        with self._lock:
            queued = sum(1 for e in self.spool.entries if e["op"] == "answer"
                         and (e["row"]["student_id"], e["row"]["worksheet"], e["row"]["step"],
                              e["row"]["question"]) == k)
        return n + queued

    def tries_counted(self, student_id: str, worksheet: str, step: str, question: str, every: bool = False) -> int:
        """The tries an ``attempts`` limit counts: the wrong ones (read and checked, not right), or with
        ``every`` all of them (a text question's submissions); the database's and the queued ones."""
        q = sa.select(sa.func.count()).select_from(answers).where(
            answers.c.student_id == student_id, answers.c.worksheet == worksheet,
            answers.c.step == step, answers.c.question == question)
        q = q.where(answers.c.reset_at.is_(None))  # the instructor reset them: history, not tries
        if not every:
            q = q.where(answers.c.valid == sa.true(), answers.c.correct == sa.false())
        n = self._read(lambda c: int(c.execute(q).scalar() or 0))
        with self._lock:
            n += sum(1 for e in self.spool.entries if e["op"] == "answer"
                     and (e["row"]["student_id"], e["row"]["worksheet"], e["row"]["step"], e["row"]["question"])
                     == (student_id, worksheet, step, question)
                     and (every or (e["row"].get("valid") and not e["row"].get("correct"))))
        return n

    # -- hand grades (free-text questions) -----------------------------------------------------
    def answers_to_regrade(self, worksheet: str, digest: str) -> list[dict]:
        """The stored answers of a worksheet checked on another version than ``digest`` (oldest first)."""
        q = sa.select(answers).where(answers.c.worksheet == worksheet,
                                     sa.or_(answers.c.digest.is_(None), answers.c.digest != digest))
        return self._read(lambda c: [dict(r._mapping) for r in c.execute(q.order_by(answers.c.id))])

    def regrade(self, updates: list[dict], digest: str) -> int:
        """Write new grades of stored answers (``id`` with ``correct``, ``points``, ``relative_error``,
        ``direction``, ``message``, ``expected``) as checked on the worksheet version ``digest``, in one
        transaction; the number of answers changed. StoreUnavailable while the database is away."""
        now = time.time()
        try:
            self._ensure_tables()
            with self.engine.begin() as c:
                for u in updates:
                    c.execute(answers.update().where(answers.c.id == u["id"]).values(
                        correct=bool(u["correct"]), valid=bool(u.get("valid", True)), points=float(u["points"]),
                        relative_error=u.get("relative_error"),
                        direction=u.get("direction"), message=str(u.get("message") or ""),
                        expected=json.dumps(u["expected"]) if u.get("expected") is not None else None,
                        digest=digest, regraded_at=now))
                ids = [int(u["id"]) for u in updates]
                touched = set(c.execute(sa.select(answers.c.student_id, answers.c.worksheet)
                                        .where(answers.c.id.in_(ids)).distinct()).all()) if ids else set()
        except sa.exc.SQLAlchemyError as exc:
            if not is_unavailable(exc):
                raise
            self._note_down(exc)
            raise StoreUnavailable() from exc
        for student_id, worksheet in sorted(touched):
            self._changed(student_id, worksheet)
        return len(updates)

    def set_hand_grade(self, *, student_id: str, worksheet: str, step: str, question: str, points: float,
                       max_points: float, comment: str) -> dict:
        """Grade a student's latest answer to a question by hand (replaces an earlier grade). KeyError when
        the student has not answered it; StoreUnavailable while the database is away (not queued: the
        instructor sees the error and saves again)."""
        last = self._read(lambda c: c.execute(
            sa.select(answers.c.id).where(answers.c.student_id == student_id, answers.c.worksheet == worksheet,
                                          answers.c.step == step, answers.c.question == question)
            .order_by(answers.c.id.desc()).limit(1)).scalar())
        if last is None:
            raise KeyError(f"{student_id} has no answer to {worksheet} {step}/{question}")
        row = dict(student_id=student_id, worksheet=worksheet, step=step, question=question, answer_id=int(last),
                   points=float(points), max_points=float(max_points), comment=str(comment)[:4000],
                   graded_at=time.time())
        keys = (hand_grades.c.student_id == student_id, hand_grades.c.worksheet == worksheet,
                hand_grades.c.step == step, hand_grades.c.question == question)
        try:
            self._ensure_tables()
            with self.engine.begin() as c:
                c.execute(hand_grades.delete().where(*keys))
                c.execute(hand_grades.insert().values(**row))
        except sa.exc.SQLAlchemyError as exc:
            if not is_unavailable(exc):
                raise
            self._note_down(exc)
            raise StoreUnavailable() from exc
        self._changed(student_id, worksheet)
        return row

    def hand_grades_of(self, student_id: str | None = None, worksheet: str | None = None) -> dict[tuple, dict]:
        """(student, worksheet, step, question) -> the hand grade (points, max_points, comment, answer_id)."""
        q = sa.select(hand_grades)
        if student_id is not None:
            q = q.where(hand_grades.c.student_id == student_id)
        if worksheet is not None:
            q = q.where(hand_grades.c.worksheet == worksheet)
        rows = self._read(lambda c: [dict(r._mapping) for r in c.execute(q)])
        return {(r["student_id"], r["worksheet"], r["step"], r["question"]): r for r in rows}

    def _changed(self, student_id: str, worksheet: str) -> None:
        for fn in self.listeners:
            try:
                fn(student_id, worksheet)
            except Exception:  # noqa: BLE001 - a listener's failure (the LMS's outbox) never loses the answer
                log.exception("progress listener")

    def record(self, *, student_id: str, student_name: str, session: str | None, worksheet: str,
               digest: str | None, step: str, question: str, kind: str, answer: str, feedback: dict,
               expected: Any, max_points: float, attempt: int, lang: str, key: str | None = None,
               late: bool = False, graded_on: dict | None = None) -> Stored:
        """Store one checked answer: ``Stored("saved", row id, key)`` when committed, or
        ``Stored("queued", None, key)`` when it went to the spool (on disk when this returns)."""
        # answer: up to 10 kB, a control law's limit (maglev/law.py); a number or a choice is 200 at most
        row = dict(student_id=student_id, student_name=student_name, session=session, worksheet=worksheet,
                   digest=digest, step=step, question=question, kind=kind, answer=str(answer)[:10_000],
                   correct=bool(feedback.get("correct")), valid=bool(feedback.get("valid", True)),
                   relative_error=feedback.get("relative_error"), direction=feedback.get("direction"),
                   points=float(feedback.get("points") or 0.0), max_points=float(max_points), attempt=attempt,
                   lang=lang, message=str(feedback.get("message") or ""),
                   expected=json.dumps(expected) if expected is not None else None, created_at=time.time(),
                   late=bool(late), graded_on=json.dumps(graded_on) if graded_on else None)
        key = key or new_key()
        if not self._queue_busy():  # while older answers wait in the spool, new ones queue behind them
            try:
                self._ensure_tables()
                with self.engine.begin() as c:
                    rid = int(c.execute(answers.insert().values(**row)).inserted_primary_key[0])
                    c.execute(answer_keys.insert().values(key=key, answer_id=rid, stored_at=time.time()))
            except sa.exc.SQLAlchemyError as exc:
                if not is_unavailable(exc):
                    raise
                self._note_down(exc)
            else:
                self._count_add((student_id, worksheet, step, question))
                self._changed(student_id, worksheet)
                return Stored("saved", rid, key)
        self._queue({"op": "answer", "key": key, "row": row})
        return Stored("queued", None, key)

    # what a student reads back of their own answers: never relative_error (the expected value follows
    # from it and the answer), which the table keeps for the instructor
    _STUDENT_COLS = ("id", "worksheet", "step", "question", "kind", "answer", "correct", "valid",
                     "direction", "points", "attempt", "message", "created_at", "late", "reset_at")

    def answers_of(self, student_id: str, worksheet: str | None = None, dues: dict | None = None) -> list[dict]:
        """One student's answers (oldest first; the queued ones last, ``"stored": "queued"``), without the
        expected values; ``late`` by the deadline that applies to the student now (:meth:`_late_now`)."""
        q = sa.select(*[answers.c[k] for k in self._STUDENT_COLS]).where(answers.c.student_id == student_id)
        if worksheet is not None:
            q = q.where(answers.c.worksheet == worksheet)
        rows = self._read(lambda c: [dict(r._mapping) | {"stored": "saved"} for r in c.execute(q.order_by(answers.c.id))])
        with self._lock:
            pending = [e for e in self.spool.entries if e["op"] == "answer" and e["row"]["student_id"] == student_id
                       and (worksheet is None or e["row"]["worksheet"] == worksheet)]
        for e in pending:
            rows.append({k: e["row"].get(k) for k in self._STUDENT_COLS} | {"id": None, "stored": "queued"})
        ext = self.extensions_of(student_id, worksheet)
        for a in rows:
            a["late"] = self._late_now(a, ext.get((student_id, a["worksheet"])), dues)
        return rows

    def all_answers(self, student_id: str | None = None, worksheet: str | None = None) -> list[dict]:
        q = sa.select(answers)
        if student_id is not None:
            q = q.where(answers.c.student_id == student_id)
        if worksheet is not None:
            q = q.where(answers.c.worksheet == worksheet)
        return self._read(lambda c: [dict(r._mapping) for r in c.execute(q.order_by(answers.c.id))])

    # -- identity: personal codes, the class list, merged records ----------------------
    # None of these is queued while the database is away: StoreUnavailable (a 503 with one line), and the
    # student or the instructor does it again; only answers and names are kept in the spool.
    def _write(self, fn):
        """``fn(connection)`` in one transaction; an unavailable database becomes StoreUnavailable."""
        try:
            self._ensure_tables()
            with self.engine.begin() as c:
                return fn(c)
        except sa.exc.SQLAlchemyError as exc:
            if not is_unavailable(exc):
                raise
            self._note_down(exc)
            raise StoreUnavailable() from exc

    def personal_code(self, student_id: str, create: bool = True) -> str | None:
        """The student's personal code (``XXXX-XXXX``), made on first need (``create``); None without one, or
        when it cannot be shown any more (the service's key changed since it was issued: the printed code still
        works, its hash is what is compared; a reissue gives one that can be shown)."""
        row = self._read(lambda c: c.execute(sa.select(student_codes.c.generation, student_codes.c.code_hash)
                                             .where(student_codes.c.student_id == student_id)).first())
        if row is None:
            return self._issue_code(student_id) if create else None
        code = personal_code(student_id, row.generation)
        return code if code_hash(code) == row.code_hash else None

    def reissue_code(self, student_id: str) -> str:
        """A new code for the student (the next generation); the old one stops working at once."""
        return self._issue_code(student_id, replace=True)

    def _issue_code(self, student_id: str, replace: bool = False) -> str | None:
        for _ in range(5):
            try:
                got = self._write(lambda c: _issue_code_in(c, student_id, replace, time.time()))
            except sa.exc.IntegrityError:  # two first requests of one student at once: the other one's code
                got = None
            if got is not None:
                return got
            if not replace:
                return self.personal_code(student_id, create=False)
        raise RuntimeError(f"could not issue a personal code for {public_id(student_id)}")  # pragma: no cover

    def student_by_code(self, code: str) -> str | None:
        """The student whose personal code is ``code`` (as :func:`app.security.normalize_code` writes it), or None."""
        h = code_hash(code)
        return self._read(lambda c: c.execute(sa.select(student_codes.c.student_id)
                                              .where(student_codes.c.code_hash == h)).scalar())

    def merged_into(self, student_id: str) -> str | None:
        """The record a merged-away record went into (None: not merged)."""
        return self._read(lambda c: c.execute(sa.select(student_merges.c.into_id)
                                              .where(student_merges.c.from_id == student_id)).scalar())

    def has_answers(self, student_id: str) -> bool:
        """Has the student any answer (stored, or queued in the spool)?"""
        with self._lock:
            if any(e["op"] == "answer" and e["row"]["student_id"] == student_id for e in self.spool.entries):
                return True
        return self._read(lambda c: c.execute(sa.select(answers.c.id).where(answers.c.student_id == student_id)
                                              .limit(1)).first() is not None)

    def roster_map(self) -> dict[str, dict]:
        """student id -> the class list's row (name, matricula, email, position)."""
        return self._read(lambda c: {r.student_id: dict(r._mapping) for r in c.execute(sa.select(roster))})

    def roster_of(self, student_id: str) -> dict | None:
        """The student's row of the class list, or None. While the database is away, the row this service last
        read (so a listed student's answers are queued, not refused), else StoreUnavailable."""
        try:
            row = self._read(lambda c: c.execute(sa.select(roster).where(roster.c.student_id == student_id)).first())
        except StoreUnavailable:
            with self._lock:
                known = self._listed.peek(student_id)
            if known is not None:
                return known
            raise
        out = dict(row._mapping) if row is not None else None
        if out is not None:
            with self._lock:
                self._listed.put(student_id, out)
        return out

    def class_records(self) -> list[dict]:
        """Every student record (on the class list, or with a name, a code or answers), the class list's first
        in its order, then by name: id, name, matricula, email, listed, answers, last_answered, code (None:
        none, or not showable)."""
        def run(c):
            recs: dict[str, dict] = {}

            def rec(sid: str) -> dict:
                return recs.setdefault(sid, {"student_id": sid, "name": "", "matricula": None, "email": None,
                                             "listed": False, "position": None, "answers": 0,
                                             "last_answered": None, "code": None})
            for r in c.execute(sa.select(students.c.id, students.c.name)):
                rec(r.id)["name"] = r.name
            for r in c.execute(sa.select(roster)):
                rec(r.student_id).update(name=r.name, matricula=r.matricula, email=r.email, listed=True,
                                         position=r.position)
            for r in c.execute(sa.select(answers.c.student_id, sa.func.count(), sa.func.max(answers.c.created_at))
                               .group_by(answers.c.student_id)):
                rec(r[0]).update(answers=int(r[1]), last_answered=r[2])
            for r in c.execute(sa.select(student_codes)):
                code = personal_code(r.student_id, r.generation)
                rec(r.student_id)["code"] = code if code_hash(code) == r.code_hash else None
            for sid in [k for k, v in recs.items() if not v["name"]]:  # an older record: its last answer's name
                recs[sid]["name"] = c.execute(sa.select(answers.c.student_name).where(answers.c.student_id == sid)
                                              .order_by(answers.c.id.desc()).limit(1)).scalar() or ""
            for (sid,) in c.execute(sa.select(student_merges.c.from_id)):
                recs.pop(sid, None)
            return list(recs.values())
        from app.names import name_key

        out = self._read(run)
        return sorted(out, key=lambda r: (not r["listed"], r["position"] if r["position"] is not None else 0,
                                          name_key(r["name"]), r["student_id"]))

    def import_roster(self, rows: list[dict]) -> dict:
        """Add or update the class list from ``rows`` (``name``, ``matricula``, ``email``, already checked: see
        :func:`app.identity.parse_class_list`), in one transaction. A row is the record already listed with the
        same matrícula, else the same e-mail, else the same name (where one side has no matrícula): updated,
        its code kept; else a new record with a new code. Records not in ``rows`` stay (with their answers).
        Returns the counts ``new``, ``updated``, ``unchanged``, ``absent``."""
        from app.names import name_key

        now = time.time()

        def run(c):
            have = [dict(r._mapping) for r in c.execute(sa.select(roster))]
            by_mat = {r["matricula"].casefold(): r for r in have if r["matricula"]}
            by_mail = {r["email"].casefold(): r for r in have if r["email"]}
            by_name: dict[str, list[dict]] = {}
            for r in have:
                by_name.setdefault(name_key(r["name"]), []).append(r)
            taken = {r[0] for r in c.execute(sa.select(student_codes.c.code_hash))}
            coded = {r[0] for r in c.execute(sa.select(student_codes.c.student_id))}
            used: set[str] = set()
            n = {"new": 0, "updated": 0, "unchanged": 0}
            for i, row in enumerate(rows):
                mat, mail = row.get("matricula") or None, row.get("email") or None
                m = by_mat.get(mat.casefold()) if mat else None
                if m is None and mail:
                    m = by_mail.get(mail.casefold())
                if m is None:
                    m = next((r for r in by_name.get(name_key(row["name"]), [])
                              if r["student_id"] not in used and (not r["matricula"] or not mat)), None)
                if m is not None and m["student_id"] in used:
                    m = None
                if m is None:
                    sid = new_student_id()
                    c.execute(roster.insert().values(student_id=sid, name=row["name"], matricula=mat, email=mail,
                                                     position=i, added_at=now, updated_at=now))
                    n["new"] += 1
                else:
                    sid = m["student_id"]
                    values = {"name": row["name"], "matricula": mat or m["matricula"], "email": mail or m["email"]}
                    changed = any(values[k] != m[k] for k in values)
                    c.execute(roster.update().where(roster.c.student_id == sid).values(
                        position=i, **values, **({"updated_at": now} if changed else {})))
                    n["updated" if changed else "unchanged"] += 1
                _set_name_in(c, sid, row["name"], now)
                if sid not in coded:
                    taken.add(_issue_code_in(c, sid, False, now, taken, hashed=True))
                    coded.add(sid)
                used.add(sid)
            n["absent"] = sum(1 for r in have if r["student_id"] not in used)
            return n
        try:
            out = self._write(run)
        except sa.exc.IntegrityError:  # a code made at this moment by a student collided: once more
            out = self._write(run)
        with self._lock:
            self._names.clear()
            self._listed.clear()
        return out

    def merge_students(self, gone: str, keep: str) -> dict:
        """Merge the record ``gone`` into ``keep`` (the same person, as the instructor says), in one transaction.

        Every answer of ``gone`` becomes ``keep``'s, each question's attempts numbered again in the order they
        were given, so the grades count the better attempt as for any student (the best points; a free-text
        question: the better hand grade of the two, the other dropped). ``keep`` keeps its values (its ``vary``
        draw), its code and its name (the class list's, where it is on it); the class list's matrícula and
        e-mail of ``gone`` fill what ``keep`` lacks. ``gone``'s code stops working; a browser still holding
        ``gone`` is moved to ``keep`` at its next request. Returns ``answers`` (moved) and ``name``."""
        if not gone or not keep or gone == keep:
            raise ValueError("escolha dois registros diferentes / choose two different records")
        now = time.time()

        def run(c):
            sheets = {r[0] for r in c.execute(sa.select(answers.c.worksheet).where(answers.c.student_id == gone)
                                              .distinct())}
            moved = c.execute(answers.update().where(answers.c.student_id == gone)
                              .values(student_id=keep)).rowcount or 0
            seen: dict[tuple, int] = {}
            for r in c.execute(sa.select(answers.c.id, answers.c.worksheet, answers.c.step, answers.c.question,
                                         answers.c.attempt).where(answers.c.student_id == keep)
                               .order_by(answers.c.created_at, answers.c.id)).all():
                k = (r.worksheet, r.step, r.question)
                seen[k] = seen.get(k, 0) + 1
                if r.attempt != seen[k]:
                    c.execute(answers.update().where(answers.c.id == r.id).values(attempt=seen[k]))
            hk = lambda sid, r: (hand_grades.c.student_id == sid, hand_grades.c.worksheet == r.worksheet,  # noqa: E731
                                 hand_grades.c.step == r.step, hand_grades.c.question == r.question)
            mine = {(r.worksheet, r.step, r.question): r
                    for r in c.execute(sa.select(hand_grades).where(hand_grades.c.student_id == keep)).all()}
            for r in c.execute(sa.select(hand_grades).where(hand_grades.c.student_id == gone)).all():
                other = mine.get((r.worksheet, r.step, r.question))
                if other is not None and (other.points, other.graded_at) >= (r.points, r.graded_at):
                    c.execute(hand_grades.delete().where(*hk(gone, r)))  # keep's grade is the better one
                    continue
                if other is not None:
                    c.execute(hand_grades.delete().where(*hk(keep, r)))
                c.execute(hand_grades.update().where(*hk(gone, r)).values(student_id=keep))
            rg = c.execute(sa.select(roster).where(roster.c.student_id == gone)).first()
            rk = c.execute(sa.select(roster).where(roster.c.student_id == keep)).first()
            if rg is not None and rk is None:
                c.execute(roster.update().where(roster.c.student_id == gone).values(student_id=keep, updated_at=now))
                rk, rg = rg, None
            elif rg is not None:
                c.execute(roster.update().where(roster.c.student_id == keep).values(
                    matricula=rk.matricula or rg.matricula, email=rk.email or rg.email, updated_at=now))
                c.execute(roster.delete().where(roster.c.student_id == gone))
            names = {r.id: r.name for r in c.execute(sa.select(students.c.id, students.c.name)
                                                     .where(students.c.id.in_([gone, keep])))}
            name = (rk.name if rk is not None else None) or names.get(keep) or names.get(gone) or ""
            c.execute(students.delete().where(students.c.id == gone))
            if name:
                _set_name_in(c, keep, name, now)
            c.execute(student_codes.delete().where(student_codes.c.student_id == gone))
            c.execute(student_merges.update().where(student_merges.c.into_id == gone).values(into_id=keep))
            c.execute(student_merges.delete().where(student_merges.c.from_id == gone))
            c.execute(student_merges.insert().values(from_id=gone, into_id=keep, merged_at=now))
            return {"answers": int(moved), "name": name, "worksheets": sorted(sheets)}
        out = self._write(run)
        with self._lock:
            self._names.clear()
            self._counts.clear()
            self._listed.clear()
        self.personal_code(keep)  # a record merged into always has a code
        for ws in out["worksheets"]:  # the kept record's scores changed (an LMS's grade outbox listens)
            self._changed(keep, ws)
        return out

    # -- one student's deadline, attempts and record -----------------------
    # Not queued while the database is away, as the identity actions: StoreUnavailable, the teacher does it again.
    def extensions_of(self, student_id: str | None = None, worksheet: str | None = None) -> dict[tuple, float]:
        """(student, worksheet) -> the student's extended deadline (unix time)."""
        q = sa.select(extensions)
        if student_id is not None:
            q = q.where(extensions.c.student_id == student_id)
        if worksheet is not None:
            q = q.where(extensions.c.worksheet == worksheet)
        return self._read(lambda c: {(r.student_id, r.worksheet): float(r.due) for r in c.execute(q)})

    def deadline_for(self, worksheet_id: str, student_id: str | None, due):
        """The deadline (an aware datetime, UTC) that applies to ``student_id`` on the worksheet whose ``due``
        (datetime or None) the caller has at hand, by :func:`effective_deadline`; None: no deadline. It also
        notes ``due`` as the worksheet's current one, for the reads that do not know it (:meth:`_late_now`).
        While the database is away, the worksheet's due alone (a late mark is never a reason to refuse)."""
        import datetime as dt

        with self._lock:
            self._dues[worksheet_id] = due
        ext = None
        if student_id is not None and due is not None:
            try:
                ext = self.extensions_of(student_id, worksheet_id).get((student_id, worksheet_id))
            except StoreUnavailable:
                ext = None
        limit = effective_deadline(due, ext)
        return None if limit is None else dt.datetime.fromtimestamp(limit, dt.timezone.utc)

    def _late_now(self, a: dict, extended: float | None, dues: dict | None = None) -> bool:
        """Is answer ``a`` late by the deadline that applies to its student now (:func:`effective_deadline`)?
        The worksheet's due comes from ``dues`` (worksheet id -> due), else the one :meth:`deadline_for` last
        saw; for a worksheet this service has not seen (removed from the folder), the mark stored with the
        answer, less what an extension covers."""
        wid = a.get("worksheet")
        with self._lock:
            self._dues.update(dues or {})  # the file's due as a caller read it: for the reads that do not know it
            known = dict(self._dues)
        when = float(a.get("created_at") or 0.0)
        if wid not in known:
            return bool(a.get("late")) and (extended is None or when > extended)
        limit = effective_deadline(known[wid], extended)
        return limit is not None and when > limit

    def set_extension(self, student_id: str, worksheet: str, due: float | None) -> None:
        """Give ``student_id`` the deadline ``due`` (unix time) on ``worksheet``, replacing an earlier one;
        None takes it away (the worksheet's due applies again)."""
        keys = (extensions.c.student_id == student_id, extensions.c.worksheet == worksheet)

        def run(c):
            c.execute(extensions.delete().where(*keys))
            if due is not None:
                c.execute(extensions.insert().values(student_id=student_id, worksheet=worksheet, due=float(due),
                                                     granted_at=time.time()))
        self._write(run)
        self._changed(student_id, worksheet)  # a late mark may have gone (an LMS is told the score again)

    def reset_attempts(self, student_id: str, worksheet: str, step: str | None = None,
                       question: str | None = None) -> int:
        """Let the student try again: their answers on the worksheet (or one question: ``step`` and
        ``question``) stop counting against the ``attempts`` limit. They stay, marked ``reset_at``, as history:
        shown to the teacher, numbered on, and their best points still count (a reset never lowers a grade).
        The number of answers reset."""
        where = [answers.c.student_id == student_id, answers.c.worksheet == worksheet, answers.c.reset_at.is_(None)]
        if step is not None and question is not None:
            where += [answers.c.step == step, answers.c.question == question]
        now = time.time()
        return int(self._write(lambda c: c.execute(answers.update().where(*where).values(reset_at=now)).rowcount
                               or 0))

    def student_footprint(self, student_id: str) -> dict:
        """What deleting the record would take away: ``answers`` (per worksheet), ``hand_grades``, ``listed``
        (on the class list), ``code`` (has a personal code), ``extensions``, ``name``."""
        def run(c):
            per = {r[0]: int(r[1]) for r in c.execute(sa.select(answers.c.worksheet, sa.func.count())
                                                      .where(answers.c.student_id == student_id)
                                                      .group_by(answers.c.worksheet))}
            count = lambda t: int(c.execute(sa.select(sa.func.count()).select_from(t)  # noqa: E731
                                            .where(t.c.student_id == student_id)).scalar() or 0)
            return {"answers": per, "hand_grades": count(hand_grades), "listed": bool(count(roster)),
                    "code": bool(count(student_codes)), "extensions": count(extensions)}
        out = self._read(run)
        out["name"] = self.student_name(student_id) or ""
        return out

    def delete_student(self, student_id: str) -> dict:
        """Delete a record for good (a test student): every answer, hand grade, extension, its name, code, row of
        the class list and the records merged into it, in one transaction; the answers still in the spool are
        dropped too. The LMS is not told (a test student's scores are not sent). Returns ``answers`` (deleted)."""
        merged = [student_id]

        def run(c):
            merged.extend(r[0] for r in c.execute(sa.select(student_merges.c.from_id)
                                                  .where(student_merges.c.into_id == student_id)))
            ids = [r[0] for r in c.execute(sa.select(answers.c.id).where(answers.c.student_id == student_id))]
            if ids:  # their keys go too (a replay of the same key would store nothing anyway: they are deleted)
                c.execute(answer_keys.delete().where(answer_keys.c.answer_id.in_(ids)))
            n = c.execute(answers.delete().where(answers.c.student_id == student_id)).rowcount or 0
            for t in (hand_grades, extensions, roster, student_codes):
                c.execute(t.delete().where(t.c.student_id == student_id))
            c.execute(students.delete().where(students.c.id == student_id))
            c.execute(student_merges.delete().where(sa.or_(student_merges.c.into_id == student_id,
                                                           student_merges.c.from_id == student_id)))
            return {"answers": int(n)}
        out = self._write(run)
        with self._lock:
            rest = [e for e in self.spool.entries if not ((e["op"] == "answer" and e["row"]["student_id"] in merged)
                                                          or (e["op"] == "student" and e["id"] in merged))]
            if len(rest) != len(self.spool.entries):
                self.spool._rewrite(rest)
                self.spool.entries = rest
            self._names.clear()
            self._counts.clear()
            self._listed.clear()
        return out

    # -- the instructor's views --------------------------------------------------------------
    def grades(self, student_id: str | None = None, worksheet: str | None = None,
               dues: dict | None = None) -> list[dict]:
        """One row per (worksheet, student, question): attempts, correct (any attempt), points (best), late
        (the answer that gave them came after the deadline that applies to the student now: :meth:`_late_now`,
        ``dues`` worksheet id -> its due). A free-text question (kind "text") counts once
        graded by hand: ``correct`` = graded, ``points`` the hand grade's, ``comment`` the instructor's;
        ``stale`` when the student answered again after the grade. ``student_id``, ``worksheet``: only theirs."""
        out: dict[tuple, dict] = {}
        names: dict[str, str] = {}
        ext = self.extensions_of(student_id, worksheet)
        for a in self.all_answers(student_id, worksheet):
            a["late"] = self._late_now(a, ext.get((a["student_id"], a["worksheet"])), dues)
            names[a["student_id"]] = a["student_name"]
            key = (a["worksheet"], a["student_id"], a["step"], a["question"])
            g = out.get(key)
            if g is None:
                g = out[key] = {"worksheet": a["worksheet"], "student_id": a["student_id"], "step": a["step"],
                                "question": a["question"], "kind": a["kind"], "attempts": 0, "correct": False,
                                "points": 0.0, "max_points": a["max_points"], "first_answered": a["created_at"],
                                "late": bool(a.get("late")), "hand_graded": False, "comment": "", "stale": False,
                                "versions": []}
            g["attempts"] += 1
            if a.get("digest") not in g["versions"]:  # the worksheet versions its answers were checked on
                g["versions"].append(a.get("digest"))
            g["correct"] = g["correct"] or a["correct"]
            if a["points"] > g["points"] or a["kind"] == "text":
                g["late"] = bool(a.get("late"))  # of the answer that counts (a text question: the last)
            g["points"] = max(g["points"], a["points"])
            g["last_answer"] = a["answer"]
            g["last_correct"] = a["correct"]
            g["last_answered"] = a["created_at"]
            g["last_id"] = a["id"]
        for k, hg in self.hand_grades_of(student_id, worksheet).items():
            g = out.get((k[1], k[0], k[2], k[3]))
            if g is None:
                continue
            g.update(hand_graded=True, correct=True, last_correct=True, points=hg["points"],
                     max_points=hg["max_points"], comment=hg["comment"], stale=hg["answer_id"] != g["last_id"])
        # the record's own name where it has one (the latest the student gave, or the class list's: so a
        # merged record or one renamed by a new class list shows one name), else the last answer's
        if names:
            names.update(self._read(lambda c: {r[0]: r[1] for r in c.execute(
                sa.select(students.c.id, students.c.name).where(students.c.id.in_(list(names)))) if r[1]}))
        for g in out.values():
            g["student_name"] = names[g["student_id"]]  # the latest name the student gave
        return sorted(out.values(), key=lambda g: (g["worksheet"], g["student_name"].lower(), g["student_id"],
                                                   g["first_answered"]))

    def worksheet_score(self, student_id: str, worksheet: str, questions) -> tuple[float, bool]:
        """A student's points on ``worksheet`` as /instructor counts them (:meth:`grades`), over the
        ``questions`` ((step, question) pairs) the worksheet has now, and whether any of them waits for a
        hand grade (answered and not graded, or answered again after the grade)."""
        rows = [g for g in self.grades(student_id, worksheet) if (g["step"], g["question"]) in questions]
        pending = any(g["kind"] == "text" and (not g["hand_graded"] or g["stale"]) for g in rows)
        return sum(float(g["points"]) for g in rows), pending

    def progress(self, dues: dict | None = None) -> dict:
        """Per worksheet, per student: each question's attempts and result, and the points; ``queued``: the
        answers checked but still in the spool (they appear here when they reach the database). ``dues``: as
        for :meth:`grades`."""
        sheets: dict[str, dict] = {}
        for g in self.grades(dues=dues):
            ws = sheets.setdefault(g["worksheet"], {"worksheet": g["worksheet"], "students": {}})
            st = ws["students"].setdefault(g["student_id"], {"student_id": g["student_id"],
                                                            "name": g["student_name"], "points": 0.0,
                                                            "answered": 0, "correct": 0, "questions": []})
            st["questions"].append({k: g[k] for k in ("step", "question", "kind", "attempts", "correct", "points",
                                                      "max_points", "last_answer", "last_correct", "late",
                                                      "hand_graded", "comment", "stale", "versions")}
                                   | {"last_answered": _iso(g["last_answered"])})
            st["points"] += g["points"]
            st["answered"] += 1
            st["correct"] += int(g["correct"])
        return {"worksheets": [{"worksheet": w["worksheet"], "students": list(w["students"].values())}
                               for w in sheets.values()], "queued": self.queued}

    def student_of_public(self, pid: str) -> str | None:
        """The student whose :func:`app.security.public_id` is ``pid`` (the instructor's links carry it), or None:
        any record with answers, a name, a code or a row in the class list."""
        def ids(c):
            out: set[str] = set()
            for col in (answers.c.student_id, students.c.id, roster.c.student_id, student_codes.c.student_id):
                out.update(r[0] for r in c.execute(sa.select(col).distinct()))
            return out
        for sid in self._read(ids):
            if public_id(sid) == pid:
                return sid
        return None

    def grade_rows(self, students: set[str] | None = None, max_of=None, dues: dict | None = None) -> list[dict]:
        """The rows of both grade CSVs (the English :meth:`grades_csv`, the Portuguese
        app.routes.instructor.grades_csv_pt): :meth:`grades`'s, each with ``matricula`` and ``email`` from the
        class list (empty for a student not on it), ``student_total`` the student's points on the worksheet
        (every question, as in /instructor) and ``worksheet_max`` the worksheet's points (``max_of(worksheet)``;
        None or without it, those of the questions answered). ``students``: those alone (an LMS course's
        instructor); None: every student. ``dues``: as for :meth:`grades`."""
        grades = [g for g in self.grades(dues=dues) if students is None or g["student_id"] in students]
        listed = self.roster_map()
        totals: dict[tuple, float] = {}
        answered_max: dict[str, dict] = {}
        for g in grades:
            totals[(g["worksheet"], g["student_id"])] = totals.get((g["worksheet"], g["student_id"]), 0.0) + g["points"]
            answered_max.setdefault(g["worksheet"], {})[(g["step"], g["question"])] = g["max_points"]
        for g in grades:
            r = listed.get(g["student_id"]) or {}
            top = max_of(g["worksheet"]) if max_of else None
            g.update(matricula=r.get("matricula") or "", email=r.get("email") or "",
                     student_total=totals[(g["worksheet"], g["student_id"])],
                     worksheet_max=top if top is not None else sum(answered_max[g["worksheet"]].values()))
        return grades

    def grades_csv(self, values_of=None, max_of=None, students: set[str] | None = None,
                   dues: dict | None = None) -> str:
        """One row per student and question (:meth:`grade_rows`), as the English spreadsheet reads it: ``,``,
        a decimal point, yes/no, times in UTC (the Portuguese one is app.routes.instructor.grades_csv_pt).
        ``values_of(worksheet, student_id)``: the student's own values as text (a worksheet's ``vary``), or ""."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\r\n")

        def yes(b) -> str:
            return "yes" if b else "no"
        w.writerow(CSV_COLUMNS)
        for g in self.grade_rows(students, max_of, dues):
            # every text column neutralized (a forged id "-A1-A1-A1" would reach a cell)
            w.writerow([_csv_safe(g["worksheet"]), public_id(g["student_id"]), _csv_safe(g["student_name"]),
                        _csv_safe(g["step"]), _csv_safe(g["question"]),
                        g["attempts"], yes(g["correct"]), f"{g['points']:g}", f"{g['max_points']:g}",
                        _csv_safe(g["last_answer"]), _iso(g["first_answered"]), _iso(g["last_answered"]),
                        yes(g["late"]), yes(g["hand_graded"]) if g["kind"] == "text" else "",
                        _csv_safe(g["comment"]),
                        _csv_safe(values_of(g["worksheet"], g["student_id"]) if values_of else ""),
                        _csv_safe(" ".join(v or "?" for v in g["versions"])),
                        _csv_safe(g["matricula"]), _csv_safe(g["email"]),
                        f"{g['student_total']:g}", f"{g['worksheet_max']:g}"])
        return buf.getvalue()


def _set_name_in(c, student_id: str, name: str, now: float) -> None:
    """The record's name, inside a transaction (update, else insert)."""
    if not c.execute(students.update().where(students.c.id == student_id).values(name=name, updated_at=now)).rowcount:
        c.execute(students.insert().values(id=student_id, name=name, created_at=now, updated_at=now))


def _issue_code_in(c, student_id: str, replace: bool, now: float, taken: set | None = None, hashed: bool = False):
    """Store the next generation of a student's code (inside a transaction): the code, or with ``hashed`` its
    hash; None when it has one and ``replace`` is false. A generation whose code another student holds (one
    chance in 10^11 per pair) is skipped."""
    cur = c.execute(sa.select(student_codes.c.generation).where(student_codes.c.student_id == student_id)).scalar()
    if cur is not None and not replace:
        return None
    gen = (cur or 0) + 1

    def other(h: str) -> bool:
        if taken is not None:
            return h in taken
        return c.execute(sa.select(student_codes.c.student_id).where(student_codes.c.code_hash == h,
                                                                     student_codes.c.student_id != student_id)
                         ).first() is not None
    while other(code_hash(personal_code(student_id, gen))):
        gen += 1
    code = personal_code(student_id, gen)
    c.execute(student_codes.delete().where(student_codes.c.student_id == student_id))
    c.execute(student_codes.insert().values(student_id=student_id, code_hash=code_hash(code), generation=gen,
                                            issued_at=now))
    return code_hash(code) if hashed else code


def _migrate(c) -> None:
    """Add the columns of :data:`MIGRATIONS` an older database lacks (in the tables' transaction)."""
    insp = sa.inspect(c)
    for table, column, ddl in MIGRATIONS:
        have = {col["name"] for col in insp.get_columns(table)}
        if column not in have:
            kind = ddl.get(c.dialect.name, ddl["sqlite"])
            c.execute(sa.text(f"ALTER TABLE {table} ADD COLUMN {column} {kind}"))
            log.warning("progress database: added column %s.%s", table, column)


def _csv_safe(text: str) -> str:
    """Keep a spreadsheet from running a student's text as a formula (also after a tab or a CR)."""
    text = str(text)
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") and not _is_number(text) else text


def _is_number(text: str) -> bool:
    try:
        float(text.replace(",", "."))
        return True
    except ValueError:
        return False
