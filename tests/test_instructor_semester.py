"""The instructor's side of a semester, through the HTTP API as the browser
does it: a hand grade typed with a decimal comma; the queue that walks the text answers waiting for a grade;
the Portuguese CSV (local times, decimal commas in the answers, "aguardando", Portuguese column names, a
choice by its label); /instructor in Portuguese with titles as headers. The pt-BR Chromium side:
tests/test_hand_grading_browser.py."""

from __future__ import annotations

import csv
import datetime as dt
import io
import re
from zoneinfo import ZoneInfo

import pytest
from fastapi.testclient import TestClient

from tests.handgrade_helpers import WS, answer, login, make_app

CHOICE = '''
[[steps.questions]]
id = "qual"
kind = "choice"
prompt.pt = "Em qual posição a esfera pede mais corrente?"
prompt.en = "At which position does the sphere need more current?"
pick = "max"
choices = [
  { id = "perto", label.pt = "Perto da bobina (10 mm)", label.en = "Near the coil (10 mm)", value = { compute = "equilibrium_current", args = { x_e = 0.01 } } },
  { id = "longe", label.pt = "Longe da bobina (20 mm)", label.en = "Far from the coil (20 mm)", value = { compute = "equilibrium_current", args = { x_e = 0.02 } } },
]
'''


@pytest.fixture()
def app(tmp_path):
    a = make_app(tmp_path, text_extra=CHOICE)
    yield a
    a.state.progress.close()


def _class(app, names=("Bia", "Ana", "Caio")) -> dict:
    """Each student answers the text question (and Ana the number and the choice); name -> client."""
    out = {}
    for n in names:
        c = TestClient(app)
        assert answer(c, "equilibrio", "explique", f"Texto de {n}.", name=n).status_code == 200
        out[n] = c
    return out


def _teacher(app) -> TestClient:
    t = TestClient(app)
    login(t)
    return t


def _hidden(page: str) -> dict:
    form = re.search(r"<form method='post' action='/instructor/grade'.*?</form>", page, re.S).group(0)
    return {m.group(1): m.group(2) for m in re.finditer(r"<input type='hidden' name='(\w+)' value='([^']*)'>", form)}


def _name_on(page: str) -> str:
    return re.search(r"<strong>Aluno\(a\):</strong> <bdi>([^<]*)</bdi>", page).group(1)


# -- a decimal comma ---------------------------------------------------------------------------------------
def test_the_grade_field_takes_a_decimal_comma(app):
    _class(app, ("Ana",))
    t = _teacher(app)
    link = re.search(r"href='(/instructor/grade\?[^']+)'", t.get("/instructor").text).group(1).replace("&amp;", "&")
    page = t.get(link).text
    # a text field (a type=number box in pt-BR Chromium turned "2,5" into 25), with the decimal keypad
    field = re.search(r"<input [^>]*name='points'[^>]*>", page).group(0)
    assert "type='text'" in field and "inputmode='decimal'" in field, field
    fields = _hidden(page)
    bad = t.post("/instructor/grade", data={**fields, "points": "2,5,1", "comment": ""}, follow_redirects=False)
    assert bad.status_code == 422 and "value='2,5,1'" in bad.text  # refused, kept in the field as typed
    for typed, want in (("2,5", 2.5), ("1.25", 1.25), (" 0,5 ", 0.5)):
        r = t.post("/instructor/grade", data={**fields, "points": typed, "comment": ""}, follow_redirects=False)
        assert r.status_code == 303, (typed, r.text[:300])
        (g,) = app.state.progress.hand_grades_of().values()
        assert g["points"] == want
    # the form shows the grade the Portuguese way, ready to be edited
    assert "value='0,5'" in t.get(link).text


# -- the grading queue -------------------------------------------------------------------------------------
def test_saving_goes_on_to_the_next_answer_waiting(app):
    _class(app)
    t = _teacher(app)
    grid = t.get("/instructor").text
    first = re.search(r"<p class='queue-link'><a href='([^']+)'>✎ Corrigir as 3 resposta\(s\) de texto aguardando",
                      grid).group(1).replace("&amp;", "&")
    page = t.get(first).text
    assert _name_on(page) == "Ana"  # the queue in name order
    assert "Fila de correção: 3 resposta(s) de texto aguardando nota, esta inclusa." in page
    assert "Ctrl+Enter salva e vai para a próxima" in page
    skip = re.search(r"id='skip-next' href='([^']+)'", page).group(1).replace("&amp;", "&")
    assert _name_on(t.get(skip).text) == "Bia"  # skipping saves nothing
    assert app.state.progress.hand_grades_of() == {}

    r = t.post("/instructor/grade", data={**_hidden(page), "points": "3", "comment": "ok", "then": "next"},
               follow_redirects=False)
    assert r.status_code == 303 and "saved=1" in r.headers["location"]
    page = t.get(r.headers["location"]).text
    assert _name_on(page) == "Bia"
    assert "Nota salva (Ana · equilibrio/explique). Esta é a próxima resposta a corrigir." in page
    assert "Fila de correção: 2 resposta(s)" in page
    back = re.search(r"<a href='([^']+)' class='prev'>rever a anterior</a>", page).group(1).replace("&amp;", "&")
    assert _name_on(t.get(back).text) == "Ana" and "Nota atual: 3 / 3" in t.get(back).text

    # "save and stay" stays; then the last one: nothing else waits
    r = t.post("/instructor/grade", data={**_hidden(page), "points": "1", "then": "stay"}, follow_redirects=False)
    assert _name_on(t.get(r.headers["location"]).text) == "Bia"
    page = t.get(r.headers["location"]).text
    nxt = re.search(r"id='skip-next' href='([^']+)'", page).group(1).replace("&amp;", "&")
    page = t.get(nxt).text
    assert _name_on(page) == "Caio" and "Fila de correção: 1 resposta(s)" in page and "skip-next" not in page
    r = t.post("/instructor/grade", data={**_hidden(page), "points": "2", "then": "next"}, follow_redirects=False)
    done = t.get(r.headers["location"]).text
    assert "Não há mais respostas de texto aguardando correção" in done and _name_on(done) == "Caio"
    assert "queue-link" not in t.get("/instructor").text
    # a student who writes again is back in the queue
    answer(TestClient(app), "equilibrio", "explique", "Outro texto.", name="Dani")
    assert "✎ Corrigir as 1 resposta(s)" in t.get("/instructor").text


# -- the Portuguese CSV ------------------------------------------------------------------------------------
def _rows(t: TestClient, query: str = "") -> tuple[list[str], list[dict]]:
    r = t.get(f"/api/instructor/grades.csv?lang=pt{query}")
    assert r.status_code == 200 and r.text.startswith("\ufeff")
    text = r.text.lstrip("\ufeff")
    header = next(csv.reader(io.StringIO(text), delimiter=";"))
    return header, list(csv.DictReader(io.StringIO(text), delimiter=";"))


def test_the_portuguese_csv(app):
    cs = _class(app, ("Ana", "Bia"))
    assert answer(cs["Ana"], "equilibrio", "ie", "0.25", name="Ana").status_code == 200
    assert answer(cs["Bia"], "equilibrio", "ie", "0,25", name="Bia").status_code == 200
    assert answer(cs["Ana"], "equilibrio", "qual", "perto", name="Ana").status_code == 200
    t = _teacher(app)
    header, rows = _rows(t)
    # Portuguese column names; the zone of the times in the header (the default: São Paulo)
    assert header[:5] == ["roteiro", "id do aluno", "nome do aluno", "etapa", "questão"]
    assert "primeira resposta em (America/Sao_Paulo)" in header and "última resposta em (America/Sao_Paulo)" in header
    assert "student_name" not in header and "correct" not in header
    by = {(r["nome do aluno"], r["questão"]): r for r in rows}
    # a number answer the same way whoever typed it
    assert by[("Ana", "ie")]["última resposta"] == "0,25" and by[("Bia", "ie")]["última resposta"] == "0,25"
    # a choice by its option's label
    assert by[("Ana", "qual")]["última resposta"] == "Perto da bobina (10 mm)"
    assert by[("Ana", "qual")]["questão (título)"] == "1.3 Corrente de equilíbrio"
    assert by[("Ana", "qual")]["título do roteiro"] == "Roteiro curto"
    # a text answer waiting for a grade: neither wrong nor 0 points
    wait = by[("Ana", "explique")]
    assert wait["certa"] == "aguardando" and wait["pontos"] == "aguardando" and wait["corrigida à mão"] == "aguardando"
    # local time as the grid shows it
    (a,) = [x for x in app.state.progress.all_answers() if x["student_name"] == "Ana" and x["question"] == "qual"]
    local = dt.datetime.fromtimestamp(a["created_at"], ZoneInfo("America/Sao_Paulo")).strftime("%d/%m/%Y %H:%M:%S")
    assert by[("Ana", "qual")]["última resposta em (America/Sao_Paulo)"] == local
    assert "T" not in local and not by[("Ana", "qual")]["última resposta em (America/Sao_Paulo)"].endswith("Z")
    # the browser's zone, as the page's script sends it; a zone that is no zone: the default
    header, rows = _rows(t, "&tz=Europe/Lisbon")
    assert "última resposta em (Europe/Lisbon)" in header
    lisbon = dt.datetime.fromtimestamp(a["created_at"], ZoneInfo("Europe/Lisbon")).strftime("%d/%m/%Y %H:%M:%S")
    assert next(r for r in rows if r["questão"] == "qual")["última resposta em (Europe/Lisbon)"] == lisbon
    assert "última resposta em (America/Sao_Paulo)" in _rows(t, "&tz=../../etc/passwd")[0]
    # once graded: the points with a decimal comma, "sim"
    t.post("/instructor/grade", data={**_hidden(t.get(
        re.search(r"href='(/instructor/grade\?[^']+)'", t.get("/instructor").text).group(1).replace("&amp;", "&")).text),
        "points": "2,5", "comment": "ok"})
    graded = next(r for r in _rows(t)[1] if r["nome do aluno"] == "Ana" and r["questão"] == "explique")
    assert graded["certa"] == "sim" and graded["pontos"] == "2,5" and graded["corrigida à mão"] == "sim"
    # the English CSV keeps its columns
    en = t.get("/api/instructor/grades.csv").text.lstrip("\ufeff")
    assert en.startswith("worksheet,student_id,student_name,")


# -- the class page in Portuguese --------------------------------------------------------------------------
def test_the_class_page_in_portuguese_with_titles(app):
    cs = _class(app, ("Ana",))
    answer(cs["Ana"], "equilibrio", "qual", "perto", name="Ana")
    t = _teacher(app)
    page = t.get("/instructor").text
    for both in ("aluno/student", "pontos/points", "respondidas/answered", "questão/question", "aluno(s) / student(s)",
                 "Class progress", "✎ corrigir / grade"):
        assert both not in page, both
    assert "<h1>Progresso da turma</h1>" in page
    assert "<th rowspan='2'>aluno</th><th rowspan='2'>pontos</th>" in page
    # the worksheet and the steps by their titles, each question numbered; the ids and the prompt in a tooltip
    assert ">Roteiro curto</a>" in page and "title='mini-texto'" in page
    assert "<th colspan='3' class='step' title='equilibrio'>Corrente de equilíbrio</th>" in page
    assert re.search(r"<th class='q' title='equilibrio/qual \(1 pt\): Em qual posição[^']*'>1\.3</th>", page)
    # a choice answer by its label (the grid's tooltip, the detail table), never its id alone
    assert "última resposta: Perto da bobina (10 mm)" in page
    assert "<td class='answer'>Perto da bobina (10 mm)</td>" in page and "<td class='answer'>perto</td>" not in page
    # English on request
    en = t.get("/instructor?lang=en").text
    assert "<h1>Class progress</h1>" in en and "<td class='answer'>Near the coil (10 mm)</td>" in en
    assert '<html lang="en">' in en and "<th rowspan='2'>student</th>" in en
    # the page's own stylesheet: the grid scrolls sideways in its box, the page uses the window's width
    assert "/static/instructor.css" in page
    css = t.get("/static/instructor.css").text
    assert "max-width: none" in css and "overflow-x: auto" in css
