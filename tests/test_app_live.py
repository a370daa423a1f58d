"""The live lab end to end on loopback: relay, per-tab sessions, slider effect, reload, limits.

A synthetic viser client (:mod:`tests.live_probe`) talks to a real uvicorn server through the relay.
"""

from __future__ import annotations

import asyncio
import time

import httpx
import pytest
import websockets

from app.live.manager import new_session_id, parse_lab_path
from tests.live_probe import ProbeClient
from app.live.viser_compat import SUBPROTOCOL
from tests.conftest import LiveServer, apoll as _until

# the fast tier (`make check`) leaves this module out: ~47 s of servers, processes or long runs
pytestmark = [pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection"), pytest.mark.slow]


def state(srv, sid):
    return httpx.get(f"{srv.base}/api/sessions/{sid}", timeout=5).json()


def test_parse_lab_path():
    assert parse_lab_path("/maglev/pabst-pid/abcdefgh?lang=en") == ("pabst-pid", "abcdefgh", "en")
    assert parse_lab_path("/maglev/pabst-pid/abcdefgh") == ("pabst-pid", "abcdefgh", "pt")
    assert parse_lab_path("/other/pabst-pid/abcdefgh") is None
    assert parse_lab_path("/maglev/pabst-pid/a b") is None
    assert parse_lab_path(None) is None


def test_stream_through_relay_and_session_is_keyed_by_url(live_server):
    sid = new_session_id()
    probe = ProbeClient(live_server.ws(f"/lab/pabst-pid/{sid}"))

    async def main():
        task = asyncio.create_task(probe.run(4.0))
        await probe.connected.wait()
        await _until(lambda: len(probe.sphere_updates) > 5)
        mid = await asyncio.to_thread(state, live_server, sid)
        await task
        return mid

    mid = asyncio.run(main())
    assert mid["session"] == sid and mid["preset"] == "pabst-pid" and mid["viewers"] == 1
    assert "sampling.f0" in probe.controls and "reference.mean" in probe.controls
    fps = probe.fps(since=probe.sphere_updates[0] + 0.5)
    # frames flow at a live rate; the 30 frames/s target itself is measured by benchmarks/bench_live.py
    assert fps >= 10, f"{fps:.1f} frames/s"
    assert "nan" not in probe.readout().lower()
    assert "tracking" in probe.readout()


def test_slider_changes_only_its_own_session_and_reload_restores(live_server):
    a, b = new_session_id(), new_session_id()
    pa = ProbeClient(live_server.ws(f"/lab/pabst-pid/{a}"))
    pb = ProbeClient(live_server.ws(f"/lab/pabst-pid/{b}"))

    async def main():
        ta, tb = asyncio.create_task(pa.run(4.0)), asyncio.create_task(pb.run(4.0))
        await pa.connected.wait()
        await pb.connected.wait()
        assert await _until(lambda: "sampling.f0" in pa.controls and "reference.amplitude" in pa.controls)
        await pa.set_control("sampling.f0", 4000.0)
        await pa.set_control("reference.amplitude", 2.0)  # mm on the slider
        await asyncio.sleep(0.5)
        await asyncio.gather(ta, tb)

    asyncio.run(main())
    sa, sb = state(live_server, a), state(live_server, b)
    assert sa["overrides"]["sampling.f0"] == 4000.0
    assert abs(sa["overrides"]["reference.amplitude"] - 0.002) < 1e-12
    assert sb["overrides"] == {}
    assert live_server.labs.sessions[a].cfg.sampling.f0 == 4000.0
    assert live_server.labs.sessions[b].cfg.sampling.f0 == 2000.0

    # a reload is a new viser client on the same URL: it finds the same session and its settings
    again = ProbeClient(live_server.ws(f"/lab/pabst-pid/{a}"))
    asyncio.run(again.run(1.5))
    assert again.controls["sampling.f0"]["value"] == 4000.0
    assert abs(again.controls["reference.amplitude"]["value"] - 2.0) < 1e-9
    assert state(live_server, a)["time"] > 1.0  # the same simulation, still running


def test_slider_effect_within_100ms(live_server):
    sid = new_session_id()
    p = ProbeClient(live_server.ws(f"/lab/pabst-pid/{sid}"))
    lat = []

    async def main():
        task = asyncio.create_task(p.run(6.0))
        await p.connected.wait()
        assert await _until(lambda: "reference.amplitude" in p.controls and p.marker_z is not None)
        await p.set_control("reference.amplitude", 0.0)
        await p.set_control("reference.kind", "constant")
        await asyncio.sleep(0.5)
        for target in (25.0, 15.0, 25.0, 15.0):
            z_before = p.marker_z
            t0 = await p.set_control("reference.mean", target)
            # visible: the reference marker has started to move toward the new mean
            ok = await _until(lambda: p.marker_z is not None and abs(p.marker_z - z_before) > 0.0003, timeout=2, every=0.002)
            assert ok
            t1 = next(t for t, z in p.marker_times if t >= t0 and abs(z - z_before) > 0.0003)
            lat.append(t1 - t0)
            await asyncio.sleep(0.4)
        await task

    asyncio.run(main())
    # the effect is seen at once; the 100 ms target itself is measured by benchmarks/bench_live.py
    # (timed asserts flake on a loaded machine)
    assert sorted(lat)[len(lat) // 2] < 0.5 and max(lat) < 2.0, lat


def test_diverged_is_shown_never_nan(live_server):
    sid = new_session_id()
    p = ProbeClient(live_server.ws(f"/lab/pabst-pid/{sid}"))

    async def main():
        task = asyncio.create_task(p.run(3.0))
        await p.connected.wait()
        assert await _until(lambda: "inner.kp" in p.controls)
        await p.set_control("inner.kp", -5000.0)  # a destabilizing gain
        await task

    asyncio.run(main())
    st = state(live_server, sid)
    assert st["status"] in ("diverged", "on_coil", "fell", "saturated"), st
    text = p.readout()
    assert text and "nan" not in text.lower() and "inf" not in text.lower()


def test_wrong_subprotocol_is_refused(live_server):
    async def main():
        with pytest.raises(websockets.InvalidStatus):
            async with websockets.connect(live_server.ws(f"/lab/pabst-pid/{new_session_id()}"), subprotocols=["nope"]):
                pass
        # another viser version: accepted by the relay, closed by viser with 1002, and the close reaches us
        async with websockets.connect(live_server.ws(f"/lab/pabst-pid/{new_session_id()}"),
                                      subprotocols=["viser-v0.0.1"]) as ws:
            with pytest.raises(websockets.ConnectionClosed) as exc:
                await asyncio.wait_for(ws.recv(), 10)
            assert exc.value.rcvd is not None and exc.value.rcvd.code == 1002
    asyncio.run(main())


def test_close_is_forwarded_and_session_kept(live_server):
    sid = new_session_id()
    p = ProbeClient(live_server.ws(f"/lab/pabst-pid/{sid}"))
    asyncio.run(p.run(1.0))  # leaves with a clean close
    labs = live_server.labs
    end = time.monotonic() + 5
    while time.monotonic() < end and labs.sessions[sid].viewers:
        time.sleep(0.05)
    assert not labs.sessions[sid].viewers  # viser saw the disconnect through the relay
    assert sid in labs.sessions  # kept for a reload


def test_lab_full():
    with LiveServer(max_sessions=1) as srv:
        p1 = ProbeClient(srv.ws(f"/lab/pabst-pd/{new_session_id()}"))
        p2 = ProbeClient(srv.ws(f"/lab/pabst-pd/{new_session_id()}"))

        async def main():
            t1 = asyncio.create_task(p1.run(2.5))
            await p1.connected.wait()
            await asyncio.sleep(1.0)
            await p2.run(1.0)
            await t1
        asyncio.run(main())
        assert p1.sphere_updates and not p2.sphere_updates
        assert any("full" in c.lower() or "cheio" in c.lower() for c in p2.markdown.values())
        assert httpx.get(srv.base + "/healthz").json()["live_sessions"] == 1


def test_request_path_of_viser_client_is_readable(live_server):
    """viser_compat relies on viser keeping the websocket request per client (checked on upgrades)."""
    sid = new_session_id()
    p = ProbeClient(live_server.ws(f"/lab/pabst-pid/{sid}"))
    asyncio.run(p.run(1.0))
    assert p.controls, "the session's GUI was built: the request path named the session"
    assert live_server.labs.sessions[sid].preset == "pabst-pid"


def test_export_of_live_session(live_server):
    sid = new_session_id()
    p = ProbeClient(live_server.ws(f"/lab/pabst-pid/{sid}"))

    async def watch():  # until the session has run 0.6 s (a loaded machine connects late)
        task = asyncio.ensure_future(p.run(120))
        state = lambda: httpx.get(f"{live_server.base}/api/sessions/{sid}").json()  # noqa: E731
        assert await _until(lambda: p.frames and state().get("time", 0) > 0.6, timeout=110, every=0.2)
        p.stop()
        await task
    asyncio.run(watch())
    r = httpx.get(f"{live_server.base}/api/sessions/{sid}/export", params={"format": "csv", "seconds": 0.5})
    assert r.status_code == 200
    # a pt-BR spreadsheet's CSV (the session's language): the run's settings as leading comments, a
    # header with units, ";" between fields, a decimal comma
    assert r.text.startswith("\ufeff# ")
    lines = r.text.lstrip("\ufeff").strip().splitlines()
    comments = [ln for ln in lines if ln.startswith("# ")]
    assert "pabst-pid" in comments[0] and "f0 = 2000 Hz" in comments[1] and "alterado: nada" in comments[2]
    assert "x = posição da esfera" in comments[3]
    rows = lines[len(comments):]
    assert rows[0].startswith("t [s];x [m];x_ref [m]")
    t_first, t_last = (float(rows[k].split(";")[0].replace(",", ".")) for k in (1, -1))
    assert 0.45 < t_last - t_first <= 0.5 + 1e-6
    assert "," in rows[-1] and "." not in rows[-1]
    j = httpx.get(f"{live_server.base}/api/sessions/{sid}/export", params={"format": "json", "seconds": 0.2}).json()
    assert j["preset"] == "pabst-pid" and len(j["signals"]["t"]) > 100 and j["config"]["sampling"]["f0"] == 2000


def test_sessions_in_worker_processes():
    """The default on 2+ cores: sessions live in worker processes; the relay and the API reach them."""
    with LiveServer(max_sessions=4, lab_workers=2) as srv:
        sids = [new_session_id() for _ in range(2)]
        probes = [ProbeClient(srv.ws(f"/lab/pabst-pid/{s}")) for s in sids]  # a sine: the sphere always moves

        async def main():
            # the probes stay connected until the checks are done: a loaded machine may need seconds
            # to build a first view in a fresh worker process
            tasks = [asyncio.create_task(p.run(90.0)) for p in probes]
            for p in probes:
                await p.connected.wait()
            assert await _until(lambda: all("sampling.f0" in p.controls for p in probes), timeout=60), \
                [(len(p.controls), p.frames, p.close_code) for p in probes]
            await probes[0].set_control("sampling.f0", 3000.0)
            assert await _until(lambda: len(probes[1].sphere_updates) > 20, timeout=60)
            await asyncio.sleep(1.0)
            for p in probes:
                p.stop()
            await asyncio.gather(*tasks)
        asyncio.run(main())
        router = srv.labs
        assert sorted(router.assign[s] for s in sids) == [0, 1]  # one session on each worker
        assert probes[1].fps(since=probes[1].sphere_updates[0]) > 5  # frames flow (30/s: bench_live measures)
        a, b = state(srv, sids[0]), state(srv, sids[1])
        assert a["overrides"] == {"sampling.f0": 3000.0} and b["overrides"] == {}
        r = httpx.get(f"{srv.base}/api/sessions/{sids[1]}/export", params={"format": "csv", "seconds": 0.2})
        assert r.status_code == 200 and "\nt [s];x [m];x_ref [m]" in r.text
        assert httpx.get(srv.base + "/healthz").json()["live_sessions"] == 2
        assert httpx.get(f"{srv.base}/api/sessions/{new_session_id()}").status_code == 404


def test_preset_switch_and_time_scale(live_server):
    sid = new_session_id()
    p = ProbeClient(live_server.ws(f"/lab/pabst-pid/{sid}"))

    async def main():
        task = asyncio.create_task(p.run(7.0))
        await p.connected.wait()
        assert await _until(lambda: "time_scale" in p.controls and "preset" in p.controls)
        await p.set_control("time_scale", "1/10")  # slow motion
        await asyncio.sleep(0.3)
        t0 = (await asyncio.to_thread(state, live_server, sid))["time"]
        await asyncio.sleep(1.5)
        t1 = (await asyncio.to_thread(state, live_server, sid))["time"]
        await p.set_control("preset", "specht-state-feedback")
        ok = await _until(lambda: "state_feedback.settling_time" in p.controls, timeout=20)
        await task
        return t1 - t0, ok

    dt, ok = asyncio.run(main())
    assert 0.08 < dt < 0.25, dt  # 1.5 s of wall time at 1/10
    assert ok, "the controls of the new preset were sent"
    st = state(live_server, sid)
    assert st["preset"] == "specht-state-feedback" and st["overrides"] == {}


@pytest.mark.parametrize("preset,words", [("elias-ts-fuzzy", "regula a esfera no ponto de operação"),
                                          ("pabst-open-loop", "Malha aberta")])
def test_a_lab_without_a_reference_says_so_and_offers_no_reference_control(live_server, preset, words):
    """A regulator (Elias) or the open loop follows no reference: its Referência tab says why, with
    no reference control that would do nothing."""
    probe = ProbeClient(live_server.ws(f"/lab/{preset}/{new_session_id()}"))

    async def main():
        task = asyncio.create_task(probe.run(60.0))
        await probe.connected.wait()
        await _until(lambda: any(words in m for m in probe.markdown.values()), timeout=50)
        probe.stop()
        await task
    asyncio.run(main())
    assert any(words in m for m in probe.markdown.values())
    assert not [k for k in probe.controls if k.startswith("reference.")]


def test_overlay_puts_the_previous_run_on_this_runs_time_at_the_same_phase():
    import numpy as np

    from app.live.view import overlay

    f = 2.0
    t_prev = np.linspace(10.0, 12.0, 201)
    t_now = np.linspace(13.13, 15.13, 201)  # 3.13 s later: 6.26 periods, moved by 6 (3.0 s)
    got = overlay(t_now, t_prev, np.sin(2 * np.pi * f * t_prev), 1 / f)
    inside = t_now <= t_prev[-1] + 3.0
    assert np.allclose(got[inside], np.sin(2 * np.pi * f * t_now[inside]), atol=1e-3)  # the same phase
    step = overlay(t_now, t_prev, t_prev, None)  # no period: moved by the time between the ends
    assert np.allclose(step, t_now - 3.13, atol=1e-4)


def test_a_change_of_setting_keeps_the_previous_x_named_by_what_it_had(live_server):
    """"Comparar com a execução anterior": after f0 2000 -> 1000 Hz the x plot carries the position of
    before, dashed, named "antes (... 2000 Hz)"."""
    sid = new_session_id()
    probe = ProbeClient(live_server.ws(f"/lab/pabst-pid/{sid}"))

    async def main():
        task = asyncio.create_task(probe.run(60.0))
        await probe.connected.wait()
        assert await _until(lambda: "sampling.f0" in probe.controls, timeout=50)
        view = next(iter(live_server.labs.sessions[sid].viewers))
        assert await _until(lambda: view._x_drawn is not None, timeout=50)
        await probe.set_control("sampling.f0", 1000.0)
        assert await _until(lambda: view._prev is not None, timeout=30)
        probe.stop()
        await task
        return view
    view = asyncio.run(main())
    assert "antes (" in view._prev["label"] and "2000 Hz" in view._prev["label"]
    assert view._plots["x"].series[3]["label"] == view._prev["label"]
    assert len(view._prev["t"]) == len(view._prev["x"]) > 10
