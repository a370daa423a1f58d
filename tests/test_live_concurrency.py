"""One writer per live session, under load: six sessions, three browsers moving sliders ten times a
second, designs finishing, control laws applied and views rebuilt, for 20 s. Nothing is logged as an
error, and at the end every browser shows the settings its session runs with.

Before the one-writer redesign five kinds of thread wrote to a session and its viser handles (viser's
callbacks, the design thread, the frame loop, the worker's pipe, the connect callback); a design panel
refreshed while a rebuild cleared the handles logged "design panel" exceptions, and a sync of the
controls could write an old value over a student's move.
"""

from __future__ import annotations

import asyncio
import logging
import math
import random
import time

import pytest

from app.live.i18n import LANGS, t
from app.live.manager import new_session_id
from tests.live_probe import ProbeClient
from maglev.config import config_value
from maglev.controls import CONTROLS
from maglev.law import example as example_law
from tests.conftest import LiveServer, apoll

pytestmark = [pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection"), pytest.mark.slow]

SECONDS = 20.0
SLIDERS = {  # key -> values a student moves it through (in the slider's shown units), all within its range
    "reference.amplitude": (1.0, 1.5, 2.0, 2.5, 3.0),
    "reference.mean": (15.0, 17.5, 20.0, 22.5, 25.0),
    "sampling.f0": (1000.0, 1500.0, 2000.0, 3000.0, 4000.0),  # a new design each time
}
SCALE = {c.key: c.scale for c in CONTROLS}


async def _busy(p: ProbeClient, rng: random.Random, end: float, law: bool, rebuild: bool) -> dict:
    """Move the sliders 10 times a second; now and then apply a law or switch the language (a rebuild)."""
    moves = laws = rebuilds = 0
    lang_cycle = [LANGS["en"], LANGS["pt"]]
    next_law = time.monotonic() + 3.0
    next_rebuild = time.monotonic() + 4.0
    while time.monotonic() < end:
        key = rng.choice(tuple(SLIDERS))
        if key in p.controls:
            await p.set_control(key, rng.choice(SLIDERS[key]))
            moves += 1
        now = time.monotonic()
        if law and now >= next_law and "law.source" in p.controls:
            lang = "en" if any(m["props"].get("label") == t("law_actions", "en") for m in p.by_label.values()) else "pt"
            await p.set_control("law.source", example_law("pabst-pid") if laws % 2 == 0 else "")
            await asyncio.sleep(0.05)
            buttons = t("law_actions", lang)
            if buttons in p.by_label:
                await p.press(buttons, t("law_apply", lang))
                laws += 1
            next_law = now + 3.0
        if rebuild and now >= next_rebuild and "lang" in p.controls:
            await p.set_control("lang", lang_cycle[rebuilds % 2])
            rebuilds += 1
            next_rebuild = now + 4.0
        await asyncio.sleep(0.1)
    return {"moves": moves, "laws": laws, "rebuilds": rebuilds}


def test_six_sessions_busy_browsers_designs_laws_rebuilds_one_writer(caplog):
    caplog.set_level(logging.WARNING)
    with LiveServer(max_sessions=20) as srv:
        sids = [new_session_id() for _ in range(6)]
        probes = [ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"), ack=True) for sid in sids]
        rng = random.Random(7)
        done: list[dict] = []

        async def main():
            tasks = [asyncio.create_task(p.run(SECONDS + 25.0)) for p in probes]
            for p in probes:
                await p.connected.wait()
            for p in probes:
                assert await apoll(lambda p=p: all(k in p.controls for k in SLIDERS), timeout=30.0), "a lab never built its view"
            end = time.monotonic() + SECONDS
            done.extend(await asyncio.gather(
                _busy(probes[0], rng, end, law=True, rebuild=False),
                _busy(probes[1], rng, end, law=False, rebuild=True),
                _busy(probes[2], rng, end, law=True, rebuild=True)))
            await asyncio.sleep(3.0)  # the last moves applied, their designs and frames sent
            snapshot = [_shown(p) for p in probes]
            for p in probes:
                p.stop()
            await asyncio.gather(*tasks)
            return snapshot

        shown = asyncio.run(main())
        sessions = [srv.labs.sessions[sid] for sid in sids]
        # the busy browsers did what they were made to do
        assert all(d["moves"] >= 100 for d in done), done
        assert done[0]["laws"] >= 3 and done[1]["rebuilds"] >= 3 and done[2]["laws"] >= 2, done
        # every session's last design comes (the design process is niced: under load it lags the moves)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not all(s.design is not None for s in sessions):
            time.sleep(0.5)
        for k, (ses, seen) in enumerate(zip(sessions, shown)):
            assert ses.sim.time > 5.0, (k, ses.sim.time)
            assert ses.design is not None, (k, ses.design_error)  # the designs of every f0 finished and reached the session
            for key in SLIDERS:
                want = float(config_value(ses.cfg, key)) * SCALE[key]
                got = seen.get(key)
                assert got is not None and math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-9), (k, key, got, want)
            for v in list(ses.viewers):  # the view's own widgets, server side, agree too
                for key in SLIDERS:
                    h = v._handles.get(key)
                    assert h is not None and math.isclose(float(h.value), float(config_value(ses.cfg, key)) * SCALE[key],
                                                          rel_tol=1e-9, abs_tol=1e-9), (k, key)
        # the quiet sessions ran on, untouched
        assert all(s.overrides == {} for s in sessions[3:])
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR or r.exc_info]
    assert not errors, [f"{r.name}: {r.getMessage()}" for r in errors[:5]]


def _shown(p: ProbeClient) -> dict[str, float]:
    """What the browser shows for each slider (its last value from the server, or the student's own move)."""
    out = {}
    for key in SLIDERS:
        m = p.controls.get(key)
        if m is not None and isinstance(m.get("value"), (int, float)):
            out[key] = float(m["value"])
    return out

