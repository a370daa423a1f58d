"""Flow control from the server to a browser: a client gets frames only as fast as it draws them.

A browser's lab page sends back the stamp of the newest frame it has drawn (app/live/viser_compat.py,
CLIENT_PATCH); a view sends a new frame only while fewer than FRAME_WINDOW are undrawn
(app/live/view.py). Here synthetic clients on loopback speak that protocol: one reads promptly, one
reads a frame every 0,25 s (a page four times too slow), one reads nothing at all. The slow ones never
have more than a bounded number of frames queued for them on the server, and the prompt one keeps
>= 30 frames/s beside them.
"""

from __future__ import annotations

import asyncio
import time

import pytest

from tests.live_probe import ProbeClient
from app.live.view import ACK_PROBE, FRAME_WINDOW
from app.live.viser_compat import queued_messages
from tests.conftest import LiveServer, issued_lab, warm_core

# the fast tier (`make check`) leaves this module out: ~17 s of servers, processes or long runs
pytestmark = pytest.mark.slow

SECONDS = 12.0


@pytest.fixture(scope="module")
def server():
    warm_core()
    with LiveServer(max_sessions=8) as srv:  # the default 36 frames/s
        yield srv


async def until_async(pred, what: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise AssertionError(f"{what}: not within {timeout:g} s")
        await asyncio.sleep(0.05)


def test_a_slow_client_gets_fewer_frames_never_a_backlog_and_a_prompt_one_keeps_its_rate(server):
    clients = {}
    for name, kw in (("prompt", dict(ack=True)), ("slow", dict(ack=True, read_delay=0.25)),
                     ("reads_nothing", dict(ack=True))):
        sid, headers = issued_lab(server.base)
        clients[name] = (sid, ProbeClient(server.ws(f"/lab/pabst-pid/{sid}"), headers=headers, **kw))
    samples: dict[str, list[tuple[int, int, int]]] = {k: [] for k in clients}  # (undrawn, queued, held)

    async def reads_nothing(probe: ProbeClient) -> None:
        # connects, reads the first frames (so it has acknowledged once), then never reads again
        task = asyncio.ensure_future(probe.run(SECONDS + 5))
        await asyncio.sleep(3.0)
        probe.read_delay = 3600.0  # parked inside its next read's wait: the socket is never read again

    async def watch() -> None:
        views = {}
        t_end = time.monotonic() + SECONDS
        while time.monotonic() < t_end:
            await asyncio.sleep(0.5)
            for name, (sid, _p) in clients.items():
                v = views.get(name) or next((v for v in list(server.labs.views.values()) if v.session.sid == sid), None)
                if v is None:
                    continue
                views[name] = v
                undrawn = v.frames - (v._acked or 0) if v._acked is not None else -1
                samples[name].append((undrawn, queued_messages(v.client) or 0, v.held))

    async def main() -> None:
        prompt, slow, idle = (clients[k][1] for k in ("prompt", "slow", "reads_nothing"))
        await asyncio.gather(prompt.run(SECONDS), slow.run(SECONDS), reads_nothing(idle), watch())
        idle.stop()

    asyncio.run(main())
    prompt, slow = clients["prompt"][1], clients["slow"][1]
    t_half = prompt.stamps[0][0] + SECONDS / 2 if prompt.stamps else 0.0
    fps_prompt = prompt.fps(since=t_half)
    for name, rows in samples.items():
        late = rows[len(rows) // 3:]
        print(f"\n{name}: undrawn frames max {max(r[0] for r in late)}, viser's queue max {max(r[1] for r in late)}"
              f" messages, frames held {late[-1][2]}")
    print(f"prompt client: {fps_prompt:.1f} frames/s (second half); slow client: {slow.fps():.1f} frames/s")
    assert fps_prompt >= 30, fps_prompt
    for name in ("slow", "reads_nothing"):
        late = samples[name][len(samples[name]) // 3:]
        assert late, f"{name}: no view seen"
        # frames made and not drawn: the window, and for a client that stopped reading one probe frame every
        # ACK_PROBE seconds (kept by the sockets' buffers and then by viser's queue, which keeps the newest)
        probes = 0 if name == "slow" else int(SECONDS / ACK_PROBE) + 1
        assert max(r[0] for r in late) <= FRAME_WINDOW + 1 + probes, (name, late)
        assert max(r[1] for r in late) <= 120, (name, late)  # messages waiting in viser for its socket
        assert late[-1][2] > 0, name  # frames were held back for it
    # the slow client still sees the simulation move: new stamps keep coming, at about its own pace
    assert 2.0 <= slow.fps() <= 8.0, slow.fps()


def test_a_client_that_never_acknowledges_is_not_held(server):
    """Scripts on this machine (the load benchmarks' probes) speak no flow control: they get every frame, as
    before (one from another machine is held once it has acknowledged nothing for NO_ACK_GRACE seconds:
    tests/test_security_seats.py)."""
    sid, headers = issued_lab(server.base)
    probe = ProbeClient(server.ws(f"/lab/pabst-pid/{sid}"), headers=headers)
    seen = []  # (acked, held) of its view while it is connected: a view goes once its client leaves

    async def main() -> None:
        task = asyncio.ensure_future(probe.run(60.0))
        # four seconds from its first frame (on a loaded machine a view may take seconds to open)
        await until_async(lambda: probe.sphere_updates, "its first frame", 30)
        end = time.monotonic() + 4.0
        while time.monotonic() < end:
            v = next((v for v in list(server.labs.views.values()) if v.session.sid == sid), None)
            if v is not None:
                seen.append((v._acked, v.held))
            await asyncio.sleep(0.2)
        probe.stop()
        await task

    asyncio.run(main())
    assert seen, f"no view of {sid} seen while its client was connected"
    assert all(acked is None and held == 0 for acked, held in seen), seen
    # a held client gets one probe frame every ACK_PROBE s (0,5 frames/s); 36 frames/s is the rate on a quiet
    # machine, 15 leaves room for a loaded one and still tells the two apart
    assert probe.fps() >= 15, probe.fps()
