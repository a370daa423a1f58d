"""No law compiles for long, none in the process that serves frames, none stays in memory.

Replayed: a law of 40 lines of 40 ``%`` passed every bound and compiled for 27 s (6.7 s on a quiet
machine); 67 lines of 148 ``%`` for 89.6 s and 550 MB; two students pressing "Aplicar" with such a law
took a third one's lab from 35.5 frames/s to 0 for 14 s, since the compile ran in the lab worker.
Now ``%`` counts as a branch (:data:`maglev.law.MAX_BRANCHES`), and every law is compiled by a
compiler process bounded in time and memory (:mod:`maglev.lawbuild`), the asking process only loading
the object code from numba's cache.
"""

from __future__ import annotations

import asyncio
import os
import signal
import threading
import time
import uuid

import pytest

from maglev import law as law_lang
from maglev import lawbuild
from maglev.engine.kernels.cascade import NS, S_IREF, S_U
from maglev.law import LawError, compile_law

# the fast tier (`make check`) leaves this module out: ~25 s of servers, processes or long runs
pytestmark = pytest.mark.slow

SLOTS = (("u", S_U), ("i_ref", S_IREF))
#: within every bound of maglev/law.py, and slow for numba: 1-3 s here
SLOW = "a = x\n" + "a = a * 0.99 + sqrt(abs(a))\n" * 198 + "v = a\n"


def _fresh(text: str) -> str:
    """The same law under a constant never seen before: numba's cache cannot hold it already."""
    return text.replace("0.99", f"0.99{uuid.uuid4().int % 10**8:08d}", 1)


def _mod_law(lines: int, per_line: int) -> str:
    return "a=r\n" + ("a=a" + "%r" * per_line + "\n") * lines + "v=a\n"


@pytest.fixture
def limits(monkeypatch):
    """This test's own limits and compiler (the compiler of the test process is replaced after)."""
    lawbuild._compiler.stop()
    yield monkeypatch
    lawbuild._compiler.stop()


@pytest.mark.parametrize("law", [_mod_law(40, 40), _mod_law(33, 148)], ids=["40x40-mod", "33x148-mod"])
def test_modulo_counts_as_branching_and_the_attack_laws_are_refused_at_once(law):
    assert len(law) <= law_lang.MAX_SOURCE
    t0 = time.monotonic()
    with pytest.raises(LawError) as err:
        compile_law(law, "v", NS, SLOTS)
    assert time.monotonic() - t0 < 1.0
    assert "%" in err.value.problems_pt[0] and "ramificam" in err.value.problems_pt[0], err.value.problems_pt


def test_a_law_using_modulo_within_the_bounds_still_runs():
    import maglev

    run = maglev.simulate("pabst-pd", law="state n = 0\nn = n + 1\nv = 5 if n % 2 < 1 else 4", duration=0.02)
    assert run.status != "law_stopped" and set(run.signals["v"][50:]) <= {4.0, 5.0}


def test_a_compile_past_the_time_limit_is_stopped_and_refused_and_the_next_law_compiles(limits):
    limits.setattr(lawbuild, "COMPILE_SECONDS", 0.3)
    law = _fresh(SLOW)
    compile_law(_fresh("v = x * 0.99"), "v", NS, SLOTS)  # the compiler started (its start is not in a law's limit)
    pid = lawbuild._compiler._proc.pid
    t0 = time.monotonic()
    with pytest.raises(LawError) as err:
        compile_law(law, "v", NS, SLOTS)
    took = time.monotonic() - t0
    assert took < 2.0, took
    assert "levou mais de 0.3 s para compilar" in err.value.problems_pt[0], err.value.problems_pt
    assert "more than 0.3 s to compile" in err.value.problems[0]
    assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split()[2] == "Z", \
        "the compiler that went past the limit still runs"
    compile_law.cache_clear()
    with pytest.raises(LawError):  # the same text again: remembered, no second compile
        compile_law(law, "v", NS, SLOTS)
    assert lawbuild._compiler._proc is None, "a refused law was compiled again"
    compiled = compile_law(_fresh("a = x * 0.99\nv = a\n"), "v", NS, SLOTS)  # a new compiler
    assert compiled.fn is not None and lawbuild._compiler._proc.pid != pid


def test_the_compiler_runs_niced_in_a_limited_address_space(limits):
    limits.setattr(lawbuild, "COMPILE_MB", 1100)
    compile_law(_fresh("a = x * 0.99\nv = a\n"), "v", NS, SLOTS)
    pid = lawbuild._compiler._proc.pid
    with open(f"/proc/{pid}/limits") as f:
        line = next(ln for ln in f if ln.startswith("Max address space"))
    assert line.split()[3] == str(1100 * 1024 * 1024), line
    assert os.getpriority(os.PRIO_PROCESS, pid) >= os.getpriority(os.PRIO_PROCESS, 0) + lawbuild.NICENESS - 1
    assert os.getppid() != pid and pid != os.getpid()


def test_a_compiler_killed_mid_compile_refuses_that_law_and_the_next_compiles(limits):
    compile_law(_fresh("v = x * 0.99"), "v", NS, SLOTS)
    pid = lawbuild._compiler._proc.pid
    killer = threading.Timer(0.3, os.kill, (pid, signal.SIGKILL))  # as the kernel's out-of-memory killer would
    killer.start()
    with pytest.raises(LawError) as err:
        compile_law(_fresh(SLOW), "v", NS, SLOTS)
    killer.join()
    assert "memória" in err.value.problems_pt[0], err.value.problems_pt
    assert compile_law(_fresh("a = x * 0.99\nv = a\n"), "v", NS, SLOTS).fn is not None


def test_the_asking_process_never_compiles_a_law(monkeypatch):
    """numba's compiler entry point made to fail here: a new law still compiles (elsewhere) and runs."""
    import numba.core.compiler as nc
    import numpy as np

    def refuse(*a, **k):
        raise AssertionError("a law was compiled in the asking process")

    monkeypatch.setattr(nc, "compile_extra", refuse)
    gain = 1.0 + uuid.uuid4().int % 10**8 / 1e8  # a law never seen before
    compiled = compile_law(f"state e1 = 0\ne = r - x\nv = {gain!r} * e + e1\ne1 = e\n", "v", NS, SLOTS)
    inp, S = np.zeros(len(law_lang.INPUTS)), np.zeros(NS + 4)
    inp[2], inp[0] = 2.0, 1.0
    assert compiled.fn(inp, S) == pytest.approx(gain)
    assert not compiled.fn._can_compile


def test_compiled_laws_are_evicted():
    assert compile_law.cache_info().maxsize == law_lang.KEPT_LAWS <= 16
    for k in range(law_lang.KEPT_LAWS + 4):
        compile_law(f"v = x * {k + 0.5}", "v", NS, SLOTS)
    assert compile_law.cache_info().currsize == law_lang.KEPT_LAWS


# ---- through the live lab: two students apply slow laws, a third keeps its frames --------------
@pytest.fixture(scope="module")
def server():
    from tests.conftest import LiveServer, warm_core

    warm_core()
    with LiveServer(max_sessions=8) as srv:
        yield srv


def test_other_labs_keep_their_frames_while_two_laws_compile(server):
    from app.live.i18n import t
    from tests.live_probe import ProbeClient, gui_update_message
    from tests.conftest import issued_lab

    def probe() -> ProbeClient:
        sid, headers = issued_lab(server.base, "pabst-pid")
        return ProbeClient(server.ws(f"/lab/pabst-pid/{sid}"), headers=headers, ack=True)

    victim, a, b = probe(), probe(), probe()
    in_use = t("law_in_use", "pt", n=200, out="v")
    refused = t("law_refused", "pt")
    marks: dict[str, tuple[float, float]] = {}  # pressed, law in use

    async def attack(p: ProbeClient, name: str) -> None:
        task = asyncio.ensure_future(p.run(120))
        await asyncio.wait_for(p.connected.wait(), 20)
        await asyncio.sleep(4.0)
        await p._ws.send(gui_update_message(p.controls["law.source"]["uuid"], _fresh(SLOW)))
        await asyncio.sleep(0.3)
        pressed = await p.press(t("law_actions", "pt"), t("law_apply", "pt"))
        while time.monotonic() < pressed + 90 and not any(in_use in m or refused in m for m in p.markdown.values()):
            await asyncio.sleep(0.05)
        marks[name] = (pressed, time.monotonic())
        p.stop()
        await task

    async def main() -> None:
        v = asyncio.ensure_future(victim.run(200))
        await asyncio.wait_for(victim.connected.wait(), 20)
        await asyncio.sleep(6.0)
        await asyncio.gather(attack(a, "a"), attack(b, "b"))
        await asyncio.sleep(1.0)
        victim.stop()
        await v

    asyncio.run(main())
    for p in (a, b):  # both laws did compile and run
        assert any(in_use in m for m in p.markdown.values()), list(p.markdown.values())[-3:]
    t0, t1 = min(m[0] for m in marks.values()), max(m[1] for m in marks.values())
    frames = [s for s, _ in victim.stamps]  # the frames the victim's lab drew (every frame has a stamp)
    during = [s for s in frames if t0 <= s <= t1]
    gaps = [y - x for x, y in zip(during, during[1:])]
    fps_during = (len(during) - 1) / (t1 - t0)
    before = (len([s for s in frames if t0 - 3.0 <= s < t0]) - 1) / 3.0
    print(f"\nvictim: {before:.1f} frames/s before, {fps_during:.1f} during the two compiles ({t1 - t0:.1f} s),"
          f" longest gap {max(gaps, default=99):.2f} s")
    # before: 18 s without a frame. A gap up to ACK_PROBE (2 s) is flow control holding a starved probe
    # client on a loaded machine, not a stop
    assert max(gaps, default=99) < 3.0, f"the lab stopped {max(gaps, default=99):.1f} s while laws compiled"
    # the attack took the lab to 0 frames/s for 14 s. What is left is the machine's: the loading of two laws
    # beside the victim on 2 cores, 36 -> 35,6 frames/s on a quiet machine and 36 -> 13,8 once in CI under load;
    # frames per second are the benchmarks' figures, this only says the lab kept moving
    assert fps_during >= 0.25 * before, (fps_during, before)
