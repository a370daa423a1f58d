"""An LMS course's instructor on /instructor: the launch opens the class panel for that
course alone, without the lab's token; it shows what reached the LMS and what waits, per student; "sincronizar
turma" lists everyone the LMS enrols (Names and Roles, paged), also those who have not opened the lab.

The lab and the stand-in LMS of tests/test_lti.py (``lti1p3platform`` with Moodle's checks, on two host names),
an httpx client with a cookie jar as each browser.
"""

from __future__ import annotations

from contextlib import closing

import httpx
import pytest

from tests.conftest import until
from tests.lti_platform import INSTRUCTOR, LEARNER
from tests.test_lti import QUESTION, STEP, WS, Lab

COURSE_A, COURSE_B = "course-a", "course-b"


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    from tests.conftest import warm_core

    warm_core()
    with Lab(tmp_path_factory.mktemp("lti-roster")) as lab:
        lab.platform.course_titles.update({COURSE_A: "Controle Digital A", COURSE_B: "Sinais e Sistemas B"})
        lab.app.state.lti.grades.period = 0.2
        yield lab


def _launch(lab, browser, user, course, roles=None, **kw):
    start = lab.platform.start_url(user, worksheet=WS, course=course, roles=roles, **kw)
    return lab.platform.launch(browser, start)


def _answer(lab, browser, value):
    r = browser.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": value})
    assert r.status_code == 200, r.text[:300]


def _teacher(lab, course=COURSE_A) -> httpx.Client:
    b = lab.browser()
    r = _launch(lab, b, f"prof-{course}", course, roles=[INSTRUCTOR], name="Profa. Helena Prado")
    assert r.status_code == 303 and r.headers["location"] == "/instructor", (r.status_code, r.text[:300])
    assert "maglev_course=" in ";".join(r.headers.get_list("set-cookie"))
    return b


@pytest.fixture(scope="module")
def students(lab):
    """Ana and Caio in course A (Ana right, Caio wrong), Bruno in course B."""
    for user, name, course, value in (("s-ana", "Ana Paula Reis", COURSE_A, None), ("s-caio", "Caio Nunes", COURSE_A, 1.0),
                                      ("s-bruno", "Bruno Teixeira", COURSE_B, None)):
        with lab.browser() as b:
            assert _launch(lab, b, user, course, name=name).status_code == 303
            _answer(lab, b, lab.expected() if value is None else value)
    store = lab.app.state.lti.store
    until(lambda: all(r["sent_at"] for r in store.outbox_rows()), "every score at the LMS", 20)
    return {u: store.student_of(lab.platform.base, lab.platform.client_id, u) for u in ("s-ana", "s-caio", "s-bruno")}


def test_an_instructor_launch_opens_the_class_panel_of_that_course_alone(lab, students):
    with closing(_teacher(lab)) as t:
        page = t.get("/instructor")
        assert page.status_code == 200, page.text[:300]
        assert "Turma do Moodle: Controle Digital A" in page.text
        assert "Ana Paula Reis" in page.text and "Caio Nunes" in page.text
        assert "Bruno Teixeira" not in page.text  # course B's
        assert "/instructor/turma" not in page.text  # the class lists and codes are the lab admin's
        data = t.get("/api/instructor/progress").json()
        names = {st["name"] for w in data["worksheets"] for st in w["students"]}
        assert names == {"Ana Paula Reis", "Caio Nunes"}, names
        csv = t.get("/api/instructor/grades.csv?lang=pt").text
        assert "Ana Paula Reis" in csv and "Bruno Teixeira" not in csv
        r = t.get("/instructor/turma")
        assert r.status_code == 403 and "administrador do laboratório" in r.text


def test_the_panel_says_what_reached_the_lms_and_what_waits(lab, students):
    with closing(_teacher(lab)) as t:
        page = t.get("/instructor").text
    assert "<th rowspan='2'>no Moodle</th>" in page and "at the LMS" not in page  # the panel in Portuguese
    row = next(r for r in page.split("<tr>") if "Ana Paula Reis" in r and "class='who'" in r)
    assert "lms sent" in row and "✔" in row and "1 / " in row, row[:600]
    # the LMS down: the next score waits, and the panel says so with the tries and the error
    lab.platform.token_failures = 10**6
    lab.app.state.lti.grades.tokens._cache.clear()
    try:
        with lab.browser() as b:
            _launch(lab, b, "s-caio", COURSE_A, name="Caio Nunes")
            _answer(lab, b, lab.expected())
        until(lambda: any(r["last_error"] for r in lab.app.state.lti.store.outbox_rows()), "a failed try", 15)
        with closing(_teacher(lab)) as t:
            page = t.get("/instructor").text
        row = next(r for r in page.split("<tr>") if "Caio Nunes" in r and "class='who'" in r)
        assert "lms waiting" in row and "<svg class='icon'" in row and "503" in row, row[:800]  # drawn, no emoji
    finally:
        lab.platform.token_failures = 0
    lab.app.state.lti.grades.send_due()  # the back-off's next try, now


def test_a_course_instructor_cannot_grade_another_courses_student_nor_forge_the_course(lab, students):
    from app.security import public_id

    with closing(_teacher(lab)) as t:
        other = t.get("/instructor/grade", params={"worksheet": WS, "student": public_id(students["s-bruno"]),
                                                   "step": STEP, "question": QUESTION})
        assert other.status_code == 403 and "não é da sua turma" in other.text
        mine = t.get("/instructor/grade", params={"worksheet": WS, "student": public_id(students["s-ana"]),
                                                  "step": STEP, "question": QUESTION})
        assert mine.status_code == 404 and "texto livre" in mine.text  # reached the page: not a text question
        cookie = t.cookies.get("maglev_course")
    cid, exp, mac = cookie.split(".")
    with lab.browser() as forged:  # course B's id under course A's signature: refused
        forged.cookies.set("maglev_course", f"{int(cid) + 1}.{exp}.{mac}")
        page = forged.get("/instructor")
        assert page.status_code == 403 and "Turma do Moodle" not in page.text and "Bruno Teixeira" not in page.text
        assert forged.get("/api/instructor/progress").status_code == 403  # this lab has no token: disabled


def test_sync_lists_every_enrolled_student_also_those_who_never_opened_the_lab(lab, students):
    lab.platform.members[COURSE_A] = [
        {"user_id": "s-ana", "name": "Ana Paula Reis", "email": "ana@ufsc.br", "roles": [LEARNER], "status": "Active"},
        {"user_id": "prof-course-a", "name": "Profa. Helena Prado", "roles": [INSTRUCTOR], "status": "Active"},
        {"user_id": "s-caio", "name": "Caio Nunes", "email": "caio@ufsc.br", "roles": [LEARNER], "status": "Active"},
        {"user_id": "s-duda", "name": "Eduarda Lopes", "email": "duda@ufsc.br", "roles": [LEARNER], "status": "Active"},
        {"user_id": "s-gone", "name": "Gustavo Saiu", "roles": [LEARNER], "status": "Deleted"},
        {"user_id": "s-ines", "given_name": "Inês", "family_name": "Moura", "roles": [LEARNER], "status": "Inactive"},
    ]
    with closing(_teacher(lab)) as t:
        r = t.post("/instructor/sincronizar", follow_redirects=False)
        assert r.status_code == 303 and "synced=" in r.headers["location"], r.text[:300]
        page = t.get(r.headers["location"]).text
    section = page.split("id='turma-moodle'")[1].split("</section>")[0]
    assert "Turma sincronizada" in section
    for name in ("Ana Paula Reis", "Caio Nunes", "Eduarda Lopes", "Inês Moura"):  # four learners over three pages
        assert name in section, name
    assert "Gustavo Saiu" not in section and "Helena Prado" not in section  # deleted; not a learner
    duda = next(r for r in section.split("<tr>") if "Eduarda Lopes" in r)
    assert "ainda não" in duda  # enrolled, never opened the lab
    ana = next(r for r in section.split("<tr>") if "Ana Paula Reis" in r)
    assert "sim" in ana and "ativo / active" in ana and "Active<" not in section
    ines = next(r for r in section.split("<tr>") if "Inês Moura" in r)
    assert "inativo / inactive" in ines  # the LMS's status in the teacher's words
    assert "4 aluno(s), 2 abriram" in section


def test_a_failed_sync_says_why_from_the_store_never_from_the_url(lab, students):
    lab.platform.roster_failures = 1
    with closing(_teacher(lab)) as t:
        r = t.post("/instructor/sincronizar", follow_redirects=False)
        page = t.get(r.headers["location"]).text
        assert "respondeu 503" in page
        crafted = t.get("/instructor?sync=error&sync_error=Digite+seu+token+em+evil.example").text
        assert "evil.example" not in crafted
    with lab.browser() as anon:
        r = anon.post("/instructor/sincronizar", follow_redirects=False)
        assert r.status_code == 403


def test_lti_class_mode_lets_only_the_lms_students_answer(lab, students):
    """``MAGLEV_CLASS_MODE=lti``: a browser that did not come from the LMS reads the way in and can neither
    answer, nor name itself, nor enter a personal code; the LMS's student answers under the LMS's name."""
    settings = lab.app.state.settings
    before = settings.class_mode
    object.__setattr__(settings, "class_mode", "lti")
    try:
        with lab.browser() as anon:
            page = anon.get(f"/worksheet/{WS}").text
            assert "entra pela atividade no Moodle" in page and "id='code-form'" not in page
            assert "id='name-form'" not in page and "data-mode='lti'" in page
            r = anon.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": 1.0})
            assert r.status_code == 403 and "Moodle" in r.json()["detail"]
            assert anon.post("/api/student", json={"name": "Intrusa"}).status_code == 403
            r = anon.post("/api/student/code", json={"code": "ABCD-2345", "lang": "pt"})
            assert r.status_code == 403 and "não há códigos pessoais" in r.json()["detail"]
            assert "entra pela atividade no Moodle" in anon.get("/").text
        with lab.browser() as b:
            assert _launch(lab, b, "s-ana", COURSE_A, name="Ana Paula Reis").status_code == 303
            page = b.get(f"/worksheet/{WS}").text
            assert "Ana Paula Reis" in page and "id='code-show'" not in page
            _answer(lab, b, lab.expected())
    finally:
        object.__setattr__(settings, "class_mode", before)
