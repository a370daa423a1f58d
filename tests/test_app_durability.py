"""Faults with nothing lost: a SIGKILL of the whole service, a database that goes away and comes back.

* the real service (``python -m app.server``) in a process group of its own, several students posting
  answers at once, SIGKILL in the middle of the stream, a restart on the same database: every answer
  whose POST returned 200 is there;
* a database that cannot be reached: the answer is still checked, kept in the fsynced spool
  (``"stored": "queued"``), reads answer a one-line 503, and the background thread stores the queue
  exactly once when the database is back (SQLite with an injected outage; a real PostgreSQL stopped
  with ``pg_ctl stop -m fast``; and a SIGKILL while answers are queued).

Everything listens on 127.0.0.1; every wait polls against a generous deadline (no timed asserts).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from tests.conftest import free_port

# the fast tier (`make check`) leaves this module out: ~25 s of servers, processes or long runs
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
WS = "pabst-1-malha-aberta"  # the lightest worksheet to load (its answers are computed at start)
STEP, Q = "equilibrio", "ie"
TOKEN = "durability-instructor-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
STUDENT_COOKIE = "maglev_student"


@pytest.fixture()
def labs(tmp_path):
    """A labs folder of one worksheet: the service loads it in a blink (the whole folder takes seconds)."""
    d = tmp_path / "labs"
    d.mkdir()
    shutil.copy(ROOT / "labs" / f"{WS}.md", d)
    return d


def _expected():
    from maglev.labs.core import load_worksheet

    return load_worksheet(ROOT / "labs" / f"{WS}.md").expected(STEP, Q)


def _until(cond, timeout: float = 60.0, period: float = 0.2, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(period)


# ---------------------------------------------------------------------------------------------------
# the real service as a subprocess
# ---------------------------------------------------------------------------------------------------
class Service:
    """``python -m app.server`` in its own session (process group), light: the live lab in this process
    (``MAGLEV_LAB_WORKERS=0``) and the design reports inline (``MAGLEV_DESIGN_PROCESS=false``)."""

    def __init__(self, tmp: Path, database_url: str, labs: Path, spool: Path):
        self.tmp, self.labs, self.spool, self.database_url = tmp, labs, spool, database_url
        self.proc: subprocess.Popen | None = None
        self.runs = 0

    def start(self) -> "Service":
        self.port = free_port()
        self.runs += 1
        env = {k: v for k, v in os.environ.items() if not k.startswith("MAGLEV_")}
        env.update(MAGLEV_DATABASE_URL=self.database_url, MAGLEV_LABS=str(self.labs),
                   MAGLEV_INSTRUCTOR_TOKEN=TOKEN, MAGLEV_ANSWER_SPOOL=str(self.spool), MAGLEV_LAB_WORKERS="0",
                   MAGLEV_DESIGN_PROCESS="false", MAGLEV_LOG_LEVEL="warning", PYTHONUNBUFFERED="1")
        self.log = self.tmp / f"service-{self.runs}.log"
        with open(self.log, "wb") as out:
            self.proc = subprocess.Popen([sys.executable, "-m", "app.server", "--host", "127.0.0.1", "--port",
                                          str(self.port)], cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)

        def ready():
            if self.proc.poll() is not None:
                raise AssertionError(f"the service exited ({self.proc.returncode}):\n{self.log.read_text()[-3000:]}")
            try:  # up, and the worksheet loaded (its answers computed)
                return httpx.get(f"{self.base}/api/worksheets/{WS}", timeout=5, trust_env=False).status_code == 200
            except httpx.HTTPError:
                return False
        _until(ready, timeout=180, what="the service to start")
        return self

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.base, timeout=30, trust_env=False)

    def kill(self) -> None:
        """SIGKILL to the whole process group: no shutdown code runs."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        if self.proc is not None:
            self.proc.wait(timeout=30)


@pytest.fixture()
def service_factory(tmp_path):
    made: list[Service] = []

    def make(database_url: str, labs: Path, spool: Path) -> Service:
        s = Service(tmp_path, database_url, labs, spool)
        made.append(s)
        return s
    yield make
    for s in made:
        s.kill()


class Students:
    """``n`` students posting distinct answers at once, each its own client (cookie); ``acked`` holds
    (student id, answer, stored) of every POST that returned 200."""

    def __init__(self, base: str, n: int, prefix: int = 1):
        self.base, self.n, self.prefix = base, n, prefix
        self.acked: list[tuple[str, str, str]] = []
        self.refused: list[tuple[int, str]] = []
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._run, args=(k,), daemon=True) for k in range(n)]

    def _run(self, k: int) -> None:
        with httpx.Client(base_url=self.base, timeout=30, trust_env=False) as c:
            i = 0
            while not self.stop.is_set():
                answer = f"{self.prefix}{k:02d}{i:05d}"  # a number, unique per student and attempt
                try:
                    r = c.post(f"/api/worksheets/{WS}/answers",
                               json={"step": STEP, "question": Q, "answer": answer, "name": f"Aluno {k}"})
                except httpx.HTTPError:
                    return  # the service is gone (killed): this POST got no answer
                if r.status_code != 200:
                    with self.lock:
                        self.refused.append((r.status_code, r.text))
                    return
                with self.lock:
                    self.acked.append((c.cookies[STUDENT_COOKIE], answer, r.json()["stored"]))
                i += 1

    def start(self) -> "Students":
        for t in self.threads:
            t.start()
        return self

    def count(self) -> int:
        with self.lock:
            return len(self.acked)

    def join(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=60)
        assert not any(t.is_alive() for t in self.threads)


def _post_for(students: Students, most: int, least: int, seconds: float = 4.0) -> None:
    """Let the students post for a few seconds (or ``most`` answers), but at least ``least`` answers
    (a loaded machine is slower: the wait for those is bounded by a generous deadline, not asserted)."""
    t0 = time.monotonic()
    while students.count() < most and (time.monotonic() - t0 < seconds or students.count() < least):
        if time.monotonic() - t0 > 120 or not any(t.is_alive() for t in students.threads):
            break
        time.sleep(0.05)


def _sqlite_rows(db: Path) -> list[tuple[str, str]]:
    """(student_id, answer) of every stored answer, read with the stdlib driver (not the service's code)."""
    con = sqlite3.connect(db)
    try:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"  # kept in the file, not set by us
        return [tuple(r) for r in con.execute("SELECT student_id, answer FROM answers ORDER BY id")]
    finally:
        con.close()


def _instructor_attempts(client: httpx.Client) -> dict[str, int]:
    """Attempts per student, keyed by the student's identity (the API shows each by its public id)."""
    r = client.get("/api/instructor/progress", headers=AUTH)
    assert r.status_code == 200, r.text
    out = {}
    for sheet in r.json()["worksheets"]:
        for st in sheet["students"]:
            for q in st["questions"]:
                if (q["step"], q["question"]) == (STEP, Q):
                    out[st["student_id"]] = q["attempts"]
    return _Public(out)


class _Public(dict):
    """A dict of public ids read with identities (app.security.public_id)."""

    def __getitem__(self, student):
        from app.security import public_id

        return super().__getitem__(public_id(student))

    def get(self, student, default=None):
        from app.security import public_id

        return super().get(public_id(student), default)


def test_sigkill_mid_stream_loses_no_acknowledged_answer(tmp_path, labs, service_factory):
    db = tmp_path / "p.db"
    svc = service_factory(f"sqlite:///{db}", labs, tmp_path / "p.spool.jsonl").start()
    students = Students(svc.base, n=6).start()
    _post_for(students, most=60, least=6)
    svc.kill()  # in the middle of the stream: the students are still posting
    students.join()
    acked = students.acked
    assert not students.refused, students.refused[:3]
    assert len(acked) >= 6, "too few answers before the kill to mean anything"
    # "queued" only if SQLite stayed locked beyond its busy timeout: then the spool holds it (checked below)
    assert {s for _, _, s in acked} <= {"saved", "queued"}

    rows = _sqlite_rows(db)  # straight from the file the killed service left (WAL recovered on open)
    assert not {(sid, a) for sid, a, s in acked if s == "saved"} - set(rows), "an acknowledged answer is missing"
    assert len(rows) == len(set(rows))  # and none twice

    svc.start()  # the same database, a new process (it replays a spool, if any, before serving)
    rows = _sqlite_rows(db)
    assert not {(sid, a) for sid, a, _ in acked} - set(rows)
    assert len(rows) == len(set(rows))
    with svc.client() as c:
        per_student = _instructor_attempts(c)
    mine: dict[str, int] = {}
    for sid, _, _ in acked:
        mine[sid] = mine.get(sid, 0) + 1
    for sid, n in mine.items():
        # at least what was acknowledged; at most one more (a POST in flight when the kill came)
        assert n <= per_student.get(sid, 0) <= n + 1, (sid, n, per_student.get(sid))
    assert not (tmp_path / "p.spool.jsonl").exists()


# ---------------------------------------------------------------------------------------------------
# a database that goes away: SQLite with an injected outage (TestClient, the app's lifespan running)
# ---------------------------------------------------------------------------------------------------
class Outage:
    """Make the store's engine unable to connect (as a database server that is down), then recover."""

    def __init__(self, engine: sa.Engine):
        self.engine, self.down = engine, False
        sa.event.listen(engine, "do_connect", self._connect)

    def _connect(self, *_args, **_kw):
        if self.down:
            raise sqlite3.OperationalError("unable to open database file (injected outage)")
        return None  # connect as usual

    def __enter__(self):
        self.down = True
        self.engine.dispose()  # the pooled connections go with the server
        return self

    def __exit__(self, *exc):
        self.down = False


def _app(db_url: str, labs: Path, spool: Path):
    from app.main import create_app
    from app.settings import Settings

    return create_app(Settings(database_url=db_url, instructor_token=TOKEN, labs=labs, answer_spool=spool),
                      live_lab=False)


def _post(c, answer, **kw):
    return c.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": Q, "answer": answer, **kw})


def _spool_lines(spool: Path) -> list[dict]:
    return [json.loads(line) for line in spool.read_text().splitlines()] if spool.exists() else []


def test_database_unavailable_answers_are_queued_then_stored_once(tmp_path, labs):
    db, spool = tmp_path / "p.db", tmp_path / "answers.spool.jsonl"
    exp = _expected()
    app = _app(f"sqlite:///{db}", labs, spool)
    store = app.state.progress
    bia = TestClient(app)  # another student (her own cookie)
    with TestClient(app) as ana:  # the lifespan runs: the spool's replay and the retry thread
        r = _post(ana, "1", name="Ana")
        assert r.status_code == 200 and r.json()["stored"] == "saved" and r.json()["attempt"] == 1
        with Outage(store.engine):
            # still checked, with feedback; kept on disk; the student is told it is on its way
            r = _post(ana, f"{exp:.6g}", name="Ana")
            assert r.status_code == 200, r.text
            assert r.json()["stored"] == "queued" and r.json()["id"] is None
            assert r.json()["feedback"]["correct"] is True and r.json()["attempt"] == 2
            r = _post(ana, "3")  # no name in the request: the one this service last saw
            assert r.status_code == 200 and r.json()["stored"] == "queued" and r.json()["attempt"] == 3
            r = _post(bia, "4", name="Bia")  # a new student during the outage
            assert r.status_code == 200 and r.json()["stored"] == "queued" and r.json()["attempt"] == 1
            # a record with an answer (here a queued one) keeps its name (a rename is no new identity);
            # a new student's name is queued like an answer
            r = bia.post("/api/student", json={"name": "Bia S."})
            assert r.status_code == 409 and "Bia" in r.json()["detail"]
            caio = TestClient(app)
            assert caio.post("/api/student", json={"name": "Caio S."}).json()["stored"] == "queued"
            # bad input keeps its 422s; a new student without a name is told so, not a 503
            assert _post(ana, "1", question="nope").status_code == 422
            assert _post(TestClient(app), "1").json()["detail"][0]["loc"] == ["body", "name"]
            # reads: a clear 503, one line, no traceback
            for resp in (ana.get(f"/api/worksheets/{WS}/answers"), ana.get("/api/instructor/progress", headers=AUTH),
                         ana.get("/api/instructor/grades.csv", headers=AUTH)):
                assert resp.status_code == 503, resp.text
                detail = resp.json()["detail"]
                assert "unavailable" in detail and "\n" not in detail and "Traceback" not in detail
                assert resp.headers["retry-after"]
            page = ana.get("/instructor", headers=AUTH)
            assert page.status_code == 503 and "indisponível" in page.text
            # the worksheet page (no database needed) carries the note shown beside a queued answer's feedback
            assert "chegará ao professor em instantes" in ana.get(f"/worksheet/{WS}").text
            assert "reach the instructor shortly" in ana.get(f"/worksheet/{WS}?lang=en").text
            queued = _spool_lines(spool)
            assert [e["op"] for e in queued] == ["answer", "answer", "student", "answer", "student"]  # Ana's name: saved
            assert len({e["key"] for e in queued if e["op"] == "answer"}) == 3
            assert store.queued == 3
            copy = tmp_path / "before-the-drain.jsonl"
            shutil.copy(spool, copy)  # the spool as a crash right after the inserts would leave it
        # the database is back: the retry thread moves the queue in, in order, and empties the spool
        _until(lambda: not spool.exists() and store.queued == 0, what="the spool to drain")
        mine = ana.get(f"/api/worksheets/{WS}/answers").json()
        assert [(a["answer"], a["attempt"], a["stored"]) for a in mine["answers"]] == [
            ("1", 1, "saved"), (f"{exp:.6g}", 2, "saved"), ("3", 3, "saved")]
        assert mine["student"]["name"] == "Ana"
        prog = ana.get("/api/instructor/progress", headers=AUTH).json()
        assert prog["queued"] == 0
        names = {st["name"]: st for st in prog["worksheets"][0]["students"]}
        assert names["Ana"]["questions"][0]["attempts"] == 3 and names["Ana"]["correct"] == 1
        assert "Bia" in names  # stored under the name she gave with the answer
        assert bia.get(f"/api/worksheets/{WS}/answers").json()["student"]["name"] == "Bia"
        assert caio.get(f"/api/worksheets/{WS}/answers").json()["student"]["name"] == "Caio S."
        r = _post(ana, "5").json()  # the queue is empty again: straight into the database
        assert (r["stored"], r["attempt"], r["id"]) == ("saved", 4, 5)

    # a crash between the inserts and the spool's truncation: the same spool again at the next start
    shutil.copy(copy, spool)
    app2 = _app(f"sqlite:///{db}", labs, spool)
    with TestClient(app2) as c:
        assert not spool.exists()  # replayed at start-up
        rows = _sqlite_rows(db)
        assert sorted(a for _, a in rows) == sorted(["1", f"{exp:.6g}", "3", "4", "5"])  # exactly once
        assert _instructor_attempts(c)[ana_id(ana)] == 4


def ana_id(client) -> str:
    return client.cookies[STUDENT_COOKIE]


def test_spool_survives_a_torn_last_line(tmp_path):
    """A SIGKILL inside an append leaves half a line (its POST never returned): it is set aside, the rest
    is kept, and the next append starts on a line of its own."""
    from app.progress import AnswerSpool

    spool = tmp_path / "s.jsonl"
    good = {"op": "student", "id": "a" * 20, "name": "Ana", "t": 1.0}
    spool.write_text(json.dumps(good) + "\n" + '{"op": "answer", "key": "k1", "ro')
    s = AnswerSpool(spool)
    assert s.entries == [good]
    assert spool.read_text() == json.dumps(good, separators=(",", ":")) + "\n"
    assert "k1" in (tmp_path / "s.jsonl.rejected").read_text()  # kept for the administrator, not dropped
    s.append({"op": "student", "id": "b" * 20, "name": "Bia", "t": 2.0})
    s.close()
    assert [e["name"] for e in AnswerSpool(spool).entries] == ["Ana", "Bia"]


def test_a_spool_entry_the_database_refuses_is_set_aside_and_the_rest_goes_in(tmp_path):
    from app.progress import ProgressStore

    spool = tmp_path / "s.jsonl"
    ok = {"op": "student", "id": "c" * 20, "name": "Caio", "t": 1.0}
    spool.write_text(json.dumps({"op": "answer", "key": "bad", "row": {"student_id": "x"}}) + "\n" + json.dumps(ok) + "\n")
    s = ProgressStore(f"sqlite:///{tmp_path / 'p.db'}", spool=spool)
    try:
        assert s.drain() is True and not spool.exists()  # not stuck behind the bad one
        assert s.student_name("c" * 20) == "Caio"
        assert '"bad"' in (tmp_path / "s.jsonl.rejected").read_text()
    finally:
        s.close()


@pytest.mark.services  # a PostgreSQL cluster of its own
def test_database_down_at_start_the_service_still_checks_and_queues(tmp_path, labs):
    """A PostgreSQL port with nothing listening: the app starts, answers are checked and queued, reads 503."""
    pytest.importorskip("psycopg")
    spool = tmp_path / "q.jsonl"
    app = _app(f"postgresql://nobody@127.0.0.1:{free_port()}/none", labs, spool)
    with TestClient(app) as c:
        r = _post(c, "1", name="Ana")
        assert r.status_code == 200 and r.json()["stored"] == "queued" and "message" in r.json()["feedback"]
        assert c.get(f"/api/worksheets/{WS}/answers").status_code == 503
        assert [e["op"] for e in _spool_lines(spool)] == ["student", "answer"]
    # the queue outlives the service; a store that can reach a database takes it (here: a SQLite file)
    from app.progress import ProgressStore

    s = ProgressStore(f"sqlite:///{tmp_path / 'later.db'}", spool=spool)
    s.start()
    try:
        assert [a["answer"] for a in s.answers_of(ana_id(c))] == ["1"] and not spool.exists()
    finally:
        s.close()


# ---------------------------------------------------------------------------------------------------
# a real PostgreSQL that stops and starts
# ---------------------------------------------------------------------------------------------------
@pytest.fixture()
def pg():
    from tests.pgcluster import pg_cluster

    with pg_cluster() as cluster:
        yield cluster


def _pg_rows(url: str) -> list[tuple[str, str]]:
    from app.progress import make_engine

    eng = make_engine(url)
    try:
        with eng.connect() as c:
            return [tuple(r) for r in c.execute(sa.text("SELECT student_id, answer FROM answers ORDER BY id"))]
    finally:
        eng.dispose()


def test_postgres_stopped_answers_queued_then_stored_once(tmp_path, labs, pg):
    spool = tmp_path / "pg.spool.jsonl"
    app = _app(pg.url, labs, spool)
    assert app.state.progress.backend == "postgresql"
    with TestClient(app) as c:
        assert _post(c, "1", name="Ana").json()["stored"] == "saved"
        pg.stop()  # pg_ctl stop -m fast: the service's pooled connections are cut
        try:
            got = [_post(c, str(v), name="Ana") for v in (2, 3, 4)]
            assert [r.status_code for r in got] == [200, 200, 200], [r.text for r in got]
            assert [r.json()["stored"] for r in got] == ["queued"] * 3
            assert all("message" in r.json()["feedback"] for r in got)  # the student got the feedback
            assert c.get(f"/api/worksheets/{WS}/answers").status_code == 503
            assert c.get("/api/instructor/progress", headers=AUTH).status_code == 503
            assert spool.exists()
        finally:
            pg.start()

        def stored():
            r = c.get("/api/instructor/progress", headers=AUTH)
            return r.status_code == 200 and r.json()["queued"] == 0 and r.json()
        prog = _until(stored, what="the queue to reach PostgreSQL")
        (st,) = prog["worksheets"][0]["students"]
        assert st["name"] == "Ana" and st["questions"][0]["attempts"] == 4
        assert [(a["answer"], a["attempt"]) for a in c.get(f"/api/worksheets/{WS}/answers").json()["answers"]] == [
            ("1", 1), ("2", 2), ("3", 3), ("4", 4)]
    assert sorted(a for _, a in _pg_rows(pg.url)) == ["1", "2", "3", "4"]  # exactly once
    assert not spool.exists()


def test_sigkill_while_answers_are_queued_they_still_arrive(tmp_path, labs, pg, service_factory):
    spool = tmp_path / "svc.spool.jsonl"
    svc = service_factory(pg.url, labs, spool).start()
    with svc.client() as c:  # the tables exist, a first answer is in
        assert _post(c, "1", name="Ana").json()["stored"] == "saved"
    pg.stop()
    try:
        students = Students(svc.base, n=4, prefix=2).start()
        _post_for(students, most=40, least=4)
        svc.kill()  # the answers are only in the spool now
        students.join()
        acked = students.acked
        assert not students.refused, students.refused[:3]
        assert len(acked) >= 4 and {s for _, _, s in acked} == {"queued"}
        assert spool.exists()

        svc.start()  # back while the database is still down: it serves, reads are a clear 503
        with svc.client() as c:
            r = c.get("/api/instructor/progress", headers=AUTH)
            assert r.status_code == 503 and "unavailable" in r.json()["detail"]
    finally:
        pg.start()

    def arrived():
        with svc.client() as c:
            r = c.get("/api/instructor/progress", headers=AUTH)
        return r.status_code == 200 and r.json()["queued"] == 0
    _until(arrived, timeout=90, what="the spooled answers to reach PostgreSQL")
    rows = _pg_rows(pg.url)
    assert len(rows) == len(set(rows))  # exactly once
    assert not {(sid, a) for sid, a, _ in acked} - set(rows), "a queued answer was lost"
    assert len(rows) <= 1 + len(acked) + 4  # at most one in-flight POST per student besides the acknowledged
    assert not spool.exists()
