"""Shared fixtures of the service tests: a real uvicorn server of the app on a free loopback port."""

from __future__ import annotations

import re

import socket
from pathlib import Path
import threading
import time

import httpx
import pytest


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    def __init__(self, **settings):
        import uvicorn

        from app.main import create_app
        from app.settings import Settings

        self.port = free_port()
        settings.setdefault("lab_workers", 0)  # sessions in this process: tests read them directly
        self.settings = Settings(host="127.0.0.1", port=self.port, **settings)
        self.app = create_app(self.settings)
        from app.server import uvicorn_options

        # the service's own uvicorn options (message size, proxies), quieter
        config = uvicorn.Config(self.app, **{**uvicorn_options(self.settings), "log_level": "warning"})
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def ws(self, path: str) -> str:
        return f"ws://127.0.0.1:{self.port}{path}"

    @property
    def labs(self):
        return self.app.state.labs

    def __enter__(self):
        self.thread.start()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.base + "/healthz", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError("server did not start")

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(timeout=15)


def warm_core() -> None:
    """Load the compiled kernel and the design code once, so a test's first session starts at once."""
    import maglev
    from app.live.session import run_design

    maglev.simulate("pabst-pid", duration=0.01)
    run_design(maglev.load_config("pabst-pid"))


@pytest.fixture(scope="module")
def live_server():
    warm_core()
    with LiveServer(max_sessions=40) as srv:  # sessions outlive their tests (kept for a reload)
        yield srv


# ---- headless Chromium for the browser tests (Debian's; `playwright install` cannot download here)
CHROMIUM = "/usr/bin/chromium"
#: viser's connection status once connected, in either language (app.live.viser_compat.CLIENT_TEXTS_PT)
CONNECTED = re.compile(r"^(Connected|Conectado)$")
ARTIFACTS = Path(__file__).resolve().parent.parent / "artifacts"
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-gpu-sandbox", "--disable-gpu-rasterization"]


def loopback_context(browser, outside: list[str], width: int = 1600, height: int = 900, locale: str = "pt-BR"):
    """A browser context from which nothing may leave the machine: any non-loopback request is refused
    and its URL appended to ``outside``."""
    ctx = browser.new_context(viewport={"width": width, "height": height}, locale=locale)

    def watch(route):
        url = route.request.url
        if not url.startswith(("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:")):
            outside.append(url)
            return route.abort()
        return route.continue_()
    ctx.route("**/*", watch)
    return ctx


def pytest_collection_modifyitems(config, items):
    """A test that takes the ``browser`` fixture is a browser test (``-m "not browser"``, ``make check``), whether
    or not its module says so."""
    for item in items:
        if "browser" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.browser)


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip playwright is not installed")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        yield b
        b.close()


def browser_headers(page_or_ctx) -> dict:
    """The Cookie header of a Playwright page's browser: a live session is its browser's only
    (docs/security.md), so the tests read a browser's session state with that browser's cookie."""
    ctx = getattr(page_or_ctx, "context", page_or_ctx)
    jar = "; ".join(f"{c['name']}={c['value']}" for c in ctx.cookies() if c["name"] == "maglev_student")
    return {"Cookie": jar} if jar else {}


def issued_lab(base: str, preset: str = "pabst-pid") -> tuple[str, dict]:
    """What a browser gets from ``/lab/<preset>``: the session id the service signed and its cookie
    (as a Cookie header); only such ids open a live session (app/security.py)."""
    import httpx

    r = httpx.get(f"{base}/lab/{preset}", follow_redirects=False, timeout=10)
    assert r.status_code == 303, r.text[:300]
    sid = r.headers["location"].split("#")[0].split("?")[0].rsplit("/", 1)[-1]
    cookie = "; ".join(f"{k}={v}" for k, v in r.cookies.items())
    return sid, ({"Cookie": cookie} if cookie else {})


async def apoll(pred, timeout: float = 10.0, every: float = 0.05) -> bool:
    """Inside an event loop (the live probes'): wait until ``pred()`` is true; False after ``timeout`` s."""
    import asyncio

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        await asyncio.sleep(every)
    return False


def until(pred, what: str, timeout: float, every: float = 0.2):
    """Poll ``pred`` until it returns something true (returned) or fail naming ``what`` after ``timeout`` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = pred()
        if got:
            return got
        time.sleep(every)
    raise AssertionError(f"{what}: not within {timeout:g} s")
