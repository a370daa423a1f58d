"""A measured answer is checked on the student's own live session, as its Measurements panel shows it:
the value follows the student's settings, and a session not at the step's settings is told which one
differs instead of being marked wrong."""

from __future__ import annotations

import re

import httpx

from app.routes.worksheets import step_settings
from tests.conftest import LiveServer
from tests.test_labs import LABS

WS, STEP, Q = "pabst-5-malha-interna", "discretizacoes", "pei"


def _own_session(srv, client) -> str:
    """A session id issued for this client's browser (its cookie), as the lab page issues one."""
    from app.security import BROWSER_COOKIE, new_session_id

    client.get(f"{srv.base}/worksheet/{WS}")  # the browser's (student's) cookie
    return new_session_id(client.cookies.get(BROWSER_COOKIE))


def _answer(srv, sid, value, client):
    r = client.post(f"{srv.base}/api/worksheets/{WS}/answers",
                    json={"step": STEP, "question": Q, "answer": value, "name": "Ana Souza", "session": sid, "lang": "pt"})
    assert r.status_code == 200, r.text
    return r.json()


def test_measure_answer_follows_the_students_session(tmp_path):
    with LiveServer(labs=LABS, database_url=f"sqlite:///{tmp_path / 'p.db'}") as srv, httpx.Client(timeout=60) as c:
        labs = srv.labs
        sid = _own_session(srv, c)
        ses = labs.get_or_create(sid, "pabst-inner", "pt",
                                 overrides=step_settings(srv.settings, f"{WS}.{STEP}", "pabst-inner"))
        ws = srv.app.state  # noqa: F841 - the app is up; its worksheets load on first use

        def run():
            with ses.lock:
                ses.running = False  # the frame loop leaves it alone; the test steps it
                ses.reset()
                ses._advance(0.12)
            return ses.measure("P_ei", (0.0, 0.1))

        v1 = run()
        shown = f"{v1:.4g}".replace(".", ",")  # as the panel writes it
        fb = _answer(srv, sid, shown, c)["feedback"]
        assert fb["correct"], fb
        wrong = _answer(srv, sid, f"{v1 * 1.6:.4g}", c)["feedback"]
        assert not wrong["correct"]

        # another setting the step leaves open: the student's own value changes, and is checked as such
        assert ses.apply({"inner.anti_aliasing": False}) == []
        v2 = run()
        assert abs(v2 - v1) > 0.1 * abs(v1), (v1, v2)
        assert not _answer(srv, sid, shown, c)["feedback"]["correct"]  # the old reading no longer holds
        assert _answer(srv, sid, f"{v2:.4g}".replace(".", ","), c)["feedback"]["correct"]

        # a setting the step asks for, changed: not marked wrong, told what differs
        assert ses.apply({"sampling.f0": 1000.0}) == []
        out = _answer(srv, sid, shown, c)
        fb = out["feedback"]
        assert out["stored"] == "not_checked" and fb["valid"] is False and not fb["correct"]
        assert "Taxa de amostragem f0 está em 1000 Hz; esta etapa pede 2000 Hz" in fb["message"], fb

        # another browser's session is not measured for this student
        from app.security import new_session_id

        other = new_session_id("someone-else")
        labs.get_or_create(other, "pabst-inner", "pt", overrides=step_settings(srv.settings, f"{WS}.{STEP}", "pabst-inner"))
        fb = _answer(srv, other, shown, c)["feedback"]
        assert fb["valid"] is False and not fb["correct"], fb

        # a window the record no longer holds: said so, with what to do
        assert ses.apply({"sampling.f0": 2000.0}) == []
        with ses.lock:
            ses.head.clear()
            ses._advance(11.0)  # past the 10 s ring, with the first seconds dropped
        fb = _answer(srv, sid, shown, c)["feedback"]
        assert fb["valid"] is False and "Reiniciar" in fb["message"], fb
        assert not re.search(r"\d", fb["message"].split("(")[0])  # no number but the window's own


def test_a_concealed_step_hides_the_design_until_its_questions_are_answered(tmp_path):
    """pabst-5's first step asks for G_vi's gain and pole, which the design panel would show."""
    with LiveServer(labs=LABS, database_url=f"sqlite:///{tmp_path / 'p.db'}") as srv, httpx.Client(timeout=60) as c:
        sid = _own_session(srv, c)
        got = step_settings(srv.settings, f"{WS}.planta", "pabst-inner")
        assert got["__conceal__"] is True
        ses = srv.labs.get_or_create(sid, "pabst-inner", "pt", overrides=got)
        assert ses.conceal_design
        from app.routes.worksheets import library

        ws = library(srv.settings).get(WS)
        hidden = [q.id for q in ws.step("planta").questions if q.lab == "conceal"]
        assert hidden[:2] == ["gvi", "polo"], hidden
        for i, q in enumerate(hidden):
            r = c.post(f"{srv.base}/api/worksheets/{WS}/answers",
                       json={"step": "planta", "question": q, "answer": f"{ws.expected('planta', q):.6g}",
                             "name": "Ana Souza", "session": sid, "lang": "pt"})
            assert r.json()["feedback"]["correct"], r.text
            assert ses.conceal_design is (i < len(hidden) - 1)  # shown once all of them are answered


def test_a_window_that_ran_before_the_last_change_is_not_checked_and_not_a_try(tmp_path):
    """The window (t = 0-0,1 s) had run with a setting the student changed afterwards (to the
    step's); the session now matched the step, so the answer was checked on a record of other settings, marked
    "muito alto" and counted. Now it is not checked, says so, and is not a try; after Reiniciar it is."""
    with LiveServer(labs=LABS, database_url=f"sqlite:///{tmp_path / 'p.db'}") as srv, httpx.Client(timeout=60) as c:
        sid = _own_session(srv, c)
        ses = srv.labs.get_or_create(sid, "pabst-inner", "pt",
                                     overrides=step_settings(srv.settings, f"{WS}.{STEP}", "pabst-inner"))
        with ses.lock:
            ses.running = False
        assert ses.apply({"sampling.f0": 1000.0}) == []
        with ses.lock:
            ses.reset()
            ses._advance(0.12)  # the window runs at 1000 Hz
        assert ses.apply({"sampling.f0": 2000.0}) == []  # now the step's: the session matches it
        with ses.lock:
            ses._advance(0.05)
        out = _answer(srv, sid, "1", c)
        assert out["stored"] == "not_checked" and out["attempt"] is None, out
        assert "antes da sua última mudança de ajuste" in out["feedback"]["message"]
        assert "não contou como tentativa" in out["feedback"]["message"]
        assert srv.app.state.progress.all_answers() == []
        with ses.lock:  # Reiniciar, and the window runs with the step's settings
            ses.reset()
            ses._advance(0.12)
            v = ses.measure("P_ei", (0.0, 0.1))
        out = _answer(srv, sid, f"{v:.4g}", c)
        assert out["feedback"]["correct"] and out["attempt"] == 1, out


def test_a_paused_step_opens_its_lab_at_t_0_until_the_student_presses_run(tmp_path):
    """pabst-1's first step says "calcule primeiro", and its lab ran by itself to "encostada na
    bobina" before the prediction. A step with ``paused = true`` opens its session paused at t = 0."""
    import time as _t

    with LiveServer(labs=LABS, database_url=f"sqlite:///{tmp_path / 'p.db'}") as srv, httpx.Client(timeout=60) as c:
        sid = _own_session(srv, c)
        got = step_settings(srv.settings, "pabst-1-malha-aberta.equilibrio", "pabst-open-loop")
        ses = srv.labs.get_or_create(sid, "pabst-open-loop", "pt", overrides=got)
        _t.sleep(1.0)
        assert not ses.running and ses.sim.time == 0.0
        other = step_settings(srv.settings, "pabst-1-malha-aberta.modelo-e-fonte", "pabst-open-loop") or {}
        assert other.get("__paused__") is False
