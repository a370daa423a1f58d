"""``maglev-lab serve``: one uvicorn process on one public port (the CLI calls :func:`serve`)."""

from __future__ import annotations

from app.settings import Settings


def build_settings(host: str | None = None, port: int | None = None, labs: str | None = None, **more) -> Settings:
    """Environment (``MAGLEV_*``) first, then the command line's options (those given)."""
    overrides = {k: v for k, v in dict(host=host, port=port, labs=labs, **more).items() if v is not None}
    return Settings(**overrides)  # init arguments outrank the environment in pydantic-settings


def serve(host: str | None = None, port: int | None = None, labs: str | None = None, **more) -> None:
    """Run the service until interrupted (``maglev-lab serve [--host --port --labs DIR]``)."""
    import uvicorn

    from app.main import create_app

    settings = build_settings(host, port, labs, **more)
    app = create_app(settings)
    print(f"Maglev Lab: http://{'localhost' if settings.host in ('127.0.0.1', '0.0.0.0') else settings.host}"
          f":{settings.port}/  (listening on {settings.host}:{settings.port})", flush=True)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level=settings.log_level,
                ws_per_message_deflate=False, ws_max_size=50 * 1024 * 1024, lifespan="on")


def main(argv: list[str] | None = None) -> None:
    """``python -m app.server [--host H] [--port P] [--labs DIR]`` (the same as ``maglev-lab serve``)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m app.server", description=serve.__doc__)
    ap.add_argument("--host")
    ap.add_argument("--port", type=int)
    ap.add_argument("--labs")
    a = ap.parse_args(argv)
    serve(a.host, a.port, a.labs)


if __name__ == "__main__":
    main()
