"""Deadlines and attempts limits, through the HTTP API: an answer after the worksheet's ``due``
is stored and marked late (the student's page and /instructor and the CSV say so), the page shows the
deadline in its own time zone, pt-BR style; after ``attempts`` wrong tries the server answers 409."""

from __future__ import annotations

import csv
import io

import pytest
from fastapi.testclient import TestClient

from maglev.labs import LabError, load_worksheet
from tests.handgrade_helpers import TOKEN, WS, answer, expected_ie, login, make_app, write_sheet

AUTH = {"Authorization": f"Bearer {TOKEN}"}


def _close(app):
    app.state.progress.close()


def test_an_answer_after_the_due_is_stored_and_marked_late(tmp_path):
    app = make_app(tmp_path, header="due = 2020-03-01T23:59:00-03:00")
    try:
        c = TestClient(app)
        page = c.get(f"/worksheet/{WS}").text
        assert "Prazo de entrega:" in page and "01/03/2020 às 23:59 (UTC−03:00)" in page
        assert "2020-03-01 at 23:59 (UTC−03:00)" in c.get(f"/worksheet/{WS}?lang=en").text
        r = answer(c, "equilibrio", "ie", str(expected_ie(app)), name="Ana")
        assert r.status_code == 200 and r.json()["late"] is True and r.json()["feedback"]["correct"]
        assert answer(c, "equilibrio", "explique", "tarde demais?", name="Ana").json()["late"] is True
        mine = c.get(f"/api/worksheets/{WS}/answers").json()["answers"]
        assert all(a["late"] for a in mine)
        page = c.get(f"/worksheet/{WS}?lang=pt").text
        assert page.count("class='late-mark'") == 2  # the text question's and the number's
        assert "entregue com atraso" in page.split("data-question='explique'")[1]
        # the instructor: the grid and the CSV
        login(c)
        grid = c.get("/instructor").text
        assert "atrasada" in grid and "atrasada / late" not in grid
        assert "⏰" not in grid and "<svg class='icon'" in grid  # drawn: no emoji font on a school's Linux
        rows = list(csv.DictReader(io.StringIO(c.get("/api/instructor/grades.csv", headers=AUTH).text.lstrip("\ufeff"))))
        assert {r["question"]: r["late"] for r in rows} == {"ie": "yes", "explique": "yes"}
        assert {r["question"]: r["hand_graded"] for r in rows} == {"ie": "", "explique": "no"}
    finally:
        _close(app)


def test_an_answer_before_the_due_is_not_late(tmp_path):
    app = make_app(tmp_path, header="due = 2099-12-20T23:59:00-03:00")
    try:
        c = TestClient(app)
        assert "20/12/2099 às 23:59 (UTC−03:00)" in c.get(f"/worksheet/{WS}").text
        assert answer(c, "equilibrio", "ie", "1", name="Bia").json()["late"] is False
        assert "class='late-mark'" not in c.get(f"/worksheet/{WS}").text
        rows = list(csv.DictReader(io.StringIO(c.get("/api/instructor/grades.csv", headers=AUTH).text.lstrip("\ufeff"))))
        assert rows[0]["late"] == "no"
    finally:
        _close(app)


def test_attempts_limit_refuses_more_wrong_tries_with_409(tmp_path):
    app = make_app(tmp_path, header="attempts = 2", text_extra="attempts = 1")
    try:
        c = TestClient(app)
        r = answer(c, "equilibrio", "ie", "abc", name="Caio")  # unreadable: not a try, not stored
        assert r.status_code == 200 and r.json()["stored"] == "not_read" and r.json()["attempt"] is None
        assert "não é um número" in r.json()["feedback"]["message"]
        r = answer(c, "equilibrio", "ie", "1", name="Caio")
        assert r.status_code == 200 and r.json()["attempt"] == 1
        assert answer(c, "equilibrio", "ie", "2", name="Caio").status_code == 200
        r = answer(c, "equilibrio", "ie", str(expected_ie(app)), name="Caio")
        assert r.status_code == 409
        assert r.json()["detail"].startswith("Você já usou as 2 tentativas permitidas")
        assert r.json()["attempts_allowed"] == 2 and r.json()["attempts_used"] == 2
        r = answer(c, "equilibrio", "ie", "3", name="Caio", lang="en")
        assert r.status_code == 409 and "You have used the 2 tries allowed" in r.json()["detail"]
        assert len(app.state.progress.all_answers()) == 2  # the refused and the unreadable ones are not stored
        # another student has their own tries; a right answer within them is fine
        other = TestClient(app)
        assert answer(other, "equilibrio", "ie", str(expected_ie(app)), name="Duda").json()["feedback"]["correct"]
        # a text question's attempts count submissions
        assert answer(c, "equilibrio", "explique", "primeira", name="Caio").status_code == 200
        assert answer(c, "equilibrio", "explique", "segunda", name="Caio").status_code == 409
        # the limit is in the worksheet's JSON for the page
        q = next(q for q in c.get(f"/api/worksheets/{WS}").json()["steps"][0]["questions"] if q["id"] == "ie")
        assert q["attempts"] == 2
    finally:
        _close(app)


def test_due_needs_its_offset_and_is_a_known_field(tmp_path):
    write_sheet(tmp_path, header="due = 2026-12-20T23:59:00")
    with pytest.raises(LabError) as exc:
        load_worksheet(tmp_path / f"{WS}.md")
    assert "due needs its UTC offset" in str(exc.value)
    write_sheet(tmp_path, header="due = 2026-12-20T23:59:00-03:00")
    ws = load_worksheet(tmp_path / f"{WS}.md")
    assert ws.header.due.isoformat() == "2026-12-20T23:59:00-03:00" and ws.to_json()["due"] == ws.header.due.isoformat()
    write_sheet(tmp_path, text_extra='answer = { compute = "equilibrium_current" }')
    with pytest.raises(LabError) as exc:
        load_worksheet(tmp_path / f"{WS}.md")
    assert "graded by hand" in str(exc.value)


def test_a_text_answer_that_is_a_formula_is_neutralized_in_the_csv(tmp_path):
    """CSV injection: a student's text starting with = + - @ reaches the spreadsheet as text."""
    app = make_app(tmp_path)
    try:
        c = TestClient(app)
        assert answer(c, "equilibrio", "explique", '=HYPERLINK("http://x.example")', name="Eva").status_code == 200
        rows = list(csv.DictReader(io.StringIO(c.get("/api/instructor/grades.csv", headers=AUTH).text.lstrip("\ufeff"))))
        (row,) = [r for r in rows if r["question"] == "explique"]
        assert row["last_answer"].startswith("'=HYPERLINK"), row
    finally:
        _close(app)


def test_the_attempts_left_are_shown_before_the_first_try_and_in_good_portuguese(tmp_path):
    """The limit was said only once used up, as "as 1 tentativas". Now each question with a
    limit says it before the first try ("2 tentativas"), then what is left ("resta 1 de 2"); one try is singular."""
    app = make_app(tmp_path, header="attempts = 2", text_extra="attempts = 1")
    try:
        c = TestClient(app)
        page = c.get(f"/worksheet/{WS}").text
        ie = page.split("data-question='ie'")[1].split("</form>")[0]
        assert "<p class='q-attempts' data-allowed='2'>2 tentativas</p>" in ie
        assert "1 tentativa</p>" in page.split("data-question='explique'")[1].split("</form>")[0]
        answer(c, "equilibrio", "ie", "1", name="Gil")
        page = c.get(f"/worksheet/{WS}").text
        assert "resta 1 de 2" in page.split("data-question='ie'")[1].split("</form>")[0]
        assert answer(c, "equilibrio", "explique", "um texto", name="Gil").status_code == 200
        r = answer(c, "equilibrio", "explique", "outro", name="Gil")
        assert r.status_code == 409 and r.json()["detail"].startswith("Você já usou a única tentativa permitida")
        assert "nenhuma tentativa restante</p>" in c.get(f"/worksheet/{WS}").text
    finally:
        _close(app)
