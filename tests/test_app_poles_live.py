"""Typed pole inputs of the state-feedback lab (Specht 2025): explicit poles act on the running session."""

from __future__ import annotations

import asyncio

from app.live.manager import new_session_id
from tests.live_probe import ProbeClient
from maglev.controls import label_of
from tests.test_app_live import _until, state


def test_typed_poles_change_the_design_and_bad_text_changes_nothing(live_server):
    sid = new_session_id()
    p = ProbeClient(live_server.ws(f"/lab/specht-state-feedback/{sid}"))
    keys = ("state_feedback.poles", "observer.poles")

    async def main():
        task = asyncio.create_task(p.run(120.0))
        await p.connected.wait()
        assert await _until(lambda: all(k in p.controls for k in keys), timeout=60)
        await p.set_control("state_feedback.poles", "-8, -9; -10")
        ok = await _until(lambda: state(live_server, sid)["overrides"].get("state_feedback.poles")
                          == [-8.0, -9.0, -10.0], timeout=30)
        assert ok, state(live_server, sid)
        await p.set_control("observer.poles", "abc")  # not numbers: a clear problem, nothing applied
        await p.set_control("observer.poles", "-30, nan, -32")  # not finite: refused by the schema
        label = label_of("observer.poles", "pt")  # named by its label, never by the raw key
        shown = await _until(lambda: any(label in m for m in p.markdown.values()), timeout=30)
        assert shown, list(p.markdown.values())
        assert "observer.poles" not in state(live_server, sid)["overrides"]
        await p.set_control("state_feedback.poles", "")  # empty: back to the poles from t_a
        ok = await _until(lambda: state(live_server, sid)["overrides"].get("state_feedback.poles", 0) is None,
                          timeout=30)
        assert ok, state(live_server, sid)
        p.stop()
        await task

    asyncio.run(main())
    ses = live_server.labs.sessions[sid]
    assert ses.cfg.state_feedback.poles is None and ses.status != "diverged"
