"""Worksheet versions: every stored answer records the version (digest) of the worksheet it was
checked on; after the file changes, /instructor says which answers came from an older version and regrades
them on demand against the current one, keeping each student's own values; the CSV names the versions."""

from __future__ import annotations

import csv
import io
import os
import time

from fastapi.testclient import TestClient

from app.progress import grading_version
from app.routes.worksheets import get_worksheet
from tests.handgrade_helpers import TOKEN, WS, answer, make_app

AUTH = {"Authorization": f"Bearer {TOKEN}"}


def _rows(c):
    return list(csv.DictReader(io.StringIO(c.get("/api/instructor/grades.csv", headers=AUTH).text.lstrip("\ufeff"))))


def test_a_changed_worksheet_is_flagged_and_regraded_on_demand(tmp_path):
    app = make_app(tmp_path)
    try:
        settings = app.state.settings
        old = get_worksheet(settings, WS)
        at_20 = old.expected("equilibrio", "ie")
        at_25 = at_20 * 0.025 / 0.02  # eq. 60: i_e is proportional to x_e
        ana, bia = TestClient(app), TestClient(app)
        assert answer(ana, "equilibrio", "ie", f"{at_20:.5f}", name="Ana").json()["feedback"]["correct"]
        assert not answer(bia, "equilibrio", "ie", f"{at_25:.5f}", name="Bia").json()["feedback"]["correct"]
        assert answer(bia, "equilibrio", "explique", "porque sim", name="Bia").status_code == 200
        assert {r["worksheet_versions"] for r in _rows(ana)} == {grading_version(old)}
        c = TestClient(app)
        assert "mudou desde" not in c.get("/instructor", headers=AUTH).text  # one version: nothing to say

        # the author moves the equilibrium point: the file changes, the service reloads it
        p = tmp_path / "labs" / f"{WS}.md"
        p.write_text(p.read_text(encoding="utf-8").replace("x_e = 0.02 }", "x_e = 0.025 }")
                     .replace("$x_e = 20$ mm", "$x_e = 25$ mm"), encoding="utf-8")
        st = os.stat(p)
        os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
        new = get_worksheet(settings, WS)
        assert new.digest != old.digest
        page = c.get("/instructor", headers=AUTH).text
        assert "mudou desde algumas respostas: 2 questão(ões) de aluno" in page and "⟲" in page
        assert "Corrigir de novo com a versão atual" in page
        # regraded on demand: Ana's answer (right for 20 mm) is now wrong, Bia's (right for 25 mm) right;
        # the text answer is the instructor's to grade by hand and stays as it was
        r = c.post("/instructor/regrade", data={"worksheet": WS}, headers=AUTH, follow_redirects=False)
        assert r.status_code == 200 and "2 resposta(s) de «Roteiro curto» corrigida(s) de novo" in r.text
        rows = {(x["student_name"], x["question"]): x for x in _rows(c)}
        assert rows[("Ana", "ie")]["correct"] == "no" and rows[("Bia", "ie")]["correct"] == "yes"
        assert rows[("Ana", "ie")]["worksheet_versions"] == grading_version(new)
        assert rows[("Bia", "explique")]["worksheet_versions"] == grading_version(old)
        page = c.get("/instructor?regraded=2", headers=AUTH).text
        assert "2 resposta(s) corrigida(s) de novo" in page
        assert "mudou desde" not in page  # the text answer is older, but the instructor's to grade by hand
        # the student sees the new grade of their answer
        mine = ana.get(f"/api/worksheets/{WS}/answers").json()["answers"]
        assert [a["correct"] for a in mine if a["question"] == "ie"] == [False]
    finally:
        app.state.progress.close()


def test_regrade_needs_the_instructor_and_this_site(tmp_path):
    app = make_app(tmp_path)
    try:
        c = TestClient(app)
        right = get_worksheet(app.state.settings, WS).expected("equilibrio", "ie")
        assert answer(c, "equilibrio", "ie", f"{right:.5f}", name="Caio").json()["feedback"]["correct"]
        r = c.post("/instructor/regrade", data={"worksheet": WS}, follow_redirects=False)
        assert r.status_code == 401 and "Token do professor" in r.text  # a student: the login form, nothing done
        r = c.post("/instructor/regrade", data={"worksheet": WS}, follow_redirects=False,
                   headers={"Authorization": "Bearer not-the-token-at-all"})
        assert r.status_code == 403
        r = c.post("/instructor/regrade", data={"worksheet": WS}, follow_redirects=False,
                   headers={**AUTH, "Origin": "http://evil.example"})
        assert r.status_code == 403 and "outro site" in r.text
        r = c.post("/instructor/regrade", data={"worksheet": "nao-existe"}, headers=AUTH)
        assert r.status_code == 404
    finally:
        app.state.progress.close()


def test_a_regrade_keeps_the_values_each_answer_was_graded_on(tmp_path):
    """An author adds per-student values after some answers: those answers were checked on the reference
    plant and stay so on a regrade (not on the draw the student now gets); a new answer uses the draw."""
    app = make_app(tmp_path)
    try:
        settings = app.state.settings
        right = get_worksheet(settings, WS).expected("equilibrio", "ie")
        ana = TestClient(app)
        assert answer(ana, "equilibrio", "ie", f"{right:.5f}", name="Ana").json()["feedback"]["correct"]
        p = tmp_path / "labs" / f"{WS}.md"
        p.write_text(p.read_text(encoding="utf-8").replace(
            '[set]', 'vary = { "plant.mass" = { scale = [0.7, 0.8], name.pt = "Massa", name.en = "Mass" } }\n\n[set]', 1),
            encoding="utf-8")
        st = os.stat(p)
        os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
        ws = get_worksheet(settings, WS)
        assert ws.header.vary
        c = TestClient(app)
        r = c.post("/instructor/regrade", data={"worksheet": WS}, headers=AUTH, follow_redirects=False)
        assert "1 resposta(s) de «Roteiro curto» corrigida(s) de novo" in r.text
        row = next(x for x in _rows(c) if x["student_name"] == "Ana" and x["question"] == "ie")
        assert row["correct"] == "yes" and row["worksheet_versions"] == grading_version(ws)
        # now Ana's answer is checked on her own, lighter sphere: the reference answer is no longer hers
        assert not answer(ana, "equilibrio", "ie", f"{right:.5f}", name="Ana").json()["feedback"]["correct"]
        from app.security import browser_of

        mine = ws.expected("equilibrio", "ie", None, ws.values_for(browser_of(ana.cookies)))
        assert answer(ana, "equilibrio", "ie", f"{mine:.5f}", name="Ana").json()["feedback"]["correct"]
    finally:
        app.state.progress.close()
