"""The viser adapter (app/live/viser_compat.py) against the installed viser: every internal it relies on is
there, a missing one is named (in the check, the log and /healthz), and with a real viser server and a real
websocket client the per-frame fast paths are the ones in use and their messages reach the client."""

from __future__ import annotations

import asyncio
import logging
import threading
import time

import httpx
import numpy as np
import pytest
import viser
import websockets
from viser._assignable_props_api import AssignablePropsBase

from app.live import viser_compat
from app.live.manager import new_session_id
from tests.live_probe import ProbeClient, camera_message, decode_frame
from tests.conftest import LiveServer, free_port, warm_core

pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")


@pytest.fixture
def server():  # one per test: its client-connect callbacks are the test's own
    srv = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield srv
    srv.stop()


@pytest.fixture
def fresh(monkeypatch):
    """This test's own counts, warnings and missing list (the module's are per process)."""
    monkeypatch.setattr(viser_compat, "COUNTS", {})
    monkeypatch.setattr(viser_compat, "_warned", set())
    monkeypatch.setattr(viser_compat, "MISSING", [])


def test_every_internal_is_there_in_the_installed_viser(server, fresh):
    """Fails when a viser (or websockets, asyncio) upgrade removes or reshapes an internal the lab relies on."""
    assert viser_compat.check_internals(server) == []
    assert viser_compat.problems() == []
    assert len(viser_compat.INTERNALS) >= 20


def test_a_missing_internal_is_named(server, fresh, monkeypatch):
    monkeypatch.setattr(viser.infra.WebsockClientConnection, "get_message_buffer", None)
    missing = viser_compat.check_internals(server)
    assert missing == ["viser.infra.WebsockClientConnection.get_message_buffer (used by LoopSafeEvent, FrameBatch)"]
    assert viser_compat.problems() == missing


def test_a_missing_internal_is_logged_and_reported_by_healthz(monkeypatch, caplog, fresh):
    """The service starts (the fallbacks work), but says so: a warning at start-up and /healthz's fields."""
    monkeypatch.setattr(viser._scene_handles._SceneNodeHandleState, "__dataclass_fields__",
                        {k: v for k, v in viser._scene_handles._SceneNodeHandleState.__dataclass_fields__.items()
                         if k != "removed"})
    with caplog.at_level(logging.WARNING, logger="maglev.live"), LiveServer(max_sessions=2) as srv:
        body = httpx.get(f"{srv.base}/healthz", timeout=10).json()
    want = "viser._scene_handles._SceneNodeHandleState.removed (used by set_position, is_removed)"
    assert body["status"] == "ok" and body["viser_fast_paths"] == "fallback" and body["viser_missing"] == [want]
    assert any(want in r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)


def test_the_lab_streams_through_the_fast_paths_and_healthz_says_ok(fresh):
    """The whole lab (relay, session, view, frame loop) with a synthetic client: its frames are made by the
    fast paths only, and /healthz says so."""
    warm_core()
    with LiveServer(max_sessions=2) as srv:
        probe = ProbeClient(srv.ws(f"/lab/pabst-pid/{new_session_id()}"))
        asyncio.run(probe.run(6.0))
        body = httpx.get(f"{srv.base}/healthz", timeout=10).json()
    assert probe.sphere_updates and probe.plot_updates and probe.markdown
    assert body["viser_fast_paths"] == "ok" and body["viser_missing"] == []
    counts = dict(viser_compat.COUNTS)
    assert all(counts.get(k, 0) > 0 for k in ("set_position", "set_uplot_data", "set_markdown")), counts
    assert not [k for k in counts if k.endswith(":fallback")], counts


def _messages_until(ws, want, timeout=20.0):
    """Decode the server's frames until ``want(messages so far)`` holds."""
    async def run():
        got: list[dict] = []
        end = time.monotonic() + timeout
        while not want(got):
            raw = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - time.monotonic()))
            if isinstance(raw, bytes):
                got += decode_frame(raw)
        return got
    return run()


def test_fast_paths_are_used_with_a_real_server_and_client(server, fresh, monkeypatch):
    """The request path reaches on_client_connect (how a client finds its session); the frame loop's three
    updates go out through the fast paths (viser's public setters are made to raise), inside a FrameBatch,
    on a client whose message event is a LoopSafeEvent; a websockets client receives each of them."""
    made: dict = {}
    ready = threading.Event()

    def on_connect(client: viser.ClientHandle) -> None:
        made["safe"] = viser_compat.make_message_event_thread_safe(client)
        made["path"] = viser_compat.request_path(server, client)
        made["client"] = client
        made["sphere"] = client.scene.add_icosphere("/sphere", radius=0.01)
        made["plot"] = client.gui.add_uplot(data=(np.arange(3.0), np.zeros(3)), series=({"label": "t"}, {"label": "x"}))
        made["md"] = client.gui.add_markdown("start")
        ready.set()

    server.on_client_connect(on_connect)
    public = AssignablePropsBase.__setattr__

    def no_public_setter(self, name, value):
        if name in ("position", "data", "content"):
            raise AssertionError(f"viser's public setter of {name} was used")
        public(self, name, value)

    def frame():  # as the frame loop does it, in a thread of its own
        monkeypatch.setattr(AssignablePropsBase, "__setattr__", no_public_setter)
        c = made["client"]
        batch = viser_compat.FrameBatch()
        with batch.frame(c):
            viser_compat.set_position(made["sphere"], (0.0, 0.0, -0.0123))
            viser_compat.set_uplot_data(made["plot"], (np.arange(4.0), np.ones(4)))
            viser_compat.set_markdown(made["md"], "x = 12.3 mm")
        batch.release()

    def seen(msgs):
        pos = any(m.get("type") == "SetPositionMessage" and m.get("name") == "/sphere"
                  and abs(m["position"][2] + 0.0123) < 1e-12 for m in msgs)
        upd = [m for m in msgs if m.get("type") == "GuiUpdateMessage"]
        data = any(m["uuid"] == made["plot"]._impl.uuid and "data" in m["updates"] for m in upd)
        md = any(m["uuid"] == made["md"]._impl.uuid and m["updates"].get("_markdown") == "x = 12.3 mm" for m in upd)
        return pos and data and md

    async def main():
        async with websockets.connect(f"ws://127.0.0.1:{server.get_port()}/maglev/pabst-pid/abcdefgh?lang=en",
                                      subprotocols=[viser_compat.SUBPROTOCOL], max_size=None, compression=None,
                                      open_timeout=20, ping_interval=None) as ws:
            await ws.send(camera_message())
            assert await asyncio.to_thread(ready.wait, 20), "viser did not register the client"
            await asyncio.to_thread(frame)
            await _messages_until(ws, seen)

    asyncio.run(main())
    assert made["safe"] is True
    assert made["path"] == "/maglev/pabst-pid/abcdefgh?lang=en"  # websockets' request.path, as the relay asked
    assert isinstance(made["client"]._websock_connection.get_message_buffer().message_event, viser_compat.LoopSafeEvent)
    assert viser_compat.COUNTS == {"set_position": 1, "set_uplot_data": 1, "set_markdown": 1}
    assert made["md"].content == "x = 12.3 mm" and made["sphere"].position[2] == pytest.approx(-0.0123)
    assert viser_compat.problems() == []


def test_a_fallback_still_delivers_and_is_reported(server, fresh, monkeypatch, caplog):
    """Without an internal, viser's public setter sends the update: counted, logged once, in problems()."""
    made: dict = {}
    ready = threading.Event()

    def on_connect(client: viser.ClientHandle) -> None:
        made["md"] = client.gui.add_markdown("start")
        ready.set()

    server.on_client_connect(on_connect)
    monkeypatch.setattr(viser_compat, "_GuiUpdate", None)  # as if viser's GuiUpdateMessage had gone

    async def main():
        async with websockets.connect(f"ws://127.0.0.1:{server.get_port()}", subprotocols=[viser_compat.SUBPROTOCOL],
                                      max_size=None, compression=None, open_timeout=20, ping_interval=None) as ws:
            await ws.send(camera_message())
            assert await asyncio.to_thread(ready.wait, 20)
            for k in range(2):
                await asyncio.to_thread(viser_compat.set_markdown, made["md"], f"fallback {k}")
            await _messages_until(ws, lambda ms: any(m.get("type") == "GuiUpdateMessage" and "fallback 1" in
                                                     str(m.get("updates", {}).get("_markdown")) for m in ms))

    with caplog.at_level(logging.WARNING, logger="maglev.live"):
        asyncio.run(main())
    assert viser_compat.COUNTS == {"set_markdown:fallback": 2}
    assert sum("set_markdown falls back" in r.getMessage() for r in caplog.records) == 1
    assert viser_compat.problems() == ["set_markdown fell back to viser's public API 2 times"]
