"""Deadlines on what a client sends: a connection that dribbles its request is closed.

uvicorn has no header timeout of its own: its only timer, ``timeout_keep_alive`` (5 s), is armed after a
response and cancelled by the first byte of the next request, and nothing is armed when a connection opens.
1100 connections that sent half a request line and stopped were held for as long as they stayed open
(16 s and more in the attack run, none closed), each a socket and a parser of the public process.

:func:`protocol_class` wraps the HTTP protocol uvicorn would pick (``auto``: httptools here, h11 without
it) with three bounds, all on the event loop (one timer handle per connection, nothing per byte):

- **headers**: from the connection's opening, or from the first byte of a kept-alive connection's next
  request, the client has ``header_timeout`` seconds to finish the request line and headers; past it the
  connection is closed. A deadline, not a pause between bytes: one byte a second does not reset it.
- **header size**: more than ``MAX_HEADER_BYTES`` without the headers' end gets 431 and is closed
  (httptools keeps growing the URL and a header's value otherwise; h11 has its own limit, set the same).
- **body**: while the service reads a request's body, ``read_timeout`` seconds without a byte closes the
  connection (not while uvicorn itself paused the reading: the app has not read what it has yet).

A websocket, once upgraded, is another protocol and none of this applies to it (it has pings).
"""

from __future__ import annotations

import asyncio

MAX_HEADER_BYTES = 64 * 1024  #: request line and headers, at most (a browser sends 1-8 KB; nginx 4 x 8 KB)

_431 = (b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-type: text/plain; charset=utf-8\r\n"
        b"connection: close\r\ncontent-length: 32\r\n\r\nrequest headers over 64 KB: 431\n")


class HeaderDeadline:
    """Mixin over uvicorn's ``HttpToolsProtocol`` or ``H11Protocol`` (both keep ``cycle``, ``flow`` and
    ``transport`` and call ``on_response_complete``); see the module's text."""

    header_timeout: float = 5.0
    read_timeout: float = 10.0
    _head_timer: asyncio.TimerHandle | None = None
    _body_timer: asyncio.TimerHandle | None = None
    _head_bytes = 0

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._arm_head()

    def data_received(self, data: bytes) -> None:
        if self._waiting() and self._head_timer is None:  # a kept-alive connection's next request begins
            self._arm_head()
        super().data_received(data)
        if self.transport.is_closing() or self.transport.get_protocol() is not self:  # closed, or a websocket
            self._disarm()
            return
        if self._waiting():
            self._head_bytes += len(data)  # counted only while the headers have not ended: a body is not
            if self._head_bytes > MAX_HEADER_BYTES:
                self._disarm()
                self.transport.write(_431)
                self.transport.close()
            return
        self._cancel_head()
        if self._reading_body():
            self._arm_body()
        else:
            self._cancel_body()

    def on_response_complete(self) -> None:
        self._disarm()  # the next request's deadline starts with its first byte (until then: keep-alive's)
        super().on_response_complete()

    def connection_lost(self, exc) -> None:
        self._disarm()
        super().connection_lost(exc)

    # -- state -------------------------------------------------------------------------------------
    def _waiting(self) -> bool:
        """No request in progress: the next bytes are a request line and headers."""
        c = self.cycle
        return c is None or c.response_complete

    def _reading_body(self) -> bool:
        c = self.cycle
        return c is not None and c.more_body and not c.response_complete

    # -- timers ------------------------------------------------------------------------------------
    def _arm_head(self) -> None:
        self._cancel_head()
        self._head_bytes = 0
        self._head_timer = self.loop.call_later(self.header_timeout, self._head_late)

    def _arm_body(self) -> None:
        self._cancel_body()
        self._body_timer = self.loop.call_later(self.read_timeout, self._body_late)

    def _cancel_head(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _cancel_body(self) -> None:
        if self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None

    def _disarm(self) -> None:
        self._cancel_head()
        self._cancel_body()

    def _ours(self) -> bool:
        return not self.transport.is_closing() and self.transport.get_protocol() is self

    def _head_late(self) -> None:
        self._head_timer = None
        if self._ours() and self._waiting():
            self.transport.close()

    def _body_late(self) -> None:
        self._body_timer = None
        if not (self._ours() and self._reading_body()):
            return
        if self.flow.read_paused:  # uvicorn stopped reading (the app has a full buffer): not the client's pause
            self._arm_body()
            return
        self.transport.close()  # the app's receive() gets http.disconnect


def protocol_class(header_timeout: float, read_timeout: float) -> type:
    """uvicorn's ``http=`` protocol: the one ``auto`` picks, with the deadlines above."""
    from uvicorn.protocols.http.auto import AutoHTTPProtocol

    return type("DeadlineHTTPProtocol", (HeaderDeadline, AutoHTTPProtocol),
                {"header_timeout": float(header_timeout), "read_timeout": float(read_timeout),
                 "__module__": __name__})
