"""The worksheet page never freezes: with its live lab beside the text, on software WebGL, it keeps answering.

A student's school PC without a GPU driver, as Chromium draws it with SwiftShader, locale pt-BR, the
service at its default 36 frames/s: the worksheet page ``pabst-1-malha-aberta`` with its lab open stays
for a while (``MAGLEV_RESPONSIVE_SECONDS``, 300 s by default, at 1366x768; the other cases a third of
it unless ``MAGLEV_RESPONSIVE_ALL=1``), counted from the moment its lab's panel is built (the time the
page took to get there is printed). Throughout, a trivial script call on the page
(``document.body.innerText.length``) must answer within 200 ms at the 95th percentile; halfway, an
answer typed into a question's form is submitted and graded; the plots show new simulated time in the
last third of the run, and after the student presses Reiniciar the 3D view draws the sphere moving. The same at 1920x1080 and
390x844, and at 1366x768 with Chromium's CPU throttled 4x (which draws fewer frames: the lab sends
it fewer). Before the fix (uPlot's accelerated 2D canvases through SwiftShader, no flow control) the
page at 1366x768 answered in 7,5 s after 12 s and 23 s after 75 s.

The figures of each case are printed (``-s``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ARTIFACTS, CHROMIUM, CONNECTED, LiveServer, loopback_context, warm_core

LABS = Path(__file__).resolve().parent.parent / "labs"
WS, STEP, QUESTION = "pabst-1-malha-aberta", "equilibrio", "ie"
LONG = float(os.environ.get("MAGLEV_RESPONSIVE_SECONDS", "300"))
SHORT = LONG if os.environ.get("MAGLEV_RESPONSIVE_ALL") == "1" else LONG / 3
P95_LIMIT = 0.200  # [s]

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]

CASES = [  # (name, width, height, CPU throttling, seconds)
    ("1366x768", 1366, 768, 1, LONG),
    ("1920x1080", 1920, 1080, 1, SHORT),
    ("390x844", 390, 844, 1, SHORT),
    ("1366x768-cpu4x", 1366, 768, 4, SHORT),
]

# in the lab's iframe: three.js's render count and the newest simulated time of the x plot
LAB_STATE = """() => {
  const tp = window.__viserTestpoints || {};
  const frames = tp.rendererInfo ? tp.rendererInfo.render.frame : -1;
  let t = -1;
  for (const p of Object.values(tp.uplots || {})) {
    const d = p.chart.data && p.chart.data[0];
    if (d && d.length && String(p.chart.series[1] && p.chart.series[1].label) === "x") t = d[d.length - 1];
  }
  return [frames, t];
}"""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    warm_core()
    db = tmp_path_factory.mktemp("responsive") / "progress.db"
    with LiveServer(max_sessions=8, labs=LABS, database_url=f"sqlite:///{db}") as srv:
        yield srv


@pytest.fixture(scope="module")
def expected_answer():
    from app.routes.worksheets import library
    from app.settings import Settings

    ws = library(Settings(labs=LABS)).get(WS)
    return f"{ws.expected(STEP, QUESTION):.5g}".replace(".", ",")  # typed the Brazilian way


def _show(page, which: str) -> None:
    """The lab (``"lab"``) or the text in sight: on a phone the tab of that name ("Texto" / "Laboratório"),
    on a wide screen the page scrolled to it (the lab is beside the text)."""
    tab = page.get_by_role("tab", name="Laboratório" if which == "lab" else "Texto")
    if tab.count() and tab.first.is_visible():
        tab.first.click()
    elif which == "lab":
        page.evaluate("document.getElementById('lab').scrollIntoView({block: 'end'})")
    else:
        page.evaluate("window.scrollTo(0, 0)")


def _lab_frame(page):
    return page.locator("#lab").element_handle().content_frame()


@pytest.mark.parametrize("name,width,height,throttle,seconds", CASES, ids=[c[0] for c in CASES])
def test_the_worksheet_page_keeps_answering_beside_its_live_lab(server, browser, expected_answer,
                                                                 name, width, height, throttle, seconds):
    outside: list[str] = []
    ctx = loopback_context(browser, outside, width=width, height=height)
    page = ctx.new_page()
    if throttle > 1:
        ctx.new_cdp_session(page).send("Emulation.setCPUThrottlingRate", {"rate": throttle})
    try:
        t_load = time.monotonic()
        page.goto(f"{server.base}/worksheet/{WS}?lang=pt")
        lab = page.frame_locator("#lab")
        _show(page, "lab")  # on a phone: its tab
        lab.get_by_text(CONNECTED).first.wait_for(timeout=60_000)
        lab.get_by_text("Maglev Lab").first.wait_for(timeout=60_000)  # the lab's own panel is built
        # this step's lab opens paused at t = 0 (paused = true: compute first); the student presses Rodar
        lab.get_by_role("button", name="Rodar").first.click()
        _show(page, "text")  # back to the question while the lab runs (on a phone: hidden, still running)
        t0 = time.monotonic()
        loaded = t0 - t_load
        latencies: list[tuple[float, float]] = []
        lab_states: list[tuple[float, int, float]] = []
        answered = None
        while time.monotonic() - t0 < seconds:
            a = time.monotonic()
            page.evaluate("document.body.innerText.length")
            latencies.append((a - t0, time.monotonic() - a))
            if answered is None and a - t0 >= seconds / 2:
                answered = _answer(page, expected_answer)
            if not lab_states or a - lab_states[-1][0] - t0 >= 5:
                f, t_sim = _lab_frame(page).evaluate(LAB_STATE)
                lab_states.append((a - t0, f, t_sim))
            time.sleep(max(0.0, 1.0 - (time.monotonic() - a)))
        f, t_sim = _lab_frame(page).evaluate(LAB_STATE)
        lab_states.append((time.monotonic() - t0, f, t_sim))
        # the student restarts the run: the sphere leaves its place again and the 3D view draws it
        _show(page, "lab")  # the whole lab in sight
        lab.get_by_role("button", name="Reiniciar").first.click()
        time.sleep(3.0)
        after_reset = _lab_frame(page).evaluate(LAB_STATE)[0] - f
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / f"responsive-{name}.png"))
        slow = _lab_frame(page).evaluate("[...document.querySelectorAll('[data-slow-client]')]"
                                         ".map(e => e.dataset.slowClient)")
    finally:
        ctx.close()

    lat = np.array([x for _, x in latencies])
    thirds = np.array_split(lat, 3)
    # the comparison point of the last part of the run: the state a third of the way back from the end
    ref = min(lab_states, key=lambda s: abs(s[0] - (lab_states[-1][0] - seconds / 3)))
    renders, sim_t = lab_states[-1][1] - ref[1], lab_states[-1][2] - ref[2]
    print(f"\n{name} (CPU throttling {throttle}x, {seconds:.0f} s): script call p50 {np.median(lat) * 1e3:.0f} ms,"
          f" p95 {np.percentile(lat, 95) * 1e3:.0f} ms, max {lat.max() * 1e3:.0f} ms; p95 by thirds "
          + ", ".join(f"{np.percentile(x, 95) * 1e3:.0f}" for x in thirds)
          + f" ms; lab built {loaded:.1f} s after the page was asked for; answer graded in {answered:.2f} s;"
          f" 3D renders in the last third {renders} ({renders / (lab_states[-1][0] - ref[0]):.1f}/s; the sphere rests"
          f" on the coil in this step), {after_reset} in 3 s after Reiniciar; plot time advanced {sim_t:.1f} s;"
          f" lab says the browser lags: {slow or 'no'}")
    assert outside == []
    assert np.percentile(lat, 95) <= P95_LIMIT, f"p95 {np.percentile(lat, 95):.3f} s"
    assert max(np.percentile(x, 95) for x in thirds) <= P95_LIMIT  # and it does not grow over the run
    assert sim_t > 0 and after_reset > 0  # the plots still move; the 3D view draws the sphere moved by a reset


def _answer(page, value: str) -> float:
    """Type the right answer into the question's form (the student's name first) and wait for its grade."""
    t = time.monotonic()
    name = page.locator("#student-name")
    if name.is_visible():
        name.fill("Ana Teste")
        page.get_by_role("button", name="Salvar").click()
        page.locator("#name-value", has_text="Ana Teste").wait_for(timeout=10_000)
    f = page.locator(f"form.question[data-step='{STEP}'][data-question='{QUESTION}']")
    f.locator("input[type=text]").fill(value)
    f.get_by_role("button", name="Verificar").click()
    f.locator(".feedback.ok", has_text="Correto").wait_for(timeout=15_000)
    return time.monotonic() - t
