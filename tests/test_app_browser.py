"""A real browser (Debian's chromium via pip playwright, headless) opens two labs and moves a slider.

It checks the 3D canvas and the connection, that the slider changes this tab's session and not the
other open tab's, and saves screenshots to artifacts/ (look at them: that is what a student sees).

A page is slow to come up on a loaded machine, and not because of the service: booting viser's
client (its bundle, React, WebGL in SwiftShader) is seconds of CPU, and a reload first waits for the
old page, busy drawing frames, to let go of its websocket (measured under a 60-session soak on the
same 2 cores: relay to viser 0.02 s, the view's build 0.2 s, but the page's main thread blocked for
10-15 s at a time, 16 s to unload and 43 s from the reload to "Connected"). So every wait here is on
a state the service can be asked about: the session's own viewer attached (its REST state, and for
a reload a viser client other than the old page's), then the page's indicator, with generous deadlines.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import CONNECTED, ARTIFACTS, CHROMIUM, LiveServer, browser_headers, loopback_context, warm_core, until


pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM} (apt-get install chromium)"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    warm_core()
    # no worksheets (a research deployment): a free lab shows its design panel; while a worksheet that conceals
    # design values is open, a student's free lab of its preset hides it (tests/test_security_api_design.py)
    with LiveServer(max_sessions=8, labs=tmp_path_factory.mktemp("no-labs")) as srv:
        yield srv


WAIT_MS = 120_000  # any wait on the page: a deadline for a loaded machine, not a measure of speed


def _until(pred, what: str, timeout: float = WAIT_MS / 1000, every: float = 0.2):
    return until(pred, what, timeout, every)  # this file's default wait


def _tab(page, name: str):
    """A visible tab of the control panel (viser also renders hidden copies for other layouts)."""
    page.bring_to_front()
    loc = page.locator("[role=tab]:visible", has_text=name).first
    loc.click()
    return loc


_HEADERS: dict[str, dict] = {}  # sid -> the Cookie header of the browser that owns it


def _session_of(page) -> str:
    sid = page.url.split("?")[0].split("#")[0].rstrip("/").rsplit("/", 1)[-1]
    _HEADERS[sid] = browser_headers(page)
    return sid


def _viewer_ids(server, sid) -> set:
    """The viser clients of a session's open views (the sessions live in the test's process)."""
    ses = server.labs.sessions.get(sid)
    return {v.client.client_id for v in list(ses.viewers)} if ses is not None else set()


def _attached(server, page, old: set = frozenset()) -> dict:
    """Wait until the page's own view is attached to its session, then for the page to show it.

    The session's REST state counts a viewer once viser has the page's first message (the page is up
    and connected); ``old``: the viser clients of the page before a reload, which must be gone (the
    new page's view, not the old one's). Then the page's connection indicator and the lab's panel.
    """
    sid = _session_of(page)

    def ready():
        r = httpx.get(f"{server.base}/api/sessions/{sid}", headers=_HEADERS.get(sid, {}), timeout=10)
        if r.status_code != 200 or r.json()["viewers"] < 1:
            return None
        ids = _viewer_ids(server, sid)
        return r.json() if ids and not ids & old else None
    st = _until(ready, f"a viewer of the page {page.url} attached to its session")
    page.get_by_text(CONNECTED).first.wait_for(timeout=WAIT_MS)
    page.get_by_text("Maglev Lab").first.wait_for(timeout=WAIT_MS)
    return st


def _open(browser, server, outside: list[str], locale="pt-BR"):
    ctx = loopback_context(browser, outside, locale=locale)
    ctx.set_default_timeout(WAIT_MS)  # every auto-wait (click, attribute, navigation) of its pages
    ctx.set_default_navigation_timeout(WAIT_MS)
    page = ctx.new_page()
    page.goto(f"{server.base}/lab/pabst-pid")
    _attached(server, page)
    return page


def _state(server, sid):
    return httpx.get(f"{server.base}/api/sessions/{sid}", headers=_HEADERS.get(sid, {}), timeout=10).json()


def test_two_tabs_slider_changes_only_its_own_session(browser, server):
    ARTIFACTS.mkdir(exist_ok=True)
    outside: list[str] = []
    a = _open(browser, server, outside)
    b = _open(browser, server, outside)
    sa, sb = _session_of(a), _session_of(b)
    assert sa != sb
    # the 3D canvas is there and has a size
    box = a.locator("canvas").first.bounding_box()
    assert box and box["width"] > 300 and box["height"] > 300
    # the live readout runs (simulated time advances) and speaks pt-BR
    a.get_by_text("seguindo a referência").first.wait_for(timeout=WAIT_MS)
    assert a.get_by_text("seguindo a referência").first.is_visible()
    t0 = _state(server, sa)["time"]
    _until(lambda: _state(server, sa)["time"] > t0 + 0.5, "half a simulated second")

    # move the sampling-rate slider of tab A with the keyboard: each arrow is one step (50 Hz)
    _tab(a, "Controlador")
    f0 = a.get_by_role("slider").first
    assert f0.get_attribute("aria-valuenow") == "2000"
    f0.focus()
    for _ in range(4):
        f0.press("ArrowRight")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and _state(server, sa)["overrides"].get("sampling.f0") != 2200.0:
        time.sleep(0.05)
    assert _state(server, sa)["overrides"].get("sampling.f0") == 2200.0
    assert server.labs.sessions[sa].cfg.sampling.f0 == 2200.0
    # the other open tab did not change
    assert _state(server, sb)["overrides"] == {}
    assert server.labs.sessions[sb].cfg.sampling.f0 == 2000.0
    _tab(b, "Controlador")
    assert b.get_by_role("slider").first.get_attribute("aria-valuenow") == "2000"

    time.sleep(1.5)  # a few frames after the change
    a.screenshot(path=str(ARTIFACTS / "lab-controller-tab.png"))
    _tab(a, "Projeto")
    # the z-plane: the unit circle and the current loop's four digital poles, designed at the new f0
    zp = a.locator("svg[data-zplane]:visible").first
    zp.wait_for(timeout=WAIT_MS)
    _until(lambda: "T0 = 0,4545 ms" in zp.text_content(), "the z-plane of the design at 2200 Hz")
    assert zp.locator("g[data-pole='inner_discrete_z']").count() == 4
    assert "malha interna, digital (z)" in zp.text_content() and "estável" in zp.text_content()
    _tab(a, "Laboratório")
    time.sleep(1.5)
    a.screenshot(path=str(ARTIFACTS / "lab-design-panel.png"))
    zp.scroll_into_view_if_needed()
    zp.screenshot(path=str(ARTIFACTS / "lab-zplane.png"))

    # export: the last seconds of this session as CSV, downloaded by the browser
    _tab(a, "Laboratório")
    a.get_by_text("Exportar").first.click()
    with a.expect_download(timeout=WAIT_MS) as dl:
        a.get_by_role("button", name="Baixar CSV").first.click()
    path = dl.value.path()
    head = [ln for ln in Path(path).read_text(encoding="utf-8-sig").splitlines() if not ln.startswith("# ")]
    assert head[0].startswith("t [s];x [m];x_ref [m]") and len(head) > 100  # a pt-BR spreadsheet's CSV
    assert "." not in head[-1]
    assert dl.value.suggested_filename.startswith("maglev-pabst-pid")

    # a reload comes back to the same session with the student's setting
    before = _viewer_ids(server, sa)
    assert before
    a.reload()
    assert _session_of(a) == sa
    st = _attached(server, a, old=before)  # the reloaded page's own view (the old one gone)
    assert st["viewers"] == 1 and st["overrides"].get("sampling.f0") == 2200.0
    _tab(a, "Controlador")
    a.get_by_role("slider").first.wait_for(timeout=WAIT_MS)
    assert _session_of(a) == sa
    assert a.get_by_role("slider").first.get_attribute("aria-valuenow") == "2200"
    assert not outside, f"requests off the machine: {outside}"
    a.context.close()
    b.context.close()


def test_english_and_reference_change_in_3d(browser, server):
    outside: list[str] = []
    page = _open(browser, server, outside, locale="en-US")
    page.get_by_text("tracking").first.wait_for(timeout=WAIT_MS)
    assert page.get_by_text("Connected").first.is_visible()  # viser's own text, kept in English
    assert page.get_by_text("tracking").first.is_visible()
    assert page.evaluate("new Intl.NumberFormat('pt-BR').format(2500.5)") == "2500.5"  # the lab's language
    _tab(page, "Reference")
    _tab(page, "Plots")
    time.sleep(2.0)
    page.screenshot(path=str(ARTIFACTS / "lab-english-reference.png"))
    assert not outside, f"requests off the machine: {outside}"
    page.context.close()


def test_the_scope_freezes_widens_and_follows_the_voltage_limit(browser, server):
    """The Gráficos tab as a scope: a student freezes the plots (the simulation goes on), shows 5 s
    instead of 2, and the voltage axis follows v_max when a worksheet or the student changes it."""
    outside: list[str] = []
    page = _open(browser, server, outside)
    sid = _session_of(page)
    ses = server.labs.sessions[sid]
    view = next(iter(ses.viewers))
    # viser's own texts in Portuguese, and its software-rendering notice (SwiftShader here, as on a school
    # PC without GPU acceleration) at the bottom, off the tabs, closing by itself
    assert page.get_by_text("Conectado").first.is_visible() and not page.get_by_text("Connected").count()
    # (it shows as the page starts and closes 12 s later: on a loaded machine it may be gone already)
    notice = page.locator("[class*='mantine-Notification-root']", has_text="sem placa de vídeo")
    box = notice.first.bounding_box() if notice.count() else None
    assert box is None or box["y"] > page.viewport_size["height"] / 2, box
    assert not page.get_by_text("Software WebGL rendering detected").count()
    # numbers as pt-BR writes them, no thousands separator, in every Intl format of the page (uPlot's
    # ticks and legends are made by `new Intl.NumberFormat(navigator.language)`), whatever locale a caller names
    assert page.evaluate("new Intl.NumberFormat('en-US').format(2500.5)") == "2500,5"
    assert page.evaluate("new Intl.NumberFormat(navigator.language, {maximumFractionDigits: 1}).format(-12345.67)") == "-12345,7"
    notice.first.wait_for(state="detached", timeout=60_000)
    _tab(page, "Gráficos")
    # the window: 5 s of wall time -> the plots' block spans 5 simulated seconds at scale 1
    page.get_by_label("Janela dos gráficos").first.click()
    page.get_by_role("option", name="5 s").first.click()
    _until(lambda: ses.plot_window == 5.0, "the 5 s window applied")
    t0 = ses.sim.time
    _until(lambda: ses.sim.time > t0 + 5.2, "5 more simulated seconds")
    block = ses.plot_block(250, ("t",))
    assert 4.9 < block[-1, 0] - block[0, 0] <= 5.0 + 1e-6
    # freeze: the plots' last stamp stays while the simulation runs on
    page.get_by_label("Congelar os gráficos").first.check()
    _until(lambda: view._frozen, "the plots frozen")
    time.sleep(1.0)
    stamp, sim_t = view._plot_stamp, ses.sim.time
    _until(lambda: ses.sim.time > sim_t + 1.0, "the simulation going on while frozen")
    assert view._plot_stamp == stamp
    page.screenshot(path=str(ARTIFACTS / "lab-scope-frozen.png"))
    page.get_by_label("Congelar os gráficos").first.uncheck()
    _until(lambda: not view._frozen and view._plot_stamp != stamp, "the plots drawing again")
    # compare with the previous run: f0 2000 -> 1000 Hz leaves the x of before dashed on the x plot
    ses.apply({"sampling.f0": 1000.0})
    _until(lambda: view._prev is not None and "2000 Hz" in view._prev["label"], "the previous run kept")
    page.get_by_text(view._prev["label"]).first.wait_for(timeout=WAIT_MS)  # named in the plot's legend
    time.sleep(2.5)
    page.screenshot(path=str(ARTIFACTS / "lab-scope-compare.png"))
    # v_max 50 -> 5 V: the voltage axis is +-5.75 V, not +-57.5
    assert view._yrange.get("v") == pytest.approx((-57.5, 57.5))
    ses.apply({"limits.v_max": 5.0})
    _until(lambda: view._yrange.get("v") == pytest.approx((-5.75, 5.75)), "the voltage axis following v_max")
    # at 0.3 V the ticks are fractions: drawn with a decimal comma (artifacts/lab-scope-ticks.png)
    ses.apply({"limits.v_max": 0.3})
    _until(lambda: view._yrange.get("v") == pytest.approx((-0.345, 0.345)), "the voltage axis at 0.3 V")
    time.sleep(2.5)
    page.locator(".uplot:visible", has_text="Tensão v e limites").first.screenshot(path=str(ARTIFACTS / "lab-scope-ticks.png"))
    # the gear opens viser's diagnostics panel: in Portuguese too (artifacts/lab-gear-panel.png)
    page.locator("button:visible:has(svg.tabler-icon-adjustments)").first.click()
    page.get_by_text("Salvar imagem do 3D").first.wait_for(timeout=WAIT_MS)
    page.get_by_text("Opções de desenvolvedor").first.click()
    page.get_by_text("Modo escuro").first.wait_for(timeout=WAIT_MS)
    for english in ("Save Canvas", "Reset View", "Dev Settings", "Dark Mode", "Scene tree", "Reset Panel Layout"):
        assert not page.get_by_text(english, exact=True).count(), english
    page.screenshot(path=str(ARTIFACTS / "lab-gear-panel.png"))
    assert not outside, f"requests off the machine: {outside}"
    page.context.close()


def test_on_a_phone_the_sphere_and_a_plot_stay_visible(browser, server):
    """390 x 844 (a phone held upright): viser puts the controls in a bottom sheet; the sphere and the
    position plot must stay on the screen with it."""
    outside: list[str] = []
    ctx = loopback_context(browser, outside, width=390, height=844)
    ctx.set_default_timeout(WAIT_MS)
    page = ctx.new_page()
    page.goto(f"{server.base}/lab/pabst-pid")
    st = _attached(server, page)
    view = next(iter(server.labs.sessions[_session_of(page)].viewers))
    _until(lambda: view.narrow is not None, "the phone's first camera message")
    assert view.narrow  # framed for the sheet: the camera looks lower, the sphere sits in the upper half
    page.get_by_text("seguindo a referência").first.wait_for(timeout=WAIT_MS)
    time.sleep(4.0)  # the sheet settles
    page.screenshot(path=str(ARTIFACTS / "lab-phone.png"))
    # the plots are the sheet's second section, one tap away
    page.get_by_text("Gráficos · Medições · Projeto").first.click()
    xplot = page.locator(".uplot:visible", has_text="Posição x e referência").first
    xplot.wait_for(timeout=WAIT_MS)
    xplot.scroll_into_view_if_needed()  # the student scrolls the sheet to it: the sphere stays above
    time.sleep(1.5)
    box, vh = xplot.bounding_box(), page.viewport_size["height"]
    assert box and box["y"] > vh * 0.3 and box["y"] + box["height"] <= vh + 1, box
    page.screenshot(path=str(ARTIFACTS / "lab-phone-plots.png"))
    assert not outside, f"requests off the machine: {outside}"
    ctx.close()
