"""Promises of the live lab against a hostile client, replayed on loopback.

Each test replays an attack that worked before the fix, bounded in count and time: a handful of
websockets (not 70: the class is scaled down to ``max_sessions=6``), seconds, not minutes.
"""

from __future__ import annotations

import asyncio
import time
from urllib.parse import quote

import httpx
import pytest
import websockets

from app.live.manager import new_session_id
from tests.live_probe import ProbeClient
from tests.conftest import LiveServer, issued_lab, warm_core

# the fast tier (`make check`) leaves this module out: ~10 s of servers, processes or long runs
pytestmark = pytest.mark.slow

MAX = 6


@pytest.fixture(scope="module")
def srv():
    warm_core()
    with LiveServer(max_sessions=MAX, unused_session_ttl=2.0, sessions_per_browser=3, design_process=False,
                    session_ttl=600) as s:
        yield s


def issued(srv) -> tuple[str, dict]:
    return issued_lab(srv.base)


def state(srv, sid, headers=None) -> httpx.Response:
    return httpx.get(f"{srv.base}/api/sessions/{sid}", headers=headers or {}, timeout=10)


async def visit(url: str, headers: dict | None = None, seconds: float = 20.0) -> ProbeClient:
    """Open a websocket, wait for the first frames, close it (what the attack did 70 times)."""
    p = ProbeClient(url, headers=headers)
    task = asyncio.create_task(p.run(seconds))
    end = time.monotonic() + seconds
    while time.monotonic() < end and not task.done() and p.frames < 2:
        await asyncio.sleep(0.05)
    p.stop()
    try:
        await asyncio.wait_for(task, 20)
    except (websockets.InvalidStatus, websockets.InvalidHandshake, OSError):
        p.close_code = -403
    return p


async def until(pred, timeout=60.0, every=0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        await asyncio.sleep(every)
    return pred()


def poll(pred, timeout=30.0, every=0.2) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(every)
    return pred()


def test_ids_visits_and_abandoned_slots_do_not_lock_the_class_out(srv):
    """Client-chosen ids make no session; server-issued ones opened and closed at once are
    reclaimed; a real student still gets a session after the visits (before: 'O laboratório está cheio')."""

    async def main():
        forged = await asyncio.gather(*[visit(srv.ws(f"/lab/pabst-pid/attacker{k:06d}")) for k in range(MAX + 2)])
        issued_visits = []
        for _ in range(MAX + 2):
            sid, h = issued(srv)
            issued_visits.append(await visit(srv.ws(f"/lab/pabst-pid/{sid}"), h))
        sid, h = issued(srv)
        student = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"), headers=h)
        task = asyncio.create_task(student.run(60.0))
        ok = await until(lambda: "sampling.f0" in student.controls, timeout=60)
        text = " ".join(student.markdown.values())
        student.stop()
        await asyncio.wait_for(task, 20)
        return forged, ok, text, sid, h

    forged, ok, text, sid, h = asyncio.run(main())
    assert all(p.controls == {} for p in forged), "a client-chosen id made a session"
    assert not any(s.startswith("attacker") for s in srv.labs.sessions)
    assert ok, f"the real student got no lab: {text!r}"
    assert state(srv, sid, h).status_code == 200


def test_a_session_nobody_used_expires_in_seconds(srv):
    sid, h = issued(srv)
    asyncio.run(visit(srv.ws(f"/lab/pabst-pid/{sid}"), h))
    assert state(srv, sid, h).status_code == 200  # kept for a reload, for a moment
    t0 = time.monotonic()
    assert poll(lambda: state(srv, sid, h).status_code == 404, timeout=20), "an unused session stayed"
    assert time.monotonic() - t0 < 15


def test_a_cap_per_browser(srv):
    """The fourth tab of one browser (cap 3 here) is refused while the three are open; closing one lets it in."""
    _sid, h = issued(srv)
    sids = []
    for _ in range(5):
        r = httpx.get(f"{srv.base}/lab/pabst-pid", headers=h, follow_redirects=False, timeout=10)
        sids.append(r.headers["location"].split("#")[0].split("?")[0].rsplit("/", 1)[-1])

    async def main():
        probes = [ProbeClient(srv.ws(f"/lab/pabst-pid/{s}"), headers=h) for s in sids[:4]]
        tasks = []
        for p in probes[:3]:
            tasks.append(asyncio.create_task(p.run(90.0)))
            assert await until(lambda p=p: "sampling.f0" in p.controls, timeout=60)
        tasks.append(asyncio.create_task(probes[3].run(90.0)))
        assert await until(lambda: probes[3].markdown, timeout=30)
        refused = " ".join(probes[3].markdown.values())
        probes[0].stop()
        await asyncio.wait_for(tasks[0], 20)
        fifth = ProbeClient(srv.ws(f"/lab/pabst-pid/{sids[4]}"), headers=h)
        tasks.append(asyncio.create_task(fifth.run(90.0)))
        ok = await until(lambda: "sampling.f0" in fifth.controls, timeout=60)
        for p in [*probes, fifth]:
            p.stop()
        await asyncio.gather(*tasks, return_exceptions=True)
        return refused, ok, probes[3].controls

    refused, ok, controls = asyncio.run(main())
    assert "navegador" in refused and not controls, refused
    assert ok, "a tab closed, its slot was not given to the browser's next one"


def test_a_busy_slider_does_not_starve_other_sessions_designs(srv):
    """Session A moves limits.v_max 10 times a second; session B's design arrives within 1 s
    (before: 20 s, the design thread slept in A's job while A's debounce kept moving)."""
    a, b = new_session_id(), new_session_id()
    labs = srv.labs

    async def main():
        pa, pb = ProbeClient(srv.ws(f"/lab/pabst-pid/{a}")), ProbeClient(srv.ws(f"/lab/pabst-pid/{b}"))
        tasks = [asyncio.create_task(pa.run(60.0)), asyncio.create_task(pb.run(60.0))]
        assert await until(lambda: "limits.v_max" in pa.controls and "sampling.f0" in pb.controls, timeout=60)
        assert await until(lambda: labs.sessions[a].design is not None and labs.sessions[b].design is not None,
                           timeout=60)
        stop = asyncio.Event()

        async def slider():
            v = 20.0
            while not stop.is_set():
                v = 30.0 if v == 20.0 else 20.0
                await pa.set_control("limits.v_max", v)
                await asyncio.sleep(0.1)

        drag = asyncio.create_task(slider())
        await asyncio.sleep(1.5)
        before = labs.sessions[b].design
        t0 = time.monotonic()
        await pb.set_control("sampling.f0", 3000.0)
        got = await until(lambda: labs.sessions[b].design is not before, timeout=8)
        waited = time.monotonic() - t0
        stop.set()
        await drag
        for p in (pa, pb):
            p.stop()
        await asyncio.gather(*tasks, return_exceptions=True)
        return got, waited

    got, waited = asyncio.run(main())
    assert got and waited < 1.5, f"B's design took {waited:.1f} s under A's slider"


def test_a_cookie_cannot_write_the_upstream_url(srv):
    """``maglev_lang=pt&set={...}`` replaced a step's settings and unlocked limits.v_max."""
    sid = new_session_id()
    payload = quote('{"__open__":["limits.v_max"],"limits.v_max":77}', safe="")
    h = {"Cookie": f"maglev_lang=pt&set={payload}"}

    async def main():
        p = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"), headers=h)
        task = asyncio.create_task(p.run(60.0))
        assert await until(lambda: sid in srv.labs.sessions, timeout=60)
        p.stop()
        await asyncio.gather(task, return_exceptions=True)

    asyncio.run(main())
    ses = srv.labs.sessions[sid]
    assert "limits.v_max" not in ses.overrides and float(ses.cfg.limits.v_max) != 77.0
    assert ses.lang == "pt"


def test_a_websocket_message_over_1mib_is_refused(srv):
    """Six 45 MB messages cost viser +740 MB and a traceback each; now 1009 at 1 MiB."""
    sid = new_session_id()

    async def main():
        async with websockets.connect(srv.ws(f"/lab/pabst-pid/{sid}"), subprotocols=["viser-v1.1.1"],
                                      max_size=None, open_timeout=20) as ws:
            await ws.send(b"\0" * (2 * 1024 * 1024))
            try:
                while True:
                    await asyncio.wait_for(ws.recv(), 10)
            except websockets.ConnectionClosed as exc:
                return exc.rcvd.code if exc.rcvd else None
            except asyncio.TimeoutError:
                return "open"

    assert asyncio.run(main()) == 1009


def test_a_session_is_its_browsers_and_origin_is_checked(srv):
    """With B's session id, A read its state, exported its CSV and drove it; a websocket from
    another site's page was accepted."""
    sid, mine = issued(srv)
    _other_sid, theirs = issued(srv)

    async def main():
        p = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"), headers=mine)
        task = asyncio.create_task(p.run(60.0))
        assert await until(lambda: "sampling.f0" in p.controls, timeout=60)
        thief = await visit(srv.ws(f"/lab/pabst-pid/{sid}"), theirs, seconds=10)
        evil = await visit(srv.ws(f"/lab/pabst-pid/{sid}"), {**mine, "Origin": "http://evil.example"}, seconds=10)
        same = await visit(srv.ws(f"/lab/pabst-pid/{sid}"), {**mine, "Origin": srv.base}, seconds=20)
        own = state(srv, sid, mine)
        p.stop()
        await asyncio.gather(task, return_exceptions=True)
        return thief, evil, same, own

    thief, evil, same, own = asyncio.run(main())
    assert own.status_code == 200 and own.json()["session"] == sid
    assert state(srv, sid, theirs).status_code == 404
    assert state(srv, sid).status_code == 404  # no cookie at all
    assert httpx.get(f"{srv.base}/api/sessions/{sid}/export", headers=theirs, timeout=10).status_code == 404
    assert thief.close_code == -403 and not thief.controls
    assert evil.close_code == -403 and not evil.controls
    assert same.frames > 0
