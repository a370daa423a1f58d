"""Relay a browser's websocket (on our public port) to viser's internal loopback port, byte for byte.

Both directions are pumped as they come; a close frame on either side is forwarded with its code and
reason, so the browser sees a clean close (not 1006, which makes viser's client reconnect at once).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import time

import websockets
from starlette.websockets import WebSocket, WebSocketDisconnect, WebSocketState
from websockets.asyncio.client import connect

log = logging.getLogger("maglev.relay")

# codes a close frame may not carry (RFC 6455 7.4.1): send 1000 / 1011 instead
_RESERVED = {1005: 1000, 1006: 1011, 1015: 1011}


#: What the relay holds of viser's frames for one browser that does not take them: the frames
#: websockets queues as received, and the kernel receive buffer of the loopback socket from viser (locked: it
#: autotuned to megabytes: a client that stopped reading had its frames sent for 16 s more after the relay's
#: send to it blocked, measured). Now viser's sender for it stops about when its own socket is full, and the
#: lab pauses that viewer (app/live/view.py, UNREAD_AFTER). On loopback the small buffer costs a reading
#: browser nothing (one session's frames are ~230 kB/s).
UPSTREAM_QUEUE = 4  # frames
UPSTREAM_RCVBUF = 128 * 1024  # [bytes]


def _small_receive_buffer(upstream) -> None:
    sock = getattr(getattr(upstream, "transport", None), "get_extra_info", lambda _k: None)("socket")
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UPSTREAM_RCVBUF)


def _sendable(code: int | None) -> int:
    if code is None:
        return 1000
    return _RESERVED.get(code, code)


def pick_subprotocol(offered: list[str]) -> str | None:
    """viser's client offers ``viser-v<version>``; accept the first such (viser itself checks the version)."""
    return next((p for p in offered if p.startswith("viser-v")), None)


class RateLimit:
    """Token bucket: ``rate`` messages per second with a burst of one second's worth.

    :meth:`wait` sleeps until a token is free, so a flooding client is slowed down, never dropped:
    the last slider value always arrives.
    """

    def __init__(self, rate: float):
        self.rate = float(rate)
        self.tokens = self.rate
        self.last = time.monotonic()

    def delay(self) -> float:
        """Seconds to wait before the next message may pass (and take its token)."""
        now = time.monotonic()
        self.tokens = min(self.rate, self.tokens + (now - self.last) * self.rate)
        self.last = now
        self.tokens -= 1.0
        return 0.0 if self.tokens >= 0 else -self.tokens / self.rate

    async def wait(self) -> None:
        d = self.delay()
        if d > 0:
            await asyncio.sleep(d)


async def relay(ws: WebSocket, upstream_url: str, *, max_size: int = 50 * 1024 * 1024,
                max_rate: float = 200.0, max_message: int = 1024 * 1024) -> None:
    """Relay until either side closes. A browser's message over ``max_message`` bytes closes the connection
    with 1009 (message too big) before it reaches viser: viser's client sends GUI updates of a few hundred
    bytes, and six 45 MB messages cost viser +740 MB and a traceback each. uvicorn
    refuses larger frames itself (``ws_max_size``, app/server.py); this is the check behind another server."""
    proto = pick_subprotocol(list(ws.scope.get("subprotocols") or []))
    if proto is None:
        await ws.close(code=1002, reason="expected subprotocol viser-v<version>")
        return
    try:
        upstream = await connect(upstream_url, subprotocols=[proto], max_size=max_size, compression=None,
                                 open_timeout=10, ping_interval=None, close_timeout=2, max_queue=UPSTREAM_QUEUE)
    except (OSError, websockets.InvalidHandshake, asyncio.TimeoutError) as exc:
        log.warning("relay: viser unreachable at %s: %s", upstream_url, exc)
        await ws.close(code=1011, reason="live view unavailable")
        return
    _small_receive_buffer(upstream)
    await ws.accept(subprotocol=upstream.subprotocol or proto)

    limit = RateLimit(max_rate)

    async def browser_to_viser() -> None:
        while True:
            msg = await ws.receive()
            kind = msg["type"]
            if kind == "websocket.disconnect":
                code = _sendable(msg.get("code"))
                with contextlib.suppress(Exception):
                    await upstream.close(code=code, reason=msg.get("reason") or "")
                return
            data = msg.get("bytes")
            if data is None:
                data = msg.get("text")
            if data is not None and len(data) > max_message:
                log.warning("relay: a %d-byte message from the browser (allowed: %d): closed", len(data), max_message)
                with contextlib.suppress(Exception):
                    await ws.close(code=1009, reason="message too big")
                return
            if data is not None:
                await limit.wait()
                await upstream.send(data)

    async def viser_to_browser() -> None:
        try:
            async for data in upstream:
                if isinstance(data, bytes):
                    await ws.send_bytes(data)
                else:
                    await ws.send_text(data)
        except websockets.ConnectionClosed:
            pass
        if ws.client_state == WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await ws.close(code=_sendable(upstream.close_code), reason=upstream.close_reason or "")

    tasks = [asyncio.create_task(browser_to_viser()), asyncio.create_task(viser_to_browser())]
    try:
        done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for t in done:
            exc = t.exception()
            if exc is not None and not isinstance(exc, (WebSocketDisconnect, websockets.ConnectionClosed, RuntimeError)):
                log.warning("relay: %r", exc)
        # the other direction: give a forwarded close a moment to complete, then stop it
        if pending:
            await asyncio.wait(pending, timeout=2)
    finally:
        for t in tasks:
            t.cancel()
        with contextlib.suppress(Exception):
            await upstream.close()
        if ws.client_state == WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await ws.close(code=1000)
