"""LTI 1.3 in a real browser: headless Chromium, pt-BR, launches the lab from a course page of the
stand-in Moodle (tests/lti_platform.py) on another host name, as a student does.

- **https, iframe**: the LMS on ``https://localhost``, the lab on ``https://127.0.0.1`` (two sites), one
  self-signed certificate made here for both. The course page "Controle Digital 2026/2" shows the activity
  in an iframe; the lab's login, Moodle's self-posting form and the lab's launch all happen inside it, with
  the lab's cookies third-party there (``SameSite=None; Secure; Partitioned``). The worksheet opens in the
  iframe, the student answers through the page, and the score reaches the LMS's line item.
  "Sair" there logs the student out (the partitioned cookie deleted, not only the first-party one).
- **cookies blocked**: the same over plain http, where a browser refuses the lab's cookies inside the
  iframe: the lab's login sees it before it goes on to the LMS and says, in Portuguese, to open the activity
  in a new window, with a button that does (Moodle's launch hint is used once: it must be offered before the
  LMS's authentication); that tab reaches the worksheet, and so does the course's "Nova janela" link.

The lab's calls to the LMS (JWKS, token, scores) go through ``requests``, told to trust the test's
certificate with ``REQUESTS_CA_BUNDLE`` for this test alone: the lab's TLS checking is not weakened.
The course's teacher opens the same activity: the class panel of that course inside the iframe.
Screenshots: artifacts/lti/iframe-launch.png, answered.png, teacher-panel.png, iframe-blocked.png, new-window.png.
Everything stays on loopback (the contexts refuse any other address); about 1 min 40 s on 2 cores.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import ssl
import threading
import time
from pathlib import Path
from urllib.parse import urlencode

import httpx
import pytest

from tests.conftest import ARGS, ARTIFACTS, CHROMIUM, CONNECTED, free_port, until
from tests.lti_platform import COURSE, LEARNER, Platform

WS = "pabst-1-malha-aberta"
STEP, QUESTION = "equilibrio", "ie"
SHOTS = ARTIFACTS / "lti"

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]


def self_signed(folder: Path) -> tuple[Path, Path]:
    """A certificate for ``localhost`` and ``127.0.0.1`` that is its own authority (the trust anchor the
    lab's ``requests`` and the test's httpx are given) and its key."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "maglev-lab test (loopback)")])
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(hours=1)).not_valid_after(now + dt.timedelta(days=2))
            .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                        x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), False)
            .add_extension(x509.BasicConstraints(ca=True, path_length=None), True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False, decipher_only=False), True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), False)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), False)
            .sign(key, hashes.SHA256()))
    cert_path, key_path = folder / "cert.pem", folder / "key.pem"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    return cert_path, key_path


class Sites:
    """The lab on 127.0.0.1 and the stand-in Moodle on localhost, both over ``scheme``, the live lab with them."""

    def __init__(self, folder: Path, scheme: str, cert: tuple[Path, Path] | None):
        import uvicorn

        from app.main import create_app
        from app.server import uvicorn_options
        from app.settings import Settings

        self.verify = ssl.create_default_context(cafile=str(cert[0])) if cert else True
        self.port, plat_port = free_port(), free_port()
        self.base = f"{scheme}://127.0.0.1:{self.port}"
        self.platform = Platform(f"{scheme}://localhost:{plat_port}", self.base)
        (folder / "platforms.toml").write_text(self.platform.toml(), encoding="utf-8")
        # the live lab beside the worksheet, light: sessions in this process, few frames
        self.settings = Settings(host="127.0.0.1", port=self.port, database_url=f"sqlite:///{folder}/p.db",
                                 lti_platforms=folder / "platforms.toml", lab_workers=0, compute_slots=1,
                                 max_sessions=4, frame_rate=8, plot_rate=4, readout_rate=2, design_process=False)
        self.app = create_app(self.settings)
        self.app.state.lti.grades.period = 0.2
        tls = {"ssl_certfile": str(cert[0]), "ssl_keyfile": str(cert[1])} if cert else {}
        self.servers = [uvicorn.Server(uvicorn.Config(self.app, **{**uvicorn_options(self.settings),
                                                                   "log_level": "warning", **tls})),
                        uvicorn.Server(uvicorn.Config(self.platform.app, host="127.0.0.1", port=plat_port,
                                                      log_level="warning", **tls))]
        self.threads = [threading.Thread(target=s.run, daemon=True) for s in self.servers]

    def _up(self, url: str) -> bool:
        try:
            return httpx.get(url, timeout=2, verify=self.verify, trust_env=False).status_code == 200
        except httpx.HTTPError:
            return False

    def __enter__(self):
        for t in self.threads:
            t.start()
        until(lambda: self._up(self.base + "/healthz") and self._up(self.platform.base + "/jwks"),
              "the lab and the LMS", 60)
        return self

    def __exit__(self, *exc):
        for s in self.servers:
            s.should_exit = True
        for t in self.threads:
            t.join(timeout=15)

    def course(self, user: str, name: str, container: str = "iframe", role: str = "student") -> str:
        """The LMS's page of the activity for ``user`` (``container``: Moodle's "Incorporar" or "Nova janela";
        ``role``: student or teacher)."""
        q = urlencode({"user": user, "worksheet": WS, "name": name, "container": container, "role": role})
        return f"{self.platform.base}/course?{q}"

    def scores(self, user: str) -> list[dict]:
        return [s for s in self.platform.scores.get("li-1", []) if s["userId"] == user]

    def worksheet(self):
        from app.labs import get_worksheet

        return get_worksheet(self.settings, WS)

    def lab_overrides(self, doc, cookie: str) -> dict:
        """The settings the live lab beside the worksheet ``doc`` (a page or a frame) runs, as its owner sees them."""
        inner = until(lambda: (doc.locator("#lab").element_handle().content_frame()), "the lab's frame", 10)
        sid = inner.url.split("?")[0].split("#")[0].rsplit("/", 1)[-1]
        r = httpx.get(f"{self.base}/api/sessions/{sid}", headers={"Cookie": f"maglev_student={cookie}"},
                      verify=self.verify, trust_env=False, timeout=10)
        assert r.status_code == 200, r.text[:300]
        return r.json()["overrides"]


@pytest.fixture(scope="module")
def chromium():
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip playwright is not installed")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS + ["--ignore-certificate-errors"])
        yield b
        b.close()


def two_sites_context(browser, sites: Sites, outside: list[str], errors: list[str]):
    """A pt-BR context that reaches the lab and the LMS of ``sites`` (two host names on loopback) and nothing
    else: any other request is refused and its URL appended to ``outside``; pages' uncaught errors go to
    ``errors``. Like Chromium's incognito windows, a Playwright context blocks third-party cookies and
    storage that are not partitioned: inside the iframe only CHIPS cookies live."""
    lab = sites.base.split("://", 1)[1]
    lms = sites.platform.base.split("://", 1)[1]
    allowed = tuple(f"{s}://{h}" for h in (lab, lms) for s in ("http", "https", "ws", "wss")) + ("data:", "blob:")
    ctx = browser.new_context(viewport={"width": 1600, "height": 1000}, locale="pt-BR")

    def watch(route):
        if not route.request.url.startswith(allowed):
            outside.append(route.request.url)
            return route.abort()
        return route.continue_()
    ctx.route("**/*", watch)
    ctx.on("page", lambda pg: pg.on("pageerror", lambda e: errors.append(f"{pg.url}: {e}")))
    return ctx


def lab_frame(page, sites: Sites, path: str):
    """The lab's document inside the course page's iframe, once it is at ``path``."""
    def found():
        el = page.locator("#contentframe").element_handle()
        frame = el.content_frame() if el else None
        return frame if frame and frame.url.startswith(sites.base + path) else None
    return until(found, f"the lab's {path} inside the LMS's iframe", 30)


def settled(lab) -> None:
    """Wait until the live lab's panels are laid out (its first plot's title on one line), then a few frames."""
    title = lab.get_by_text("Posição x e referência").first
    title.wait_for(timeout=30_000)
    until(lambda: (title.bounding_box() or {}).get("height", 99) < 30, "the lab's plots laid out", 20)
    time.sleep(1.0)


def cookie(ctx, sites: Sites, name: str = "maglev_student") -> dict | None:
    return next((c for c in ctx.cookies(sites.base) if c["name"] == name), None)


@pytest.fixture
def tls(monkeypatch, tmp_path):
    cert = self_signed(tmp_path)
    # the lab's requests to the LMS (JWKS, token, scores) trust this certificate, in this test only
    monkeypatch.setenv("REQUESTS_CA_BUNDLE", str(cert[0]))
    return cert


def test_a_student_in_the_lms_iframe_answers_and_the_score_reaches_the_line_item(chromium, tmp_path, tls):
    from tests.conftest import warm_core

    warm_core()
    SHOTS.mkdir(parents=True, exist_ok=True)
    outside, errors = [], []
    with Sites(tmp_path, "https", tls) as sites:
        ctx = two_sites_context(chromium, sites, outside, errors)
        page = ctx.new_page()
        page.goto(sites.course("u-ana", "Ana Souza"))
        assert page.get_by_role("heading", name=COURSE).is_visible()
        # login, Moodle's form, launch: all inside the iframe, which ends on the worksheet
        frame = lab_frame(page, sites, f"/worksheet/{WS}")
        frame.locator("#name-value", has_text="Ana Souza").wait_for(timeout=15_000)  # the name from Moodle
        assert frame.locator("#name-form").is_hidden()  # no "Seu nome" form for a known student
        lab = frame.frame_locator("#lab")
        lab.get_by_text(CONNECTED).first.wait_for(timeout=45_000)  # the live lab, two frames deep
        # the lab's cookies inside the iframe: third-party, partitioned under the LMS's site (CHIPS)
        mine = cookie(ctx, sites)
        assert mine and mine["secure"] and mine["sameSite"] == "None", ctx.cookies()
        if "partitionKey" in mine:
            assert "localhost" in str(mine["partitionKey"]), mine
        settled(lab)
        page.screenshot(path=str(SHOTS / "iframe-launch.png"))
        overrides = sites.lab_overrides(frame, mine["value"])

        form = frame.locator(f"form.question[data-step='{STEP}'][data-question='{QUESTION}']")
        form.scroll_into_view_if_needed()
        right = float(sites.worksheet().expected(STEP, QUESTION))
        form.locator("input[type=text]").fill(f"{right:.4g}".replace(".", ","))  # typed the Brazilian way
        form.get_by_role("button", name="Verificar").click()
        form.locator(".feedback.ok", has_text="Correto").wait_for(timeout=15_000)
        score = until(lambda: next((s for s in sites.scores("u-ana") if s.get("scoreGiven")), None),
                      "the score at the LMS's line item", 20)
        form.scroll_into_view_if_needed()
        settled(lab)
        page.screenshot(path=str(SHOTS / "answered.png"))

        # "Sair" inside the iframe: the partitioned identity goes (a Lax deletion alone does not reach it)
        # (no dialog: the LMS brings her back, there is no personal code to warn of)
        frame.locator("#logout-btn").click()
        frame.get_by_text("Você saiu").wait_for(timeout=15_000)
        frame.locator("#name-form").wait_for(timeout=5_000)
        assert "Ana Souza" not in frame.locator("body").inner_text()
        after = cookie(ctx, sites)
        assert after is None or after["value"] != mine["value"], after
        ctx.close()

        # the course's teacher opens the same activity: the class panel of this course, inside the iframe, with
        # what reached Moodle; "Sincronizar turma" lists the enrolled student who has not opened the lab yet
        sites.platform.members["course-1"] = [
            {"user_id": "u-ana", "name": "Ana Souza", "email": "ana@ufsc.br", "roles": [LEARNER], "status": "Active"},
            {"user_id": "u-davi", "name": "Davi Moreira", "email": "davi@ufsc.br", "roles": [LEARNER],
             "status": "Active"}]
        ctx = two_sites_context(chromium, sites, outside, errors)
        page = ctx.new_page()
        page.goto(sites.course("prof-helena", "Profa. Helena Prado", role="teacher"))
        panel = lab_frame(page, sites, "/instructor")
        panel.get_by_role("heading", name=f"Turma do Moodle: {COURSE}").wait_for(timeout=15_000)
        ana = panel.locator("table.class-grid tr", has_text="Ana Souza")
        assert ana.locator("td.lms.sent").count() == 1, ana.inner_html()
        panel.get_by_role("button", name="Sincronizar turma com o Moodle / sync the class").click()
        panel.get_by_text("Turma sincronizada").wait_for(timeout=15_000)
        davi = panel.locator("table.roster tr", has_text="Davi Moreira")
        assert "ainda não" in davi.inner_text()
        page.screenshot(path=str(SHOTS / "teacher-panel.png"), full_page=True)
        ctx.close()
    assert score["gradingProgress"] == "FullyGraded" and score["scoreGiven"] == pytest.approx(1.0), score
    assert not sites.platform.refused, sites.platform.refused
    assert errors == [] and outside == [], (errors, outside)
    want = sites.worksheet().overrides(STEP)
    # the step's settings reach the lab inside the iframe: /worksheet/<id>/lab's cookies are third-party ones
    # there (app.security.set_site_cookie; with SameSite=Lax the browser refused them and the lab ran the preset)
    assert overrides == want, (overrides, want)


def test_blocked_cookies_in_the_iframe_say_open_in_a_new_window_and_the_new_window_works(chromium, tmp_path):
    SHOTS.mkdir(parents=True, exist_ok=True)
    outside, errors = [], []
    with Sites(tmp_path, "http", None) as sites:
        ctx = two_sites_context(chromium, sites, outside, errors)
        page = ctx.new_page()
        page.goto(sites.course("u-bia", "Bia Lima"))
        # over http the lab's cookies cannot live inside the iframe: its login says so before going on to the LMS
        frame = lab_frame(page, sites, "/lti/login")
        button = frame.get_by_role("link", name="Abrir em nova janela")
        button.wait_for(timeout=15_000)
        text = frame.locator("body").inner_text()
        assert "Abra a atividade em nova janela" in text and "bloqueia os cookies" in text, text
        page.screenshot(path=str(SHOTS / "iframe-blocked.png"))

        # the lab's own button: the same login in a tab of its own, where the cookies are first-party
        with ctx.expect_page() as new:
            button.click()
        tab = new.value
        tab.wait_for_url(f"{sites.base}/worksheet/{WS}*", timeout=20_000)
        tab.locator("#name-value", has_text="Bia Lima").wait_for(timeout=15_000)
        tab.frame_locator("#lab").get_by_text(CONNECTED).first.wait_for(timeout=45_000)
        time.sleep(0.5)
        tab.screenshot(path=str(SHOTS / "new-window.png"))
        # first-party, the lab beside the worksheet runs the step's settings (in the iframe it did not)
        assert sites.lab_overrides(tab, cookie(ctx, sites)["value"]) == sites.worksheet().overrides(STEP)
        tab.close()

        # the teacher's remedy: the activity set to "Nova janela" in the LMS, its link opens the lab in a tab
        page.goto(sites.course("u-bia", "Bia Lima", container="window"))
        with ctx.expect_page() as new:
            page.get_by_role("link", name="Abrir Maglev Lab em nova janela").click()
        tab = new.value
        tab.wait_for_url(f"{sites.base}/worksheet/{WS}*", timeout=20_000)
        tab.locator("#name-value", has_text="Bia Lima").wait_for(timeout=15_000)
        ctx.close()
    assert not sites.platform.refused, sites.platform.refused
    assert errors == [] and outside == [], (errors, outside)
