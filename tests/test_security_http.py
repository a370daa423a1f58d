"""Promises of the HTTP side against a hostile client.

Each test replays what worked before the fix, bounded (tens of requests, seconds), on loopback or
in-process (TestClient). docs/security.md lists them.
"""

from __future__ import annotations

import csv
import io
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from tests.conftest import free_port

# the fast tier (`make check`) leaves this module out: ~10 s of servers, processes or long runs
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
LABS = ROOT / "labs"
WS = "pabst-5-malha-interna"
TOKEN = "s3cret-instructor-token"


@pytest.fixture()
def app(tmp_path):
    a = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'p.db'}", instructor_token=TOKEN, labs=LABS),
                   live_lab=False)
    yield a
    a.state.progress.close()


@pytest.fixture()
def client(app):
    with TestClient(app) as c:
        yield c


class Served:
    """The app (no live lab) under the service's own uvicorn options, on a free loopback port."""

    def __init__(self, tmp_path, **settings):
        import uvicorn

        from app.server import uvicorn_options

        self.port = free_port()
        s = Settings(host="127.0.0.1", port=self.port, database_url=f"sqlite:///{tmp_path / 's.db'}",
                     instructor_token=TOKEN, labs=LABS, **settings)
        self.app = create_app(s, live_lab=False)
        self.server = uvicorn.Server(uvicorn.Config(self.app, **{**uvicorn_options(s), "log_level": "warning"}))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.base = f"http://127.0.0.1:{self.port}"

    def __enter__(self):
        self.thread.start()
        end = time.monotonic() + 30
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


def _answer(c, step, q, answer, **kw):
    return c.post(f"/api/worksheets/{WS}/answers", json={"step": step, "question": q, "answer": answer,
                                                         "name": "Ana", **kw})


def _expected(step, q):
    from app.routes.worksheets import library

    return library(Settings(labs=LABS)).get(WS).expected(step, q)


# -- worksheet sources ----------------------------------------------------------------
def test_3a_worksheet_sources_are_not_served_to_students(client):
    page = client.get("/").text
    assert not re.search(r"href=['\"]/labs/[^'\"]+\.md", page), "the landing page links a worksheet's source"
    assert f"/worksheet/{WS}" in page
    assert "Malha interna" in page or "malha interna" in page  # listed by its Portuguese title, not its file
    assert client.get(f"/labs/{WS}.md").status_code == 404
    ok = client.get(f"/labs/{WS}.md", headers={"Authorization": f"Bearer {TOKEN}"})
    assert ok.status_code == 200 and "answer" in ok.text.lower()


# -- coarse feedback -------------------------------------------------------------------------
def test_wrong_answer_feedback_gives_no_number_that_yields_the_expected_value(client):
    """Before: expected = given / (1 + relative_error), correct at attempt 2 with full points."""
    client.get(f"/worksheet/{WS}")
    e = _expected("planta", "polo")
    tol = 0.05 * abs(e)
    for given in (1.0, e * 1.07, e * 1.5, e * 1000, e / 1000, -e, -3 * e):
        fb = _answer(client, "planta", "polo", given).json()["feedback"]
        assert not fb["correct"]
        assert "relative_error" not in fb and "factor" not in fb and "expected" not in fb
        # the only number a student reads is the tolerance (the question's, not the answer's)
        text = re.sub(r"\((tolerância|tolerance): [^)]*\)", "", fb["message"])
        assert not re.search(r"\d", text), fb["message"]
    mine = client.get(f"/api/worksheets/{WS}/answers").json()["answers"]
    assert mine and all("relative_error" not in a for a in mine)
    fb = _answer(client, "planta", "polo", e * 1.05 * 1.02).json()["feedback"]
    assert "um pouco alto" in fb["message"]
    fb = _answer(client, "planta", "polo", e * 3).json()["feedback"]
    assert "muito alto" in fb["message"]


# -- request size ----------------------------------------------------------------------------
def test_bodies_over_64kb_are_refused_by_length_and_while_streaming(tmp_path):
    with Served(tmp_path) as s:
        big = b'{"preset": "pabst-pid", "overrides": {"x": "' + b"a" * (1024 * 1024) + b'"}}'
        r = httpx.post(s.base + "/api/simulate", content=big, headers={"content-type": "application/json"},
                       timeout=30)
        assert r.status_code == 413

        def chunks():
            yield b'{"preset": "pabst-pid", "overrides": {"x": "'
            for _ in range(64):
                yield b"a" * 16384
            yield b'"}}'

        r = httpx.post(s.base + "/api/simulate", content=chunks(), headers={"content-type": "application/json"},
                       timeout=30)
        assert r.status_code == 413
        assert httpx.get(s.base + "/healthz", timeout=5).status_code == 200
        small = httpx.post(s.base + "/api/design", json={"preset": "nope"}, timeout=30)
        assert small.status_code == 422  # an ordinary body still reaches the route


# -- the instructor's login ----------------------------------------------------------------
def test_wrong_logins_are_slowed_down_with_429(client):
    """Before: 1000 wrong logins in 5.2 s, no 429, no delay."""
    codes, t0 = [], time.monotonic()
    for k in range(30):
        r = client.post("/instructor/login", data={"token": f"guess-{k:04d}-xxxxxxxx"}, follow_redirects=False)
        codes.append(r.status_code)
        if r.status_code == 429:
            assert int(r.headers["retry-after"]) >= 1
    assert time.monotonic() - t0 < 20
    assert codes[:5] == [403] * 5 and codes.count(429) >= 20, codes
    # the right token inside the back-off is not even checked: the wait protects it too
    r = client.post("/instructor/login", data={"token": TOKEN}, follow_redirects=False)
    assert r.status_code == 429


def test_serve_refuses_a_short_token():
    env = dict(os.environ, MAGLEV_INSTRUCTOR_TOKEN="short", MAGLEV_LAB_WORKERS="0", MAGLEV_LOG_LEVEL="warning")
    p = subprocess.Popen([sys.executable, "-m", "app.server", "--host", "127.0.0.1", "--port", str(free_port())],
                         cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        out, err = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        p.communicate()
        pytest.fail("the service started with a 5-character instructor token")
    assert p.returncode != 0 and "16" in err and "Traceback" not in err, err


def test_each_login_is_its_own_cookie_and_logout_revokes_it(client):
    """Before: the cookie was HMAC(token, constant): the same on every login, valid after logout."""
    def login():
        r = client.post("/instructor/login", data={"token": TOKEN}, follow_redirects=False)
        assert r.status_code == 303
        return r.cookies.get("maglev_instructor")

    a, b = login(), login()
    assert a and b and a != b and TOKEN not in a
    client.cookies.clear()
    client.cookies.set("maglev_instructor", a)
    assert client.get("/api/instructor/progress").status_code == 200
    client.post("/instructor/logout", follow_redirects=False)
    client.cookies.clear()
    client.cookies.set("maglev_instructor", a)  # the cookie kept by whoever copied it
    assert client.get("/api/instructor/progress").status_code == 403
    client.cookies.set("maglev_instructor", b)
    assert client.get("/api/instructor/progress").status_code == 200


# -- students -------------------------------------------------------------------------
def test_two_students_with_one_name_are_told_apart(app):
    for _ in range(2):
        with TestClient(app) as c:
            c.get(f"/worksheet/{WS}")
            assert _answer(c, "planta", "polo", 1.0, name="Bob Silva").status_code == 200
    with TestClient(app) as t:
        page = t.get("/instructor", headers={"Authorization": f"Bearer {TOKEN}"}).text
    ids = set(re.findall(r"class='sid'>#([A-Za-z0-9_-]{6})<", page))
    assert len(ids) == 2 and "nome repetido" in page


def test_the_student_id_is_server_issued_and_csv_cells_are_neutral(app):
    """Before: the cookie value ``-A1-A1-A1...`` reached a CSV cell as the student id."""
    forged = "-A1-A1-A1-A1-A1-A1-A1"
    with TestClient(app) as c:
        c.cookies.set("maglev_student", forged)
        r = _answer(c, "planta", "polo", 1.0, name="=cmd|' /C calc'!A0")
        assert r.status_code == 200
        assert r.cookies.get("maglev_student") not in (None, forged)  # a new, signed id
    with TestClient(app) as t:
        body = t.get("/api/instructor/grades.csv", headers={"Authorization": f"Bearer {TOKEN}"}).text
    rows = list(csv.reader(io.StringIO(body.lstrip("\ufeff"))))
    assert len(rows) >= 2
    for row in rows[1:]:
        assert forged not in row
        for cell in row:
            assert cell[:1] not in ("=", "+", "@", "\t", "\r") and not (cell.startswith("-") and not
                                                                    re.fullmatch(r"-?[\d.eE+-]+", cell)), row


def test_a_name_with_nul_is_refused_in_both_languages(client):
    r = client.post("/api/student", json={"name": "Bob\x00Silva"})
    assert r.status_code == 422
    msg = " ".join(d["msg"] for d in r.json()["detail"])
    assert "nome" in msg and "name" in msg and "NUL" in msg
    r = _answer(client, "planta", "polo", 1.0, name="Ana\x00")
    assert r.status_code == 422
    assert client.post("/api/student", json={"name": "Bob Silva"}).status_code == 200  # nothing else lost


# -- an export's length ---------------------------------------------------------------------------
def test_export_seconds_out_of_range_is_a_422_naming_the_field(client):
    for bad in ("inf", "1e308", "nan", "-1"):
        r = client.get(f"/api/sessions/abcdefgh12/export?seconds={bad}")
        assert r.status_code == 422, (bad, r.status_code)
        assert "seconds" in r.text


# -- headers and Secure cookies ---------------------------------------------------------------
def test_security_headers_on_every_page(client):
    for path in ("/", f"/worksheet/{WS}", "/lab/pabst-pid/abcdefgh1234", "/api/presets", "/docs", "/healthz",
                 "/static/style.css", "/instructor"):
        h = client.get(path, follow_redirects=False).headers
        assert "frame-ancestors 'self'" in h.get("content-security-policy", ""), path
        assert h.get("x-content-type-options") == "nosniff", path
        assert h.get("x-frame-options") == "SAMEORIGIN", path
        assert h.get("referrer-policy") == "same-origin", path


def test_cookies_are_secure_over_https_through_a_trusted_proxy(tmp_path):
    with Served(tmp_path) as s:  # 127.0.0.1 is the trusted proxy (forwarded_allow_ips)
        plain = httpx.get(f"{s.base}/worksheet/{WS}", timeout=30)
        https = httpx.get(f"{s.base}/worksheet/{WS}", headers={"X-Forwarded-Proto": "https"}, timeout=30)
        assert "secure" not in plain.headers["set-cookie"].lower()
        assert all("secure" in c.lower() for c in https.headers.get_list("set-cookie"))
    with Served(tmp_path, forwarded_allow_ips="10.1.2.3") as s:  # an untrusted peer's claim is ignored
        r = httpx.get(f"{s.base}/worksheet/{WS}", headers={"X-Forwarded-Proto": "https"}, timeout=30)
        assert "secure" not in r.headers["set-cookie"].lower()
