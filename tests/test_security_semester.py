"""Promises of a service that lasts a semester, replayed in-process.

- wrong instructor Bearer tokens on ``GET /instructor``, ``/labs/*.md``, ``GET``/``POST
  /instructor/grade`` and ``POST /instructor/regrade`` got 403 every time, never 429 (1253 guesses in
  3 s), and during the login form's back-off the right token still got 200. Now one back-off for every
  route that compares the token.

- 12 parallel wrong answers to a question with ``attempts = 1`` stored 5 attempts. Now the count
  is checked and the answer stored under one lock per student and question: one is stored, 11 get 409.
- one worksheet in ``--labs`` with 5000 nested ``[`` in its header raised RecursionError, and
  ``/api/worksheets`` and every ``/worksheet/<id>`` gave 500. Now it is one line naming the file and
  the nesting, and every other worksheet is served.
- ``/labs/<name>.md`` followed a symbolic link out of the labs folder for the instructor
  (``passwd.md -> /etc/passwd`` served with the token). Now 404, as assets.
- the grades CSV's ``student_id`` column was the student's identity cookie value itself: whoever
  got the CSV could pose as any student. Now the CSV, ``/instructor`` and its API show a short public id
  derived one-way from it, and the grading form takes that id.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
GOOD = "pabst-1-malha-aberta"
TOKEN = "s3cret-instructor-token"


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


def test_a_deeply_nested_header_is_one_line_and_the_others_are_served(tmp_path, folder):
    (folder / "fundo.md").write_text("+++\nid = 'fundo'\nx = " + "[" * 5000 + "\n+++\n# texto\n", encoding="utf-8")
    app, c = _client(tmp_path, folder)
    with c:
        r = c.get("/api/worksheets")
        assert r.status_code == 200, r.text[:300]
        assert GOOD in r.text
        assert c.get(f"/worksheet/{GOOD}").status_code == 200
    app.state.progress.close()
    from maglev.labs import check_worksheets

    problems = "\n".join(check_worksheets(folder / "fundo.md", reproduce=False)[str(folder / "fundo.md")])
    print("\n" + problems)
    assert "fundo.md:2:" in problems and "nests lists or tables too deep" in problems
    assert "RecursionError" not in problems


def test_a_symbolic_link_out_of_the_labs_folder_is_not_served(tmp_path, folder):
    secret = tmp_path / "secret.txt"
    secret.write_text("root:x:0:0:the instructor must never get this", encoding="utf-8")
    (folder / "passwd.md").symlink_to(secret)
    app, c = _client(tmp_path, folder)
    with c:
        auth = {"Authorization": f"Bearer {TOKEN}"}
        r = c.get("/labs/passwd.md", headers=auth)
        assert r.status_code == 404 and "root:x" not in r.text
        assert c.get(f"/labs/{GOOD}.md", headers=auth).status_code == 200  # a worksheet's own source still is
    app.state.progress.close()


def test_the_csv_and_the_instructor_never_show_the_identity(tmp_path, folder):
    import csv
    import io

    from app.security import public_id

    app, c = _client(tmp_path, folder)
    with c:
        assert c.post("/api/student", json={"name": "Ana"}).status_code == 200
        r = c.post(f"/api/worksheets/{GOOD}/answers", json={"step": "equilibrio", "question": "ie", "answer": "1",
                                                            "name": "Ana"})
        assert r.status_code == 200, r.text
        identity = c.cookies.get("maglev_student")
        assert identity
        auth = {"Authorization": f"Bearer {TOKEN}"}
        teacher = TestClient(app)
        body = teacher.get("/api/instructor/grades.csv", headers=auth).text
        page = teacher.get("/instructor", headers=auth).text
        api = teacher.get("/api/instructor/progress", headers=auth).text
        for text in (body, page, api):
            assert identity not in text
        rows = list(csv.DictReader(io.StringIO(body.lstrip("\ufeff"))))
        assert rows and rows[0]["student_id"] == public_id(identity)
        assert public_id(identity)[:6] in page
        # the public id does not open the student's session: a cookie of it is refused as unsigned
        stranger = TestClient(app)
        stranger.cookies.set("maglev_student", public_id(identity))
        assert stranger.get(f"/api/worksheets/{GOOD}/answers").json()["answers"] == []
    app.state.progress.close()


@pytest.mark.parametrize("method,path", [("GET", "/instructor"), ("GET", f"/labs/{GOOD}.md"),
                                         ("GET", "/instructor/grade?worksheet=w&student=s&step=a&question=b"),
                                         ("POST", "/instructor/grade"), ("POST", "/instructor/regrade"),
                                         ("GET", "/api/instructor/progress")])
def test_wrong_bearer_tokens_meet_the_login_back_off_on_every_route(tmp_path, folder, method, path):
    app, c = _client(tmp_path, folder)
    with c:
        codes = [c.request(method, path, headers={"Authorization": f"Bearer guess-{k}"}).status_code
                 for k in range(12)]
        print(f"\n{method} {path}: {codes}")
        assert codes[:5] == [codes[0]] * 5 and codes[0] in (403, 404)  # the free failures
        assert 429 in codes[5:] or (path.startswith("/labs/") and set(codes) == {404})
        # inside the back-off even the right token is not compared
        right = c.request(method, path, headers={"Authorization": f"Bearer {TOKEN}"})
        assert right.status_code in (429, 404), right.status_code
        if not path.startswith("/labs/"):
            assert int(right.headers["Retry-After"]) >= 1
    app.state.progress.close()


def test_parallel_answers_do_not_pass_the_attempts(tmp_path, folder):
    import threading

    src = folder / f"{GOOD}.md"
    text = src.read_text(encoding="utf-8")
    src.write_text(text.replace('id = "ie"\nkind = "number"\n', 'id = "ie"\nkind = "number"\nattempts = 1\n', 1),
                   encoding="utf-8")
    app, c = _client(tmp_path, folder)
    with c:
        assert c.post("/api/student", json={"name": "Ana"}).status_code == 200
        cookies = dict(c.cookies)
        codes: list[int] = []
        go = threading.Event()

        def answer(k: int) -> None:
            with TestClient(app, cookies=cookies) as t:
                go.wait()
                codes.append(t.post(f"/api/worksheets/{GOOD}/answers", json={
                    "step": "equilibrio", "question": "ie", "answer": f"{7 + k}", "name": "Ana"}).status_code)

        threads = [threading.Thread(target=answer, args=(k,)) for k in range(12)]
        for t in threads:
            t.start()
        go.set()
        for t in threads:
            t.join(timeout=60)
        stored = [a for a in app.state.progress.all_answers() if a["question"] == "ie"]
        print(f"\n12 parallel answers: {sorted(codes)}; stored {len(stored)}")
        assert len(stored) == 1 and sorted(codes) == [200] + [409] * 11
    app.state.progress.close()
