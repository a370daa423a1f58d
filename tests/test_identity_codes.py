"""A student's identity without an LMS, through the HTTP API (TestClient).

- Shared computer: student A answers (and is graded, with a comment), logs out ("Sair"); student B on the
  same browser sees none of A's answers, values, grade or comment, and B's answers are B's.
- Personal code: typed on a second browser it brings back the student's answers, values and record; a
  wrong code is refused with one message whether or not anybody has it; code entry is rate-limited.
- A name is fixed once the record has answers ("trocar" refused; a page sending another name renames
  nothing).
- Roster mode: the class list uploaded (``;``, BOM, Latin-1, a header from Moodle), codes downloaded,
  reissued (the old one stops working), two records of one person merged (the better attempt counts).
- Shared computers' idle time: the server forgets an identity idle longer than it.
- an unknown ``MAGLEV_CLASS_MODE`` is refused in one line (``lti``: tests/test_lti_roster.py).
"""

from __future__ import annotations

import csv
import io
import re
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings

# the fast tier (`make check`) leaves this module out: ~25 s of servers, processes or long runs
pytestmark = pytest.mark.slow

WS = "mini-codigo"
TOKEN = "identity-codes-token-1234"
AUTH = {"Authorization": f"Bearer {TOKEN}"}

SHEET = """+++
id = "mini-codigo"
title.pt = "Cada um com a sua esfera"
title.en = "Each with their own sphere"
source = "Pabst (2018)"
section = "2.2, eq. 60"
preset = "pabst-pid"

[set]
"reference.kind" = "constant"
"reference.mean" = 0.02
"initial.x" = 0.02

[vary]
"plant.mass" = { range = [0.0008, 0.0013], digits = 6, name.pt = "Massa da esfera", name.en = "Sphere mass", unit = "g", factor = 1000 }

[[steps]]
id = "equilibrio"
title.pt = "Corrente de equilíbrio"
title.en = "Equilibrium current"

[[steps.questions]]
id = "ie"
kind = "number"
prompt.pt = 'Calcule a corrente de equilíbrio $i_e$ da sua esfera para $x_e = 20$ mm (eq. 60).'
prompt.en = 'Compute the equilibrium current $i_e$ of your sphere for $x_e = 20$ mm (eq. 60).'
unit = "A"
tolerance = 0.005
answer = { compute = "equilibrium_current", args = { x_e = 0.02 } }

[[steps.questions]]
id = "explique"
kind = "text"
prompt.pt = "Explique com suas palavras por que a esfera cai sem controle."
prompt.en = "Explain in your own words why the sphere falls without control."
points = 3
max_length = 1500
+++

::: intro pt
Um roteiro curto.
::: intro en
A short worksheet.
::: equilibrio pt
Texto.
::: equilibrio en
Text.
"""


def write_labs(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{WS}.md").write_text(SHEET, encoding="utf-8")
    return folder


def make_app(tmp_path: Path, **settings):
    labs = write_labs(tmp_path / "labs")
    settings.setdefault("database_url", f"sqlite:///{tmp_path / 'progress.db'}")
    return create_app(Settings(instructor_token=TOKEN, labs=labs, **settings), live_lab=False)


@pytest.fixture()
def app(tmp_path):
    a = make_app(tmp_path)
    yield a
    a.state.progress.close()


def ws_of(app):
    from app.routes.worksheets import get_worksheet

    return get_worksheet(app.state.settings, WS)


def expected(app, student: str) -> float:
    ws = ws_of(app)
    return ws.expected("equilibrio", "ie", values=ws.values_for(student))


def values_text(app, student: str) -> list[str]:
    ws = ws_of(app)
    return ws.values_text(ws.values_for(student), "pt")


def answer(client, q, value, **kw):
    return client.post(f"/api/worksheets/{WS}/answers", json={"step": "equilibrio", "question": q,
                                                              "answer": value, **kw})


def sid(client) -> str:
    return client.cookies.get("maglev_student")


def page(client, **q) -> str:
    r = client.get(f"/worksheet/{WS}", params=q)
    assert r.status_code == 200, r.text[:300]
    return r.text


def code_on(html: str) -> str | None:
    m = re.search(r"id='code-value' class='code'>([A-Z0-9-]*)<", html)
    return m.group(1) or None if m else None


def grade(app, student: str, points: float, comment: str) -> None:
    c = TestClient(app)
    from app.security import public_id

    r = c.post("/instructor/grade", headers=AUTH, follow_redirects=False,
               data={"worksheet": WS, "student": public_id(student), "step": "equilibrio", "question": "explique",
                     "points": str(points), "comment": comment})
    assert r.status_code == 303, r.text[:500]


def new_student(app, name: str) -> tuple[TestClient, str]:
    c = TestClient(app)
    page(c)
    r = c.post("/api/student", json={"name": name})
    assert r.status_code == 200, r.text
    return c, r.json()["code"]


# -- the shared computer ---------------------------------------------------------------------------------
def test_shared_computer_the_next_student_sees_nothing_of_the_previous_one(app):
    pc = TestClient(app)  # one browser: the lab computer
    first = page(pc)
    assert "id='name-form'" in first and "Já tenho um código" in first and "id='logout-btn'" in first
    ana = sid(pc)
    r = pc.post("/api/student", json={"name": "Ana Souza"})
    ana_code = r.json()["code"]
    assert re.fullmatch(r"[2-9A-HJ-NP-Z]{4}-[2-9A-HJ-NP-Z]{4}", ana_code)
    assert answer(pc, "ie", f"{expected(app, ana) * 1.3:.5g}", name="Ana Souza").json()["feedback"]["correct"] is False
    assert answer(pc, "explique", "Porque a força magnética cresce quando ela se aproxima.", name="Ana Souza").status_code == 200
    grade(app, ana, 2.5, "Bom raciocínio, Ana; falta a linearização.")
    mine = page(pc)
    ana_values = values_text(app, ana)
    assert "Bom raciocínio, Ana" in mine and "2,5 / 3" in mine and ana_values[0] in mine
    assert code_on(mine) == ana_code and "anote-o para continuar em outro computador" in mine
    assert "id='name-change' class='link' hidden" in mine  # answers exist: "trocar" is gone

    # "trocar" is not a new identity: refused once the record has answers, and the name stays
    r = pc.post("/api/student", json={"name": "Bia Lima"})
    assert r.status_code == 409 and "Sair" in r.json()["detail"] and "Ana Souza" in r.json()["detail"]
    assert answer(pc, "ie", "1", name="Bia Lima").status_code == 200  # an old page with another name
    assert {a["student_name"] for a in app.state.progress.all_answers()} == {"Ana Souza"}
    n_ana = len(app.state.progress.answers_of(ana))

    # "Sair": the identity's cookies go; the next page is a new student with nothing of Ana's
    r = pc.post("/sair", data={"next": f"/worksheet/{WS}?lang=pt"}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == f"/worksheet/{WS}?lang=pt&saiu=1"
    assert "maglev_student=" in r.headers["set-cookie"] and "Max-Age=0" in r.headers["set-cookie"]
    assert r.headers["clear-site-data"] == '"storage"'
    assert sid(pc) is None
    nxt = pc.get(r.headers["location"])
    assert nxt.headers["cache-control"] == "no-store"
    bia = sid(pc)
    assert bia and bia != ana
    text = nxt.text
    assert "Você saiu. Este computador está pronto para o próximo aluno" in text
    for leaked in ("Ana Souza", "Bom raciocínio", "2,5 / 3", "força magnética", ana_code, *ana_values):
        assert leaked not in text, leaked
    assert pc.get(f"/api/worksheets/{WS}/answers").json() == {"student": {"name": None}, "answers": []}
    assert values_text(app, bia)[0] in text  # her own draw

    # Bia answers: stored for Bia, Ana's record untouched
    assert pc.post("/api/student", json={"name": "Bia Lima"}).status_code == 200
    r = answer(pc, "ie", f"{expected(app, bia):.6g}", name="Bia Lima")
    assert r.status_code == 200 and r.json()["feedback"]["correct"] is True
    assert [a["answer"] for a in pc.get(f"/api/worksheets/{WS}/answers").json()["answers"]] == [f"{expected(app, bia):.6g}"]
    assert len(app.state.progress.answers_of(ana)) == n_ana
    assert [a["student_name"] for a in app.state.progress.all_answers() if a["student_id"] == bia] == ["Bia Lima"]
    assert "Bom raciocínio" not in page(pc)

    # the worksheet list names the student and has "Sair" too
    home = pc.get("/?lang=pt").text
    assert "Bia Lima" in home and "action='/sair'" in home and "Ana Souza" not in home


def test_logout_from_another_site_is_refused(app):
    c, _ = new_student(app, "Ana Souza")
    r = c.post("/sair", data={"next": "/"}, headers={"Origin": "http://evil.example"}, follow_redirects=False)
    assert r.status_code == 403 and sid(c)
    r = c.post("/sair", data={"next": "//evil.example/x"}, follow_redirects=False)
    assert r.headers["location"] == "/?saiu=1"  # only a page of this site


# -- the personal code ---------------------------------------------------------------------------------------
def test_a_code_on_a_second_computer_brings_back_the_answers_and_values(app):
    home, code = new_student(app, "Ana Souza")
    ana = sid(home)
    right = f"{expected(app, ana):.6g}"
    assert answer(home, "ie", right, name="Ana Souza").json()["feedback"]["correct"] is True
    assert code_on(page(home)) == code

    other = TestClient(app)  # another computer: a new browser, a new draw
    before = page(other)
    assert sid(other) != ana and "Ana Souza" not in before
    typed = code.lower().replace("-", " ")  # case, spaces and dashes do not matter
    r = other.post("/api/student/code", json={"code": typed})
    assert r.status_code == 200 and r.json() == {"name": "Ana Souza", "code": code}
    assert sid(other) == ana  # her identity: her answers, her vary draw, her lab's owner
    again = page(other)
    assert "Ana Souza" in again and code_on(again) == code
    assert all(v in again for v in values_text(app, ana))
    assert [a["answer"] for a in other.get(f"/api/worksheets/{WS}/answers").json()["answers"]] == [right]
    assert answer(other, "ie", right, name="Ana Souza").json()["attempt"] == 2  # the same record

    # the page of its own (the codes' link): a form, back to where the student was going
    third = TestClient(app)
    r = third.post("/entrar", data={"code": code, "next": f"/worksheet/{WS}"}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == f"/worksheet/{WS}" and sid(third) == ana
    r = TestClient(app).post("/entrar", data={"code": "ZZZZ-ZZZZ", "next": "/"})
    assert r.status_code == 403 and "Código não reconhecido" in r.text and "value=\"ZZZZ-ZZZZ\"" in r.text


def test_a_wrong_code_says_nothing_of_who_exists_and_codes_are_rate_limited(tmp_path):
    app = make_app(tmp_path, code_free_failures=3)
    try:
        ana_browser, code = new_student(app, "Ana Souza")
        ana = sid(ana_browser)
        old = code
        app.state.progress.reissue_code(ana)  # a code that was somebody's, and one that never was
        guesser = TestClient(app, client=("10.9.9.9", 5000))
        never = next(c for c in ("ZZZZ-ZZZZ", "YYYY-YYYY") if c != old)
        r1 = guesser.post("/api/student/code", json={"code": old})
        r2 = guesser.post("/api/student/code", json={"code": never})
        assert r1.status_code == r2.status_code == 403 and r1.json() == r2.json()
        assert r1.json()["detail"] == "Código não reconhecido: confira as 8 letras e algarismos e digite de novo."
        assert "Ana" not in r1.text and sid(guesser) is None
        # a malformed code is said so and not counted (it cannot be anybody's)
        for bad in ("ABC", "ABCD-EFG0", "IIII-LLLL"):
            r = guesser.post("/api/student/code", json={"code": bad})
            assert r.status_code == 422 and "8 letras" in r.json()["detail"][0]["msg"]  # FastAPI's 422 shape
        assert guesser.post("/api/student/code", json={"code": "WWWW-WWWW"}).status_code == 403  # 3 free ones
        r = guesser.post("/api/student/code", json={"code": "XXXX-XXXX"})  # the 4th wrong one: the wait starts
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1 and "espere" in r.json()["detail"]
        right = app.state.progress.personal_code(ana)
        r = guesser.post("/api/student/code", json={"code": right})  # inside the wait even the right code
        assert r.status_code == 429 and sid(guesser) is None  # is not compared
        # another address is not slowed down by this one
        assert TestClient(app, client=("10.9.9.10", 5000)).post("/api/student/code", json={"code": right}).status_code == 200
        # a right code does not reset the count (a student could otherwise reset it with their own)
        from app.identity import code_backoff

        assert code_backoff(type("R", (), {"app": app})()).retry_after("10.9.9.9") > 0
    finally:
        app.state.progress.close()


def test_a_name_typed_is_no_way_into_a_record(app):
    c, _ = new_student(app, "Ana Souza")
    assert answer(c, "ie", "1", name="Ana Souza").status_code == 200
    other = TestClient(app)
    assert other.post("/api/student", json={"name": "Ana Souza"}).status_code == 200  # another record, one name
    assert sid(other) != sid(c)
    assert other.get(f"/api/worksheets/{WS}/answers").json()["answers"] == []


# -- roster mode -------------------------------------------------------------------------------------------------
CLASS_LIST = ("Nome;Sobrenome;Número de identificação;Endereço de email\r\n"
              "João;Conceição;2024001;joao@escola.br\r\n"
              "Ana;Souza;2024002;ana@escola.br\r\n"
              "Bia;Lima;2024003;bia@escola\r\n"  # no domain: refused, one line naming it
              ";;;\r\n"
              "Caio;Prado;2024004;\r\n")


def upload(client, data: bytes, name: str = "turma.csv", text: str = ""):
    files = {"arquivo": (name, data, "text/csv")}
    return client.post("/instructor/turma/lista", headers=AUTH, files=files, data={"texto": text},
                       follow_redirects=False)


def codes_of(client, lang="pt") -> list[dict]:
    r = client.get(f"/instructor/turma/codigos.csv?lang={lang}", headers=AUTH)
    assert r.status_code == 200 and r.text.startswith("\ufeff") and r.headers["content-type"].startswith("text/csv")
    return list(csv.DictReader(io.StringIO(r.text.lstrip("\ufeff")), delimiter=";" if lang == "pt" else ","))


def test_roster_upload_codes_and_answers_only_after_the_code(tmp_path):
    app = make_app(tmp_path, class_mode="roster")
    try:
        teacher = TestClient(app)
        r = upload(teacher, b"\xef\xbb\xbf" + CLASS_LIST.encode("utf-8"))
        assert r.status_code == 200  # the good rows in; the page lists the bad one
        assert "linha 4: e-mail inválido (bia@escola)" in r.text and "3 aluno(s) novo(s)" in r.text
        rows = {x["nome"]: x for x in codes_of(teacher)}
        assert set(rows) == {"João Conceição", "Ana Souza", "Caio Prado"}
        assert rows["João Conceição"]["matrícula"] == "2024001" and rows["Ana Souza"]["e-mail"] == "ana@escola.br"
        assert rows["Ana Souza"]["link"].endswith("/entrar#" + rows["Ana Souza"]["código"])
        codes = {n: x["código"] for n, x in rows.items()}
        assert len(set(codes.values())) == 3 and all(re.fullmatch(r"\w{4}-\w{4}", c) for c in codes.values())
        page_ = teacher.get("/instructor/turma", headers=AUTH).text
        assert all(c in page_ for c in codes.values()) and "2024001" in page_

        # the same list again, from Excel for Windows (Latin-1, ','), a name fixed: no new record, codes kept
        latin = ("nome,matrícula,e-mail\nJoão da Conceição,2024001,joao@escola.br\nAna Souza,2024002,ana@escola.br\n"
                 "Bia Lima,2024003,bia@escola.br\n").encode("latin-1")
        r = upload(teacher, latin, "turma-latin1.csv")
        assert r.status_code == 303, r.text[:500]
        again = {x["matrícula"]: x for x in codes_of(teacher)}
        assert again["2024001"]["nome"] == "João da Conceição" and again["2024001"]["código"] == codes["João Conceição"]
        assert again["2024002"]["código"] == codes["Ana Souza"] and "2024003" in again and len(again) == 4
        assert "1 aluno(s) novo(s), 1 atualizado(s), 1 sem mudança; 1 da lista anterior" in \
            teacher.get(r.headers["location"], headers=AUTH).text

        # a student: no name of their own, nothing answered before the code
        s = TestClient(app)
        first = page(s)
        assert "Digite o seu código pessoal" in first and "id='name-form'" not in first
        assert "Massa da esfera" not in first  # no values before the student is someone
        assert s.post("/api/student", json={"name": "Ana Souza"}).status_code == 403
        r = answer(s, "ie", "1", name="Ana Souza")
        assert r.status_code == 403 and r.json()["detail"] == "Digite o seu código pessoal acima antes de responder."
        assert app.state.progress.all_answers() == []
        assert s.post("/api/student/code", json={"code": codes["Ana Souza"]}).status_code == 200
        mine = page(s)
        assert "Ana Souza" in mine and code_on(mine) == codes["Ana Souza"] and "Massa da esfera" in mine
        r = answer(s, "ie", "1", name="Alguém")  # the class list's name, whatever the page sends
        assert r.status_code == 200
        assert [a["student_name"] for a in app.state.progress.all_answers()] == ["Ana Souza"]

        # the grades CSV: matrícula, e-mail and the student's total; the totals CSV: one row per student
        g = list(csv.DictReader(io.StringIO(teacher.get("/api/instructor/grades.csv", headers=AUTH).text.lstrip("\ufeff"))))
        assert g[0]["matricula"] == "2024002" and g[0]["email"] == "ana@escola.br"
        assert g[0]["student_total"] == "0" and g[0]["worksheet_max"] == "4"
        t = teacher.get("/api/instructor/totals.csv?lang=pt", headers=AUTH)
        tot = {x["student_name"]: x for x in csv.DictReader(io.StringIO(t.text.lstrip("\ufeff")), delimiter=";")}
        assert set(tot) == {"João da Conceição", "Ana Souza", "Caio Prado", "Bia Lima"}
        assert tot["Ana Souza"]["matricula"] == "2024002" and tot["Ana Souza"][WS] == "0"
        assert tot["Caio Prado"][WS] == "" and tot["Caio Prado"]["total"] == "0" and tot["Ana Souza"]["total_max"] == "4"
    finally:
        app.state.progress.close()


def test_the_class_list_reads_commas_tabs_and_names_only_and_keeps_a_pasted_list_on_error(app):
    from app.identity import parse_class_list

    rows, problems = parse_class_list("Ana Souza\nBia Lima\n\n")
    assert [r["name"] for r in rows] == ["Ana Souza", "Bia Lima"] and problems == []
    rows, problems = parse_class_list("Ana Souza\t2024002\tana@escola.br\nBia\t2,02E+09\t\n")  # pasted from a sheet
    assert rows[0]["matricula"] == "2024002" and "notação científica" in problems[0]
    rows, problems = parse_class_list("nome;matrícula\nAna;1\nBia;1\n".encode("utf-16"))
    assert [r["name"] for r in rows] == ["Ana"] and "linha 3: a matrícula 1 já está na linha 2" in problems[0]
    teacher = TestClient(app)
    pasted = "nome;matrícula;e-mail\nAna;1;não-é-email\n"
    r = teacher.post("/instructor/turma/lista", headers=AUTH, data={"texto": pasted})
    assert r.status_code == 422 and "e-mail inválido" in r.text and "Ana;1;não-é-email" in r.text
    assert TestClient(app).post("/instructor/turma/lista", data={"texto": "Ana"}).status_code == 401


def test_reissue_the_old_code_stops_working(tmp_path):
    app = make_app(tmp_path, class_mode="roster")
    try:
        teacher = TestClient(app)
        upload(teacher, "nome;matrícula;e-mail\nAna Souza;2024002;ana@escola.br\n".encode())
        old = codes_of(teacher)[0]["código"]
        pid = codes_of(teacher)[0]["aluno_id"]
        r = teacher.post("/instructor/turma/reemitir", headers=AUTH, data={"student": pid}, follow_redirects=False)
        assert r.status_code == 303
        new = codes_of(teacher)[0]["código"]
        assert new != old and new in teacher.get(r.headers["location"], headers=AUTH).text
        s = TestClient(app)
        assert s.post("/api/student/code", json={"code": old}).status_code == 403
        assert s.post("/api/student/code", json={"code": new}).status_code == 200
        assert code_on(page(s)) == new
        assert TestClient(app).post("/instructor/turma/reemitir", data={"student": pid}).status_code == 401
    finally:
        app.state.progress.close()


def test_merge_two_records_of_one_person_keeps_the_answers_and_the_better_attempt(tmp_path):
    app = make_app(tmp_path)  # open mode: Ana started once anonymously, and is on the class list too
    try:
        teacher = TestClient(app)
        upload(teacher, "nome;matrícula;e-mail\nAna Souza;2024002;ana@escola.br\n".encode())
        kept_code = codes_of(teacher)[0]["código"]
        lost, lost_code = new_student(app, "Ana Souza")  # a second computer, without the code
        gone = sid(lost)
        assert answer(lost, "ie", f"{expected(app, gone):.6g}", name="Ana Souza").json()["feedback"]["correct"]
        assert answer(lost, "explique", "Texto do outro computador.", name="Ana Souza").status_code == 200
        grade(app, gone, 2.0, "Bom.")
        s = TestClient(app)
        assert s.post("/api/student/code", json={"code": kept_code}).status_code == 200
        keep = sid(s)
        assert answer(s, "ie", "1", name="Ana Souza").json()["feedback"]["correct"] is False
        assert answer(s, "explique", "Texto depois.", name="Ana Souza").status_code == 200
        grade(app, keep, 1.0, "Incompleto.")
        turma = teacher.get("/instructor/turma", headers=AUTH).text
        assert "Parecem a mesma pessoa" in turma  # the two records side by side
        assert "unir? / merge?" in teacher.get("/instructor", headers=AUTH).text

        from app.security import public_id

        form = {"gone": public_id(gone), "keep": public_id(keep)}
        r = teacher.post("/instructor/turma/unir", headers=AUTH, data=form)
        assert r.status_code == 200 and "Confirmar a união" in r.text and kept_code in r.text
        assert app.state.progress.merged_into(gone) is None  # asked first, nothing done
        r = teacher.post("/instructor/turma/unir", headers=AUTH, data={**form, "confirm": "1"}, follow_redirects=False)
        assert r.status_code == 303
        assert "2 resposta(s) agora são de Ana Souza" in teacher.get(r.headers["location"], headers=AUTH).text
        g = {(x["question"]): x for x in app.state.progress.grades()}
        assert {x["student_id"] for x in app.state.progress.grades()} == {keep}
        assert g["ie"]["correct"] is True and g["ie"]["attempts"] == 2 and g["ie"]["points"] == 1.0  # the better one
        assert g["explique"]["points"] == 2.0 and g["explique"]["comment"] == "Bom."  # the better hand grade
        assert sorted(a["attempt"] for a in app.state.progress.answers_of(keep) if a["question"] == "ie") == [1, 2]
        # the merged-away code stops working; its browser is moved to the kept record at its next page
        assert TestClient(app).post("/api/student/code", json={"code": lost_code}).status_code == 403
        moved = page(lost)
        assert sid(lost) == keep and code_on(moved) == kept_code and "Texto depois." in moved
        rows = list(csv.DictReader(io.StringIO(teacher.get("/api/instructor/grades.csv", headers=AUTH).text.lstrip("\ufeff"))))
        assert {r["matricula"] for r in rows} == {"2024002"} and {r["student_total"] for r in rows} == {"3"}
        assert len(codes_of(teacher)) == 1
    finally:
        app.state.progress.close()


# -- shared computers' idle time ------------------------------------------------------------------------------
def test_a_shared_computer_forgets_an_idle_student(tmp_path, monkeypatch):
    app = make_app(tmp_path, shared_idle_minutes=2)
    try:
        pc = TestClient(app, client=("10.1.2.30", 5000))
        first = page(pc)
        assert 'data-idle="120"' in first and 'data-ping="40"' in first
        assert pc.post("/api/student", json={"name": "Ana Souza"}).status_code == 200
        ana = sid(pc)
        assert answer(pc, "ie", "1", name="Ana Souza").status_code == 200
        assert pc.post("/api/student/alive").status_code == 204
        import app.security as sec

        real = time.time
        monkeypatch.setattr(sec.time, "time", lambda: real() + 200)  # 200 s later: past 120 s (+40 s of slack)
        assert pc.post("/api/student/alive").status_code == 401
        r = answer(pc, "ie", "2", name="Ana Souza")
        assert r.status_code == 401 and "inatividade" in r.json()["detail"]
        assert len(app.state.progress.answers_of(ana)) == 1  # nothing stored for anybody
        later = page(pc)
        assert "sem atividade (computador compartilhado)" in later and "Ana Souza" not in later
        assert sid(pc) != ana
        # a computer outside MAGLEV_SHARED_ADDRESSES keeps its student
        app.state.settings.shared_addresses = "10.1.2.0/24"
        home = TestClient(app, client=("192.168.0.5", 5000))
        assert 'data-idle' not in page(home) and 'data-idle="120"' in page(pc)
    finally:
        app.state.progress.close()


# -- the class mode --------------------------------------------------------------------------------------------
def test_an_unknown_class_mode_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    from app.identity import ClassModeError

    with pytest.raises(ClassModeError, match="use open, roster ou lti"):
        make_app(tmp_path, class_mode="rooster")
    from app.server import serve

    monkeypatch.setenv("MAGLEV_CLASS_MODE", "moodle")
    monkeypatch.setenv("MAGLEV_DATABASE_URL", f"sqlite:///{tmp_path / 'x.db'}")
    with pytest.raises(SystemExit) as exc:
        serve(port=0)
    assert str(exc.value).startswith("maglev-lab serve: MAGLEV_CLASS_MODE='moodle'") and "\n" not in str(exc.value)


# -- PostgreSQL: the same tables and statements ---------------------------------------------------------------
@pytest.mark.services  # a PostgreSQL cluster of its own
def test_codes_class_list_and_merge_on_postgresql(tmp_path):
    from tests.pgcluster import pg_cluster

    with pg_cluster() as pg:
        app = make_app(tmp_path, database_url=pg.url, class_mode="roster")
        try:
            teacher = TestClient(app)
            assert upload(teacher, "nome;matrícula\nAna Souza;1\nAna S.;2\n".encode()).status_code == 303
            rows = {r["nome"]: r for r in codes_of(teacher)}
            a, b = TestClient(app), TestClient(app)
            assert a.post("/api/student/code", json={"code": rows["Ana Souza"]["código"]}).status_code == 200
            assert b.post("/api/student/code", json={"code": rows["Ana S."]["código"]}).status_code == 200
            assert answer(a, "ie", "1").status_code == 200 and answer(b, "ie", "2").status_code == 200
            r = teacher.post("/instructor/turma/unir", headers=AUTH, follow_redirects=False,
                             data={"gone": rows["Ana S."]["aluno_id"], "keep": rows["Ana Souza"]["aluno_id"], "confirm": "1"})
            assert r.status_code == 303
            assert [x["matrícula"] for x in codes_of(teacher)] == ["1"]
            assert sorted(x["attempt"] for x in app.state.progress.answers_of(sid(a))) == [1, 2]
            old = rows["Ana Souza"]["código"]
            app.state.progress.reissue_code(sid(a))
            assert TestClient(app).post("/api/student/code", json={"code": old}).status_code == 403
        finally:
            app.state.progress.close()


def test_roster_answers_are_queued_not_refused_while_the_database_is_away(tmp_path):
    """A listed student who answered once keeps answering through an outage: queued, then stored as theirs."""
    from tests.test_app_durability import Outage

    app = make_app(tmp_path, class_mode="roster")
    try:
        with TestClient(app) as teacher:  # the lifespan: the spool's retry thread
            upload(teacher, "nome;matrícula\nAna Souza;2024002\n".encode())
            s = TestClient(app)
            assert s.post("/api/student/code", json={"code": codes_of(teacher)[0]["código"]}).status_code == 200
            assert answer(s, "ie", "1").json()["stored"] == "saved"
            with Outage(app.state.progress.engine):
                r = answer(s, "ie", "2")
                assert r.status_code == 200 and r.json()["stored"] == "queued"
                assert s.post("/api/student/code", json={"code": "ZZZZ-ZZZZ"}).status_code == 503  # one line
            deadline = time.monotonic() + 20
            while app.state.progress.queued and time.monotonic() < deadline:
                time.sleep(0.2)
            assert [(a["answer"], a["student_name"]) for a in app.state.progress.all_answers()
                    if a["student_id"] == sid(s)] == [("1", "Ana Souza"), ("2", "Ana Souza")]
    finally:
        app.state.progress.close()
