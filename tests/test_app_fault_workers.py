"""Promise: a lab worker that dies is replaced, and its students get a working lab again.

Before: ``kill -9`` of one lab worker left it dead until a restart: 3 of 6 new students got a 500 on
the websocket, every new tab of a browser whose sessions lived there failed, and /healthz said ok.
Now the public process notices within a second, sends new sessions to the other worker while it
starts a new one, and a student whose session was lost gets a new session at once (viser's page
reconnects by itself) whose readout says the lab restarted. Also the design process: a
killed one is replaced at the next design. Loopback only, bounded in time.
"""

from __future__ import annotations

import asyncio
import os
import signal
import time

import httpx
import pytest

from tests.live_probe import ProbeClient
from tests.conftest import LiveServer, issued_lab, until, warm_core

# the fast tier (`make check`) leaves this module out: ~70 s of servers, processes or long runs
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def srv(tmp_path_factory):
    warm_core()
    # no worksheets: a student's free lab shows its design panel (open worksheets that conceal design values
    # would hide it, app/routes/live.py), which the law's design test reads
    with LiveServer(max_sessions=12, lab_workers=2, labs=tmp_path_factory.mktemp("no-labs")) as s:
        yield s


def _health(srv) -> dict:
    return httpx.get(f"{srv.base}/healthz", timeout=10).json()


def _stream(srv, sid: str, headers: dict, seconds: float = 3.0) -> ProbeClient:
    p = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"), headers=headers)
    asyncio.run(p.run(seconds))
    return p


def test_a_killed_lab_worker_is_replaced_and_its_students_get_a_new_session(srv):
    labs = srv.labs
    students = [issued_lab(srv.base) for _ in range(6)]
    for sid, headers in students:
        assert len(_stream(srv, sid, headers, 2.0).sphere_updates) > 10
    k = labs.assign[students[0][0]]
    victims = [(sid, h) for sid, h in students if labs.assign.get(sid) == k]
    others = [(sid, h) for sid, h in students if labs.assign.get(sid) != k]
    old_pid = labs.workers[k].proc.pid
    os.kill(old_pid, signal.SIGKILL)
    t_kill = time.monotonic()
    health = until(lambda: (h := _health(srv))["status"] == "degraded" and h, "healthz degraded", 5)
    print(f"\nafter kill -9 of lab worker {k} ({len(victims)} of 6 sessions on it): {health['problems']}")
    # within 10 s every student has a working lab again: the lost ones a new session that says why
    for sid, headers in victims:
        p = until(lambda: (q := _stream(srv, sid, headers, 2.0)) and len(q.sphere_updates) > 10 and q,
                  f"a new session for {sid}", 10)
        assert "reiniciou" in p.readout() or "restarted" in p.readout(), p.readout()
    for sid, headers in others:  # the other worker's students kept theirs
        p = _stream(srv, sid, headers, 2.0)
        assert len(p.sphere_updates) > 10 and "reiniciou" not in p.readout()
    fresh = issued_lab(srv.base)
    assert len(_stream(srv, *fresh, 2.0).sphere_updates) > 10
    took = time.monotonic() - t_kill
    assert took < 10 + 3 * len(students), took
    until(lambda: labs.workers[k].proc.pid != old_pid and labs.workers[k].proc.is_alive() and not labs.down,
          "the worker started again", 180)
    print(f"worker {k} started again {time.monotonic() - t_kill:.1f} s after the kill; /healthz: "
          f"{_health(srv)['problems']}")
    # /metrics counts it (what an alert on worker restarts reads: docs/deploy.md, monitoring)
    from tests.test_metrics import scrape, value

    m = scrape(srv.base)
    assert value(m, "maglev_lab_worker_restarts_total") == 1.0 and value(m, "maglev_lab_workers_down") == 0.0
    # the new worker takes sessions again
    for _ in range(4):
        sid, headers = issued_lab(srv.base)
        assert len(_stream(srv, sid, headers, 1.5).sphere_updates) > 5


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except (OSError, ValueError, IndexError):
                pass
    return out


def test_a_killed_design_process_is_replaced_at_the_next_design(srv):
    sid, headers = issued_lab(srv.base)
    assert len(_stream(srv, sid, headers, 2.0).sphere_updates) > 10
    w = srv.labs.workers[srv.labs.assign[sid]]
    design = [c for c in _children(w.proc.pid)
              if b"spawn_main" in open(f"/proc/{c}/cmdline", "rb").read()]
    assert design, "the worker's design process"
    for c in design:
        os.kill(c, signal.SIGKILL)
    # the student moves the sampling rate: a design is due; the dead process is replaced and designs it
    p = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"), headers=headers)

    async def move():
        task = asyncio.ensure_future(p.run(15.0))
        await asyncio.wait_for(p.connected.wait(), 20)
        until_t = time.monotonic() + 10
        while "sampling.f0" not in p.controls and time.monotonic() < until_t:
            await asyncio.sleep(0.2)
        await p.set_control("sampling.f0", 3000.0)
        await task

    asyncio.run(move())
    problems = until(lambda: [x for x in _health(srv)["problems"] if "design process died" in x],
                     "healthz reports the design loss", 30)
    print("\n/healthz:", problems)
    new = [c for c in _children(w.proc.pid) if b"spawn_main" in open(f"/proc/{c}/cmdline", "rb").read()]
    assert new and not set(new) & set(design)


def test_a_student_with_their_own_law_gets_its_design_when_the_design_process_is_killed(srv):
    """kill -9 of the design process while a student's own law is being analysed (the as-built loop runs the
    law's Python form in the design process, maglev/design/as_built.py): the design panel still comes, made
    with the student's law ("com a sua lei, como simulado"), and the next one too once a new process is up."""
    from app.live.i18n import t

    sid, headers = issued_lab(srv.base)
    assert len(_stream(srv, sid, headers, 2.0).sphere_updates) > 10
    w = srv.labs.workers[srv.labs.assign[sid]]

    def design_children() -> list[int]:
        return [c for c in _children(w.proc.pid) if b"spawn_main" in open(f"/proc/{c}/cmdline", "rb").read()]
    old = until(design_children, "the worker's design process", 60)
    with_law = t("ab_built_law", "pt")
    p = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"), headers=headers)
    seen: dict[str, float] = {}

    async def run():
        task = asyncio.ensure_future(p.run(60.0))
        await asyncio.wait_for(p.connected.wait(), 20)
        until_t = time.monotonic() + 10
        while "law.source" not in p.controls and time.monotonic() < until_t:
            await asyncio.sleep(0.2)
        await p.press(t("law_actions", "pt"), t("law_example", "pt"))
        await asyncio.sleep(0.5)
        await p.press(t("law_actions", "pt"), t("law_apply", "pt"))
        await asyncio.sleep(0.3)  # the law's design is asked for (debounce 0.2 s): kill its process now
        for c in old:
            os.kill(c, signal.SIGKILL)
        seen["killed"] = time.monotonic()
        end = time.monotonic() + 30
        while time.monotonic() < end and "first" not in seen:
            if any(with_law in m for m in p.markdown.values()):
                seen["first"] = time.monotonic()
            await asyncio.sleep(0.1)
        new = await asyncio.to_thread(until, lambda: [c for c in design_children() if c not in old],
                                      "a new design process", 120)
        await asyncio.to_thread(time.sleep, 1.0)
        for m in list(p.markdown):  # forget what came; the next design must bring the law again
            p.markdown[m] = ""
        await p.set_control("sampling.f0", 3000.0)
        end = time.monotonic() + 30
        while time.monotonic() < end and "second" not in seen:
            if any(with_law in m for m in p.markdown.values()):
                seen["second"] = time.monotonic()
            await asyncio.sleep(0.1)
        seen["new"] = bool(new)
        p.stop()
        await task

    asyncio.run(run())
    print(f"\nlaw design {seen['first'] - seen['killed']:.1f} s after kill -9 of the design process; again with the"
          " new process")
    assert "first" in seen, "no design with the student's law came after kill -9 of the design process"
    assert seen["first"] - seen["killed"] < 10, seen
    assert seen.get("new") and "second" in seen, f"after the new design process started: {seen}"
    problems = [x for x in _health(srv)["problems"] if "design process died" in x]
    assert problems, "/healthz did not report the design loss"
