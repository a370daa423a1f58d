"""Every screen as a student, an instructor and a visitor see it: the landing
page, a worksheet and the instructor page in Portuguese and English at 1366x768, 1920x1080 and
390x844, and a lab of each architecture in Portuguese; screenshots under artifacts/screens/ (look at them).

On the rendered text: no raw configuration key (``sampling.f0``), no English choice value on a
Portuguese screen, numbers with a decimal comma in Portuguese.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import pytest

from playwright.sync_api import TimeoutError as PlaywrightTimeout

from maglev.controls import CONTROLS
from tests.conftest import ARTIFACTS, CHROMIUM, LiveServer, loopback_context, until

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]

LABS = Path(__file__).resolve().parent.parent / "labs"
TOKEN = "screens-test-token-0123"
SIZES = ((1366, 768), (1920, 1080), (390, 844))
SHOTS = ARTIFACTS / "screens"
WAIT_MS = 120_000
#: every key a control is bound to: none may show as text (a label or a tooltip says what it is)
KEYS = sorted({c.key for c in CONTROLS if "." in c.key}, key=len, reverse=True)
#: the English words of choice values a Portuguese screen must not show as a whole word
ENGLISH_CHOICES = ("constant", "square", "sine", "triangle", "designed", "printed", "none")
#: and of the sources' places on the landing page
ENGLISH_PLACES = ("section", "sections", "Figure", "Figures")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    db = tmp_path_factory.mktemp("screens") / "progress.db"
    with LiveServer(max_sessions=8, lab_workers=1, frame_rate=12, plot_rate=6, readout_rate=2, design_process=False,
                    labs=LABS, database_url=f"sqlite:///{db}", instructor_token=TOKEN) as srv:
        yield srv


def _raw_keys(text: str) -> list[str]:
    return [k for k in KEYS if re.search(r"(?<![\w.])" + re.escape(k) + r"(?![\w.])", text)]


def _english(text: str) -> list[str]:
    return [w for w in ENGLISH_CHOICES if re.search(r"\b" + w + r"\b", text)]


def test_landing_worksheet_and_instructor_in_both_languages_at_three_sizes(browser, server):
    SHOTS.mkdir(parents=True, exist_ok=True)
    outside: list[str] = []
    ws = "pabst-1-malha-aberta"
    for w, h in SIZES:
        ctx = loopback_context(browser, outside, width=w, height=h)
        ctx.set_default_timeout(WAIT_MS)
        page = ctx.new_page()
        page.goto(f"{server.base}/instructor")
        page.locator("input[name=token]").fill(TOKEN)
        page.get_by_role("button", name="Entrar / Log in").click()
        page.wait_for_load_state("load")
        for lang in ("pt", "en"):
            for name, path in (("landing", f"/?lang={lang}"), ("worksheet", f"/worksheet/{ws}?lang={lang}"),
                               ("instructor", f"/instructor?lang={lang}")):
                page.goto(server.base + path, wait_until="domcontentloaded")
                page.wait_for_load_state("load")
                text = page.locator("body").inner_text()
                if name == "worksheet":  # its own text only: the lab beside it is checked below
                    text = page.locator("main, article, body").first.inner_text()
                assert not _raw_keys(text), (name, lang, w, _raw_keys(text))
                if lang == "pt":
                    assert not _english(text), (name, w, _english(text))
                    if name == "landing":
                        assert not [x for x in ENGLISH_PLACES if re.search(rf"\b{x}\b", text)], text
                page.screenshot(path=str(SHOTS / f"{name}-{lang}-{w}x{h}.png"), full_page=(w > 400))
        if w == 390:  # the page fits the phone: no sideways scroll of the text
            page.goto(f"{server.base}/worksheet/{ws}?lang=pt")
            assert page.evaluate("document.documentElement.scrollWidth") <= w + 2
        ctx.close()
    landing = (SHOTS / "landing-pt-1366x768.png")
    assert landing.stat().st_size > 10_000
    assert not outside, outside


@pytest.mark.parametrize("preset", ["pabst-pid", "specht-observer", "elias-ts-fuzzy"])  # one per architecture
def test_each_lab_speaks_portuguese(browser, server, preset):
    """The lab of each preset, in Portuguese at 1366x768: its status word, no raw key, no English
    choice value, numbers with a decimal comma (the readout's t = ... s)."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    outside: list[str] = []
    ctx = loopback_context(browser, outside, width=1366, height=768)
    ctx.set_default_timeout(WAIT_MS)
    page = ctx.new_page()
    page.goto(f"{server.base}/lab/{preset}?lang=pt")
    page.get_by_text("Estado:").first.wait_for()
    until(lambda: re.search(r"t = \d+,\d+ s", page.locator("body").inner_text()), "a readout with a decimal comma",
          WAIT_MS / 1000, 0.5)
    seen = []
    for tab in ("Controlador", "Referência", "Perturbações", "Projeto", "Medições", "Gráficos"):
        loc = page.locator("[role=tab]:visible", has_text=tab)
        if loc.count():
            try:
                loc.first.click(timeout=15_000)
            except PlaywrightTimeout:  # a tab this lab does not show
                continue
            time.sleep(0.8)
            seen.append(page.locator("body").inner_text())
    text = "\n".join(seen)
    assert not _raw_keys(text), (preset, _raw_keys(text))
    assert not _english(text), (preset, _english(text))
    assert "Connected" not in text
    page.screenshot(path=str(SHOTS / f"lab-{preset}-pt-1366x768.png"))
    assert not outside, outside
    ctx.close()


#: what a student once read in the pt-BR lab panel: viser's own status and
#: developer view, and hints that were code names; none may show in a Portuguese lab
DEV_TEXTS = ("Inactive", "/WorldAxes", "Scene tree", "Árvore da cena", "ws://", "Server URL")
CODE_HINTS = ("lang", "preset", "time_scale", "law_output")
#: the page's own Worker (viser's websocket), caught so that the test can drop its connection
CATCH_WORKER = """(() => {
  const W = window.Worker;
  function Caught(url, options) { const w = new W(url, options); (window.__labWorkers = window.__labWorkers || []).push(w); return w; }
  Caught.prototype = W.prototype;
  window.Worker = Caught;
  document.hasFocus = () => false;  // a lab in a worksheet's frame that the student has not clicked
})();"""


def _tooltip_of(page, label: str) -> str:
    """The hint viser shows on hovering the input of the control labelled ``label`` ('' if none)."""
    for_id = page.get_by_text(label, exact=True).first.get_attribute("for")
    page.locator(f"[id='{for_id}']").first.hover()
    tips = page.locator("[role=tooltip]")
    try:
        tips.first.wait_for(state="visible", timeout=3000)
    except PlaywrightTimeout:
        return ""
    text = " ".join(tips.all_inner_texts()).strip()
    page.mouse.move(700, 700)
    until(lambda: page.locator("[role=tooltip]:visible").count() == 0, "the tooltip closed", 10)
    return text


def _dev_texts(page) -> list[str]:
    text = page.locator("body").inner_text()
    shown = [s for s in DEV_TEXTS if s in text]
    shown += [v for v in page.evaluate("Array.from(document.querySelectorAll('input')).filter(i => i.offsetParent"
                                       " !== null).map(i => i.value)") if v.startswith(("ws://", "wss://"))]
    return shown


def test_the_lab_panel_shows_a_student_no_code_and_no_developer_view(browser, server):
    """pt-BR lab: hints in Portuguese (not ``lang``, ``preset``, ``time_scale``), the experiments by their
    titles, and neither viser's server address, its scene tree (``/WorldAxes``) nor "Inactive", also when the
    connection drops while the page has no focus (viser then shows its own panel)."""
    import maglev

    outside: list[str] = []
    ctx = loopback_context(browser, outside, width=1366, height=768)
    ctx.set_default_timeout(WAIT_MS)
    ctx.add_init_script(CATCH_WORKER)
    page = ctx.new_page()
    page.goto(f"{server.base}/lab/pabst-open-loop?lang=pt")
    page.get_by_text("Estado:").first.wait_for()
    time.sleep(1)
    hints = {lab: _tooltip_of(page, lab) for lab in ("Idioma / Language", "Experimento (preset)",
                                                      "Escala de tempo (câmera lenta → tempo real)")}
    assert all(h and h not in CODE_HINTS for h in hints.values()), hints
    assert "Segundos simulados" in hints["Escala de tempo (câmera lenta → tempo real)"], hints
    # the experiments by title
    chosen = page.locator(f"[id='{page.get_by_text('Experimento (preset)', exact=True).get_attribute('for')}']")
    assert chosen.input_value() == "Pabst (2018): malha aberta (Figura 11)"
    chosen.click()
    options = page.locator("[role=option]").all_inner_texts()
    page.keyboard.press("Escape")
    assert len(options) >= 3 and not set(options) & set(maglev.list_presets()), options
    # the gear: viser's own panel
    page.locator("svg.tabler-icon-adjustments").first.click()
    page.get_by_text("Salvar imagem do 3D").first.wait_for()
    assert not _dev_texts(page), _dev_texts(page)
    page.screenshot(path=str(SHOTS / "lab-gear-pt-1366x768.png"))
    # the connection drops while the page has no focus: viser shows "Inactive" and its panel again
    page.evaluate("window.__labWorkers.forEach(w => w.postMessage({type: 'set_server', server: 'ws://127.0.0.1:9/'}))")
    until(lambda: "Sem conexão" in page.locator("body").inner_text(), "the status 'Sem conexão'", 30)
    time.sleep(1)
    assert not _dev_texts(page), _dev_texts(page)
    page.screenshot(path=str(SHOTS / "lab-disconnected-pt-1366x768.png"))
    ctx.close()
    assert not outside, outside
