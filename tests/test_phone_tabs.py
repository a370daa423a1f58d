"""A worksheet on a phone: "Texto" / "Laboratório" tabs instead of the lab ~4300 px
down the page; one tap shows the lab on the whole screen below the tabs, Rodar/Pausar not covered by
the software-rendering notice; back on "Texto" the text is where the student left it. At 1366 px the
page is as it was: the text beside the lab, no tabs. Screenshots /tmp/a3-phone-*.png (look at them).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from tests.conftest import CHROMIUM, LiveServer, loopback_context, until

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "pabst-1-malha-aberta"
WAIT_MS = 120_000


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    db = tmp_path_factory.mktemp("phone") / "progress.db"
    with LiveServer(max_sessions=8, lab_workers=0, frame_rate=12, plot_rate=6, readout_rate=2, design_process=False,
                    labs=LABS, database_url=f"sqlite:///{db}") as srv:
        yield srv


def _lab_frame(page):
    return until(lambda: next((f for f in page.frames if "/lab/" in f.url and "/worksheet/" not in f.url), None),
                 "the lab's frame", WAIT_MS / 1000)


def _uncovered(frame, name: str) -> bool:
    """The button ``name`` of the lab is on screen and nothing lies over its centre."""
    return frame.evaluate("""(name) => {
      const b = Array.from(document.querySelectorAll('button')).find(x => x.textContent.trim() === name);
      if (!b) return false;
      const r = b.getBoundingClientRect();
      if (r.width === 0 || r.bottom > innerHeight || r.right > innerWidth) return false;
      const top = document.elementFromPoint(r.x + r.width / 2, r.y + r.height / 2);
      return !!top && (top === b || b.contains(top));
    }""", name)


def test_a_phone_reaches_the_lab_with_one_tap_and_keeps_the_texts_place(browser, server):
    outside: list[str] = []
    ctx = loopback_context(browser, outside, width=390, height=844)
    ctx.set_default_timeout(WAIT_MS)
    page = ctx.new_page()
    page.goto(f"{server.base}/worksheet/{WS}?lang=pt")
    page.wait_for_load_state("load")
    tab_text = page.get_by_role("tab", name="Texto")
    tab_lab = page.get_by_role("tab", name="Laboratório")
    assert tab_text.is_visible() and tab_lab.is_visible()
    assert tab_lab.bounding_box()["y"] < 60  # on the first screen, at the top
    assert page.evaluate("document.documentElement.scrollWidth") <= 392  # no sideways scroll
    assert not page.locator("#lab").is_visible()  # the text tab: the lab waits, hidden (and loaded)
    page.mouse.wheel(0, 1200)
    until(lambda: page.evaluate("scrollY") >= 1000, "the text scrolled", 10)
    y_text = page.evaluate("scrollY")
    assert tab_lab.is_visible()  # the tabs stay on top while the text scrolls
    page.screenshot(path="/tmp/a3-phone-text.png")

    tab_lab.click()  # one tap
    box = page.locator("#lab").bounding_box()
    assert page.locator("#lab").is_visible()
    assert box["y"] < 140 and box["y"] + box["height"] >= 843 and box["width"] >= 389, box  # the whole screen
    assert tab_lab.get_attribute("aria-selected") == "true"
    frame = _lab_frame(page)
    frame.get_by_text("Estado:").first.wait_for()
    until(lambda: _uncovered(frame, "Rodar") and _uncovered(frame, "Pausar"), "Rodar and Pausar in view, uncovered", 30)
    # the software-rendering notice (headless Chromium draws with SwiftShader): never over Rodar/Pausar
    notice = frame.locator("[class*='mantine-Notification-root']")
    for _ in range(20):
        if notice.count():
            break
        time.sleep(0.5)
    if notice.count() and notice.first.is_visible():
        n = notice.first.bounding_box()
        for name in ("Rodar", "Pausar"):
            b = frame.get_by_role("button", name=name, exact=True).first.bounding_box()
            assert n["y"] + n["height"] <= b["y"] or b["y"] + b["height"] <= n["y"] \
                or n["x"] + n["width"] <= b["x"] or b["x"] + b["width"] <= n["x"], (name, n, b)
    assert _uncovered(frame, "Rodar") and _uncovered(frame, "Pausar")
    time.sleep(3)  # the 3D labels
    page.screenshot(path="/tmp/a3-phone-lab.png")

    tab_text.click()
    assert not page.locator("#lab").is_visible()
    until(lambda: abs(page.evaluate("scrollY") - y_text) < 5, "the text back where it was", 5)
    # a step's "Abrir esta etapa no laboratório" goes to the lab as well
    page.locator("button.to-lab").first.click()
    until(lambda: page.locator("#lab").is_visible(), "the lab after 'Abrir esta etapa'", 5)
    assert tab_lab.get_attribute("aria-selected") == "true"
    ctx.close()
    assert not outside, outside


def test_a_wide_screen_keeps_the_text_beside_the_lab(browser, server):
    outside: list[str] = []
    ctx = loopback_context(browser, outside, width=1366, height=768)
    page = ctx.new_page()
    page.goto(f"{server.base}/worksheet/{WS}?lang=pt")
    page.wait_for_load_state("load")
    assert not page.get_by_role("tab", name="Laboratório").is_visible()
    text, lab = page.locator("article.ws-text").bounding_box(), page.locator("#lab").bounding_box()
    assert page.locator("#lab").is_visible() and lab["x"] >= text["x"] + text["width"] - 2 and lab["y"] < 60
    page.screenshot(path="/tmp/a3-phone-desktop.png")
    ctx.close()
    assert not outside, outside
