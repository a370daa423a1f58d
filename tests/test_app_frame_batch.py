"""A pass of the frame loop hands its frames to viser's loop with one wake-up (viser_compat.FrameBatch)."""

from __future__ import annotations

import asyncio
import threading
import time
from types import SimpleNamespace

from viser._messages import SetPositionMessage
from viser.infra._async_message_buffer import AsyncMessageBuffer

from app.live.viser_compat import FrameBatch, LoopSafeEvent


def _client(loop):
    buf = AsyncMessageBuffer(loop, persistent_messages=False)
    buf.message_event = LoopSafeEvent(loop, buf)  # as LabManager._on_connect installs it
    return SimpleNamespace(_websock_connection=SimpleNamespace(get_message_buffer=lambda: buf)), buf


def test_frames_go_out_together_with_one_wake_up():
    loop = asyncio.new_event_loop()
    clients = [_client(loop) for _ in range(5)]
    got: dict[int, float] = {}
    wakes = []
    original = loop.call_soon_threadsafe

    def counting(cb, *args, **kw):
        wakes.append(cb)
        return original(cb, *args, **kw)

    async def consume(k, buf):
        windows = buf.window_generator(k)
        async for window in windows:
            if any(isinstance(m, SetPositionMessage) for m in window):
                got.setdefault(k, time.monotonic())
                break
        await windows.aclose()

    released = []

    def frame_thread():
        time.sleep(0.2)  # the consumers are waiting on their events
        loop.call_soon_threadsafe = counting
        batch = FrameBatch()
        for c, buf in clients:
            with batch.frame(c):
                buf.push(SetPositionMessage("/sphere", (0.0, 0.0, -0.02)))
                assert buf.atomic_counter == 1  # viser's window loop sends nothing of a frame being made
            assert buf.atomic_counter == 0
        time.sleep(0.3)  # made, not yet released: no consumer may have been woken
        held = dict(got)
        released.append(time.monotonic())
        batch.release()
        released.append(held)

    async def main():
        await asyncio.wait_for(asyncio.gather(*(consume(k, buf) for k, (_c, buf) in enumerate(clients))), timeout=5)
        loop.call_soon_threadsafe = original  # count no further (the generators' clean-up schedules its own)

    t = threading.Thread(target=frame_thread)
    t.start()
    loop.run_until_complete(main())
    t.join()
    loop.close()
    t_release, held = released
    assert held == {}  # nothing went out before the release
    assert sorted(got) == list(range(5))
    assert all(t_release <= ts <= t_release + 0.5 for ts in got.values())
    assert len(wakes) == 1  # five frames, one wake-up of the loop


def test_without_viser_internals_a_frame_is_viser_atomic_block():
    entered = []

    class Client:
        def atomic(self):
            import contextlib

            @contextlib.contextmanager
            def cm():
                entered.append("in")
                yield
                entered.append("out")
            return cm()

    batch = FrameBatch()
    with batch.frame(Client()):
        assert entered == ["in"]
    assert entered == ["in", "out"]
    batch.release()  # nothing held: nothing to wake
