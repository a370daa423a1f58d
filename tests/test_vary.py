"""Per-student variations and answers from the student's own setting, through the HTTP API.

A worksheet's ``vary`` gives each student a fixed draw (by the student's signed id and the worksheet);
the lab opens with it, every expected answer is computed for it, the page shows it to the student and
/instructor and the CSV show it beside the student. A question's ``own`` checks the answer against the
setting the student chose in their own lab session, within the author's range.
"""

from __future__ import annotations

import csv
import io
import json
import math

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from maglev.labs import LabError, load_worksheet
from tests.handgrade_helpers import TOKEN, login

# the fast tier (`make check`) leaves this module out: ~12 s of servers, processes or long runs
pytestmark = pytest.mark.slow

WS = "mini-vary"
AUTH = {"Authorization": f"Bearer {TOKEN}"}

SHEET = """+++
id = "mini-vary"
title.pt = "Cada um com a sua esfera"
title.en = "Each with their own sphere"
source = "Pabst (2018)"
section = "3.1, eq. 60"
preset = "pabst-pid"
{open}
[set]
"reference.kind" = "constant"

[vary]
"plant.mass" = {{ range = [0.0008, 0.0013], digits = 4, name.pt = "Massa da esfera", name.en = "Sphere mass", unit = "g", factor = 1000 }}
"reference.mean" = {{ among = [0.015, 0.02, 0.025] }}
{vary_extra}

[[steps]]
id = "equilibrio"
title.pt = "Corrente de equilíbrio"
title.en = "Equilibrium current"
{step_open}

[[steps.questions]]
id = "ie"
kind = "number"
prompt.pt = 'Calcule a corrente de equilíbrio da sua esfera no seu ponto de equilíbrio (eq. 60).'
prompt.en = 'Compute the equilibrium current of your sphere at your equilibrium point (eq. 60).'
unit = "A"
tolerance = 0.005
answer = {{ compute = "equilibrium_current", args = {{ x_e = "@reference.mean" }} }}

[[steps.questions]]
id = "explique"
kind = "text"
prompt.pt = "Explique por que a sua corrente difere da do colega."
prompt.en = "Explain why your current differs from your classmate's."

[[steps.questions]]
id = "q0"
kind = "number"
prompt.pt = 'Com a sua taxa de amostragem, quanto vale o q0 da malha interna (Discretização 2)?'
prompt.en = 'With your sampling rate, what is the inner loop q0 (Discretization 2)?'
unit = "V/A"
tolerance = 0.005
own = {{ "sampling.f0" = [1000, 8000] }}
answer = {{ compute = "pid_coefficient", args = {{ form = 2, coefficient = "q0" }} }}
+++

::: intro pt
Valores seus.
::: intro en
Values of your own.
::: equilibrio pt
Texto.
::: equilibrio en
Text.
"""


def _sheet(folder, open_='', vary_extra='', step_open='open = ["sampling.f0"]'):
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / f"{WS}.md"
    p.write_text(SHEET.format(open=open_, vary_extra=vary_extra, step_open=step_open), encoding="utf-8")
    return p


def _app(tmp_path):
    _sheet(tmp_path / "labs")
    return create_app(Settings(database_url=f"sqlite:///{tmp_path / 'progress.db'}", instructor_token=TOKEN,
                               labs=tmp_path / "labs"), live_lab=False)


def _ie(mass: float, x_e: float) -> float:
    """Eq. 60 by hand, independent of maglev: i_e = x_e sqrt((m g - f_e) / k), Table 1's k, D, rho, g."""
    g, k, D, rho = 9.81, 1.5236e-6, 6.340e-3, 1.2928
    f_e = rho * g * math.pi * D ** 3 / 6
    return x_e * math.sqrt((mass * g - f_e) / k)


def _student_values(client) -> dict:
    """The values the student's page shows, read back as numbers (pt-BR: decimal comma)."""
    page = client.get(f"/worksheet/{WS}?lang=pt").text
    box = page.split("id='my-values'")[1].split("</div>")[0]
    assert "Os seus valores" in box
    items = [li.split("</li>")[0] for li in box.split("<li>")[1:]]
    mass = next(i for i in items if i.startswith("Massa da esfera: "))
    xe = next(i for i in items if i.startswith("Valor médio: "))
    return {"mass": float(mass.split(": ")[1].removesuffix(" g").replace(",", ".")) / 1000,
            "x_e": float(xe.split(": ")[1].removesuffix(" mm").replace(",", ".")) / 1000}


class _OneSession:
    """The lab workers as a route sees them, holding one student's session ``sid`` at ``f0`` [Hz]."""

    def __init__(self, f0: float, sid: str):
        self.f0, self.sid = f0, sid

    def session_state(self, s):
        return {"overrides": {"sampling.f0": self.f0}} if s == self.sid else None


def _post(client, q, value, name, **kw):
    return client.post(f"/api/worksheets/{WS}/answers", json={"step": "equilibrio", "question": q, "answer": value,
                                                              "name": name, **kw})


def test_two_students_get_their_own_values_and_each_is_graded_on_their_own(tmp_path):
    app = _app(tmp_path)
    try:
        clients, values = [], []
        for _ in range(12):  # the draw is by a random id: a few students, until one's answer differs from the first's
            c = TestClient(app)
            clients.append(c)
            values.append(_student_values(c))
            if abs(_ie(values[-1]["mass"], values[-1]["x_e"]) / _ie(values[0]["mass"], values[0]["x_e"]) - 1) > 0.03:
                break
        a, b = clients[0], clients[-1]
        va, vb = values[0], values[-1]
        assert va != vb
        assert 0.0008 <= va["mass"] <= 0.0013 and va["x_e"] in (0.015, 0.02, 0.025)
        assert _student_values(a) == va  # a fixed draw: the same on every visit
        ia, ib = _ie(va["mass"], va["x_e"]), _ie(vb["mass"], vb["x_e"])
        assert abs(ia / ib - 1) > 0.01  # different answers, beyond the tolerance
        # each is right with their own value, typed as a student types it, and wrong with the other's
        assert _post(a, "ie", f"{ia:.4f}".replace(".", ","), "Ana").json()["feedback"]["correct"]
        assert not _post(b, "ie", f"{ia:.4f}", "Bruno").json()["feedback"]["correct"]
        assert _post(b, "ie", f"{ib:.4f}", "Bruno").json()["feedback"]["correct"]
        # the record says what the answer was graded on
        rows = {r["student_name"]: r for r in app.state.progress.all_answers()}
        assert json.loads(rows["Ana"]["graded_on"])["values"]["plant.mass"] == pytest.approx(va["mass"])
        # the instructor sees each student's values: the page's column and the CSV's
        login(a)
        page = a.get("/instructor").text
        assert "valores do aluno" in page and "student values" not in page
        grid = page.split("class='class-grid'")[1].split("</table>")[0]
        ana = next(r for r in grid.split("<tr>") if "Ana" in r)
        assert f"Massa da esfera: {va['mass'] * 1000:.4g}".replace(".", ",") in ana
        csv_rows = list(csv.DictReader(io.StringIO(a.get("/api/instructor/grades.csv", headers=AUTH).text.lstrip("\ufeff"))))
        bruno = next(r for r in csv_rows if r["student_name"] == "Bruno")
        assert f"Sphere mass: {vb['mass'] * 1000:.4g} g" in bruno["student_values"]
    finally:
        app.state.progress.close()


def test_the_draw_is_the_same_after_a_restart_and_the_lab_opens_with_it(tmp_path):
    from app.routes.worksheets import step_cookie, step_settings

    p = _sheet(tmp_path / "labs")
    one, two = load_worksheet(p), load_worksheet(p)
    assert one.values_for("student-x") == two.values_for("student-x")  # any replica, any restart
    assert one.values_for("student-x") != one.values_for("student-y") or one.values_for("student-z") != one.values_for("student-x")
    assert one.values_for(None) == {}
    settings = Settings(labs=tmp_path / "labs")
    got = step_settings(settings, step_cookie(WS, "equilibrio"), "pabst-pid", "student-x")
    assert got["plant.mass"] == one.values_for("student-x")["plant.mass"]
    assert got["reference.mean"] == one.values_for("student-x")["reference.mean"]
    assert "plant.mass" not in got["__open__"]  # a varied value is locked in the student's lab


def test_own_setting_checks_against_the_students_own_session_within_the_range(tmp_path):
    from app.live.manager import new_session_id
    from app.security import browser_of

    app = _app(tmp_path)
    try:
        c = TestClient(app)
        c.get(f"/worksheet/{WS}")  # the student's cookie
        r = _post(c, "q0", "600", "Caio")
        assert r.json()["stored"] == "not_checked"
        assert "abra esta etapa no laboratório" in r.json()["feedback"]["message"]
        browser = browser_of(c.cookies)
        sid = new_session_id(browser)

        labs = app.state.labs = _OneSession(500.0, sid)
        r = _post(c, "q0", "600", "Caio", session=sid)
        msg = r.json()["feedback"]["message"]
        assert r.json()["stored"] == "not_checked" and "entre 1000 Hz e 8000 Hz" in msg and "agora: 500 Hz" in msg
        labs.f0 = 4000.0
        ws = load_worksheet(tmp_path / "labs" / f"{WS}.md")
        values = ws.values_for(browser)
        at4k = ws.expected("equilibrio", "q0", {"sampling.f0": 4000.0}, values)
        at2k = ws.expected("equilibrio", "q0", {"sampling.f0": 2000.0}, values)
        assert abs(at4k / at2k - 1) > 0.2  # the choice matters
        assert not _post(c, "q0", f"{at2k:.2f}", "Caio", session=sid).json()["feedback"]["correct"]
        ok = _post(c, "q0", f"{at4k:.2f}", "Caio", session=sid).json()
        assert ok["feedback"]["correct"]
        rec = app.state.progress.all_answers()[-1]
        assert json.loads(rec["graded_on"])["chosen"] == {"sampling.f0": 4000.0}
        # another student's session is not this student's: refused as no lab
        other = new_session_id("another-browser")
        r = _post(c, "q0", f"{at4k:.2f}", "Caio", session=other)
        assert r.status_code == 422 or r.json()["stored"] == "not_checked"
        # the page says which setting to choose, and within what
        page = c.get(f"/worksheet/{WS}?lang=pt").text
        assert "Escolha no laboratório: Taxa de amostragem f0 entre 1000 Hz e 8000 Hz." in page
    finally:
        app.state.progress.close()


@pytest.mark.parametrize("change, expect", [
    (dict(open_='open = ["reference.mean"]'), "'reference.mean' varia por aluno (vary)"),
    (dict(vary_extra='"plant.mas" = { scale = [0.9, 1.1], name.pt = "m", name.en = "m" }'), "você quis dizer 'plant.mass'?"),
    (dict(vary_extra='"plant.R" = { range = [-1.0, 1.0], name.pt = "R", name.en = "R" }'), "um aluno pode receber plant.R = -1.0"),
    (dict(vary_extra='"plant.L1" = { scale = [0.9, 1.1] }'), "o laboratório não tem controle para 'plant.L1'"),
    (dict(vary_extra='"plant.D" = { scale = [1.1, 0.9], name.pt = "D", name.en = "D" }'), "lo < hi"),
    (dict(step_open=''), "own: 'sampling.f0' não está aberto nesta etapa"),
])
def test_labs_check_explains_a_wrong_variation(tmp_path, change, expect):
    p = _sheet(tmp_path, **change)
    with pytest.raises(LabError) as err:
        load_worksheet(p)
    assert expect in str(err.value), str(err.value)
    assert all(line.startswith(f"{p}:") for line in err.value.problems)  # file:line, one per mistake


def test_a_students_own_answer_is_computed_once_in_the_bounded_queue(tmp_path):
    """The attack: a student moves the setting and answers again and again, each time a new configuration
    to compute (a simulation for a ``simulate`` answer). Each new one goes through the compute queue (429
    with Retry-After when it is full), and one already computed is not computed again."""
    from app.compute import Busy
    from app.live.manager import new_session_id
    from app.security import browser_of

    app = _app(tmp_path)
    try:
        c = TestClient(app)
        c.get(f"/worksheet/{WS}")
        sid = new_session_id(browser_of(c.cookies))

        class Queue:  # the compute queue: counts the jobs, full after the first
            jobs: list = []

            def run_blocking(self, fn, *args, **_kw):  # owner, timeout: the queue's own
                self.jobs.append(args)
                if len(self.jobs) > 1:
                    raise Busy(7)
                return fn(*args)
        labs = app.state.labs = _OneSession(4000.0, sid)
        app.state.compute = Queue()
        assert _post(c, "q0", "1", "Duda", session=sid).status_code == 200  # computed: one job
        assert _post(c, "q0", "2", "Duda", session=sid).status_code == 200  # the same f0: no new job
        assert len(Queue.jobs) == 1 and Queue.jobs[0][-2] == {"sampling.f0": 4000.0}
        labs.f0 = 5000.0
        r = _post(c, "q0", "3", "Duda", session=sid)
        assert r.status_code == 429 and r.headers["retry-after"] == "7" and "ocupado" in r.json()["detail"]
        assert len(app.state.progress.all_answers()) == 2  # the refused one is not stored
    finally:
        app.state.progress.close()


def test_a_student_cannot_choose_their_draw_with_a_forged_id(tmp_path):
    """The draw is by the service's signed id: a cookie the client wrote (to get a classmate's values, or a
    draw it likes) is replaced by a new id, and the page shows that id's values, never the forged one's."""
    from app.security import BROWSER_COOKIE

    app = _app(tmp_path)
    try:
        ws = load_worksheet(tmp_path / "labs" / f"{WS}.md")
        for name in ("a-classmate", "x" * 20, "aaaa.bbbb"):
            r = TestClient(app).get(f"/worksheet/{WS}?lang=pt", headers={"Cookie": f"{BROWSER_COOKIE}={name}"})
            issued = r.cookies.get(BROWSER_COOKIE)
            assert issued and issued != name
            box = r.text.split("id='my-values'")[1].split("</div>")[0]
            for line in ws.values_text(ws.values_for(issued), "pt"):
                assert line in box
            forged = ws.values_text(ws.values_for(name), "pt")
            assert ws.values_for(name) == ws.values_for(issued) or not all(line in box for line in forged)
    finally:
        app.state.progress.close()


def test_labs_check_computes_every_answer_at_the_draws_extremes(tmp_path):
    """A draw that breaks an answer for some students is found before any student meets it: a plant mass so
    small that the sphere's weight is below its buoyancy has no equilibrium current (eq. 60)."""
    p = _sheet(tmp_path)
    text = p.read_text(encoding="utf-8").replace('range = [0.0008, 0.0013]', 'range = [0.0000001, 0.0013]')
    p.write_text(text, encoding="utf-8")
    ws = load_worksheet(p)
    found = [x for x in ws.problems if "não pode ser calculada com" in x and "plant.mass = 1e-07" in x]
    assert found and found[0].startswith(f"{p}:"), ws.problems


def test_one_student_sliding_a_setting_is_slowed_down_and_text_answers_need_no_queue(tmp_path):
    """At most OWN_NEW_PER_MINUTE new settings a minute are computed for one student and question (a 429
    with Retry-After beyond): one student cannot hold the queue the class shares. A free-text answer of a
    varied worksheet has nothing to compute: it never waits for the queue."""
    from app.compute import Busy
    from app.live.manager import new_session_id
    from app.routes.worksheets import OWN_NEW_PER_MINUTE
    from app.security import browser_of

    app = _app(tmp_path)
    try:
        c = TestClient(app)
        c.get(f"/worksheet/{WS}")
        sid = new_session_id(browser_of(c.cookies))

        labs = app.state.labs = _OneSession(1000.0, sid)
        for n in range(OWN_NEW_PER_MINUTE):
            labs.f0 = 1000.0 + 500 * n
            assert _post(c, "q0", "1", "Eva", session=sid).status_code == 200
        labs.f0 = 7900.0
        r = _post(c, "q0", "1", "Eva", session=sid)
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1 and "muitas vezes" in r.json()["detail"]
        labs.f0 = 1000.0  # one already computed: no new work, answered at once
        assert _post(c, "q0", "1", "Eva", session=sid).status_code == 200

        class Full:
            def run_blocking(self, fn, *args, **_kw):  # owner, timeout: the queue's own
                raise Busy(5)
        app.state.compute = Full()
        r = _post(c, "explique", "Porque a minha esfera é mais pesada.", "Eva")
        assert r.status_code == 200 and r.json()["feedback"]["pending"]
    finally:
        app.state.progress.close()
