"""A worksheet's visibility window: ``draft``, ``opens``, ``due``, ``closes`` and
``order``. A draft and a worksheet before its opening are not listed for the students and their pages say why
(the instructor sees them, marked); answers are refused before ``opens`` and after ``closes`` with a pt-BR
message, accepted and marked late between ``due`` and ``closes``; the landing page lists the worksheets in the
course's order, numbered, with their deadlines, and the labs by their titles."""

from __future__ import annotations

import re
from datetime import datetime, timedelta, timezone
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from maglev.labs import LabError, load_worksheet
from tests.handgrade_helpers import TOKEN, WS, answer, expected_ie, login, make_app, write_sheet

LABS = Path(__file__).resolve().parent.parent / "labs"
PAST, FUTURE = "2020-03-01T08:00:00-03:00", "2099-03-01T08:00:00-03:00"


def _client(tmp_path, header: str):
    app = make_app(tmp_path, header=header)
    return app, TestClient(app)


def _listed(c, lang: str = "pt") -> list[str]:
    return re.findall(r"href='/worksheet/([a-z0-9_-]+)\?lang=", c.get(f"/?lang={lang}").text)


# ------------------------------------------------------------------ the schema and the one rule
def _header(tmp_path, header: str):
    return load_worksheet(write_sheet(tmp_path, header=header) / f"{WS}.md", compute=False).header


def test_closes_before_due_is_refused_in_portuguese_and_english(tmp_path):
    with pytest.raises(LabError) as err:
        _header(tmp_path, "due = 2027-06-30T23:59:00-03:00\ncloses = 2027-06-01T23:59:00-03:00")
    msg = str(err.value)
    assert "closes: o encerramento (01/06/2027 23:59) não pode vir antes do prazo, due (30/06/2027 23:59)" in msg
    assert "[en: closes: the hard close (2027-06-01 23:59) cannot come before the deadline, due" in msg
    assert re.search(r"mini-texto\.md:\d+: closes:", msg)  # the line of closes


@pytest.mark.parametrize("header, words", [
    (f"opens = 2027-06-30T23:59:00-03:00\ndue = 2027-06-01T23:59:00-03:00", "o prazo (01/06/2027 23:59) deve vir depois da abertura"),
    (f"opens = 2027-06-30T23:59:00-03:00\ncloses = 2027-06-01T23:59:00-03:00", "o encerramento (01/06/2027 23:59) deve vir"),
    ("closes = 2027-06-30T23:59:00", "closes precisa do fuso horário, ex.: closes = 2026-12-20T23:59:00-03:00"),
    ("opens = 2027-06-30T23:59:00", "opens precisa do fuso horário"),
    ("draft = 'sim'", "draft"),
])
def test_dates_out_of_order_or_without_offset_are_refused(tmp_path, header, words):
    with pytest.raises(LabError) as err:
        _header(tmp_path, header)
    assert words in str(err.value)


def test_the_window_rule_and_a_students_own_deadline(tmp_path):
    h = _header(tmp_path, "opens = 2027-06-01T08:00:00-03:00\ndue = 2027-06-30T23:59:00-03:00\n"
                          "closes = 2027-07-07T23:59:00-03:00")
    tz = timezone(timedelta(hours=-3))
    at = lambda *a: datetime(*a, tzinfo=tz).timestamp()  # noqa: E731
    assert h.state(at(2027, 5, 31, 12, 0)) == "scheduled" and not h.is_listed(at(2027, 5, 31, 12, 0))
    assert h.state(at(2027, 6, 10, 12, 0)) == "open" and h.is_listed(at(2027, 6, 10, 12, 0))
    assert h.state(at(2027, 7, 2, 12, 0)) == "late" and not h.is_closed(at(2027, 7, 2, 12, 0))
    assert h.state(at(2027, 7, 8, 0, 0)) == "closed"
    # an extension of 10 days moves the hard close by 10 days too (the student keeps the class's late week)
    mine = datetime(2027, 7, 10, 23, 59, tzinfo=tz)
    assert h.closes_for(mine) == datetime(2027, 7, 17, 23, 59, tzinfo=tz)
    assert h.closes_for(mine.timestamp()) == h.closes_for(mine)  # unix time or a datetime
    assert not h.is_closed(at(2027, 7, 15, 0, 0), due=mine) and h.is_closed(at(2027, 7, 15, 0, 0))
    assert not h.is_late(at(2027, 7, 5, 0, 0), due=mine) and h.is_late(at(2027, 7, 5, 0, 0))
    assert h.closes_for(datetime(2027, 6, 1, tzinfo=tz)) == h.closes  # an earlier one never closes sooner
    assert not h.draft and _header(tmp_path, "draft = true").state(0) == "draft"


# ------------------------------------------------------------------ a draft
def test_a_draft_is_not_listed_and_its_page_says_it_is_not_published(tmp_path):
    app, c = _client(tmp_path, "draft = true")
    try:
        assert WS not in _listed(c)
        assert c.get("/api/worksheets").json()["worksheets"] == []
        page = c.get(f"/worksheet/{WS}?lang=pt")
        assert page.status_code == 403 and "Este roteiro ainda não foi publicado pelo professor." in page.text
        assert "data-question" not in page.text  # none of its questions
        assert "has not been published" in c.get(f"/worksheet/{WS}?lang=en").text
        assert c.get(f"/api/worksheets/{WS}").status_code == 403  # nor its questions as JSON, nor its hints
        assert c.get(f"/api/worksheets/{WS}/hint", params={"step": "equilibrio", "question": "ie"}).status_code == 403
        assert c.get(f"/worksheet/{WS}/lab", params={"step": "equilibrio"}, follow_redirects=False).status_code == 403
        r = answer(c, "equilibrio", "ie", "1", name="Ana")
        assert r.status_code == 403 and r.json()["detail"] == "Este roteiro ainda não foi publicado: ainda não aceita respostas."
        assert app.state.progress.all_answers() == []
        # the instructor sees it, marked, and may try it
        t = TestClient(app)
        login(t)
        landing = t.get("/?lang=pt").text
        assert WS in _listed(t) and "rascunho" in landing and "só o professor vê" in landing
        page = t.get(f"/worksheet/{WS}?lang=pt")
        assert page.status_code == 200 and "Rascunho: só o professor vê este roteiro" in page.text
        assert t.get("/api/worksheets").json()["worksheets"][0]["state"] == "draft"
        assert answer(t, "equilibrio", "ie", str(expected_ie(app)), name="Professora").status_code == 200
        assert t.get(f"/worksheet/{WS}/lab", params={"step": "equilibrio"}, follow_redirects=False).status_code == 303
        assert "Roteiro curto (rascunho)" in t.get("/instructor?lang=pt").text
    finally:
        app.state.progress.close()


# ------------------------------------------------------------------ before opens
def test_before_it_opens_a_worksheet_is_hidden_and_refuses_answers(tmp_path):
    app, c = _client(tmp_path, f"opens = {FUTURE}")
    try:
        assert WS not in _listed(c)
        page = c.get(f"/worksheet/{WS}?lang=pt")
        assert page.status_code == 403 and "Este roteiro abre em 01/03/2099 às 08:00 (UTC−03:00)." in page.text
        assert "opens on 2099-03-01 at 08:00 (UTC−03:00)" in c.get(f"/worksheet/{WS}?lang=en").text
        r = answer(c, "equilibrio", "ie", "1", name="Bia")
        assert r.status_code == 403
        assert r.json()["detail"] == "Este roteiro abre em 01/03/2099 às 08:00 (UTC−03:00): ainda não aceita respostas."
        assert "does not accept answers yet" in answer(c, "equilibrio", "ie", "1", name="Bia", lang="en").json()["detail"]
        assert app.state.progress.all_answers() == []
        t = TestClient(app)
        login(t)
        assert WS in _listed(t) and "abre em 01/03/2099 às 08:00 (UTC−03:00)" in t.get("/?lang=pt").text
        assert "Os alunos veem este roteiro a partir de 01/03/2099" in t.get(f"/worksheet/{WS}").text
    finally:
        app.state.progress.close()


def test_an_opened_worksheet_is_listed_and_answered(tmp_path):
    app, c = _client(tmp_path, f"opens = {PAST}")
    try:
        assert _listed(c) == [WS]
        assert c.get(f"/worksheet/{WS}").status_code == 200
        r = answer(c, "equilibrio", "ie", str(expected_ie(app)), name="Caio")
        assert r.status_code == 200 and r.json()["late"] is False
    finally:
        app.state.progress.close()


# ------------------------------------------------------------------ between due and closes, after closes
def test_between_due_and_closes_answers_are_accepted_and_late(tmp_path):
    app, c = _client(tmp_path, f"due = {PAST}\ncloses = {FUTURE}")
    try:
        r = answer(c, "equilibrio", "ie", str(expected_ie(app)), name="Duda")
        assert r.status_code == 200 and r.json()["late"] is True and r.json()["feedback"]["correct"]
        page = c.get(f"/worksheet/{WS}?lang=pt").text
        assert "Encerramento: <time datetime='2099-03-01T08:00:00-03:00'>01/03/2099 às 08:00 (UTC−03:00)</time>" in page
        assert "disabled" not in page.split("<section class='step'")[1]
        landing = c.get("/?lang=pt").text
        assert "Prazo: <time datetime='2020-03-01T08:00:00-03:00'>01/03/2020 às 08:00 (UTC−03:00)</time>" in landing
        assert "aceita respostas com atraso até 01/03/2099 às 08:00 (UTC−03:00)" in landing
    finally:
        app.state.progress.close()


def test_after_closes_answers_are_refused_and_the_page_is_read_only(tmp_path):
    app, c = _client(tmp_path, "due = 2020-03-01T23:59:00-03:00\ncloses = 2020-03-08T23:59:00-03:00")
    try:
        assert answer(c, "equilibrio", "ie", "1", name="Eva").status_code == 403  # a first try: nothing stored
        r = answer(c, "equilibrio", "explique", "tarde demais", name="Eva")
        assert r.status_code == 403
        assert r.json() == {"detail": "Este roteiro foi encerrado em 08/03/2020 às 23:59 (UTC−03:00): não aceita mais"
                                      " respostas.", "state": "closed"}
        assert "closed on 2020-03-08 at 23:59" in answer(c, "equilibrio", "ie", "1", name="Eva", lang="en").json()["detail"]
        assert app.state.progress.all_answers() == []
        page = c.get(f"/worksheet/{WS}?lang=pt")
        assert page.status_code == 200  # still readable: the questions and the student's answers
        assert "Roteiro encerrado em 08/03/2020 às 23:59 (UTC−03:00)" in page.text
        steps = page.text.split("<section class='step'")[1]
        assert "<textarea disabled name='a-equilibrio-explique'" in steps and "<textarea name=" not in steps
        assert "<input disabled type='text' name='a-equilibrio-ie'" in steps
        assert steps.count("<button type='submit' disabled") == 2 and "class='to-lab'" in steps
        assert WS in _listed(c) and "Encerrado em 08/03/2020 às 23:59 (UTC−03:00)" in c.get("/?lang=pt").text
        assert "Closed on 2020-03-08 at 23:59 (UTC−03:00)" in c.get("/?lang=en").text
        assert c.get("/api/worksheets").json()["worksheets"][0]["state"] == "closed"
    finally:
        app.state.progress.close()


# ------------------------------------------------------------------ the landing page: order, numbers, titles
COURSE = ["pabst-1-malha-aberta", "pabst-2-modelagem", "pabst-2b-sua-esfera", "pabst-3-linearizacao",
          "pabst-4-controle-discreto", "pabst-4a-amostragem-plano-z", "pabst-4b-efeitos-digitais",
          "pabst-5-malha-interna", "pabst-5b-margens-e-projeto-em-z", "pabst-6-malha-externa",
          "pabst-6b-faixa-e-perfis", "pabst-7-conclusoes", "specht-2025-estados", "elias-2016-fuzzy", "exemplo-prazos"]


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    db = tmp_path_factory.mktemp("visibility") / "progress.db"
    app = create_app(Settings(database_url=f"sqlite:///{db}", instructor_token=TOKEN, labs=LABS), live_lab=False)
    yield TestClient(app)
    app.state.progress.close()


def test_the_landing_lists_the_course_in_order_numbered_with_deadlines(shipped):
    page = shipped.get("/?lang=pt").text
    assert _listed(shipped) == COURSE  # not alphabetically (Elias came first)
    rows = re.findall(r"<li class='worksheet-row[^']*'><span class='n'>(\d+)</span><span class='sheet'><a class='worksheet'"
                      r" href='/worksheet/([a-z0-9-]+)\?", page)
    assert rows == [(str(i + 1), w) for i, w in enumerate(COURSE)]
    ex = page.split("/worksheet/exemplo-prazos")[1].split("</li>")[0]
    assert "Prazo: <time datetime='2027-06-30T23:59:00-03:00'>30/06/2027 às 23:59 (UTC−03:00)</time>" in ex
    assert "encerra em 07/07/2027 às 23:59 (UTC−03:00)" in ex
    api = shipped.get("/api/worksheets").json()["worksheets"]
    assert [w["id"] for w in api] == COURSE and [w["number"] for w in api] == list(range(1, len(COURSE) + 1))
    assert api[-1]["due"] == "2027-06-30T23:59:00-03:00" and api[-1]["closes"] == "2027-07-07T23:59:00-03:00"


def test_labs_are_listed_and_a_worksheet_names_its_lab_by_title(shipped):
    import maglev

    page = shipped.get("/?lang=pt").text
    for name in maglev.list_presets():
        title = maglev.load_config(name).title_pt
        assert f"<a class='lab' href='/lab/{name}?lang=pt'>{title}</a>" in page
        assert f">{name}</a>" not in page
    ws = shipped.get("/worksheet/pabst-1-malha-aberta?lang=pt").text
    head = ws.split("<header>")[1].split("</header>")[0]
    assert "Laboratório: <span class=\"preset\" title=\"pabst-open-loop\">Pabst (2018): malha aberta (Figura 11)</span>" in head
    assert "<code>pabst-open-loop</code>" not in ws
    assert "Lab: <span class=\"preset\" title=\"pabst-open-loop\">Pabst (2018): open loop (Figure 11)" in \
        shipped.get("/worksheet/pabst-1-malha-aberta?lang=en").text


def test_files_without_an_order_come_after_in_file_name_order(tmp_path):
    from maglev.labs.schema import course_order

    class H:
        def __init__(self, order):
            self.order = order
    got = course_order([("b.md", H(None)), ("z.md", H(2)), ("a.md", None), ("y.md", H(1)), ("c.md", H(None))])
    assert [(n, name) for n, name, _h in got] == [(1, "y.md"), (2, "z.md"), (3, "a.md"), (4, "b.md"), (5, "c.md")]


def test_a_students_extension_moves_their_hard_close(tmp_path):
    """A student given 10 more days (app/progress.py's extension) may still answer after the class's close."""
    app, c = _client(tmp_path, "due = 2020-03-01T23:59:00-03:00\ncloses = 2020-03-08T23:59:00-03:00")
    try:
        other = TestClient(app)
        assert answer(c, "equilibrio", "ie", "1", name="Gil").status_code == 403  # the cookie: Gil's id
        c.get(f"/worksheet/{WS}")
        student = c.cookies.get("maglev_student")
        from app.security import browser_of

        sid = browser_of({"maglev_student": student})
        extended = datetime(2099, 3, 1, 23, 59, tzinfo=timezone(timedelta(hours=-3))).timestamp()
        app.state.progress.set_extension(sid, WS, extended)
        r = answer(c, "equilibrio", "ie", str(expected_ie(app)), name="Gil")
        assert r.status_code == 200 and r.json()["late"] is False
        assert answer(other, "equilibrio", "ie", "1", name="Hugo").status_code == 403  # the others: closed
    finally:
        app.state.progress.close()
