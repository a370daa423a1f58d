"""Class progress: every checked answer of every student, in SQLite (default) or PostgreSQL.

One table ``answers`` keeps each attempt as it was checked (the student's id and chosen name, the
live session, the worksheet/step/question, the answer, the check result) and one table ``students``
the latest name of each student id. SQLite runs in WAL mode with synchronous=FULL: an answer is on
disk when its POST returns, so a restart of the service loses none. The same code runs on
PostgreSQL through ``MAGLEV_DATABASE_URL=postgresql://...`` (SQLAlchemy Core, no ORM).
"""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path
from typing import Any

import sqlalchemy as sa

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
)
sa.Index("ix_answers_question", answers.c.student_id, answers.c.worksheet, answers.c.step, answers.c.question)

CSV_COLUMNS = ["worksheet", "student_id", "student_name", "step", "question", "attempts", "correct", "points",
               "max_points", "last_answer", "first_answered", "last_answered"]


def _iso(t: float | None) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t)) if t else ""


def make_engine(url: str) -> sa.Engine:
    """An SQLAlchemy engine; SQLite gets WAL, synchronous=FULL and a busy timeout on every connection."""
    if url.startswith("sqlite"):
        u = sa.make_url(url)
        if u.database and u.database != ":memory:":
            Path(u.database).expanduser().resolve().parent.mkdir(parents=True, exist_ok=True)
        eng = sa.create_engine(url, connect_args={"check_same_thread": False, "timeout": 15})

        @sa.event.listens_for(eng, "connect")
        def _pragmas(dbapi_conn, _record):
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=FULL")
            cur.execute("PRAGMA busy_timeout=15000")
            cur.close()
        return eng
    return sa.create_engine(postgres_url(url), pool_pre_ping=True)


def postgres_url(url: str) -> str:
    """``postgres://`` and ``postgresql://`` mean the psycopg 3 driver (the ``postgres`` extra)."""
    for prefix in ("postgres://", "postgresql://"):
        if url.startswith(prefix):
            return "postgresql+psycopg://" + url[len(prefix):]
    return url


class ProgressStore:
    """Answers and students; ``create_all`` on construction (idempotent)."""

    def __init__(self, url: str):
        self.url = url
        self.engine = make_engine(url)
        metadata.create_all(self.engine)

    def close(self) -> None:
        self.engine.dispose()

    @property
    def backend(self) -> str:
        return self.engine.dialect.name

    # -- students ---------------------------------------------------------------------------
    def set_student(self, student_id: str, name: str) -> None:
        now = time.time()
        with self.engine.begin() as c:
            n = c.execute(students.update().where(students.c.id == student_id)
                          .values(name=name, updated_at=now)).rowcount
            if not n:
                c.execute(students.insert().values(id=student_id, name=name, created_at=now, updated_at=now))

    def student_name(self, student_id: str) -> str | None:
        with self.engine.connect() as c:
            return c.execute(sa.select(students.c.name).where(students.c.id == student_id)).scalar()

    # -- answers ----------------------------------------------------------------------------
    def attempts(self, student_id: str, worksheet: str, step: str, question: str) -> int:
        q = sa.select(sa.func.count()).select_from(answers).where(
            answers.c.student_id == student_id, answers.c.worksheet == worksheet,
            answers.c.step == step, answers.c.question == question)
        with self.engine.connect() as c:
            return int(c.execute(q).scalar() or 0)

    def record(self, *, student_id: str, student_name: str, session: str | None, worksheet: str,
               digest: str | None, step: str, question: str, kind: str, answer: str, feedback: dict,
               expected: Any, max_points: float, attempt: int, lang: str) -> int:
        """Store one checked answer; returns its row id (committed when this returns)."""
        row = dict(student_id=student_id, student_name=student_name, session=session, worksheet=worksheet,
                   digest=digest, step=step, question=question, kind=kind, answer=str(answer)[:500],
                   correct=bool(feedback.get("correct")), valid=bool(feedback.get("valid", True)),
                   relative_error=feedback.get("relative_error"), direction=feedback.get("direction"),
                   points=float(feedback.get("points") or 0.0), max_points=float(max_points), attempt=attempt,
                   lang=lang, message=str(feedback.get("message") or ""),
                   expected=json.dumps(expected) if expected is not None else None, created_at=time.time())
        with self.engine.begin() as c:
            return int(c.execute(answers.insert().values(**row)).inserted_primary_key[0])

    def answers_of(self, student_id: str, worksheet: str | None = None) -> list[dict]:
        """One student's answers (oldest first), without the expected values."""
        cols = [answers.c[k] for k in ("id", "worksheet", "step", "question", "kind", "answer", "correct", "valid",
                                       "relative_error", "direction", "points", "attempt", "message", "created_at")]
        q = sa.select(*cols).where(answers.c.student_id == student_id)
        if worksheet is not None:
            q = q.where(answers.c.worksheet == worksheet)
        with self.engine.connect() as c:
            return [dict(r._mapping) for r in c.execute(q.order_by(answers.c.id))]

    def all_answers(self) -> list[dict]:
        with self.engine.connect() as c:
            return [dict(r._mapping) for r in c.execute(sa.select(answers).order_by(answers.c.id))]

    # -- the instructor's views --------------------------------------------------------------
    def grades(self) -> list[dict]:
        """One row per (worksheet, student, question): attempts, correct (any attempt), points (best)."""
        out: dict[tuple, dict] = {}
        names: dict[str, str] = {}
        for a in self.all_answers():
            names[a["student_id"]] = a["student_name"]
            key = (a["worksheet"], a["student_id"], a["step"], a["question"])
            g = out.get(key)
            if g is None:
                g = out[key] = {"worksheet": a["worksheet"], "student_id": a["student_id"], "step": a["step"],
                                "question": a["question"], "attempts": 0, "correct": False, "points": 0.0,
                                "max_points": a["max_points"], "first_answered": a["created_at"]}
            g["attempts"] += 1
            g["correct"] = g["correct"] or a["correct"]
            g["points"] = max(g["points"], a["points"])
            g["last_answer"] = a["answer"]
            g["last_correct"] = a["correct"]
            g["last_answered"] = a["created_at"]
        for g in out.values():
            g["student_name"] = names[g["student_id"]]  # the latest name the student gave
        return sorted(out.values(), key=lambda g: (g["worksheet"], g["student_name"].lower(), g["student_id"],
                                                   g["first_answered"]))

    def progress(self) -> dict:
        """Per worksheet, per student: each question's attempts and result, and the points."""
        sheets: dict[str, dict] = {}
        for g in self.grades():
            ws = sheets.setdefault(g["worksheet"], {"worksheet": g["worksheet"], "students": {}})
            st = ws["students"].setdefault(g["student_id"], {"student_id": g["student_id"],
                                                            "name": g["student_name"], "points": 0.0,
                                                            "answered": 0, "correct": 0, "questions": []})
            st["questions"].append({k: g[k] for k in ("step", "question", "attempts", "correct", "points",
                                                      "max_points", "last_answer", "last_correct")}
                                   | {"last_answered": _iso(g["last_answered"])})
            st["points"] += g["points"]
            st["answered"] += 1
            st["correct"] += int(g["correct"])
        return {"worksheets": [{"worksheet": w["worksheet"], "students": list(w["students"].values())}
                               for w in sheets.values()]}

    def grades_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\r\n")
        w.writerow(CSV_COLUMNS)
        for g in self.grades():
            w.writerow([g["worksheet"], g["student_id"], _csv_safe(g["student_name"]), g["step"], g["question"],
                        g["attempts"], "yes" if g["correct"] else "no", f"{g['points']:g}", f"{g['max_points']:g}",
                        _csv_safe(g["last_answer"]), _iso(g["first_answered"]), _iso(g["last_answered"])])
        return buf.getvalue()


def _csv_safe(text: str) -> str:
    """Keep a spreadsheet from running a student's text as a formula."""
    return "'" + text if text[:1] in ("=", "+", "-", "@") and not _is_number(text) else text


def _is_number(text: str) -> bool:
    try:
        float(text.replace(",", "."))
        return True
    except ValueError:
        return False
