"""HTTPS on one machine with no proxy: ``MAGLEV_TLS_CERT`` and ``MAGLEV_TLS_KEY`` (docs/deploy.md §1).

A self-signed certificate for 127.0.0.1 is made here; the service serves the pages, the cookies (Secure)
and the live lab's websocket (wss) over it, and Chromium draws a lab through it.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import ssl
import threading
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import ARTIFACTS, CONNECTED, free_port, warm_core

# the fast tier (`make check`) leaves this module out: ~14 s of servers, processes or long runs
pytestmark = pytest.mark.slow


def _self_signed(folder: Path, name: str = "lab") -> tuple[Path, Path]:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "127.0.0.1")])
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                           critical=False)
            .sign(key, hashes.SHA256()))
    c, k = folder / f"{name}.crt", folder / f"{name}.key"
    c.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    k.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                    serialization.NoEncryption()))
    return c, k


@pytest.fixture(scope="module")
def https_server(tmp_path_factory):
    import uvicorn

    from app.main import create_app
    from app.server import check_tls, uvicorn_options
    from app.settings import Settings

    warm_core()
    d = tmp_path_factory.mktemp("tls")
    cert, key = _self_signed(d)
    port = free_port()
    settings = Settings(host="127.0.0.1", port=port, lab_workers=0, tls_cert=cert, tls_key=key,
                        database_url=f"sqlite:///{d / 'p.db'}")
    check_tls(settings)
    server = uvicorn.Server(uvicorn.Config(create_app(settings), **{**uvicorn_options(settings), "log_level": "warning"}))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    base = f"https://127.0.0.1:{port}"
    end = time.monotonic() + 60
    while time.monotonic() < end:
        try:
            if httpx.get(base + "/healthz", verify=ssl.create_default_context(cafile=str(cert)), timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            time.sleep(0.1)
    else:
        raise RuntimeError("https server did not start")
    yield base, port, cert
    server.should_exit = True
    thread.join(timeout=15)


def test_pages_and_cookies_come_over_https_and_the_cookies_are_secure(https_server):
    base, port, cert = https_server
    r = httpx.get(base + "/", verify=ssl.create_default_context(cafile=str(cert)), timeout=10)
    assert r.status_code == 200 and "Maglev" in r.text
    r = httpx.get(base + "/lab/pabst-pid", verify=ssl.create_default_context(cafile=str(cert)), follow_redirects=False, timeout=10)
    assert r.status_code == 303
    cookies = r.headers.get_list("set-cookie")
    assert cookies and all("secure" in c.lower() for c in cookies), cookies
    with pytest.raises(httpx.HTTPError):  # the port speaks TLS only
        httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=3)


def test_the_live_lab_websocket_runs_over_wss(https_server):
    from websockets.sync.client import connect

    from tests.live_probe import SUBPROTOCOL

    base, port, cert = https_server
    r = httpx.get(base + "/lab/pabst-pid", verify=ssl.create_default_context(cafile=str(cert)), follow_redirects=False, timeout=10)
    sid = r.headers["location"].split("#")[0].split("?")[0].rsplit("/", 1)[-1]
    cookie = "; ".join(f"{k}={v}" for k, v in r.cookies.items())
    ctx = ssl.create_default_context(cafile=str(cert))
    with connect(f"wss://127.0.0.1:{port}/lab/pabst-pid/{sid}", ssl=ctx, additional_headers={"Cookie": cookie},
                 subprotocols=[SUBPROTOCOL], open_timeout=20) as ws:
        first = ws.recv(timeout=20)
    assert first  # the lab's first message: the scene and panel arrive over TLS


def test_chromium_draws_a_lab_over_https(https_server, browser):
    base, _port, _cert = https_server
    ctx = browser.new_context(viewport={"width": 1366, "height": 768}, locale="pt-BR", ignore_https_errors=True)
    try:
        page = ctx.new_page()
        page.goto(base + "/lab/pabst-pid", timeout=60_000)
        page.get_by_text(CONNECTED).first.wait_for(timeout=60_000)
        page.get_by_role("button", name="Pausar").first.wait_for(timeout=60_000)  # the lab's panel came over wss
        page.wait_for_timeout(1500)
        assert page.url.startswith("https://")
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "tls-lab.png"))
    finally:
        ctx.close()


def test_a_certificate_without_its_key_or_a_wrong_pair_is_one_line_at_start(tmp_path):
    from app.server import TlsError, check_tls
    from app.settings import Settings

    cert, key = _self_signed(tmp_path, "a")
    _other_cert, other_key = _self_signed(tmp_path, "b")
    with pytest.raises(TlsError, match="MAGLEV_TLS_CERT sem MAGLEV_TLS_KEY"):
        check_tls(Settings(tls_cert=cert))
    with pytest.raises(TlsError, match="não pôde ser lido"):
        check_tls(Settings(tls_cert=cert, tls_key=tmp_path / "missing.key"))
    with pytest.raises(TlsError, match="não formam um par"):
        check_tls(Settings(tls_cert=cert, tls_key=other_key))
    check_tls(Settings(tls_cert=cert, tls_key=key))  # the right pair passes


def test_the_image_healthcheck_asks_healthz_over_https_when_the_service_serves_it(https_server):
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    _base, port, cert = https_server
    env = {**os.environ, "PYTHONPATH": str(root), "MAGLEV_PORT": str(port)}
    run = lambda e: subprocess.run([sys.executable, "-m", "app.healthcheck"], env=e, timeout=30).returncode  # noqa: E731
    assert run({**env, "MAGLEV_TLS_CERT": str(cert)}) == 0
    assert run({k: v for k, v in env.items() if k != "MAGLEV_TLS_CERT"}) == 1  # http to a TLS port: unhealthy
    assert run({**env, "MAGLEV_TLS_CERT": str(cert), "MAGLEV_PORT": str(free_port())}) == 1  # nothing there
