"""The teacher's per-student class management: one student's deadline extended
(their answers up to it are no longer late, on every page and in both CSVs), their attempts reset (a refused
question answers again, the old answers kept as history), a test student deleted (after a confirmation page);
a worksheet edit that cannot change a grade (the deadline, a text) marks no answer ⟲, and a regrade says whose
points changed, on which question, from what to what; both CSVs come from one row source."""

from __future__ import annotations

import csv
import io
import os
import re

from fastapi.testclient import TestClient

from app.progress import effective_deadline
from app.security import browser_of, public_id
from tests.handgrade_helpers import TOKEN, WS, answer, expected_ie, login, make_app

AUTH = {"Authorization": f"Bearer {TOKEN}"}
PAST_DUE = "due = 2020-03-01T23:59:00-03:00"


def _csv(c, lang: str = "en") -> list[dict]:
    text = c.get(f"/api/instructor/grades.csv?lang={lang}", headers=AUTH).text.lstrip("\ufeff")
    return list(csv.DictReader(io.StringIO(text), delimiter=";" if lang == "pt" else ","))


def _pid(client) -> str:
    return public_id(browser_of(client.cookies))


def _edit(tmp_path, old: str, new: str) -> None:
    p = tmp_path / "labs" / f"{WS}.md"
    text = p.read_text(encoding="utf-8")
    assert old in text
    p.write_text(text.replace(old, new), encoding="utf-8")
    st = os.stat(p)
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))


def test_the_one_rule_of_the_deadline():
    import datetime as dt

    due = dt.datetime(2026, 5, 1, 23, 59, tzinfo=dt.timezone(dt.timedelta(hours=-3)))
    assert effective_deadline(due, None) == due.timestamp()
    assert effective_deadline(due, due.timestamp() + 3600) == due.timestamp() + 3600  # a later extension
    assert effective_deadline(due, due.timestamp() - 3600) == due.timestamp()  # an earlier one changes nothing
    assert effective_deadline(None, due.timestamp()) is None  # no due: nobody is late


def test_an_extension_clears_late_for_that_student_alone(tmp_path):
    app = make_app(tmp_path, header=PAST_DUE)
    try:
        ana, bia, t = TestClient(app), TestClient(app), TestClient(app)
        right = str(expected_ie(app))
        assert answer(ana, "equilibrio", "ie", right, name="Ana").json()["late"] is True
        assert answer(bia, "equilibrio", "ie", right, name="Bia").json()["late"] is True
        login(t)
        page = t.get(f"/instructor/aluno?student={_pid(ana)}").text
        assert "Prazo deste aluno" in page and "01/03/2020 às 23:59 (UTC−03:00)" in page
        # a date before the worksheet's due is refused, in Portuguese
        r = t.post("/instructor/aluno/prazo", data={"student": _pid(ana), "worksheet": WS, "due": "2020-02-01T10:00"})
        assert r.status_code == 422 and "precisa ser depois do prazo do roteiro" in r.text
        r = t.post("/instructor/aluno/prazo", data={"student": _pid(ana), "worksheet": WS, "due": "2099-12-20T23:59"},
                   follow_redirects=False)
        assert r.status_code == 303
        page = t.get(r.headers["location"]).text
        assert "Prazo de Ana em «Roteiro curto» prorrogado até 20/12/2099 às 23:59 (UTC−03:00)." in page
        # Ana's answer already sent is on time now: the grid, both CSVs, her page and her API; Bia's stays late
        rows = {r["student_name"]: r["late"] for r in _csv(t) if r["question"] == "ie"}
        assert rows == {"Ana": "no", "Bia": "yes"}
        rows_pt = {r["nome do aluno"]: r["atrasada"] for r in _csv(t, "pt") if r["questão"] == "ie"}
        assert rows_pt == {"Ana": "não", "Bia": "sim"}
        grid = t.get("/instructor").text
        ana_row = next(x for x in grid.split("<tr>") if "<bdi>Ana</bdi>" in x and "class='score'" in x)
        bia_row = next(x for x in grid.split("<tr>") if "<bdi>Bia</bdi>" in x and "class='score'" in x)
        assert "class='late'" not in ana_row and "class='late'" in bia_row
        assert "class='late-mark'" not in ana.get(f"/worksheet/{WS}").text
        assert not any(a["late"] for a in ana.get(f"/api/worksheets/{WS}/answers").json()["answers"])
        # and her next answer is not late; Bia's is
        assert answer(ana, "equilibrio", "explique", "no prazo", name="Ana").json()["late"] is False
        assert answer(bia, "equilibrio", "explique", "atrasada", name="Bia").json()["late"] is True
        # taken back: the worksheet's due applies to her again
        r = t.post("/instructor/aluno/prazo", data={"student": _pid(ana), "worksheet": WS, "remove": "1"},
                   follow_redirects=False)
        assert "voltou ao prazo do roteiro" in t.get(r.headers["location"]).text
        assert {r["late"] for r in _csv(t) if r["student_name"] == "Ana"} == {"yes"}
    finally:
        app.state.progress.close()


def test_moving_the_due_in_the_file_moves_the_late_marks(tmp_path):
    """The author moved the deadline later; the marks follow (no regrade needed)."""
    app = make_app(tmp_path, header=PAST_DUE)
    try:
        ana = TestClient(app)
        assert answer(ana, "equilibrio", "ie", str(expected_ie(app)), name="Ana").json()["late"] is True
        _edit(tmp_path, PAST_DUE, "due = 2099-03-01T23:59:00-03:00")
        assert [r["late"] for r in _csv(ana)] == ["no"]
        assert "class='late-mark'" not in ana.get(f"/worksheet/{WS}").text
        assert "⟲" not in TestClient(app).get("/instructor", headers=AUTH).text  # a new deadline grades nothing
    finally:
        app.state.progress.close()


def test_reset_attempts_lets_a_refused_question_be_answered_again(tmp_path):
    app = make_app(tmp_path, header="attempts = 2")
    try:
        ana, t = TestClient(app), TestClient(app)
        assert answer(ana, "equilibrio", "ie", "1", name="Ana").status_code == 200
        assert answer(ana, "equilibrio", "ie", "2", name="Ana").status_code == 200
        assert answer(ana, "equilibrio", "ie", "3", name="Ana").status_code == 409  # used up
        login(t)
        r = t.post("/instructor/aluno/tentativas", data={"student": _pid(ana), "worksheet": WS,
                                                         "question": "equilibrio/ie"}, follow_redirects=False)
        assert r.status_code == 303
        assert "2 resposta(s) de Ana em «Roteiro curto» agora são histórico" in t.get(r.headers["location"]).text
        r = answer(ana, "equilibrio", "ie", str(expected_ie(app)), name="Ana")
        assert r.status_code == 200 and r.json()["feedback"]["correct"]
        # the old answers stay (history): three attempts, the best counts
        row = next(x for x in _csv(t) if x["question"] == "ie")
        assert row["attempts"] == "3" and row["correct"] == "yes"
        # every question of the worksheet at once, and an English page
        r = t.post("/instructor/aluno/tentativas?lang=en", data={"student": _pid(ana), "worksheet": WS, "question": ""},
                   follow_redirects=False)
        assert "lang=en" in r.headers["location"]
        assert "1 answer(s) of Ana on “Short worksheet” are history now" in t.get(r.headers["location"]).text
    finally:
        app.state.progress.close()


def test_delete_a_test_student_after_a_confirmation(tmp_path):
    app = make_app(tmp_path)
    try:
        ana, teste, t = TestClient(app), TestClient(app), TestClient(app)
        assert answer(ana, "equilibrio", "ie", "1", name="Ana").status_code == 200
        assert answer(teste, "equilibrio", "ie", "1", name="Aluno Teste").status_code == 200
        assert answer(teste, "equilibrio", "explique", "teste", name="Aluno Teste").status_code == 200
        login(t)
        assert f"/instructor/aluno?student={_pid(teste)}" in t.get("/instructor").text  # linked from the grid
        assert f"/instructor/aluno?student={_pid(teste)}" in t.get("/instructor/turma").text
        r = t.post("/instructor/aluno/excluir", data={"student": _pid(teste)})
        assert r.status_code == 200 and "Excluir <bdi>Aluno Teste</bdi>?" in r.text
        assert "2 resposta(s) de <bdi>Aluno Teste</bdi>" in r.text and "Não dá para desfazer" in r.text
        assert {x["student_name"] for x in _csv(t)} == {"Ana", "Aluno Teste"}  # nothing deleted yet
        # another site's form is refused
        r = t.post("/instructor/aluno/excluir", data={"student": _pid(teste), "confirm": "1"},
                   headers={"Origin": "http://evil.example"})
        assert r.status_code == 403
        r = t.post("/instructor/aluno/excluir", data={"student": _pid(teste), "confirm": "1"}, follow_redirects=False)
        assert r.status_code == 303
        assert "Aluno excluído: 2 resposta(s) apagada(s)." in t.get(r.headers["location"]).text
        assert {x["student_name"] for x in _csv(t)} == {"Ana"}
        assert {x["nome do aluno"] for x in _csv(t, "pt")} == {"Ana"}
        assert "Aluno Teste" not in t.get("/instructor").text
        assert "Aluno Teste" not in t.get("/instructor/turma").text
    finally:
        app.state.progress.close()


def test_student_actions_need_the_instructor(tmp_path):
    app = make_app(tmp_path)
    try:
        ana = TestClient(app)
        assert answer(ana, "equilibrio", "ie", "1", name="Ana").status_code == 200
        for path, data in (("/instructor/aluno/prazo", {"worksheet": WS, "due": "2099-01-01T00:00"}),
                           ("/instructor/aluno/tentativas", {"worksheet": WS}),
                           ("/instructor/aluno/excluir", {"confirm": "1"})):
            r = ana.post(path, data={"student": _pid(ana), **data}, follow_redirects=False)
            assert r.status_code == 401, path
        assert len(_csv(TestClient(app))) == 1
    finally:
        app.state.progress.close()


def test_a_deadline_or_text_edit_marks_no_answer_old(tmp_path):
    app = make_app(tmp_path, header="due = 2099-03-01T23:59:00-03:00")
    try:
        ana = TestClient(app)
        assert answer(ana, "equilibrio", "ie", str(expected_ie(app)), name="Ana").status_code == 200
        before = _csv(ana)[0]["worksheet_versions"]
        _edit(tmp_path, "due = 2099-03-01T23:59:00-03:00", "due = 2099-04-01T23:59:00-03:00")
        _edit(tmp_path, "Calcule a corrente", "Calcule agora a corrente")
        page = TestClient(app).get("/instructor", headers=AUTH).text
        assert "⟲" not in page and "mudou desde" not in page
        assert _csv(ana)[0]["worksheet_versions"] == before
        # a change of what grades it (the points) is one
        _edit(tmp_path, 'unit = "A"', 'unit = "A"\npoints = 2')
        page = TestClient(app).get("/instructor", headers=AUTH).text
        assert "⟲" in page and "mudou desde" in page
    finally:
        app.state.progress.close()


def test_the_regrade_page_says_whose_points_changed(tmp_path):
    app = make_app(tmp_path)
    try:
        at_20 = expected_ie(app)
        ana, bia, t = TestClient(app), TestClient(app), TestClient(app)
        assert answer(ana, "equilibrio", "ie", f"{at_20:.5f}", name="Ana").json()["feedback"]["correct"]
        assert not answer(bia, "equilibrio", "ie", f"{at_20 * 1.25:.5f}", name="Bia").json()["feedback"]["correct"]
        _edit(tmp_path, "x_e = 0.02 }", "x_e = 0.025 }")
        login(t)
        r = t.post("/instructor/regrade", data={"worksheet": WS})
        assert r.status_code == 200
        text = re.sub(r"\s+", " ", r.text)
        assert "2 resposta(s) de «Roteiro curto» corrigida(s) de novo" in text
        assert "A nota de 2 aluno(s) mudou:" in text
        ana_li = text.split("<bdi>Ana</bdi>")[1].split("</ul>")[0]
        bia_li = text.split("<bdi>Bia</bdi>")[1].split("</ul>")[0]
        assert "perdeu" in ana_li and "total 1 → 0 pontos" in ana_li
        assert "questão 1.1 (Corrente de equilíbrio): 1 → 0 pontos (certa → errada)" in ana_li
        assert "ganhou" in bia_li and "0 → 1 pontos (errada → certa)" in bia_li
        assert "⟲" not in t.get("/instructor").text
        # nothing left: a second regrade changes nobody
        assert "Nenhuma nota mudou." in t.post("/instructor/regrade", data={"worksheet": WS}).text
    finally:
        app.state.progress.close()


def test_measurement_answers_lose_the_old_mark_after_a_regrade(tmp_path):
    """A measurement read in the student's session is regraded against the value it read (row 17b)."""
    app = make_app(tmp_path)
    try:
        store = app.state.progress
        from app.routes.worksheets import get_worksheet
        from app.progress import grading_version

        ws = get_worksheet(app.state.settings, WS)
        store.record(student_id="s1", student_name="Caio", session="sess", worksheet=WS, digest="old-version",
                     step="equilibrio", question="ie", kind="measure", answer="1.0", feedback={"correct": False},
                     expected=1.0, max_points=1, attempt=1, lang="pt")
        from app.routes.instructor import _regrade_measured

        rows = store.answers_to_regrade(WS, grading_version(ws))
        ups = _regrade_measured(ws, rows)
        assert [u["correct"] for u in ups] == [True]  # 1.0 against the 1.0 the session read
        store.regrade(ups, grading_version(ws))
        assert store.answers_to_regrade(WS, grading_version(ws)) == []
    finally:
        app.state.progress.close()
