"""A student writes a controller through the screen (headless Chromium, in Portuguese).

The walk: open the lab, the Controlador tab, "Meu controlador"; load the Example and apply it (the
sphere keeps levitating on the student's law); type a law the language refuses (the line comes back
quoted with a caret under the column, the previous law keeps running); type one that divides by zero
(the run stops and the status says why); go back to the preset's controller. Screenshots in artifacts/.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from app.live.session import LAW_GAP
from tests.conftest import ARTIFACTS, CHROMIUM, LiveServer, warm_core
from tests.test_app_browser import WAIT_MS, _open, _session_of, _tab, _until

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]


@pytest.fixture(scope="module")
def server():
    warm_core()
    with LiveServer(max_sessions=4) as srv:
        yield srv


def _editor(page):
    return page.locator("textarea:visible").first


def _button(page, name: str):
    return page.get_by_role("button", name=name).locator("visible=true").first


def test_a_student_writes_applies_and_mends_a_control_law(browser, server):
    ARTIFACTS.mkdir(exist_ok=True)
    outside: list[str] = []
    page = _open(browser, server, outside)
    ses = server.labs.sessions[_session_of(page)]
    _tab(page, "Controlador")
    page.get_by_text("Meu controlador (lei de controle)").locator("visible=true").first.click()
    page.get_by_text("Em uso:").locator("visible=true").first.wait_for(timeout=WAIT_MS)

    # the Example: the preset's own controller written in the language; nothing runs until Aplicar
    _button(page, "Exemplo").click()
    _until(lambda: "state ex1 = 0" in _editor(page).input_value(), "the example in the editor")
    assert not ses.cfg.law.source
    _button(page, "Aplicar").click()
    _until(lambda: ses.cfg.law.source.strip().startswith("# Pabst (2018), preset pabst-pid"), "the law applied")
    page.get_by_text("a sua lei").locator("visible=true").first.wait_for(timeout=WAIT_MS)
    t0 = ses.sim.time
    _until(lambda: ses.sim.time > t0 + 1.0, "a simulated second on the student's law")
    assert ses.status in ("tracking", "off_reference") and not ses.sim.diverged
    page.screenshot(path=str(ARTIFACTS / "lab-own-controller.png"))

    # a refused law: the line and column in Portuguese, the line quoted, the running law unchanged
    running = ses.cfg.law.source
    _editor(page).fill("state e1 = 0\ne = r - x\nv = 2000 * e + e1.real\ne1 = e\n")
    _button(page, "Aplicar").click()
    page.get_by_text("Lei recusada").locator("visible=true").first.wait_for(timeout=WAIT_MS)
    page.get_by_text("linha 3, coluna 16: acesso a atributo").locator("visible=true").first.wait_for(timeout=WAIT_MS)
    assert page.get_by_text("3 | v = 2000 * e + e1.real").locator("visible=true").count()
    assert ses.cfg.law.source == running
    page.screenshot(path=str(ARTIFACTS / "lab-own-controller-refused.png"))

    # a division by zero: the run stops and the status says why, in words (2 s after the last new law:
    # a session compiles at most one every LAW_GAP)
    time.sleep(max(0.0, ses._last_law + LAW_GAP + 0.1 - time.monotonic()))
    _editor(page).fill("v = 1 / (x - x)\n")
    _button(page, "Aplicar").click()
    _until(lambda: ses.status == "law_stopped", "the run stopped on the law's output")
    page.get_by_text("a sua lei deu um valor não finito").locator("visible=true").first.wait_for(timeout=WAIT_MS)

    # back to the preset's controller; Reiniciar starts again
    _button(page, "Voltar ao controlador do preset").click()
    _until(lambda: not ses.cfg.law.source, "the preset's controller back")
    page.get_by_role("tab", name="Laboratório").locator("visible=true").first.click()
    _button(page, "Reiniciar").click()
    _until(lambda: ses.status in ("tracking", "off_reference") and not ses.sim.diverged and ses.sim.time > 0.5,
           "the built-in controller running again")
    assert not outside, f"requests off the machine: {outside}"
    page.context.close()


def test_a_student_submits_a_law_to_a_worksheet_and_reads_which_criterion_failed(browser, tmp_path):
    """pabst-5, step "projete-1k": the designed gains fail at 1 kHz (the feedback names the criterion
    and how far off), half the gain passes. The lab beside the page opens the step (its f0 of 1 kHz)."""
    import maglev
    from tests.conftest import CONNECTED, loopback_context

    labs = Path(__file__).resolve().parent.parent / "labs"
    law = maglev.law.example("pabst-inner")
    outside: list[str] = []
    with LiveServer(max_sessions=4, lab_workers=1, frame_rate=12, plot_rate=6, readout_rate=2, design_process=False,
                    labs=labs, database_url=f"sqlite:///{tmp_path / 'p.db'}") as srv:
        ctx = loopback_context(browser, outside, height=950)
        ctx.set_default_timeout(WAIT_MS)
        page = ctx.new_page()
        page.goto(f"{srv.base}/worksheet/pabst-5-malha-interna")
        page.locator("#student-name").fill("Bia Teste")
        page.get_by_role("button", name="Salvar").click()
        page.locator("#name-value", has_text="Bia Teste").wait_for()
        page.frame_locator("#lab").get_by_text(CONNECTED).first.wait_for(timeout=WAIT_MS)
        form = page.locator("form.question[data-step='projete-1k'][data-question='lei-1k']")
        form.locator("li", has_text="erro médio de corrente de 60 a 100 ms [A]").wait_for()  # the criteria, before any try
        form.locator("textarea").fill(law)
        form.get_by_role("button", name="Verificar").click()
        form.locator(".feedback.no", has_text="Ainda não:").wait_for()
        assert "✗ fração das amostras com a tensão saturada ≤ 0,05 — deu" in form.locator(".feedback").inner_text()
        form.scroll_into_view_if_needed()
        page.screenshot(path=str(ARTIFACTS / "worksheet-controller-wrong.png"))
        form.locator("textarea").fill(law.replace("Kp = 191.6184747667643", "Kp = 60.0"))
        form.get_by_role("button", name="Verificar").click()
        form.locator(".feedback.ok", has_text="Correto: a sua lei passa em todos os critérios").wait_for()
        page.screenshot(path=str(ARTIFACTS / "worksheet-controller-right.png"))
        page.reload()  # the law comes back with its feedback
        form = page.locator("form.question[data-step='projete-1k'][data-question='lei-1k']")
        form.locator(".feedback.ok").wait_for()
        assert "Kp = 60.0" in form.locator("textarea").input_value()
        assert not outside, f"requests off the machine: {outside}"
        ctx.close()
