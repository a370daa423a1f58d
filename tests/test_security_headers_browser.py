"""Promise: the lab works under its Content-Security-Policy (headless Chromium).

viser's bundled client is one index.html with inline module scripts and styles, workers and images
from blob:/data: URLs and WebGL: the policy of app/security.py must let all of it run. The test opens
the lab and a worksheet beside its lab, waits until each connects and draws, and fails on any CSP
violation (the page's own ``securitypolicyviolation`` events and the console's reports).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from tests.conftest import CONNECTED, ARTIFACTS, LiveServer, loopback_context, warm_core

# the fast tier (`make check`) leaves this module out: ~22 s of servers, processes or long runs
pytestmark = pytest.mark.slow

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "pabst-5-malha-interna"
WAIT_MS = 90_000

WATCH = """
window.__csp = [];
document.addEventListener('securitypolicyviolation', function (e) {
  window.__csp.push(e.violatedDirective + ' ' + e.blockedURI + ' ' + (e.sourceFile || '') + ':' + e.lineNumber);
});
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    warm_core()
    db = tmp_path_factory.mktemp("csp") / "p.db"
    with LiveServer(max_sessions=4, labs=LABS, database_url=f"sqlite:///{db}", design_process=False) as srv:
        yield srv


def _watch(ctx, console: list[str]):
    ctx.add_init_script(WATCH)

    def on_console(msg):
        if "Content Security Policy" in msg.text or "Content-Security-Policy" in msg.text:
            console.append(msg.text)
    return on_console


def test_the_lab_connects_and_draws_under_the_csp(browser, server):
    outside: list[str] = []
    console: list[str] = []
    ctx = loopback_context(browser, outside)
    handler = _watch(ctx, console)
    page = ctx.new_page()
    page.on("console", handler)
    resp = page.goto(f"{server.base}/lab/pabst-pid")
    assert "frame-ancestors" in (resp.headers.get("content-security-policy") or "")
    page.get_by_text(CONNECTED).first.wait_for(timeout=WAIT_MS)
    page.get_by_text("seguindo a referência").first.wait_for(timeout=WAIT_MS)
    box = page.locator("canvas").first.bounding_box()
    assert box and box["width"] > 300 and box["height"] > 300
    time.sleep(2.0)  # a few frames drawn, workers started
    violations = page.evaluate("window.__csp")
    assert not violations and not console, (violations, console)
    # drawing: the simulation runs and its readout changes on the page (the scene is WebGL: its pixels
    # are not readable back without preserveDrawingBuffer; the screenshot below shows it)
    sid = page.url.split("?")[0].split("#")[0].rstrip("/").rsplit("/", 1)[-1]
    ses = server.labs.sessions[sid]
    t0 = ses.state()["time"]
    time.sleep(2.0)
    st = ses.state()
    assert st["viewers"] == 1 and st["time"] > t0, st
    ARTIFACTS.mkdir(exist_ok=True)
    try:  # a picture to look at; slow under swiftshader on a busy machine, so not a condition
        page.screenshot(path=str(ARTIFACTS / "security-csp-lab.png"), timeout=90_000)
    except Exception:  # noqa: BLE001
        pass
    assert not page.evaluate("window.__csp") and not console
    assert not outside, outside
    ctx.close()


def test_a_worksheet_and_its_lab_work_under_the_csp(browser, server):
    outside: list[str] = []
    console: list[str] = []
    ctx = loopback_context(browser, outside, height=950)
    handler = _watch(ctx, console)
    page = ctx.new_page()
    page.on("console", handler)
    page.goto(f"{server.base}/worksheet/{WS}?lang=pt")
    lab = page.frame_locator("iframe#lab")
    lab.get_by_text(CONNECTED).first.wait_for(timeout=WAIT_MS)
    page.locator("math").first.wait_for(timeout=WAIT_MS)
    time.sleep(2.0)
    frames = [page.main_frame, *page.main_frame.child_frames]
    violations = [v for f in frames for v in (f.evaluate("window.__csp || []"))]
    assert not violations and not console, (violations, console)
    assert not outside, outside
    ctx.close()
