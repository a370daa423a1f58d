"""A real browser (Debian chromium, headless): a student does a worksheet step beside the live lab,
answers one question right and one wrong; the instructor page shows both, also after a restart.

Screenshots go to artifacts/ (worksheet-student.png, worksheet-instructor.png, worksheet-after-restart.png).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import CONNECTED, ARTIFACTS, CHROMIUM, LiveServer, browser_headers, loopback_context

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "pabst-5-malha-interna"
STEP = "discretizacoes"
TOKEN = "browser-test-token"

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]


def _server(db: Path) -> LiveServer:
    # the sessions in a worker process and fewer frames: on 2 cores chromium's software WebGL and the
    # stepping would otherwise starve the test (and the design in the worker, not one more process)
    return LiveServer(max_sessions=8, lab_workers=1, frame_rate=12, plot_rate=6, readout_rate=2,
                      design_process=False, labs=LABS, database_url=f"sqlite:///{db}", instructor_token=TOKEN)


def _context(browser, outside: list[str]):
    return loopback_context(browser, outside, height=950)


def _lab_sid(page) -> str:
    frame = page.locator("#lab").element_handle().content_frame()
    return frame.url.split("?")[0].rstrip("/").rsplit("/", 1)[-1]


def _form(page, q: str):
    return page.locator(f"form.question[data-step='{STEP}'][data-question='{q}']")


def test_student_answers_and_instructor_sees_both_after_restart(browser, tmp_path):
    from app.routes.worksheets import library
    from app.settings import Settings

    ws = library(Settings(labs=LABS)).get(WS)
    right = f"{ws.expected(STEP, 'z-1k'):.5g}".replace(".", ",")  # typed the Brazilian way
    wrong = next(c.id for c in ws.questions[(STEP, "instavel-2k")].q.choices if c.id != ws.expected(STEP, "instavel-2k"))
    ARTIFACTS.mkdir(exist_ok=True)
    db = tmp_path / "progress.db"
    outside: list[str] = []
    ctx = _context(browser, outside)
    with _server(db) as srv:
        page = ctx.new_page()
        page.goto(f"{srv.base}/worksheet/{WS}")
        page.locator("#student-name").fill("Ana Teste")
        page.get_by_role("button", name="Salvar").click()
        page.locator("#name-value", has_text="Ana Teste").wait_for()
        lab = page.frame_locator("#lab")
        lab.get_by_text(CONNECTED).first.wait_for(timeout=30_000)
        lab.get_by_text("Maglev Lab").first.wait_for(timeout=30_000)  # the lab's own panel is built
        page.screenshot(path=str(ARTIFACTS / "worksheet-top.png"))

        # the step: open it in the lab (a new session with the step's settings), tick what to do
        first_sid = _lab_sid(page)
        step = page.locator(f"section.step[data-step='{STEP}']")
        step.scroll_into_view_if_needed()
        step.get_by_role("button", name="Abrir esta etapa no laboratório").click()
        deadline = time.monotonic() + 20
        while _lab_sid(page) in (first_sid, "lab") and time.monotonic() < deadline:
            time.sleep(0.1)
        lab.get_by_text(CONNECTED).first.wait_for(timeout=30_000)
        sid = _lab_sid(page)
        assert sid != first_sid
        state = None
        while time.monotonic() < deadline:
            r = httpx.get(f"{srv.base}/api/sessions/{sid}", headers=browser_headers(page), timeout=5)
            if r.status_code == 200:
                state = r.json()
                break
            time.sleep(0.2)
        assert state is not None and state["preset"] == ws.preset
        assert state["overrides"] == ws.overrides(STEP)  # the lab runs the step's settings
        for box in step.locator(".do input[type=checkbox]").all():
            box.check()
        # Table 2 holds this step's answers: beside the run only once they are answered right
        assert step.locator("table").count() == 0
        assert "quando você acertar" in step.locator("details.repro-box").text_content()

        # one right (a number), one wrong (a choice)
        f = _form(page, "z-1k")
        f.locator("input[type=text]").fill(right)
        f.get_by_role("button", name="Verificar").click()
        f.locator(".feedback.ok", has_text="Correto").wait_for()
        g = _form(page, "instavel-2k")
        g.locator(f"input[type=radio][value='{wrong}']").check()
        g.get_by_role("button", name="Verificar").click()
        g.locator(".feedback.no", has_text="Não é esta a alternativa").wait_for()
        assert page.locator("math").count() > 10
        # equations are laid out as MathML (a fraction has height), not shown as raw LaTeX
        assert page.locator("mfrac").first.bounding_box()["height"] > 15
        assert "\\frac" not in page.locator("article").inner_text()
        f.scroll_into_view_if_needed()
        time.sleep(1.0)  # a few frames of the live view
        page.screenshot(path=str(ARTIFACTS / "worksheet-student.png"))
        lab_box = page.locator("#lab").bounding_box()
        assert lab_box["width"] > 600 and lab_box["height"] > 600 and lab_box["x"] > 600  # beside the text

        # the instructor logs in and sees both answers
        ip = ctx.new_page()
        ip.goto(f"{srv.base}/instructor")
        ip.locator("input[name=token]").fill(TOKEN)
        ip.get_by_role("button", name="Entrar / Log in").click()
        # the class grid: the student's row, a score out of the worksheet's total; times in local time
        grid = ip.locator("table.class-grid tr", has_text="Ana Teste")
        grid.wait_for()
        assert " / " in grid.locator("td.score").inner_text()
        assert "UTC" not in ip.locator("time").first.inner_text()  # the page's script localized it
        ip.get_by_text("todas as respostas").first.click()
        row_ok = ip.locator("tr.ok", has_text=f"{STEP}/z-1k")
        row_no = ip.locator("tr.no", has_text=f"{STEP}/instavel-2k")
        row_ok.wait_for()
        assert "Ana Teste" in row_ok.inner_text() and "Ana Teste" in row_no.inner_text()
        ip.screenshot(path=str(ARTIFACTS / "worksheet-instructor.png"), full_page=True)

    # a restart of the service (a new process state on the same database file)
    with _server(db) as srv2:
        ip.goto(f"{srv2.base}/instructor")  # the cookie holds for the host; same token
        ip.get_by_text("todas as respostas").first.click()
        ip.locator("tr.ok", has_text=f"{STEP}/z-1k").wait_for()
        assert ip.locator("tr.no", has_text=f"{STEP}/instavel-2k").count() == 1
        page.goto(f"{srv2.base}/worksheet/{WS}")
        _form(page, "z-1k").locator(".feedback.ok").wait_for()
        _form(page, "instavel-2k").locator(".feedback.no").wait_for()
        assert page.locator("#name-value").inner_text() == "Ana Teste"  # the name, from the server
        assert _form(page, "z-1k").locator("input[type=text]").input_value() == right
        _form(page, "z-1k").scroll_into_view_if_needed()
        page.screenshot(path=str(ARTIFACTS / "worksheet-after-restart.png"))
        assert step.locator("table").count() == 0  # questions still unanswered: the table stays hidden
    ctx.close()
    assert outside == []
