"""Sessions end and give their memory back: expiry after the TTL, a reload within it, the idle pause.

One in-process service (``lab_workers=0``, so the test can hold weak references to the manager's
objects) with a 2 s ``session_ttl``. A test that needs another TTL or ``idle_pause`` sets it on the
service's settings for its duration (the manager reads them at every check). Everything is polled
with generous deadlines: the machine may be loaded, nothing here times the service.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import threading
import time
import weakref

import httpx
import pytest

from app.live.i18n import t
from app.live.manager import new_session_id
from tests.live_probe import ProbeClient
from app.settings import Settings
from tests.conftest import LiveServer, warm_core

# the fast tier (`make check`) leaves this module out: ~58 s of servers, processes or long runs
pytestmark = [pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection"), pytest.mark.slow]

TTL = 2.0
DEADLINE = 60.0  # generous: a housekeeping pass every 5 s, a loaded 2-core machine


@pytest.fixture(scope="module")
def srv():
    warm_core()
    with LiveServer(max_sessions=12, session_ttl=TTL, idle_pause=0) as s:
        yield s


@contextlib.contextmanager
def setting(srv, **values):
    old = {k: getattr(srv.settings, k) for k in values}
    for k, v in values.items():
        setattr(srv.settings, k, v)
    try:
        yield
    finally:
        for k, v in old.items():
            setattr(srv.settings, k, v)


def state(srv, sid) -> httpx.Response:
    return httpx.get(f"{srv.base}/api/sessions/{sid}", timeout=10)


def live_sessions(srv) -> int:
    return httpx.get(f"{srv.base}/healthz", timeout=10).json()["live_sessions"]


def poll(pred, timeout=DEADLINE, every=0.1) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(every)
    return pred()


async def apoll(pred, timeout=DEADLINE, every=0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        await asyncio.sleep(every)
    return pred()


def ready(p: ProbeClient) -> bool:
    return "sampling.f0" in p.controls and "reference.amplitude" in p.controls and len(p.sphere_updates) > 2


async def close(p: ProbeClient, task: asyncio.Task) -> None:
    """Close the tab (a clean websocket close through the relay) and let its run() return."""
    p.stop()
    await asyncio.wait_for(task, 30)


def weak_parts(labs, sids) -> dict[str, list[weakref.ref]]:
    """Weak references to what each session holds: itself, its record (and the ~6 MB array),
    its simulation and the views of its open tabs. No strong reference outlives this call."""
    refs = {}
    for sid in sids:
        ses = labs.sessions[sid]
        views = list(ses.viewers)
        assert views, f"session {sid} has its tab open"
        refs[sid] = ([weakref.ref(ses), weakref.ref(ses.history), weakref.ref(ses.history.buf), weakref.ref(ses.sim)]
                     + [weakref.ref(v) for v in views] + [weakref.ref(v.client) for v in views])
    return refs


def alive(refs) -> list[str]:
    return [type(o).__name__ for rs in refs.values() for r in rs if (o := r()) is not None]


def who_holds(refs) -> str:
    """For a failure message: what still refers to the first object left alive."""
    for rs in refs.values():
        for r in rs:
            o = r()
            if o is not None:
                holders = [type(h).__name__ + (f" {list(h)[:3]}" if isinstance(h, (list, tuple)) else "")
                           for h in gc.get_referrers(o)]
                return f"{type(o).__name__} held by {holders[:6]}"
    return ""


def test_idle_pause_setting_from_environment(monkeypatch):
    assert Settings().idle_pause == 1800.0
    monkeypatch.setenv("MAGLEV_IDLE_PAUSE", "0")
    assert Settings().idle_pause == 0.0  # never
    monkeypatch.setenv("MAGLEV_IDLE_PAUSE", "-1")
    with pytest.raises(ValueError):
        Settings()


def test_closed_sessions_expire_and_their_memory_is_released(srv):
    labs = srv.labs
    sids = [new_session_id() for _ in range(4)]
    probes = [ProbeClient(srv.ws(f"/lab/pabst-pid/{s}")) for s in sids]

    async def main():
        tasks = [asyncio.create_task(p.run(120.0)) for p in probes]
        assert await apoll(lambda: all(ready(p) for p in probes)), [(len(p.controls), p.frames) for p in probes]
        # a change (a design queued for it) and a rebuilt view (a preset switch) in two of them
        await probes[0].set_control("sampling.f0", 4000.0)
        await probes[1].set_control("preset", "pabst-pd")
        assert await apoll(lambda: "outer.kind" in probes[1].controls and labs.sessions[sids[1]].preset == "pabst-pd")
        refs = weak_parts(labs, sids)
        for p, task in zip(probes, tasks):
            await close(p, task)
        return refs

    refs = asyncio.run(main())
    assert all(state(srv, s).status_code == 200 for s in sids)  # closed, kept for a reload (for now)

    # (a) past the TTL they are gone, for the API and for /healthz
    assert poll(lambda: all(state(srv, s).status_code == 404 for s in sids)), [state(srv, s).status_code for s in sids]
    assert poll(lambda: live_sessions(srv) == 0), live_sessions(srv)
    assert not any(s in labs.sessions for s in sids)
    assert not labs.views, "the manager dropped the views of the closed tabs"

    # (b) and nothing keeps them alive: session, record, simulation, views and viser clients are freed
    # (polled: a design already running for one of them holds it until it returns)
    assert poll(lambda: (gc.collect(), not alive(refs))[1], every=0.5), f"alive: {alive(refs)}; {who_holds(refs)}"


def test_a_design_queued_for_an_expired_session_does_not_keep_it(srv):
    """Designs are computed one at a time; the jobs waiting behind a slow one name their session by
    id, so a session that expires meanwhile is freed at once (and is not designed for nobody)."""
    labs = srv.labs
    blocker = threading.Event()
    labs._design_pool.submit(blocker.wait, 120)  # a slow design ahead of theirs
    try:
        sids = [new_session_id() for _ in range(2)]
        probes = [ProbeClient(srv.ws(f"/lab/pabst-pid/{s}")) for s in sids]

        async def main():
            tasks = [asyncio.create_task(p.run(120.0)) for p in probes]
            assert await apoll(lambda: all(ready(p) for p in probes))
            await probes[0].set_control("sampling.f0", 3000.0)
            refs = weak_parts(labs, sids)
            for p, task in zip(probes, tasks):
                await close(p, task)
            return refs

        refs = asyncio.run(main())
        assert poll(lambda: not any(s in labs.sessions for s in sids))
        assert poll(lambda: (gc.collect(), not alive(refs))[1], every=0.5), f"alive: {alive(refs)}; {who_holds(refs)}"
        assert not any(s in labs._design_pending for s in sids)
    finally:
        blocker.set()


def test_reload_within_ttl_finds_the_session_with_its_settings(srv):
    labs = srv.labs
    sid = new_session_id()
    with setting(srv, session_ttl=120.0):
        first = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"))

        async def set_and_close():
            task = asyncio.create_task(first.run(120.0))
            assert await apoll(lambda: ready(first))
            await first.set_control("sampling.f0", 4000.0)
            await first.set_control("reference.amplitude", 2.0)  # mm
            assert await apoll(lambda: labs.sessions[sid].overrides.get("sampling.f0") == 4000.0
                               and "reference.amplitude" in labs.sessions[sid].overrides)
            await close(first, task)

        asyncio.run(set_and_close())
        assert poll(lambda: state(srv, sid).json()["viewers"] == 0)
        before = weakref.ref(labs.sessions[sid])
        time_before = state(srv, sid).json()["time"]
        time.sleep(TTL + 5.5)  # longer than the module's TTL, and at least one housekeeping pass
        assert state(srv, sid).status_code == 200, "kept: 120 s is this test's TTL"

        again = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"))

        async def reload():
            task = asyncio.create_task(again.run(120.0))
            assert await apoll(lambda: ready(again) and again.controls["sampling.f0"].get("value") == 4000.0)
            await close(again, task)

        asyncio.run(reload())
        assert labs.sessions[sid] is before(), "the same session object, not a new one"
        st = state(srv, sid).json()
        assert st["overrides"]["sampling.f0"] == 4000.0 and abs(st["overrides"]["reference.amplitude"] - 0.002) < 1e-12
        assert abs(again.controls["reference.amplitude"]["value"] - 2.0) < 1e-9
        assert st["time"] > time_before, "its simulation carried on after the reload"
    # back at the module's TTL it expires like any other
    assert poll(lambda: state(srv, sid).status_code == 404)


def test_idle_tab_is_paused_and_input_or_run_resumes(srv):
    sid = new_session_id()
    p = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"))
    buttons = t("step_hint", "pt")  # the hint of the run/pause/step/reset group
    idle_word = t("idle_paused", "pt")

    def st():
        return state(srv, sid).json()

    async def idle_pause():
        """Let the session be paused for inactivity (idle_pause 2 s), then turn the check off, so
        what follows is not raced by another pause."""
        with setting(srv, idle_pause=2.0):
            assert await apoll(lambda: st()["idle_paused"], every=0.3)
        s = await asyncio.to_thread(st)
        assert not s["running"] and s["idle_paused"]
        return s

    async def main():
        task = asyncio.create_task(p.run(300.0))
        assert await apoll(lambda: ready(p) and buttons in p.controls)
        s0 = await asyncio.to_thread(st)
        assert s0["running"] and not s0["idle_paused"]

        # no input: paused at a housekeeping pass after 2 s, the readout says why, nothing is stepped
        s1 = await idle_pause()
        assert await apoll(lambda: idle_word in p.readout()), p.readout()
        await asyncio.sleep(0.5)
        assert (await asyncio.to_thread(st))["time"] == s1["time"], "a paused session is not stepped"

        # any input resumes it
        await p.set_control("reference.amplitude", 1.0)
        assert await apoll(lambda: st()["running"], every=0.2)
        assert not (await asyncio.to_thread(st))["idle_paused"]
        assert await apoll(lambda: idle_word not in p.readout() and "data-status" in p.readout())
        assert await apoll(lambda: st()["time"] > s1["time"])

        # the Run button resumes it
        await idle_pause()
        await p.set_control(buttons, t("run", "pt"))
        assert await apoll(lambda: st()["running"] and not st()["idle_paused"], every=0.2)

        # Pause after an idle pause is the student's own pause: the readout no longer says idle
        await idle_pause()
        await p.set_control(buttons, t("pause", "pt"))
        assert await apoll(lambda: not st()["idle_paused"], every=0.2)
        assert not (await asyncio.to_thread(st))["running"]
        assert await apoll(lambda: idle_word not in p.readout() and t("paused", "pt") in p.readout())
        await close(p, task)

    asyncio.run(main())


def test_worker_router_forgets_expired_sessions():
    """With worker processes, the router's session -> worker map drops what the workers expired."""
    warm_core()
    with LiveServer(max_sessions=4, lab_workers=2, session_ttl=1.0, design_process=False) as live:
        router = live.labs
        sids = [new_session_id() for _ in range(4)]

        async def open_and_close():
            for sid in sids:
                p = ProbeClient(live.ws(f"/lab/pabst-pid/{sid}"))
                task = asyncio.create_task(p.run(60.0))
                await p.connected.wait()
                deadline = time.monotonic() + 60
                while time.monotonic() < deadline and "sampling.f0" not in p.controls:
                    await asyncio.sleep(0.05)
                p.stop()
                await task
        asyncio.run(open_and_close())
        assert set(router.assign) == set(sids)
        assert sorted(w.assigned for w in router.workers) == [2, 2]
        # the workers drop them at a housekeeping pass (every 5 s) once the TTL has passed
        deadline = time.monotonic() + 60
        gone = 0
        while time.monotonic() < deadline and router.assign:
            gone += router.prune(min_age=0.0)
            time.sleep(0.5)
        assert router.assign == {} and gone == 4
        assert [w.assigned for w in router.workers] == [0, 0]
        assert httpx.get(f"{live.base}/api/sessions/{sids[0]}").status_code == 404


def test_paused_session_sends_no_unchanged_plots(srv):
    """A paused session's plots hold still: they are not sent again (15 a second, 4 plots) until it runs."""
    sid = new_session_id()
    p = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"))
    buttons = t("step_hint", "pt")

    async def main():
        task = asyncio.create_task(p.run(300.0))
        assert await apoll(lambda: ready(p) and buttons in p.controls and len(p.plot_updates) > 8)
        await p.set_control(buttons, t("pause", "pt"))
        assert await apoll(lambda: not state(srv, sid).json()["running"], every=0.1)
        # frames already made go out, and the spectrum (every 2 s) shows the last samples once
        await asyncio.sleep(2.5)
        n0, s0 = len(p.plot_updates), len(p.sphere_updates)
        await asyncio.sleep(2.5)
        assert len(p.plot_updates) == n0 and len(p.sphere_updates) == s0  # nothing new, nothing sent
        await p.set_control(buttons, t("run", "pt"))
        assert await apoll(lambda: len(p.plot_updates) > n0 + 8)  # running again: the plots move
        await close(p, task)

    asyncio.run(main())
