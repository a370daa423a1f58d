"""A synthetic viser client on loopback, for the tests and the load benchmark (no browser needed).

It speaks viser 1.1.1's wire format through our relay: it offers the ``viser-v<version>``
subprotocol, sends a ``ViewerCameraMessage`` first (viser registers a client then), decodes the
server's frames (``[u64 raw len][u64 zstd len][zstd msgpack][aligned binary buffers]``) and can move a
slider by sending a ``GuiUpdateMessage``. Only for 127.0.0.1: it is a measuring tool, not a client.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np
import websockets
import zstandard

from app.live.viser_compat import ACK_INTERVAL_MS, FRAME_ACK_LABEL, SUBPROTOCOL

_ZSTD = zstandard.ZstdDecompressor()


def decode_frame(raw: bytes) -> list[dict]:
    """The messages of one server frame (binary arrays are left as placeholders)."""
    n_raw = int.from_bytes(raw[:8], "little")
    n_comp = int.from_bytes(raw[8:16], "little")
    inner = _ZSTD.decompress(raw[16:16 + n_comp], max_output_size=n_raw)
    doc = msgspec.msgpack.decode(inner)
    return list(doc.get("messages", ()))


def camera_message() -> bytes:
    return msgspec.msgpack.encode({
        "type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0), "position": (0.15, 0.04, 0.0), "fov": 1.0,
        "near": 0.001, "far": 10.0, "image_height": 720, "image_width": 1280, "look_at": (0.0, 0.0, -0.02),
        "up_direction": (0.0, 0.0, 1.0)})


def gui_update_message(uuid: str, value: Any) -> bytes:
    return msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})


#: the lab's own controls (not configuration keys), by the i18n key of their label: the name a probe uses
VIEW_CONTROLS = {"language": "lang", "preset": "preset", "time_scale": "time_scale"}


def _labels() -> dict[str, str]:
    """Label -> the key a probe names a control by: a configuration control's dotted key, or a view control's
    name (:data:`VIEW_CONTROLS`). By label: a student reads labels, and the tooltips say what a control does."""
    from app.live.i18n import t
    from maglev.controls import CONTROLS

    out = {}
    for lang in ("pt", "en"):
        for c in CONTROLS:
            lab = c.label(lang)
            out[f"{lab} [{c.unit}]" if c.unit else lab] = c.key
        for i18n_key, name in VIEW_CONTROLS.items():
            out[t(i18n_key, lang)] = name
    return out


_KEY_OF_LABEL = _labels()


@dataclass
class ProbeClient:
    url: str
    frames: int = 0  #: websocket frames received
    sphere_updates: list[float] = field(default_factory=list)  #: arrival times of sphere moves
    marker_z: float | None = None  #: latest reference-marker height [m]
    marker_times: list[tuple[float, float]] = field(default_factory=list)
    controls: dict[str, dict] = field(default_factory=dict)  #: dotted key (or view control, else hint) -> message
    by_label: dict[str, dict] = field(default_factory=dict)  #: label -> creation message (buttons, any control)
    markdown: dict[str, str] = field(default_factory=dict)  #: uuid -> content
    plot_updates: list[float] = field(default_factory=list)  #: arrival times of new plot data (any plot)
    bytes_received: int = 0
    close_code: int | None = None
    connected: asyncio.Event = field(default_factory=asyncio.Event)
    headers: dict | None = None  #: extra request headers (a browser's Cookie, Origin)
    ack: bool = False  #: send back the frame stamps it reads, as the lab page does (flow control)
    read_delay: float = 0.0  #: seconds it waits after each frame it reads (a slow client)
    stamps: list[tuple[float, int]] = field(default_factory=list)  #: (arrival, frame stamp) read
    _ack_uuid: str | None = None
    _acked_at: float = -1e9
    _ws: Any = None
    _end: float = 0.0

    async def run(self, seconds: float) -> None:
        async with websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None, compression=None,
                                      open_timeout=20, ping_interval=None, additional_headers=self.headers) as ws:
            self._ws = ws
            await ws.send(camera_message())
            self.connected.set()
            self._end = time.monotonic() + seconds
            try:
                while True:
                    left = self._end - time.monotonic()
                    if left <= 0:
                        break
                    try:
                        raw = await asyncio.wait_for(ws.recv(), timeout=left)
                    except asyncio.TimeoutError:
                        break
                    self._handle(raw)
                    await self._send_ack()
                    if self.read_delay:
                        await asyncio.sleep(self.read_delay)
            except websockets.ConnectionClosed as exc:
                self.close_code = exc.rcvd.code if exc.rcvd else None
            self._ws = None

    def stop(self) -> None:
        """End :meth:`run` now (at its next frame or within its wait)."""
        self._end = time.monotonic()
        if self._ws is not None:
            asyncio.ensure_future(self._ws.close())

    async def _send_ack(self) -> None:
        """The newest stamp read, negated, at most every ACK_INTERVAL_MS (the page's rule)."""
        if not (self.ack and self.stamps and self._ack_uuid) or self._ws is None:
            return
        now = time.monotonic()
        if (now - self._acked_at) * 1e3 < ACK_INTERVAL_MS:
            return
        self._acked_at = now
        await self._ws.send(gui_update_message(self._ack_uuid, -float(self.stamps[-1][1])))

    def _handle(self, raw: bytes | str) -> None:
        now = time.monotonic()
        self.frames += 1
        self.bytes_received += len(raw)
        if not isinstance(raw, bytes):
            return
        moved = False
        for m in decode_frame(raw):
            kind = m.get("type", "")
            if kind == "SetPositionMessage":
                name = m.get("name")
                if name == "/sphere":
                    moved = True
                elif name == "/markers/reference":
                    self.marker_z = float(m["position"][2])
                    self.marker_times.append((now, self.marker_z))
            elif kind.startswith("Gui") and isinstance(m.get("props"), dict):
                if m["props"].get("label"):
                    self.by_label[m["props"]["label"]] = m
                # a configuration control by its label (the lab shows no raw keys), else by its hint
                key = _KEY_OF_LABEL.get(m["props"].get("label")) or m["props"].get("hint")
                if key:
                    self.controls[key] = m
                if kind == "GuiMarkdownMessage":
                    self.markdown[m["uuid"]] = m["props"].get("_markdown", "")
                if kind == "GuiNumberMessage" and m["props"].get("label") == FRAME_ACK_LABEL:
                    self._ack_uuid = m["uuid"]
            elif kind == "GuiUpdateMessage":
                upd = m.get("updates") or {}
                if "data" in upd:
                    self.plot_updates.append(now)
                if "_markdown" in upd:
                    self.markdown[m["uuid"]] = upd["_markdown"]
                if "value" in upd and m.get("uuid") == self._ack_uuid:
                    self.stamps.append((now, int(upd["value"])))
                elif "value" in upd:
                    for c in self.controls.values():
                        if c.get("uuid") == m.get("uuid"):
                            c["value"] = upd["value"]
        if moved:
            self.sphere_updates.append(now)

    async def set_control(self, hint: str, value: Any) -> float:
        """Move the control of configuration key (or hint) ``hint``; returns the send time.

        A choice may be given by its configuration value (``"constant"``, a preset's id): it is sent as the
        label the dropdown shows, as a student's click would.
        """
        m = self.controls[hint]
        uuid = m["uuid"]
        options = m["props"].get("options")
        if options is not None and value not in options and hint == "preset":
            from app.live.view import preset_titles

            value = next((v for lang in ("pt", "en") for v in preset_titles((value,), lang).values()
                          if v in options), value)
        elif options is not None and value not in options:
            from maglev.controls import CONTROLS

            for c in CONTROLS:
                if c.key == hint:
                    for ch in c.choices:
                        if ch.value == value:
                            value = ch.pt if ch.pt in options else ch.en
                    break
        t0 = time.monotonic()
        await self._ws.send(gui_update_message(uuid, value))
        m["value"] = value  # the widget shows what the student gave (until the server writes another)
        return t0

    async def press(self, label: str, option: str | None = None) -> float:
        """Click the button (or the ``option`` of the button group) labelled ``label``, as a student would."""
        t0 = time.monotonic()
        await self._ws.send(gui_update_message(self.by_label[label]["uuid"], option if option is not None else True))
        return t0

    def fps(self, since: float | None = None) -> float:
        ts = [t for t in self.sphere_updates if since is None or t >= since]
        if len(ts) < 2:
            return 0.0
        return (len(ts) - 1) / (ts[-1] - ts[0])

    def readout(self) -> str:
        return next((c for c in self.markdown.values() if "data-status" in c), "")


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")
