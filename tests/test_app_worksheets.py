"""Worksheets in the service: the page, checked answers stored per student, the instructor API (TestClient)."""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "pabst-5-malha-interna"
TOKEN = "s3cret-instructor-token"


def _app(db: Path, token: str | None = TOKEN):
    return create_app(Settings(database_url=f"sqlite:///{db}", instructor_token=token, labs=LABS), live_lab=False)


@pytest.fixture()
def db(tmp_path):
    return tmp_path / "progress.db"


@pytest.fixture()
def app(db):
    a = _app(db)
    yield a
    a.state.progress.close()


def _expected(step, q):
    from app.routes.worksheets import library

    return library(Settings(labs=LABS)).get(WS).expected(step, q)


def _answer(client, step, q, answer, **kw):
    return client.post(f"/api/worksheets/{WS}/answers", json={"step": step, "question": q, "answer": answer, **kw})


def test_page_in_portuguese_with_mathml_and_the_lab(app):
    c = TestClient(app)
    r = c.get(f"/worksheet/{WS}")
    assert r.status_code == 200
    page = r.text
    assert 'lang="pt-BR"' in page
    assert "Abrir esta etapa no laboratório" in page and "Verificar" in page
    assert page.count("<math") > 10  # equations rendered to MathML on the server
    assert "math-src" not in page  # every formula converted
    assert f'src="/worksheet/{WS}/lab?step=' in page  # the live lab beside the text
    assert not re.search(r"(src|href)=['\"]https?://", page)  # nothing from the internet
    # the step reproducing Table 2 holds its answers: the table comes once they are answered
    assert "<table>" not in page and "data-later='1'" in page
    assert "maglev_student" in r.headers["set-cookie"] and "httponly" in r.headers["set-cookie"].lower()
    en = c.get(f"/worksheet/{WS}?lang=en").text
    assert 'lang="en"' in en and "Open this step in the lab" in en
    assert "Open this step" in c.get(f"/worksheet/{WS}").text  # the choice is kept (cookie)
    assert c.get("/worksheet/no-such-sheet").status_code == 404


def test_every_worksheet_renders_all_its_math():
    from app.routes.worksheets import library, worksheet_page

    lib = library(Settings(labs=LABS))
    for ws in lib.list():
        for lang in ("pt", "en"):
            page = worksheet_page(ws, lang)
            assert "math-src" not in page, ws.id
            assert "$" not in re.sub(r"<[^>]+>", "", page.split("<script")[0]).replace("US$", ""), ws.id


def test_lab_opens_with_the_step_settings(app):
    c = TestClient(app)
    r = c.get(f"/worksheet/{WS}/lab?step=discretizacoes&lang=pt", follow_redirects=False)
    assert r.status_code == 303
    m = re.match(r"^/lab/pabst-inner/([A-Za-z0-9_-]+)\?lang=pt#new$", r.headers["location"])
    assert m
    from app.routes.worksheets import STEP_COOKIE, library, step_settings

    # the step travels with the browser (a cookie on this session's path only), not in this process
    cookie = next(h for h in r.headers.get_list("set-cookie") if h.startswith(STEP_COOKIE + "="))
    assert f"{STEP_COOKIE}={WS}.discretizacoes;" in cookie
    assert f"Path=/lab/pabst-inner/{m.group(1)}" in cookie and "HttpOnly" in cookie and "SameSite=lax" in cookie
    ws = library(Settings(labs=LABS)).get(WS)
    got = step_settings(app.state.settings, f"{WS}.discretizacoes", "pabst-inner")
    assert got.pop("__open__") == ws.open_controls("discretizacoes")  # the rest is locked in the session
    assert got.pop("__conceal__") is False  # no question of this step asks for a design panel value
    assert got.pop("__paused__") is False  # the step does not ask for a prediction before the run
    assert got == ws.overrides("discretizacoes")
    bad = c.get(f"/worksheet/{WS}/lab?step=nope", follow_redirects=False)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "step"]
    assert STEP_COOKIE not in bad.headers.get("set-cookie", "")


def test_an_edited_step_cookie_opens_nothing_a_worksheet_does_not(app):
    from app.routes.worksheets import library, step_settings

    s = app.state.settings
    whole = step_settings(s, WS, "pabst-inner")  # the worksheet without a step: its own settings and opens
    ws = library(Settings(labs=LABS)).get(WS)
    assert whole.pop("__open__") == ws.open_controls() and whole.pop("__conceal__") is False
    assert whole.pop("__paused__") is False and whole == ws.overrides()
    for forged in (f"{WS}.nope", "no-such-sheet.planta", f"{WS}.planta.extra", f"{WS}.PLANTA",
                   '{"__open__":["limits.v_max"]}', "../labs", "", f"{WS}.planta;x", "x" * 200):
        assert step_settings(s, forged, "pabst-inner") is None, forged  # an ordinary lab, as /lab/<preset> gives
    assert step_settings(s, f"{WS}.planta", "pabst-pid") is None  # a worksheet of another preset than the URL's


def test_answer_right_and_wrong_feedback_stored(app):
    c = TestClient(app)
    c.get(f"/worksheet/{WS}")
    exp = _expected("planta", "gvi")
    ok = _answer(c, "planta", "gvi", f"{exp:.6g}".replace(".", ","), name="Ana Souza")
    assert ok.status_code == 200, ok.text
    fb = ok.json()["feedback"]
    assert fb["correct"] is True and ok.json()["attempt"] == 1
    wrong = _answer(c, "planta", "polo", str(_expected("planta", "polo") * 1.3))
    fbw = wrong.json()["feedback"]
    assert fbw["correct"] is False and fbw["direction"] == "high" and "relative_error" not in fbw
    assert "expected" not in fbw and "alto" in fbw["message"]  # which way, a coarse band; no number
    choice = _answer(c, "discretizacoes", "instavel-2k", "d1", lang="en")
    assert choice.json()["feedback"]["correct"] is False and "expected" not in choice.json()["feedback"]
    mine = c.get(f"/api/worksheets/{WS}/answers").json()
    assert mine["student"]["name"] == "Ana Souza"
    assert [(a["question"], a["correct"]) for a in mine["answers"]] == [("gvi", True), ("polo", False),
                                                                       ("instavel-2k", False)]
    assert all("expected" not in a for a in mine["answers"])
    again = _answer(c, "planta", "polo", "1")
    assert again.json()["attempt"] == 2


def test_students_see_only_their_own_answers(app):
    a, b = TestClient(app), TestClient(app)
    _answer(a, "planta", "gvi", "1", name="Ana")
    _answer(b, "planta", "gvi", "2", name="Bruno")
    ra = a.get(f"/api/worksheets/{WS}/answers").json()
    rb = b.get(f"/api/worksheets/{WS}/answers").json()
    assert [x["answer"] for x in ra["answers"]] == ["1"] and ra["student"]["name"] == "Ana"
    assert [x["answer"] for x in rb["answers"]] == ["2"] and rb["student"]["name"] == "Bruno"
    assert TestClient(app).get(f"/api/worksheets/{WS}/answers").json() == {"student": None, "answers": []}


def test_validation_errors_name_the_field(app):
    c = TestClient(app)
    r = _answer(c, "planta", "gvi", "1")  # a new student without a name
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "name"]
    r = _answer(c, "planta", "nope", "1", name="Ana")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "question"]
    r = _answer(c, "nope", "gvi", "1", name="Ana")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "step"]
    r = _answer(c, "planta", "gvi", "1", name="Ana", lang="de")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "lang"]
    r = c.post(f"/api/worksheets/{WS}/answers", json={"step": "planta", "question": "gvi", "name": "Ana"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "answer"]
    assert c.post("/api/worksheets/nope/answers", json={"step": "a", "question": "b", "answer": "1"}).status_code == 404
    # an unreadable number is checked (and stored) as invalid, with a message
    r = _answer(c, "planta", "gvi", "abc", name="Ana")
    assert r.status_code == 200 and r.json()["feedback"]["valid"] is False


def test_hints_on_request(app):
    c = TestClient(app)
    ws = c.get(f"/api/worksheets/{WS}").json()
    step, q = next((s["id"], q) for s in ws["steps"] for q in s["questions"] if q["n_hints"])
    r = c.get(f"/api/worksheets/{WS}/hint", params={"step": step, "question": q["id"], "n": 1}).json()
    assert r["hint"] and r["n_hints"] == q["n_hints"]
    assert "expected" not in str(ws)  # the worksheet JSON has no answers


def test_instructor_token_required_and_wrong_token_refused(app):
    c = TestClient(app)
    _answer(c, "planta", "gvi", str(_expected("planta", "gvi")), name="Ana")
    _answer(c, "planta", "polo", "123", name="Ana")
    assert c.get("/api/instructor/progress").status_code == 401
    assert c.get("/api/instructor/progress", headers={"Authorization": "Bearer wrong"}).status_code == 403
    assert c.get("/api/instructor/grades.csv", headers={"Authorization": "Basic xyz"}).status_code == 403
    r = c.get("/api/instructor/progress", headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 200
    (sheet,) = r.json()["worksheets"]
    assert sheet["worksheet"] == WS
    (st,) = sheet["students"]
    assert st["name"] == "Ana" and st["answered"] == 2 and st["correct"] == 1
    assert {(q["question"], q["correct"], q["attempts"]) for q in st["questions"]} == {("gvi", True, 1),
                                                                                       ("polo", False, 1)}
    # the page: a login form, a wrong token refused, the right one sets an HttpOnly cookie (not the token)
    assert "type=\"password\"" in c.get("/instructor").text
    assert c.post("/instructor/login", data={"token": "nope"}).status_code == 403
    r = c.post("/instructor/login", data={"token": TOKEN}, follow_redirects=False)
    assert r.status_code == 303
    cookie = r.headers["set-cookie"]
    assert "httponly" in cookie.lower() and TOKEN not in cookie
    page = c.get("/instructor").text
    assert "Ana" in page and "planta/gvi" in page and "planta/polo" in page
    assert c.get("/api/instructor/progress").status_code == 200  # the cookie works for the API too
    # the class view: a students x questions grid, each score out of the worksheet's total (every
    # question, answered or not), the unanswered ones marked, times for the page's script to localize
    from app.routes.worksheets import get_worksheet

    ws = get_worksheet(app.state.settings, WS)
    total = sum(q.points for st in ws.header.steps for q in st.questions)
    n = sum(len(st.questions) for st in ws.header.steps)
    assert "class='class-grid'" in page and f"<td class='score'>1 / {total:g}</td>" in page
    assert f"<td>2 / {n}</td>" in page and page.count("<td class='none'") == n - 2
    assert "<time datetime='" in page and "/static/instructor.js" in page


def test_instructor_disabled_without_token(db):
    a = _app(db, token=None)
    c = TestClient(a)
    r = c.get("/api/instructor/progress", headers={"Authorization": "Bearer anything"})
    assert r.status_code == 403 and "MAGLEV_INSTRUCTOR_TOKEN" in r.json()["detail"]
    assert c.get("/instructor").status_code == 403
    a.state.progress.close()


def test_csv_export(app):
    c = TestClient(app)
    _answer(c, "planta", "gvi", str(_expected("planta", "gvi")), name="Ana")
    # an unreadable "=1+1" is no longer stored (not a try): the name carries the formula; "+1" is a number
    _answer(TestClient(app), "planta", "gvi", "+1", name="=HYPERLINK()")
    r = c.get("/api/instructor/grades.csv", headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(r.text.lstrip("\ufeff"))))
    assert len(rows) == 2
    by = {row["student_name"]: row for row in rows}
    assert by["Ana"]["correct"] == "yes" and by["Ana"]["attempts"] == "1" and by["Ana"]["points"] == "1"
    assert by["'=HYPERLINK()"]["correct"] == "no" and by["'=HYPERLINK()"]["last_answer"] == "+1"
    # the same as a pt-BR spreadsheet reads it: ';' between fields, sim/não
    r = c.get("/api/instructor/grades.csv?lang=pt", headers={"Authorization": f"Bearer {TOKEN}"})
    rows = list(csv.DictReader(io.StringIO(r.text.lstrip("\ufeff")), delimiter=";"))
    by = {row["nome do aluno"]: row for row in rows}
    assert by["Ana"]["certa"] == "sim" and by["'=HYPERLINK()"]["certa"] == "não"


def test_the_class_view_flags_a_student_who_keeps_missing(app):
    c = TestClient(app)
    for wrong in ("1", "2", "3"):
        _answer(c, "planta", "gvi", wrong, name="Caio")
    page = c.get("/instructor", headers={"Authorization": f"Bearer {TOKEN}"}).text
    assert "Caio" in page and "precisa de ajuda?" in page and "class='no help'" in page


def test_restart_keeps_every_answer(db):
    a1 = _app(db)
    c = TestClient(a1)
    _answer(c, "planta", "gvi", str(_expected("planta", "gvi")), name="Ana")
    _answer(c, "planta", "polo", "1", name="Ana")
    cookies = dict(c.cookies)
    a1.state.progress.close()
    assert (db.parent / "progress.db-wal").exists() or db.exists()
    from app.progress import make_engine

    with make_engine(f"sqlite:///{db}").connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"

    a2 = _app(db)  # a new service on the same file
    c2 = TestClient(a2, cookies=cookies)
    mine = c2.get(f"/api/worksheets/{WS}/answers").json()
    assert [(x["question"], x["correct"]) for x in mine["answers"]] == [("gvi", True), ("polo", False)]
    prog = c2.get("/api/instructor/progress", headers={"Authorization": f"Bearer {TOKEN}"}).json()
    assert prog["worksheets"][0]["students"][0]["name"] == "Ana"
    assert _answer(c2, "planta", "polo", "2").json()["attempt"] == 2  # attempts continue
    a2.state.progress.close()


def test_landing_page_links_the_worksheets(app):
    page = TestClient(app).get("/?lang=pt").text
    assert f"/worksheet/{WS}?lang=pt" in page


def test_a_reproduction_holding_answers_is_shown_only_after_they_are_answered(app):
    from app.routes.worksheets import library

    c = TestClient(app)
    c.get(f"/worksheet/{WS}")  # the student cookie
    url = f"/api/worksheets/{WS}/reproduction?step=discretizacoes&lang=pt"
    r = c.get(url)
    missing = set(r.json()["missing"])
    ws = library(app.state.settings).get(WS)
    step_qs = {q.id for q in ws.step("discretizacoes").questions}
    # every answer the table shows is held: the step's P_ei, its stability verdicts and the D1/D2 comparison
    assert r.status_code == 403 and {"pei", "instavel-2k", "z-1k", "pei-d1"} <= missing <= step_qs, missing
    for q in sorted(missing):
        exp = ws.expected("discretizacoes", q)
        ans = exp if isinstance(exp, str) else f"{exp:.6g}"
        fb = c.post(f"/api/worksheets/{WS}/answers", json={"step": "discretizacoes", "question": q, "answer": ans,
                                                           "name": "Ana"}).json()["feedback"]
        assert fb["correct"], (q, fb)
    r = c.get(url)
    assert r.status_code == 200 and "<table>" in r.json()["html"]


def test_a_steps_settings_are_shown_by_their_labels_not_raw_keys(app):
    """No raw configuration key on a student's screen (pabst-6 showed `outer.kind = "pd"`)."""
    c = TestClient(app)
    page = c.get("/worksheet/pabst-6-malha-externa?lang=pt").text
    sets = " ".join(re.findall(r"<p class='sets'>(.*?)</p>", page, re.S))
    assert "Controlador de posição: PD" in sets and "Tempo de acomodação externo: 50 ms" in sets
    assert "Duração da corrida: 0,5 s" in sets
    assert not re.search(r"\b(outer|inner|reference|limits|sampling)\.[a-z_]+", sets), sets


def test_operator_names_latex2mathml_lacks_are_rendered():
    """pabst-4 writes $f = f_0\\,\\arg z/2\\pi$: latex2mathml printed a literal "\\argz"."""
    from app.worksheet_render import render_plain

    for tex in (r"$f = f_0\,\arg z/2\pi$", r"$\sgn(x)$", r"$\deg p$"):
        out = str(render_plain(tex))
        assert "\\" not in out and "<math" in out, (tex, out)
    assert "<mo>arg</mo>" in str(render_plain(r"$\arg z$"))


def test_a_decimal_comma_in_math_is_one_number():
    """``$g = 9{,}81$`` (the LaTeX way to write a decimal comma) showed as "9, 81": latex2mathml writes the
    comma as an operator, which browsers space as a list separator."""
    from app.worksheet_render import render_plain

    out = str(render_plain(r"$g = 9{,}81$ e $k = 1{,}5236\times10^{-6}$"))
    assert "<mn>9,81</mn>" in out and "<mn>1,5236</mn>" in out and "&#x0002C;" not in out
    assert "<mo>&#x0002C;</mo>" in str(render_plain(r"$f(x, y)$"))  # a comma between arguments stays one


def test_after_a_reload_the_lab_opens_at_the_students_step(app):
    """A reload (or another computer) opened the lab at step 1 and its settings. The page opens
    the lab at the step of the student's latest answer."""
    c = TestClient(app)
    page = c.get(f"/worksheet/{WS}").text
    assert "data-first-step=\"planta\"" in page and f"/worksheet/{WS}/lab?step=planta&amp;" in page
    _answer(c, "projeto", "zeta", "0.7", name="Lia")
    page = c.get(f"/worksheet/{WS}").text
    assert "data-first-step=\"projeto\"" in page and f"/worksheet/{WS}/lab?step=projeto&amp;" in page
    assert "<strong id=\"lab-step\">2 " in page


def test_the_page_has_an_icon_and_draws_its_marks_without_an_emoji_font(app):
    """Every page asked for /favicon.ico (404); ⏰ 💡 ⏳ were empty boxes without an emoji font."""
    c = TestClient(app)
    r = c.get("/favicon.ico")
    assert r.status_code == 200 and r.headers["content-type"] == "image/x-icon" and r.content[:4] == b"\x00\x00\x01\x00"
    page = c.get(f"/worksheet/{WS}").text
    assert not any(ch in page for ch in "⏰💡⏳") and "svg class=" in page  # the icons, in the page script's strings
    js = (Path(__file__).resolve().parent.parent / "app" / "static" / "worksheet.js").read_text(encoding="utf-8")
    assert not any(ch in js for ch in "⏰💡⏳")
