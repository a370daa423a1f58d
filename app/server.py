"""``maglev-lab serve``: one uvicorn process on one public port (the CLI calls :func:`serve`)."""

from __future__ import annotations

import argparse

from app.cli import serve_arguments
from app.settings import MIN_TOKEN, Settings  # noqa: F401  (MIN_TOKEN: its home is the settings' validator)


def build_settings(host: str | None = None, port: int | None = None, labs: str | None = None, **more) -> Settings:
    """Environment (``MAGLEV_*``) first, then the command line's options (those given)."""
    overrides = {k: v for k, v in dict(host=host, port=port, labs=labs, **more).items() if v is not None}
    return Settings(**overrides)  # init arguments outrank the environment in pydantic-settings


def serve(host: str | None = None, port: int | None = None, labs: str | None = None, **more) -> None:
    """Run the service until interrupted (``maglev-lab serve [--host --port --labs DIR]``)."""
    import os

    import uvicorn

    from app.main import create_app

    # Files and folders the service makes are group-writable (0664/0775): the image runs as any uid of group 0,
    # and with 0644 a second uid on the same volume got "attempt to write a readonly database".
    os.umask(0o002)
    import logging

    # the service's own lines (capacity, the start's phases, workers restarted, sessions reclaimed) at INFO beside
    # uvicorn's; unconfigured, Python showed only its warnings
    lg = logging.getLogger("maglev")
    if not lg.handlers:
        h = logging.StreamHandler()
        h.setFormatter(logging.Formatter("%(levelname)s:     %(name)s: %(message)s"))
        lg.addHandler(h)
        lg.setLevel(logging.INFO)
        lg.propagate = False
    from pydantic import ValidationError

    try:
        settings = build_settings(host, port, labs, **more)
    except ValidationError as exc:  # a setting out of its range (a short token, a port): one line each, no traceback
        raise SystemExit("maglev-lab serve: " + "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'settings'}: {e['msg'].removeprefix('Value error, ')}"
            for e in exc.errors())) from None
    from app.identity import ClassModeError, check_settings

    try:  # an unknown MAGLEV_CLASS_MODE is refused here, in one line
        check_settings(settings)
    except ClassModeError as exc:
        raise SystemExit(f"maglev-lab serve: {exc}") from None
    from app.progress import StoragePathError, check_storage

    try:  # before the app: its signing key is kept beside the database file too (app/security.py)
        check_storage(settings.database_url, settings.answer_spool)
    except StoragePathError as exc:  # a mistake of whoever starts it: one line, no traceback
        raise SystemExit(f"maglev-lab serve: {exc}") from None
    from app.lti.config import PlatformsError, load_platforms

    try:  # a platforms file with a mistake: one line naming it and the field
        load_platforms(settings.lti_platforms)
    except PlatformsError as exc:
        raise SystemExit(f"maglev-lab serve: {exc}") from None
    try:
        check_tls(settings)
    except TlsError as exc:
        raise SystemExit(f"maglev-lab serve: {exc}") from None
    app = create_app(settings)
    scheme = "https" if settings.tls_cert else "http"
    print(f"Maglev Lab: {scheme}://{'localhost' if settings.host in ('127.0.0.1', '0.0.0.0') else settings.host}"
          f":{settings.port}/  (listening on {settings.host}:{settings.port})", flush=True)
    uvicorn.run(app, **uvicorn_options(settings))


class TlsError(ValueError):
    """MAGLEV_TLS_CERT / MAGLEV_TLS_KEY that cannot serve https (one line, Portuguese / English)."""


def check_tls(settings: Settings) -> None:
    """Both files or neither, each readable, and a key that belongs to the certificate: else :class:`TlsError`
    (ssl's own message would come as a traceback from inside uvicorn, after the app had started)."""
    import ssl

    cert, key = settings.tls_cert, settings.tls_key
    if cert is None and key is None:
        return
    if cert is None or key is None:
        given, missing = ("MAGLEV_TLS_CERT", "MAGLEV_TLS_KEY") if key is None else ("MAGLEV_TLS_KEY", "MAGLEV_TLS_CERT")
        raise TlsError(f"{given} sem {missing}: https precisa dos dois / {given} without {missing}: https needs both")
    for name, path in (("MAGLEV_TLS_CERT", cert), ("MAGLEV_TLS_KEY", key)):
        try:
            path.open("rb").close()
        except OSError as exc:
            raise TlsError(f"{name}={path}: não pôde ser lido ({exc.strerror}) / cannot be read") from None
    try:
        ssl.create_default_context(ssl.Purpose.CLIENT_AUTH).load_cert_chain(str(cert), str(key))
    except ssl.SSLError as exc:
        raise TlsError(f"{cert} e {key} não formam um par certificado/chave PEM ({exc.reason or exc}) / "
                       "are not a PEM certificate and its key") from None


def uvicorn_options(settings: Settings) -> dict:
    """uvicorn's options for the service (the tests' servers use the same).

    ``ws_max_size``: a browser's websocket message over ``ws_max_message`` (1 MiB) is refused by uvicorn
    before it is whole in memory (it was 50 MiB: six 45 MB messages cost +740 MB). ``forwarded_allow_ips``:
    the proxies whose X-Forwarded-For / -Proto are believed (https through them gives Secure cookies).
    ``ssl_certfile``/``ssl_keyfile``: https on the port itself (``tls_cert``, ``tls_key``); the request's
    scheme is then https and the cookies Secure, as behind a proxy.
    ``http``: uvicorn's own protocol with a deadline on the headers and on pauses in a body (uvicorn has
    none: 1100 connections that sent half a request were held, none closed; app/http_deadlines.py), and
    h11's limit on unfinished headers at the same 64 KB."""
    from app.http_deadlines import MAX_HEADER_BYTES, protocol_class

    return dict(host=settings.host, port=settings.port, log_level=settings.log_level, ws_per_message_deflate=False,
                ws_max_size=settings.ws_max_message, lifespan="on", proxy_headers=True,
                forwarded_allow_ips=settings.forwarded_allow_ips,
                http=protocol_class(settings.header_timeout, settings.read_timeout),
                h11_max_incomplete_event_size=MAX_HEADER_BYTES,
                **({"ssl_certfile": str(settings.tls_cert), "ssl_keyfile": str(settings.tls_key)}
                   if settings.tls_cert and settings.tls_key else {}))


def main(argv: list[str] | None = None) -> None:
    """``python -m app.server [--host H] [--port P] [--labs DIR]``: ``maglev-lab serve`` (its options are
    :func:`app.cli.serve_arguments`, one list for both)."""
    ap = serve_arguments(argparse.ArgumentParser(prog="python -m app.server", description=serve.__doc__))
    a = ap.parse_args(argv)
    serve(a.host, a.port, a.labs)


if __name__ == "__main__":
    main()
