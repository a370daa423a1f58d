"""The per-client message event stays correct when the frame thread sets it while the loop waits on it."""

from __future__ import annotations

import asyncio
import threading
import time

from app.live.viser_compat import LoopSafeEvent


def _race(ev_factory):
    """A consumer in the loop waits/clears as viser's window loop does; another thread sets the event."""
    loop = asyncio.new_event_loop()
    ev = ev_factory(loop)
    woken: list[float] = []
    errors: list[BaseException] = []
    last_set: list[float] = []
    done = threading.Event()

    async def consumer():
        while not done.is_set():
            try:
                await asyncio.wait_for(ev.wait(), timeout=3.0)
            except asyncio.TimeoutError:
                continue
            ev.clear()
            woken.append(time.monotonic())
            await asyncio.sleep(0)

    def producer():
        try:
            for _ in range(20000):  # many sets racing the loop's waits (the soak hit the race once in 30 min)
                ev.set()
            time.sleep(0.5)  # the loop goes idle, waiting
            last_set.append(time.monotonic())
            ev.set()  # one more frame: it must wake the waiter now, not at some later timer
            time.sleep(1.5)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            errors.append(exc)
        finally:
            done.set()
            try:
                loop.call_soon_threadsafe(lambda: None)
            except RuntimeError:
                pass

    t = threading.Thread(target=producer)
    t.start()
    loop.run_until_complete(consumer())
    t.join()
    loop.close()
    return woken, errors, last_set[0]


def test_event_set_from_another_thread_wakes_its_waiter_at_once():
    woken, errors, t_set = _race(LoopSafeEvent)
    assert not errors
    assert any(t_set <= t <= t_set + 1.0 for t in woken)  # a plain asyncio.Event waits for the 3 s timer
