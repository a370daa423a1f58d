"""A free-text question graded by hand, through the HTTP API as the browser does it: the student
submits a text (stored as awaiting grading, never right or wrong), the instructor opens it on /instructor,
gives points and a comment, the student sees both on the worksheet page; a student's text is escaped on
both pages; the grading route is the instructor's only; an older database gains the new column in place."""

from __future__ import annotations

import csv
import io
import re

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from tests.handgrade_helpers import TOKEN, WS, answer, expected_ie, login, make_app

EVIL = "A esfera cai porque <script>alert('x')</script> a força & o peso não se equilibram"


@pytest.fixture()
def app(tmp_path):
    a = make_app(tmp_path)
    yield a
    a.state.progress.close()


def _grade_form(page: str) -> dict:
    """The hidden fields of the grading form, as the browser would post them."""
    form = re.search(r"<form method='post' action='/instructor/grade'.*?</form>", page, re.S).group(0)
    return {m.group(1): m.group(2) for m in re.finditer(r"<input type='hidden' name='(\w+)' value='([^']*)'>", form)}


def test_student_text_graded_by_hand_with_a_comment_the_student_sees(app):
    student, teacher = TestClient(app), TestClient(app)
    r = answer(student, "equilibrio", "explique", EVIL, name="Ana <b>Souza</b>")
    assert r.status_code == 200, r.text
    fb = r.json()["feedback"]
    assert fb["pending"] and not fb["correct"] and fb["points"] == 0 and "aguardando" in fb["message"]
    assert "expected" not in fb
    # the page the student reloads: the text back in its box (escaped), "awaiting grading"
    page = student.get(f"/worksheet/{WS}").text
    assert "<script>alert" not in page  # the quotes as &#39; (the templates' autoescape) or &#x27; (html.escape)
    assert re.search(r"&lt;script&gt;alert\((&#39;|&#x27;)x(&#39;|&#x27;)\)&lt;/script&gt;", page)
    assert "aguardando correção do professor" in page

    # the instructor: the grid links the answer awaiting grading; the form shows it escaped
    login(teacher)
    grid = teacher.get("/instructor").text
    assert "✎ corrigir" in grid and "<script>alert" not in grid and "<b>Souza</b>" not in grid
    link = re.search(r"href='(/instructor/grade\?[^']+)'", grid).group(1).replace("&amp;", "&")
    form_page = teacher.get(link)
    assert form_page.status_code == 200
    assert "<script>alert" not in form_page.text and "&lt;script&gt;" in form_page.text
    assert "Nota (de 0 a 3)" in form_page.text and "Salvar nota" in form_page.text  # Portuguese by default
    fields = _grade_form(form_page.text)
    assert fields["worksheet"] == WS and fields["step"] == "equilibrio" and fields["question"] == "explique"

    # out of range refused, nothing stored
    bad = teacher.post("/instructor/grade", data={**fields, "points": "4", "comment": "x"}, follow_redirects=False)
    assert bad.status_code == 422 and "A nota vai de 0 a 3" in bad.text
    assert app.state.progress.hand_grades_of() == {}
    comment = "Boa ideia, mas faltou citar a eq. 60.\n<img src=x onerror=alert(1)>"
    r = teacher.post("/instructor/grade", data={**fields, "points": "2,5", "comment": comment}, follow_redirects=False)
    assert r.status_code == 303 and "saved=1" in r.headers["location"]
    saved = teacher.get(r.headers["location"]).text
    assert "Nota salva" in saved and "Nota atual: 2,5 / 3" in saved and "<img src=x" not in saved

    # the student reloads: the grade and the comment beside the question, escaped
    page = student.get(f"/worksheet/{WS}").text
    assert "Nota do professor:" in page and "2,5 / 3" in page  # a decimal comma in pt-BR
    assert "Boa ideia, mas faltou citar a eq. 60." in page
    assert "<img src=x" not in page and "&lt;img src=x onerror=alert(1)&gt;" in page
    mine = student.get(f"/api/worksheets/{WS}/answers").json()["answers"]
    assert mine[-1]["hand_grade"] == {"points": 2.5, "max_points": 3.0, "comment": comment.replace("\r\n", "\n")}

    # the class view counts it once graded; the CSV has the hand grade and the comment
    prog = teacher.get("/api/instructor/progress").json()
    (st,) = prog["worksheets"][0]["students"]
    (q,) = st["questions"]
    assert q["hand_graded"] and q["correct"] and q["points"] == 2.5 and st["points"] == 2.5 and st["correct"] == 1
    assert "✔<small>2,5</small>" in teacher.get("/instructor").text
    rows = list(csv.DictReader(io.StringIO(teacher.get("/api/instructor/grades.csv?lang=pt").text.lstrip("\ufeff")),
                               delimiter=";"))
    (row,) = rows
    assert row["pontos"] == "2,5" and row["pontos máximos"] == "3" and row["corrigida à mão"] == "sim"
    assert row["comentário"].startswith("Boa ideia") and row["atrasada"] == "não" and row["última resposta"] == EVIL

    # a new answer after the grade: the grade stays, the instructor is told it predates the new text
    answer(student, "equilibrio", "explique", "Uma versão melhor.", name="Ana")
    assert "o aluno respondeu de novo depois desta nota" in teacher.get(link).text
    assert "aguardando correção do professor" in student.get(f"/worksheet/{WS}").text


def test_text_answers_up_to_max_length_not_200(app):
    c = TestClient(app)
    assert answer(c, "equilibrio", "explique", "x" * 1500, name="Bia").status_code == 200
    r = answer(c, "equilibrio", "explique", "x" * 1501, name="Bia")
    assert r.status_code == 422 and "1500" in r.text
    # a number question keeps its 200 characters
    assert answer(c, "equilibrio", "ie", "1" * 201, name="Bia").status_code == 422


def test_the_grading_route_is_the_instructors_only(app):
    student = TestClient(app)
    answer(student, "equilibrio", "explique", "texto", name="Caio")
    (row,) = app.state.progress.all_answers()
    from app.security import public_id

    # the form names the student by the public id the instructor's page links with, never the identity
    fields = {"worksheet": WS, "student": public_id(row["student_id"]), "step": "equilibrio", "question": "explique",
              "points": "3", "comment": "forjado"}
    # no login (the student's own cookies), a wrong token, another site's form: refused, nothing stored
    assert student.post("/instructor/grade", data=fields).status_code == 401
    assert student.get("/instructor/grade", params=fields).status_code == 401
    assert TestClient(app).post("/instructor/grade", data=fields,
                                headers={"Authorization": "Bearer wrong"}).status_code == 403
    teacher = TestClient(app)
    login(teacher)
    r = teacher.post("/instructor/grade", data=fields, headers={"Origin": "https://evil.example"})
    assert r.status_code == 403
    assert app.state.progress.hand_grades_of() == {}
    # only a text question, only an answered one
    assert teacher.post("/instructor/grade", data={**fields, "question": "ie"}).status_code == 404
    assert teacher.post("/instructor/grade", data={**fields, "student": "nobody"}).status_code == 404
    # the Bearer token works too (a script of the instructor's), and English when asked
    r = TestClient(app).post("/instructor/grade?lang=en", data=fields, headers={"Authorization": f"Bearer {TOKEN}"},
                             follow_redirects=False)
    assert r.status_code == 303
    assert app.state.progress.hand_grades_of()[(row["student_id"], WS, "equilibrio", "explique")]["points"] == 3
    en = teacher.get("/instructor/grade", params={**fields, "lang": "en"}).text
    assert "Points (0 to 3)" in en and "Save grade" in en


def _older_database_gains_the_column(url: str) -> None:
    """An ``answers`` table made before ``late`` existed, one answer in it: the store adds the column in place."""
    from app.progress import ProgressStore, answers, make_engine

    eng = make_engine(url)
    old = sa.MetaData()
    sa.Table("answers", old, *[sa.Column(c.name, c.type, primary_key=c.primary_key, nullable=c.nullable)
                               for c in answers.columns if c.name != "late"])
    old.create_all(eng)
    with eng.begin() as c:
        c.execute(sa.text("INSERT INTO answers (student_id, student_name, worksheet, step, question, kind, answer,"
                          " correct, valid, points, max_points, attempt, lang, message, created_at) VALUES"
                          " ('s1', 'Ana', 'w', 'p', 'q', 'number', '1', true, true, 1, 1, 1, 'pt', 'ok', 1.0)"))
    eng.dispose()
    store = ProgressStore(url, spool=None)
    try:
        store.record(student_id="s1", student_name="Ana", session=None, worksheet="w", digest=None, step="p",
                     question="t", kind="text", answer="texto", feedback={"correct": False}, expected=None,
                     max_points=2, attempt=1, lang="pt", late=True)
        rows = store.all_answers()
        assert [r["late"] for r in rows] == [False, True]  # the old answer: not late
        store.set_hand_grade(student_id="s1", worksheet="w", step="p", question="t", points=1, max_points=2,
                             comment="ok")
        by = {g["question"]: g for g in store.grades()}
        assert by["t"]["hand_graded"] and by["t"]["points"] == 1 and by["t"]["late"] and not by["q"]["late"]
    finally:
        store.close()
    eng = make_engine(url)
    assert "late" in {c["name"] for c in sa.inspect(eng).get_columns("answers")}
    eng.dispose()


def test_an_older_database_gains_the_new_column_in_place(tmp_path):
    _older_database_gains_the_column(f"sqlite:///{tmp_path / 'old.db'}")


@pytest.mark.services  # a PostgreSQL cluster of its own
def test_an_older_postgres_database_gains_the_new_column_in_place(tmp_path, monkeypatch):
    from tests.pgcluster import pg_cluster  # skips when there is no PostgreSQL

    monkeypatch.chdir(tmp_path)  # the spool of a PostgreSQL store: ./maglev-answer-spool.jsonl
    with pg_cluster() as pg:
        _older_database_gains_the_column(pg.url)
