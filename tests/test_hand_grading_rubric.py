"""A free-text question's rubric ("why" questions graded by hand, with what a full answer says) is on
the teacher's grading page, in the teacher's language, and in nothing a student gets: the worksheet page,
its JSON, the list of worksheets, the hints, the answer's feedback."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient

from tests.handgrade_helpers import WS, answer, login, make_app

RUBRIC_PT = "Cita a força magnética que cresce quando a esfera sobe (dL/dx) e o polo instável em malha aberta."
RUBRIC_EN = "Names the magnetic force that grows as the sphere rises (dL/dx) and the open-loop unstable pole."
RUBRIC = (f'rubric.pt = "{RUBRIC_PT}"\nrubric.en = "{RUBRIC_EN}"\n'
          'hints.pt = ["Pense no que acontece com a força quando x diminui."]\n'
          'hints.en = ["Think of what the force does as x decreases."]')


@pytest.fixture()
def app(tmp_path):
    a = make_app(tmp_path, text_extra=RUBRIC)
    yield a
    a.state.progress.close()


def test_the_rubric_is_on_the_grading_page_and_nowhere_a_student_reads(app):
    student, teacher = TestClient(app), TestClient(app)
    r = answer(student, "equilibrio", "explique", "Porque a força aumenta quando ela sobe.", name="Ana Souza")
    assert r.status_code == 200, r.text
    got = [r.text]
    got.append(student.get(f"/worksheet/{WS}").text)
    got.append(student.get(f"/worksheet/{WS}?lang=en").text)
    for lang in ("pt", "en"):
        got.append(student.get(f"/api/worksheets/{WS}?lang={lang}").text)
        got.append(student.get(f"/api/worksheets?lang={lang}").text)
        got.append(student.get(f"/api/worksheets/{WS}/hint?step=equilibrio&question=explique&n=1&lang={lang}").text)
    got.append(student.get(f"/api/worksheets/{WS}/answers").text)
    assert "Think of what the force does" in got[-2] and "força quando x diminui" in got[5], got[5]  # hints answered
    for text in got:
        for needle in (RUBRIC_PT[:40], RUBRIC_EN[:40], "dL/dx) e o polo", "Rubrica", "rubric\""):
            assert needle not in text, (needle, text[:300])

    login(teacher)
    grid = teacher.get("/instructor").text
    link = re.search(r"href='(/instructor/grade\?[^']+)'", grid).group(1).replace("&amp;", "&")
    page = teacher.get(link).text
    assert "Rubrica (o que diz uma resposta completa; o aluno não a vê)" in page and RUBRIC_PT in page
    page_en = teacher.get(link + "&lang=en").text
    assert "Rubric (what a full answer says" in page_en and RUBRIC_EN in page_en


def test_a_question_without_a_rubric_shows_none(tmp_path):
    a = make_app(tmp_path)
    try:
        student, teacher = TestClient(a), TestClient(a)
        answer(student, "equilibrio", "explique", "Texto.", name="Ana Souza")
        login(teacher)
        link = re.search(r"href='(/instructor/grade\?[^']+)'", teacher.get("/instructor").text).group(1)
        assert "class='rubric'" not in teacher.get(link.replace("&amp;", "&")).text
    finally:
        a.state.progress.close()
