"""Promises of a service that lasts a semester, the small rows.

- look-alike student names were not flagged: a zero-width space, a double space, a Cyrillic "а",
  and a right-to-left override (which also turned the short id after the name around). Now a name is
  stored cleaned (NFKC, no invisible characters, single spaces), bidi controls are refused, and the
  grid compares names case-folded with Cyrillic/Greek look-alikes read as Latin, flagging mixed alphabets.
- 1100 connections that sent part of their headers were held for 16 s and more, none closed.
  Now a connection has ``header_timeout`` (5 s) to finish its headers, 64 KB of them at most, and a body
  may pause ``read_timeout`` at most (a real uvicorn server on loopback: the deadline is in its protocol).
- a database path whose parent is a file was a ``FileExistsError`` traceback at start. Now one
  line naming ``MAGLEV_DATABASE_URL`` and what is wrong, exit status 1.
- two worksheet files with the same ``id`` were both listed. Now ``labs check`` and the service
  name both files, and the service serves the first by file name only.
"""

from __future__ import annotations

import asyncio
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from fastapi import WebSocket, WebSocketDisconnect  # module level: the route's annotation is resolved here
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from tests.conftest import free_port

# the fast tier (`make check`) leaves this module out: ~21 s of servers, processes or long runs
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
GOOD = "pabst-1-malha-aberta"
TOKEN = "s3cret-instructor-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture()
def folder(tmp_path):
    labs = tmp_path / "labs"
    labs.mkdir()
    shutil.copy(ROOT / "labs" / f"{GOOD}.md", labs / f"{GOOD}.md")
    return labs


def _client(tmp_path, labs):
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'p.db'}", instructor_token=TOKEN, labs=labs),
                     live_lab=False)
    return app, TestClient(app)


def _answer(c, name: str):
    return c.post(f"/api/worksheets/{GOOD}/answers", json={"step": "equilibrio", "question": "ie", "answer": "1",
                                                           "name": name})


# -- look-alike names -----------------------------------------------------------------------
LOOKALIKES = {"zero-width space": "An\u200ba Silva", "double space": "Ana  Silva", "Cyrillic а": "\u0410na Silva",
              "case and a no-break space": "ANA\u00a0SILVA"}


def test_look_alike_names_are_flagged_and_bidi_controls_refused(tmp_path, folder):
    from app.security import public_id

    app, c = _client(tmp_path, folder)
    with c:
        ids = {}
        for what, name in {"plain": "Ana Silva", **LOOKALIKES}.items():
            c.cookies.clear()  # a new student each time
            r = c.post("/api/student", json={"name": name})
            assert r.status_code == 200, (what, r.text)
            if what in ("zero-width space", "double space"):
                assert r.json()["name"] == "Ana Silva", what  # one spelling stored
            assert _answer(c, name).status_code == 200
            ids[what] = public_id(c.cookies.get("maglev_student"))[:6]
        stored = {a["student_name"] for a in app.state.progress.all_answers()}
        assert not any(ch in n for n in stored for ch in "\u200b\u00a0") and "Ana  Silva" not in stored

        # a right-to-left override: refused (pt and en), nothing stored; the same student then goes on
        c.cookies.clear()
        n_before = len(app.state.progress.all_answers())
        for bad in ("Ana Silva\u202e", "\u2067Ana Silva", "Ana\u200fSilva"):
            r = c.post("/api/student", json={"name": bad})
            assert r.status_code == 422, bad
            msg = " ".join(d["msg"] for d in r.json()["detail"])
            assert "nome" in msg and "name" in msg and "U+202E" in msg
            assert _answer(c, bad).status_code == 422
        assert len(app.state.progress.all_answers()) == n_before
        assert c.post("/api/student", json={"name": "Bia Costa"}).status_code == 200
        assert c.post("/api/student", json={"name": "\u200b \u200b"}).status_code == 422  # only invisible: empty

        page = TestClient(app).get("/instructor", headers=AUTH).text
        shown = {what: re.search(rf"<bdi>[^<]*</bdi> <small class='sid'>#{re.escape(sid)}</small>"
                                 rf"(?: <span class[^>]*>[^<]*</span>)*", page) for what, sid in ids.items()}
        print("\n" + "\n".join(f"{what}: {m.group(0) if m else None}" for what, m in shown.items()))
        for what, m in shown.items():  # every look-alike of "Ana Silva" is flagged as a repeated name
            assert m and "⚠ nome repetido / same name" in m.group(0), what
            assert ("mixed alphabets" in m.group(0)) == (what == "Cyrillic а"), what
        assert "\u202e" not in page
    app.state.progress.close()


def test_the_comparison_key_reads_look_alikes_as_one_name():
    from app.names import clean_name, mixed_scripts, name_key

    key = name_key("Ana Silva")
    for v in ("аnа ѕilvа", "Ａｎａ Silva", " Ana\u2060 Silva ", "ANA\tSILVA",
              "Ana\u202e Silva"):  # the last: a name stored before bidi controls were refused
        assert name_key(v) == key, repr(v)
    assert name_key("Ana Souza") != key
    assert clean_name("Ａｎａ\u3000\u200dSilva") == "Ana Silva"
    assert mixed_scripts("\u0410na") and not mixed_scripts("Олег Petrov") and not mixed_scripts("José Ολγα")


# -- partial headers ------------------------------------------------------------------------
class Served:
    """The app (no live lab, an empty labs folder) under the service's own uvicorn options on loopback,
    with a websocket route of the test's (a websocket is not bound by the header deadline)."""

    def __init__(self, tmp_path, **settings):
        import uvicorn

        from app.server import uvicorn_options

        (tmp_path / "empty").mkdir(exist_ok=True)
        self.port = free_port()
        s = Settings(host="127.0.0.1", port=self.port, database_url=f"sqlite:///{tmp_path / 's.db'}",
                     labs=tmp_path / "empty", **settings)
        self.settings = s
        self.app = create_app(s, live_lab=False)

        @self.app.websocket("/test-echo")
        async def echo(ws: WebSocket):
            await ws.accept()
            try:
                while True:
                    await ws.send_text(await ws.receive_text())
            except WebSocketDisconnect:
                return

        self.server = uvicorn.Server(uvicorn.Config(self.app, **{**uvicorn_options(s), "log_level": "warning"}))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.base = f"http://127.0.0.1:{self.port}"

    def __enter__(self):
        self.thread.start()
        end = time.monotonic() + 60
        while time.monotonic() < end:
            try:
                if httpx.get(self.base + "/healthz", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                time.sleep(0.1)
        raise RuntimeError("server did not start")

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(timeout=10)
        self.app.state.progress.close()


async def _partial_headers(port: int, n: int, hold: float, dribble: int) -> tuple[list[float], int]:
    """``n`` connections that send half a request's headers (``dribble`` of them then one byte every
    0.5 s); the seconds after which the server closed each, and how many were still open after ``hold``."""
    t0 = time.monotonic()
    closed: list[float] = []

    async def one(k: int) -> bool:
        r, w = await asyncio.open_connection("127.0.0.1", port)
        w.write(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        await w.drain()
        try:
            while time.monotonic() - t0 < hold:
                try:
                    if not await asyncio.wait_for(r.read(1024), 0.5):
                        closed.append(time.monotonic() - t0)
                        return True
                except asyncio.TimeoutError:
                    if k < dribble:
                        w.write(b"a")
                        await w.drain()
        except (ConnectionError, OSError):
            closed.append(time.monotonic() - t0)
            return True
        w.close()
        return False

    results = await asyncio.gather(*(one(k) for k in range(n)))
    return closed, results.count(False)


def test_connections_with_partial_headers_are_closed_within_the_header_timeout(tmp_path):
    with Served(tmp_path, read_timeout=2.0) as s:
        limit = getattr(s.settings, "header_timeout", 5.0)  # the default: 5 s
        assert limit <= 5
        closed, held = asyncio.run(_partial_headers(s.port, 300, limit + 6, dribble=30))
        when = f", first after {min(closed):.1f} s, last {max(closed):.1f} s" if closed else ""
        print(f"\n300 connections with partial headers (30 dribbling a byte every 0.5 s): {len(closed)} closed"
              f"{when}; {held} still open after {limit + 6:.0f} s")
        assert held == 0 and len(closed) == 300
        assert limit - 0.5 <= min(closed) and max(closed) <= limit + 3

        # over 64 KB of headers: 431 at once, not a growing buffer
        with socket.create_connection(("127.0.0.1", s.port), timeout=10) as k:
            k.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 70_000)
            assert k.recv(100).startswith(b"HTTP/1.1 431")

        # a body that stops: closed after read_timeout (2 s here), and a body that pauses less is answered
        with socket.create_connection(("127.0.0.1", s.port), timeout=20) as k:
            t = time.monotonic()
            k.sendall(b"POST /api/student HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 40\r\n\r\n{\"na")
            assert k.recv(100) == b"" and 1.5 <= time.monotonic() - t <= 5
        with socket.create_connection(("127.0.0.1", s.port), timeout=20) as k:
            k.sendall(b"POST /api/student HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 15\r\n\r\n{\"name\":")
            time.sleep(1)
            k.sendall(b" \"Ana\"}")
            assert k.recv(200).startswith(b"HTTP/1.1 200")

        # what a browser does still works: kept-alive requests with pauses, pipelining, a websocket open
        # longer than the header deadline
        with httpx.Client(base_url=s.base) as c:
            assert c.get("/healthz").status_code == 200
            time.sleep(2)
            assert c.get("/healthz").status_code == 200
        with socket.create_connection(("127.0.0.1", s.port), timeout=10) as k:
            k.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n" * 2)
            got, end = b"", time.monotonic() + 5
            while got.count(b"HTTP/1.1 200") < 2 and time.monotonic() < end:
                got += k.recv(65536)
            assert got.count(b"HTTP/1.1 200") == 2
        from websockets.sync.client import connect

        with connect(f"ws://127.0.0.1:{s.port}/test-echo", open_timeout=10) as ws:
            time.sleep(limit + 1)
            ws.send("still here")
            assert ws.recv(timeout=5) == "still here"


# -- a database path under a file ------------------------------------------------------------
@pytest.mark.parametrize("under", ["afile/p.db", "afile/sub/p.db"])
def test_a_database_path_under_a_file_is_one_line_naming_the_setting(tmp_path, under):
    (tmp_path / "afile").write_text("not a folder")
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAGLEV_")}
    env.update(MAGLEV_DATABASE_URL=f"sqlite:///{tmp_path / under}", MAGLEV_LAB_WORKERS="0", PYTHONUNBUFFERED="1")
    t = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "app.server", "--port", str(free_port()), "--labs", str(tmp_path)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    print(f"\nexit {p.returncode} after {time.monotonic() - t:.1f} s: {p.stderr.strip()}")
    assert p.returncode == 1 and len(lines) == 1, p.stderr[-2000:]
    line = lines[0]
    assert "Traceback" not in p.stderr and "FileExistsError" not in line and "NotADirectoryError" not in line
    assert "MAGLEV_DATABASE_URL" in line and str(tmp_path / "afile") in line
    assert "é um arquivo, não uma pasta" in line and "is a file, not a folder" in line
    assert (tmp_path / "afile").read_text() == "not a folder"

    from app.progress import ProgressStore, StoragePathError

    with pytest.raises(StoragePathError, match="MAGLEV_DATABASE_URL"):  # in-process too: no OSError traceback
        ProgressStore(f"sqlite:///{tmp_path / under}")


# -- two files, one id ----------------------------------------------------------------------
def test_two_files_with_one_id_both_named_and_one_served(tmp_path, folder):
    text = (folder / f"{GOOD}.md").read_text(encoding="utf-8")
    copy = "zz-copia.md"  # after the original by file name
    (folder / copy).write_text(text.replace('title.pt = "Introdução', 'title.pt = "CÓPIA Introdução', 1),
                               encoding="utf-8")
    app, c = _client(tmp_path, folder)
    with c:
        j = c.get("/api/worksheets").json()
        listed = [w["id"] for w in j["worksheets"]]
        assert listed == [GOOD], listed  # before: listed twice
        problem = " ".join(j["errors"][copy])
        print("\n" + problem)
        assert f"{GOOD}.md" in problem and copy in problem and GOOD in problem
        page = c.get(f"/worksheet/{GOOD}").text
        assert "CÓPIA" not in page  # the first by file name is the one served
        assert c.get("/worksheet/zz-copia").status_code == 404
        box = re.search(r"<div class='lab-error'[^>]*data-file='zz-copia\.md'.*?</div>",
                        TestClient(app).get("/instructor", headers=AUTH).text, re.S)
        assert box and f"{GOOD}.md" in box.group(0) and "não está no ar" in box.group(0)
        # the copy gets an id of its own: both served, no problem left
        (folder / copy).write_text(text.replace(f'id = "{GOOD}"', 'id = "zz-copia"', 1), encoding="utf-8")
        j = c.get("/api/worksheets").json()
        assert sorted(w["id"] for w in j["worksheets"]) == [GOOD, "zz-copia"] and not j["errors"]
    app.state.progress.close()

    from maglev.labs import check_worksheets

    (folder / copy).write_text(text, encoding="utf-8")
    out = check_worksheets(folder, reproduce=False)
    assert out[str(folder / f"{GOOD}.md")] == []
    line = " ".join(out[str(folder / copy)])
    assert str(folder / f"{GOOD}.md") in line and f"{copy}:2:" in line and "o serviço serve só aquele" in line
