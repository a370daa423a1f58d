"""Guessing costs points: a right answer's points fall with the
tries it took, as the author sets them (``points_per_attempt``, a question's or the header's), and by default a
choice between two options has one try and any other choice falls to 0 after (options - 1) wrong tries. The
student reads what a right answer is worth before answering, and the points given after it; the teacher's
grid and CSV show the scaled points, the best try kept."""

from __future__ import annotations

import csv
import io

import pytest
from fastapi.testclient import TestClient

from maglev.labs import LabError
from maglev.labs.core import load_worksheet
from tests.handgrade_helpers import WS, answer, expected_ie, login, make_app, write_sheet

SIM_NAO = '''
[[steps.questions]]
id = "instavel"
kind = "choice"
prompt.pt = "Sem controle, a esfera fica parada?"
prompt.en = "Without control, does the sphere stay put?"
answer = "nao"
choices = [ { id = "sim", label.pt = "Sim", label.en = "Yes" }, { id = "nao", label.pt = "Não", label.en = "No" } ]
'''

TRES = '''
[[steps.questions]]
id = "onde"
kind = "choice"
prompt.pt = "Para onde vai a esfera?"
prompt.en = "Where does the sphere go?"
answer = "bobina"
choices = [ { id = "bobina", label.pt = "Para a bobina", label.en = "To the coil" },
            { id = "chao", label.pt = "Para o chão", label.en = "To the floor" },
            { id = "fica", label.pt = "Fica", label.en = "It stays" } ]
'''


def _app(tmp_path, **sheet):
    return make_app(tmp_path, **sheet)


@pytest.fixture()
def scaled(tmp_path):
    """``ie`` worth 2 points, [1, 0.5, 0.25]; a sim/não and a three-option choice with the defaults."""
    a = _app(tmp_path, number_extra="points = 2\npoints_per_attempt = [1.0, 0.5, 0.25]", text_extra=SIM_NAO + TRES)
    yield a
    a.state.progress.close()


def _grade(app, name: str, q: str = "ie") -> dict:
    return next(g for g in app.state.progress.grades(worksheet=WS) if g["student_name"] == name and g["question"] == q)


# -- the schema ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", ["[]", "[0.5, 1.0]", "[1.0, 1.5]", "[1.0, -0.5]"])
def test_a_bad_list_is_refused_at_its_line_in_portuguese(tmp_path, bad):
    folder = write_sheet(tmp_path / "labs", number_extra=f"points_per_attempt = {bad}")
    with pytest.raises(LabError) as err:
        load_worksheet(folder / f"{WS}.md")
    msg = "\n".join(err.value.problems)
    assert "points_per_attempt" in msg and "frações dos pontos" in msg and "sem crescer" in msg, msg
    line = (folder / f"{WS}.md").read_text().splitlines().index(f"points_per_attempt = {bad}") + 1
    assert f"{WS}.md:{line}: pergunta 'equilibrio/ie'" in msg, msg  # the key's line, the question named


def test_the_header_sets_the_default_and_a_text_question_takes_none(tmp_path):
    folder = write_sheet(tmp_path / "labs", header="points_per_attempt = [1.0, 0.5, 0.0]", text_extra=TRES)
    ws = load_worksheet(folder / f"{WS}.md")
    assert ws.points_scale(ws.questions[("equilibrio", "ie")].q) == [1.0, 0.5, 0.0]
    assert ws.points_scale(ws.questions[("equilibrio", "explique")].q) is None  # graded by hand
    folder = write_sheet(tmp_path / "b", text_extra="points_per_attempt = [1.0, 0.5]")
    with pytest.raises(LabError, match="corrigida à mão"):
        load_worksheet(folder / f"{WS}.md")


def test_the_defaults_two_options_one_try_more_options_fall_to_zero_numbers_full(tmp_path):
    four = TRES.replace('{ id = "fica"', '{ id = "sobe", label.pt = "Sobe", label.en = "Up" },\n { id = "fica"')
    folder = write_sheet(tmp_path / "labs", text_extra=SIM_NAO + four.replace('"onde"', '"quatro"') + TRES)
    ws = load_worksheet(folder / f"{WS}.md")
    q = {k[1]: cq.q for k, cq in ws.questions.items()}
    assert ws.attempts_allowed(q["instavel"]) == 1 and ws.points_scale(q["instavel"]) == [1.0, 0.0]
    assert ws.attempts_allowed(q["onde"]) is None and ws.points_scale(q["onde"]) == [1.0, 0.5, 0.0]
    assert [round(ws.points_for(q["quatro"], k), 3) for k in (1, 2, 3, 4, 5)] == [1, 0.667, 0.333, 0, 0]
    assert ws.attempts_allowed(q["ie"]) is None and ws.points_scale(q["ie"]) is None  # full points at any try
    # the author's word wins: a question's own attempts, or the header's
    folder = write_sheet(tmp_path / "b", header="attempts = 3", text_extra=SIM_NAO.replace(
        'answer = "nao"', 'answer = "nao"\npoints_per_attempt = [1.0]'))
    ws = load_worksheet(folder / f"{WS}.md")
    q = ws.questions[("equilibrio", "instavel")].q
    assert ws.attempts_allowed(q) == 3 and ws.points_scale(q) is None


# -- through the app -------------------------------------------------------------------------------------
def test_a_right_answer_earns_the_fraction_of_the_try_it_came_at(scaled):
    right = expected_ie(scaled)
    for k, want in ((1, 2.0), (2, 1.0), (3, 0.5), (4, 0.5)):  # the last fraction holds on
        c = TestClient(scaled)
        for _ in range(k - 1):
            assert answer(c, "equilibrio", "ie", right * 1.5, name=f"A{k}").json()["feedback"]["correct"] is False
        r = answer(c, "equilibrio", "ie", right, name=f"A{k}").json()
        assert r["feedback"]["correct"] and r["feedback"]["points"] == want
        assert r["feedback"]["points_text"] == f"{want:g}".replace(".", ",") + " de 2 pt."
        assert _grade(scaled, f"A{k}")["points"] == want and _grade(scaled, f"A{k}")["attempts"] == k


def test_an_unreadable_answer_is_no_try(scaled):
    c = TestClient(scaled)
    assert answer(c, "equilibrio", "ie", "dois ampères", name="Ana").json()["stored"] == "not_read"
    assert answer(c, "equilibrio", "ie", "nao", name="Ana") .json()["stored"] == "not_read"
    assert answer(c, "equilibrio", "ie", expected_ie(scaled), name="Ana").json()["feedback"]["points"] == 2.0


def test_the_best_try_counts(scaled):
    c = TestClient(scaled)
    right = expected_ie(scaled)
    assert answer(c, "equilibrio", "ie", right, name="Bia").json()["feedback"]["points"] == 2.0
    assert answer(c, "equilibrio", "ie", right * 2, name="Bia").json()["feedback"]["points"] == 0.0
    assert answer(c, "equilibrio", "ie", right, name="Bia").json()["feedback"]["points"] == 1.0  # at try 2
    assert _grade(scaled, "Bia")["points"] == 2.0  # a later right answer never lowers an earlier one


def test_a_sim_nao_question_has_one_try(scaled):
    c = TestClient(scaled)
    r = answer(c, "equilibrio", "instavel", "sim", name="Caio")
    assert r.status_code == 200 and r.json()["feedback"]["correct"] is False
    r = answer(c, "equilibrio", "instavel", "nao", name="Caio")
    assert r.status_code == 409 and r.json()["attempts_allowed"] == 1
    assert "única tentativa" in r.json()["detail"]
    assert _grade(scaled, "Caio", "instavel")["points"] == 0.0


def test_three_options_go_through_half_then_nothing(scaled):
    for wrong, want in (([], 1.0), (["chao"], 0.5), (["chao", "fica"], 0.0)):
        c = TestClient(scaled)
        name = f"D{len(wrong)}"
        for w in wrong:
            answer(c, "equilibrio", "onde", w, name=name)
        r = answer(c, "equilibrio", "onde", "bobina", name=name).json()
        assert r["feedback"]["correct"] and r["feedback"]["points"] == want


def test_the_page_says_what_a_right_answer_is_worth_now(scaled):
    c = TestClient(scaled)
    right = expected_ie(scaled)
    page = c.get(f"/worksheet/{WS}").text
    assert "<p class='q-worth'>vale 2 pt nesta tentativa</p>" in page  # before the first try
    assert "<p class='q-worth'>vale 1 pt nesta tentativa</p>" in page  # the three-option choice
    assert page.count("q-worth") == 2  # not the sim/não: one try, so its worth never changes
    r = answer(c, "equilibrio", "ie", right * 1.5, name="Eva").json()
    assert r["worth"] == "vale 1 pt nesta tentativa"
    assert "vale 1 pt nesta tentativa" in c.get(f"/worksheet/{WS}").text  # after a reload too
    r = answer(c, "equilibrio", "ie", right * 1.5, name="Eva", lang="en").json()
    assert r["worth"] == "worth 0.5 pt at this try"
    assert "<p class='q-worth'>worth 0.5 pt at this try</p>" in c.get(f"/worksheet/{WS}?lang=en").text
    r = answer(c, "equilibrio", "ie", right, name="Eva", lang="en").json()
    assert r["feedback"]["points_text"] == "0.5 of 2 pt."
    page = c.get(f"/worksheet/{WS}").text
    assert page.count("q-worth") == 1  # answered right: no "vale" for it; the three-option choice's stays
    # a question whose points never fall says nothing of the kind
    assert "q-worth" not in page.split("data-question='explique'")[1].split("</form>")[0]


def test_the_teachers_csv_shows_the_scaled_points(scaled):
    c = TestClient(scaled)
    right = expected_ie(scaled)
    answer(c, "equilibrio", "ie", right * 1.5, name="Fabi")
    answer(c, "equilibrio", "ie", right, name="Fabi")
    t = TestClient(scaled)
    login(t)
    rows = list(csv.DictReader(io.StringIO(t.get("/api/instructor/grades.csv").text)))
    row = next(r for r in rows if r["student_name"] == "Fabi" and r["question"] == "ie")
    assert (row["attempts"], row["correct"], row["points"], row["max_points"]) == ("2", "yes", "1", "2")
    page = t.get("/instructor").text
    assert "<td>1 / 2</td>" in page  # the class detail: the points given of the question's
    assert " · 1 / 2 pt'>✔<small>2</small>" in page  # the grid's cell: right at try 2, for 1 of 2 points


def test_a_reset_gives_the_full_scale_back(scaled):
    c = TestClient(scaled)
    right = expected_ie(scaled)
    answer(c, "equilibrio", "ie", right * 1.5, name="Gil")
    answer(c, "equilibrio", "ie", right * 1.5, name="Gil")
    sid = _grade(scaled, "Gil")["student_id"]
    scaled.state.progress.reset_attempts(sid, WS, "equilibrio", "ie")
    assert answer(c, "equilibrio", "ie", right, name="Gil").json()["feedback"]["points"] == 2.0


def test_a_regrade_scales_by_the_try_on_the_new_grades(tmp_path):
    from app.routes.instructor import _points_at_try

    folder = write_sheet(tmp_path / "labs", number_extra="points = 2\npoints_per_attempt = [1.0, 0.5, 0.25]")
    ws = load_worksheet(folder / f"{WS}.md")
    row = {"student_id": "s", "step": "equilibrio", "question": "ie", "valid": True, "reset_at": None}
    stored = [row | {"id": 1, "correct": True}, row | {"id": 2, "correct": False},
              row | {"id": 3, "correct": False}, row | {"id": 4, "correct": False, "reset_at": 9.0}]
    # the regrade turns answer 1 wrong and 3 right: 3 came at try 3 (1 is wrong now), 2 x 0.25; 4 after a reset
    updates = [{"id": 1, "correct": False, "valid": True, "points": 0.0},
               {"id": 3, "correct": True, "valid": True, "points": 2.0},
               {"id": 4, "correct": True, "valid": True, "points": 2.0}]
    _points_at_try(ws, stored, updates)
    assert [u["points"] for u in updates] == [0.0, 0.5, 2.0]


def test_the_key_changes_the_grading_version_only_where_it_is_set(tmp_path):
    from app.progress import _graded_part, grading_version

    plain = load_worksheet(write_sheet(tmp_path / "a") / f"{WS}.md")
    assert "points_per_attempt" not in str(_graded_part(plain.header))  # the versions of the answers stored before
    scaled = load_worksheet(write_sheet(tmp_path / "b", number_extra="points_per_attempt = [1.0, 0.5]") / f"{WS}.md")
    assert grading_version(scaled) != grading_version(plain)  # its answers are marked ⟲: a regrade rescales them


def test_adding_the_key_marks_the_answers_and_a_regrade_scales_them(tmp_path):
    import os

    from tests.handgrade_helpers import TOKEN

    app = _app(tmp_path)
    try:
        c, right = TestClient(app), expected_ie(app)
        answer(c, "equilibrio", "ie", right * 1.5, name="Hugo")
        assert answer(c, "equilibrio", "ie", right, name="Hugo").json()["feedback"]["points"] == 1.0  # full: no key
        p = tmp_path / "labs" / f"{WS}.md"
        p.write_text(p.read_text(encoding="utf-8").replace('unit = "A"', 'unit = "A"\npoints_per_attempt = [1.0, 0.4]'),
                     encoding="utf-8")
        st = os.stat(p)
        os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
        t = TestClient(app)
        auth = {"Authorization": f"Bearer {TOKEN}"}
        assert "⟲" in t.get("/instructor", headers=auth).text
        r = t.post("/instructor/regrade", data={"worksheet": WS}, headers=auth, follow_redirects=False)
        assert r.status_code == 200 and "1 → 0,4" in r.text, r.text  # who lost points, and how many
        assert _grade(app, "Hugo")["points"] == 0.4
    finally:
        app.state.progress.close()
