"""The service's start, said while it happens.

On a loaded 2-core host the start took 14-31 s to ``/healthz`` (the answers' database and spool, the lab
worker processes, each importing numba's kernels), and uvicorn serves nothing until its lifespan
startup returns: the port stayed closed and nothing said what the service was doing. Now the lifespan
returns at once and the phases run in a task beside the server:

* ``/healthz`` answers at once: HTTP 503 with ``status = "starting"`` and the current ``phase`` until the
  service is ready (the image's HEALTHCHECK and a Kubernetes startup probe count that as not ready
  yet), then 200 as before; 503 ``"failed"`` with the reason if a phase raised;
* every other request (and websocket) waits for the start, up to ``hold`` seconds, then gets a 503 in
  both languages with ``Retry-After``: a student who opens the lab during a restart waits instead of
  seeing a refused connection, and a test's first request finds a ready service as before.

The start log keeps its lines ``start: <phase> in <s> s`` and ``start: ready in <s> s``.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time

log = logging.getLogger("maglev.app")

#: paths that answer during the start: the health check, the metrics (maglev_ready 0) and the pages' static files
ALWAYS = ("/healthz", "/metrics", "/static/")


class Startup:
    """Where the start is: ``phase`` (a few words), ``ready``, ``error``; ``elapsed`` since it began."""

    def __init__(self) -> None:
        self.t0 = self._last = time.monotonic()
        self.phase = "starting"
        self.error: str | None = None
        self._ready: asyncio.Event | None = None  # made by the lifespan (bind)
        self.ready = False

    def bind(self) -> None:
        """Make the event in the running loop (the lifespan's)."""
        self._ready = asyncio.Event()

    def begin(self, phase: str) -> None:
        self.phase = phase

    def done(self) -> None:
        """The phase :meth:`begin` named finished: one log line with its time (the next one starts now)."""
        now = time.monotonic()
        log.info("start: %s in %.1f s", self.phase, now - self._last)
        self._last = now

    def finish(self, error: BaseException | None = None) -> None:
        if error is None:
            self.phase, self.ready = "ready", True
            log.info("start: ready in %.1f s", time.monotonic() - self.t0)
        else:
            self.error = f"{type(error).__name__}: {error}"
            log.error("start: failed during '%s' after %.1f s: %s", self.phase, time.monotonic() - self.t0,
                      self.error)
            self.phase = "failed"
        if self._ready is not None:
            self._ready.set()

    @property
    def pending(self) -> bool:
        """Under way (or failed): a lifespan began it and it is not ready. An app run without its lifespan
        (a test's client outside ``with``) never starts and is served as before."""
        return self._ready is not None and not self.ready

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    async def wait(self, timeout: float) -> bool:
        """True once ready (False: failed, or still starting after ``timeout`` seconds)."""
        if not self.pending:
            return True
        try:
            await asyncio.wait_for(self._ready.wait(), timeout)
        except asyncio.TimeoutError:
            return False
        return self.ready


class HoldUntilReady:
    """ASGI middleware: requests other than :data:`ALWAYS` wait for the start (see the module's docstring)."""

    def __init__(self, app, startup: Startup, hold: float = 60.0) -> None:
        self.app, self.startup, self.hold = app, startup, hold

    async def __call__(self, scope, receive, send):
        st = self.startup
        if scope["type"] not in ("http", "websocket") or not st.pending or scope["path"].startswith(ALWAYS):
            return await self.app(scope, receive, send)
        if await st.wait(self.hold):
            return await self.app(scope, receive, send)
        if scope["type"] == "websocket":  # refused before it is accepted: the page's reconnection retries
            await send({"type": "websocket.close", "code": 1013})
            return
        body = json.dumps({"detail": "O serviço está iniciando; tente de novo em alguns segundos. / The service is"
                                     " starting; try again in a few seconds.",
                           "phase": st.phase}, ensure_ascii=False).encode()
        await send({"type": "http.response.start", "status": 503,
                    "headers": [(b"content-type", b"application/json; charset=utf-8"), (b"retry-after", b"5"),
                                (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})
