"""A student writes a controller through the screen (headless Chromium, in Portuguese).

The walk: open the lab, the Controlador tab, "Meu controlador"; load the Example and apply it (the
sphere keeps levitating on the student's law); type a law the language refuses (the line comes back
quoted with a caret under the column, the previous law keeps running); type one that divides by zero
(the run stops and the status says why); go back to the preset's controller. Screenshots in artifacts/.
"""

from __future__ import annotations

import os

import pytest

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

    # a division by zero: the run stops and the status says why, in words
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
