"""Maglev Lab service: FastAPI + uvicorn + viser, one isolated live simulation per browser tab.

Layout (like FastAPI's full-stack template):

- :mod:`app.settings`      pydantic-settings (env prefix ``MAGLEV_``, CLI overrides)
- :mod:`app.schemas`       request/response models of the REST API
- :mod:`app.dependencies`  FastAPI dependencies (settings, engine, lab manager)
- :mod:`app.routes`        pages (landing, lab), REST API, websocket relay, health
- :mod:`app.live`          per-student sessions, the viser scene and GUI, the frame loop
- :mod:`app.main`          ``create_app()``; :mod:`app.server` ``serve()`` for ``maglev-lab serve``
"""
