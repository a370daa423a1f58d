"""A real browser (Debian chromium, headless): a student writes a free-text answer in Portuguese on the
shipped worksheet pabst-7, the instructor grades it on /instructor with points and a comment, the student
reloads and sees both beside the question. The grade is typed "1,5" as a pt-BR teacher types it (a
type=number box turned "2,5" into 25) and saved with Ctrl+Enter; the class page at 1366 px uses the
window's width and shows its grid whole or in a box that scrolls sideways.
Screenshots: artifacts/hand-grading-*.png."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from tests.conftest import ARTIFACTS, CHROMIUM, LiveServer, loopback_context, until

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "pabst-7-conclusoes"
STEP, Q = "incerteza", "por-que"
TOKEN = "browser-hand-grading-token"
TEXT = ("Com a massa 50 % maior, o peso m·g é maior que o previsto: a linearização por realimentação calcula a "
        "corrente com a massa de projeto e deixa sobrar força <para baixo>; o PID só corrige esse resto com erro.")
COMMENT = "Muito bem! Faltou dizer que o integrador acaba zerando o erro médio."

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]


def test_student_writes_instructor_grades_student_sees_the_grade(browser, tmp_path):
    labs = tmp_path / "labs"
    labs.mkdir()
    shutil.copy(LABS / f"{WS}.md", labs)  # this worksheet only: the service loads one
    ARTIFACTS.mkdir(exist_ok=True)
    outside: list[str] = []
    ctx = loopback_context(browser, outside, height=950)
    srv = LiveServer(max_sessions=4, lab_workers=1, frame_rate=6, plot_rate=3, readout_rate=1, design_process=False,
                     labs=labs, database_url=f"sqlite:///{tmp_path / 'progress.db'}", instructor_token=TOKEN)
    with srv:
        page = ctx.new_page()
        page.goto(f"{srv.base}/worksheet/{WS}")
        page.locator("#student-name").fill("Ana Teste")
        page.get_by_role("button", name="Salvar").click()
        page.locator("#name-value", has_text="Ana Teste").wait_for()
        f = page.locator(f"form.question[data-step='{STEP}'][data-question='{Q}']")
        f.scroll_into_view_if_needed()
        f.locator("textarea").fill(TEXT)
        f.get_by_role("button", name="Enviar").click()
        f.locator(".feedback.pending", has_text="aguardando a correção do professor").wait_for()
        page.screenshot(path=str(ARTIFACTS / "hand-grading-student-sent.png"))

        # the instructor: the grid's "grade it" link, the text (escaped), points and a comment
        ip = ctx.new_page()
        ip.set_viewport_size({"width": 1366, "height": 768})  # a school laptop's screen
        ip.goto(f"{srv.base}/instructor")
        ip.locator("input[name=token]").fill(TOKEN)
        ip.get_by_role("button", name="Entrar / Log in").click()
        row = ip.locator("table.class-grid tr", has_text="Ana Teste")
        row.wait_for()
        ip.screenshot(path=str(ARTIFACTS / "hand-grading-instructor-grid.png"), full_page=True)
        assert row.get_by_role("link", name="✎ corrigir").count() == 1  # in the grid, and listed above it
        # not cut off on the right: the page uses the window's width, a wider grid scrolls in its own box
        fit = ip.evaluate("""() => [...document.querySelectorAll('.table-wrap')].filter((w) => w.offsetParent)
            .map((w) => ({right: w.getBoundingClientRect().right, inner: innerWidth, fits: w.scrollWidth <= w.clientWidth,
                          scrolls: ['auto', 'scroll'].includes(getComputedStyle(w).overflowX)}))""")
        assert fit and all(f["right"] <= f["inner"] and (f["fits"] or f["scrolls"]) for f in fit), fit
        assert ip.evaluate("document.documentElement.scrollWidth <= innerWidth")
        assert ip.locator("main").bounding_box()["width"] > 1200, ip.locator("main").bounding_box()
        assert ip.locator("table.class-grid th", has_text="aluno/student").count() == 0  # Portuguese only
        ip.locator(".waiting", has_text="aguardando correção").get_by_role("link", name="✎ corrigir").click()
        ip.locator(".answer-text").wait_for()
        assert ip.locator(".answer-text").inner_text() == TEXT  # the student's text as written, "<para baixo>" too
        points = ip.get_by_label("Nota (de 0 a 2)")
        until(lambda: points.evaluate("el => el === document.activeElement"), "the grade field focused", 5)
        points.press_sequentially("1,5")  # keystrokes, as the teacher types them in pt-BR
        assert points.input_value() == "1,5"
        ip.get_by_label("Comentário para o aluno").fill(COMMENT)
        ip.screenshot(path=str(ARTIFACTS / "hand-grading-instructor-form.png"), full_page=True)
        ip.keyboard.press("Control+Enter")  # saves and goes on (nothing else waits: stays here)
        ip.get_by_text("Nota salva").wait_for()
        assert "Não há mais respostas de texto aguardando correção" in ip.locator(".saved").inner_text()
        assert "1,5 / 2" in ip.locator(".current").inner_text()
        ip.goto(f"{srv.base}/instructor")
        ip.locator("table.class-grid td.graded").wait_for()
        assert ip.locator(".waiting").count() == 0
        assert "1,5 / " in ip.locator("table.class-grid tr", has_text="Ana Teste").locator("td.score").inner_text()

        # the student reloads: the grade and the comment beside the question
        page.reload()
        f = page.locator(f"form.question[data-step='{STEP}'][data-question='{Q}']")
        grade = f.locator(".hand-grade")
        grade.wait_for()
        assert "1,5 / 2" in grade.inner_text() and COMMENT in grade.inner_text()
        assert f.locator("textarea").input_value() == TEXT
        f.scroll_into_view_if_needed()
        page.screenshot(path=str(ARTIFACTS / "hand-grading-student-graded.png"))
    ctx.close()
    assert outside == []
