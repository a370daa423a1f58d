"""Faults a classroom produces: a thousand connect/disconnect cycles, a client that drops mid-message.

All traffic goes to the test's own server on 127.0.0.1; every loop is bounded in count and time.
"""

from __future__ import annotations

import asyncio
import base64
import os
import socket
import time

import httpx
import pytest
import websockets

from app.live.manager import new_session_id
from tests.live_probe import ProbeClient, camera_message
from app.live.viser_compat import SUBPROTOCOL

# the fast tier (`make check`) leaves this module out: ~19 s of servers, processes or long runs
pytestmark = pytest.mark.slow


async def _cycles(url: str, n: int, deadline: float) -> int:
    done = 0
    for k in range(n):
        if time.monotonic() > deadline:
            break
        async with websockets.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=5, max_size=None) as ws:
            if k % 10 == 0:  # every tenth one registers as a viewer, then drops the TCP connection abruptly
                await ws.send(camera_message())
                await asyncio.sleep(0.01)
                ws.transport.abort()
        done += 1
    return done


def _partial_frame(port: int, path: str) -> None:
    """Upgrade to a websocket, send half a binary frame, and vanish."""
    key = base64.b64encode(os.urandom(16)).decode()
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                   f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n").encode())
        assert b" 101 " in s.recv(4096).split(b"\r\n")[0]
        # FIN + binary, masked, 16-bit length 1000, a mask key, then only 10 of the 1000 payload bytes
        s.sendall(bytes([0x82, 0x80 | 126, 0x03, 0xE8]) + os.urandom(4) + os.urandom(10))


def test_a_thousand_connect_disconnect_cycles_leave_the_service_healthy(live_server):
    sid = new_session_id()
    url = live_server.ws(f"/lab/pabst-pid/{sid}")
    done = asyncio.run(_cycles(url, 1000, time.monotonic() + 240))
    assert done == 1000
    for _ in range(5):
        _partial_frame(live_server.port, f"/lab/pabst-pid/{sid}")
    assert httpx.get(f"{live_server.base}/healthz", timeout=5).status_code == 200
    # the same student's session still streams to a well-behaved client
    probe = ProbeClient(url)
    asyncio.run(probe.run(2.0))
    assert len(probe.sphere_updates) > 10
    state = httpx.get(f"{live_server.base}/api/sessions/{sid}", timeout=5).json()
    assert state["session"] == sid


def test_rate_limit_slows_a_flood_and_drops_nothing():
    from app.live.relay import RateLimit

    lim = RateLimit(100.0)
    delays = [lim.delay() for _ in range(300)]  # 300 messages at once
    assert delays[:100] == [0.0] * 100  # the burst passes
    assert 1.9 < delays[-1] < 2.1  # the rest are spread at 100 per second
    assert all(b >= a for a, b in zip(delays[100:], delays[101:]))


def test_api_run_beyond_its_cpu_or_memory_budget_is_a_clear_422():
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    client = TestClient(create_app(Settings(), live_lab=False))
    r = client.post("/api/simulate", json={"preset": "pabst-pid", "duration": 30,
                                           "overrides": {"integration.dt": 1e-7}})
    assert r.status_code == 422 and r.json()["problems"][0].startswith("integration.dt:")
    r = client.post("/api/simulate", json={"preset": "pabst-pid", "duration": 30,
                                           "overrides": {"output.sample_rate": 100000}})
    assert r.status_code == 422 and r.json()["problems"][0].startswith("output.sample_rate:")
