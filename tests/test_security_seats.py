"""Clients that never read their frames hold no seat, and one address cannot hold every seat.

Replayed on loopback, bounded in count and time. Before: from one address, with a fresh cookie each,
websockets that said hello and never read held every seat for as long as they stayed open; a real
student read "O laboratório está cheio (30 sessões)" (a worker's share, not the 60 configured), and
such clients took the other students' frames while the sockets' buffers filled.

A remote client comes through a proxy the service trusts (``X-Forwarded-For`` from 127.0.0.1, as nginx
in front of it does): each test's "address" is the one that header names.

- ``workers``: the service as ``maglev-lab serve`` runs it on 2 cores (two lab workers), class scaled
  down to 8 seats: the attack, a student served during it, and the refusal naming the capacity.
- ``single``: one process, so that each session's state can be read at once: a viewer that reads
  nothing is paused, resumes when it reads, and gives its seat before any reading one; the fair share.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time

import pytest
import websockets

from tests.live_probe import ProbeClient, camera_message
from app.live.viser_compat import SUBPROTOCOL
from tests.conftest import LiveServer, issued_lab, warm_core

# the fast tier (`make check`) leaves this module out: ~141 s of servers, processes or long runs
pytestmark = pytest.mark.slow

MAX = 8  # seats of the 2-worker service (4 a worker)
SINGLE_MAX = 6


@pytest.fixture(scope="module")
def workers():
    warm_core()
    with LiveServer(max_sessions=MAX, lab_workers=2, design_process=False, unused_session_ttl=3.0) as s:
        yield s


@pytest.fixture(scope="module")
def single():
    warm_core()
    # unused_session_ttl: an unused session none of whose viewers reads is dropped this long after it stopped
    # reading. At 3 s the row-7 pause test raced it: between the pause being seen and n1.resume() it samples,
    # sleeps 2 s and polls, and under load n1 was gone first (2 of 3 full runs here, session_state None)
    with LiveServer(max_sessions=SINGLE_MAX, design_process=False, unused_session_ttl=8.0, session_ttl=600) as s:
        yield s


def lab(srv, addr: str | None = None, lang: str | None = None) -> tuple[str, str, dict]:
    """A browser's new lab: (sid, websocket URL, headers), from ``addr`` (through the trusted proxy)."""
    sid, h = issued_lab(srv.base)
    h = dict(h)
    if lang:
        h["Cookie"] = (h.get("Cookie", "") + f"; maglev_lang={lang}").lstrip("; ")
    if addr:
        h["X-Forwarded-For"] = addr
    return sid, srv.ws(f"/lab/pabst-pid/{sid}"), h


class NonReader:
    """Says hello and never reads (websockets' queue of one frame, then nothing), until :meth:`resume`."""

    def __init__(self, url: str, headers: dict, tiny_buffer: bool = False):
        self.url, self.headers, self.tiny = url, headers, tiny_buffer
        self.read = 0
        self._resume = asyncio.Event()
        self._stop = asyncio.Event()
        self.error: str | None = None

    async def run(self) -> None:
        kw = {}
        if self.tiny:  # a small receive buffer: the server's buffers are what fills
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            host, port = self.url.split("//")[1].split("/")[0].rsplit(":", 1)
            s.connect((host, int(port)))
            s.setblocking(False)
            kw["sock"] = s
        try:
            async with websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None, compression=None,
                                          max_queue=1, ping_interval=None, open_timeout=30,
                                          additional_headers=self.headers, **kw) as ws:
                await ws.send(camera_message())
                stop = asyncio.ensure_future(self._stop.wait())
                await asyncio.wait([stop, asyncio.ensure_future(self._resume.wait())],
                                   return_when=asyncio.FIRST_COMPLETED)
                while not self._stop.is_set():  # resumed: reads everything
                    recv = asyncio.ensure_future(ws.recv())
                    done, _ = await asyncio.wait([recv, stop], return_when=asyncio.FIRST_COMPLETED)
                    if recv not in done:
                        recv.cancel()
                        break
                    recv.result()
                    self.read += 1
        except websockets.ConnectionClosed:
            pass
        except Exception as exc:  # noqa: BLE001 - reported by the test that needs it
            self.error = f"{type(exc).__name__}: {exc}"

    def resume(self) -> None:
        self._resume.set()

    def stop(self) -> None:
        self._stop.set()


def state(srv, sid: str) -> dict | None:
    return srv.labs.session_state(sid)


async def until(pred, timeout: float, every: float = 0.25):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = pred()
        if got:
            return got
        await asyncio.sleep(every)
    return pred()


def has_lab(p: ProbeClient) -> bool:
    return "sampling.f0" in p.controls


def text(p: ProbeClient) -> str:
    return " ".join(p.markdown.values())


async def student(srv, addr: str, seconds: float, ack: bool = True, lang: str | None = None):
    sid, url, h = lab(srv, addr, lang)
    p = ProbeClient(url, headers=h, ack=ack)
    return sid, p, asyncio.create_task(p.run(seconds))


async def finish(*items) -> None:
    for it in items:
        it.stop()
    await asyncio.sleep(0.3)


# ---------------------------------------------------------------------------------------------------------
# the service with two lab workers
# ---------------------------------------------------------------------------------------------------------
def test_the_full_message_names_the_services_capacity(workers):
    """Eight students who draw fill the 8 seats (4 in each worker); the ninth reads the service's 8, in
    pt and in en (before: each worker's share, 4)."""

    async def main():
        await until(lambda: workers.labs.live_count() == 0, 20)
        seated = [await student(workers, f"10.7.1.{k}", 40.0) for k in range(MAX)]
        ok = await until(lambda: all(has_lab(p) for _s, p, _t in seated), 60)
        await asyncio.sleep(0.5)
        late_pt = await student(workers, "10.7.1.100", 15.0)
        late_en = await student(workers, "10.7.1.101", 15.0, lang="en")
        await until(lambda: text(late_pt[1]) and text(late_en[1]), 20)
        got = (ok, text(late_pt[1]), text(late_en[1]), has_lab(late_pt[1]) or has_lab(late_en[1]))
        await finish(*[p for _s, p, _t in seated], late_pt[1], late_en[1])
        await asyncio.gather(*[t for _s, _p, t in seated], late_pt[2], late_en[2], return_exceptions=True)
        return got

    ok, pt, en, seated_late = asyncio.run(main())
    assert ok, "the class of 8 did not get its labs"
    assert not seated_late, "a ninth session in 8 seats"
    assert f"O laboratório está cheio ({MAX} sessões)" in pt, pt
    assert f"The lab is full ({MAX} sessions)" in en, en


def test_clients_that_never_read_do_not_keep_a_student_out(workers):
    """From one address, 14 websockets with fresh cookies say hello and never read: 8 take every seat. Ten
    seconds on (they drew nothing) a student from another address gets a lab within seconds, and so does
    a classmate behind the attacker's own address; a student beside such clients keeps its frame rate."""

    def rate(p: ProbeClient, t0: float, t1: float) -> float:
        ts = [t for t in p.sphere_updates if t0 <= t <= t1]
        return (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 else 0.0

    async def attack(n: int) -> list:
        out = []
        for _ in range(n):
            _s, url, h = lab(workers, "10.7.2.66")
            a = NonReader(url, h)
            out.append((a, asyncio.create_task(a.run())))
            await asyncio.sleep(0.05)
        return out

    async def main():
        await until(lambda: workers.labs.live_count() == 0, 20)
        _sid, ref, task = await student(workers, "10.7.2.1", 8.0)  # a reference rate in the same run: alone
        await task
        base = rate(ref, ref.sphere_updates[0] + 2.0, ref.sphere_updates[-1]) if ref.sphere_updates else 0.0
        attackers = await attack(6)  # the seats are not all taken yet: a student beside them
        t_attack = time.monotonic()
        _sid, beside, task = await student(workers, "10.7.2.2", 13.0)
        await task
        rate_beside = rate(beside, t_attack + 6.0, t_attack + 12.0)
        attackers += await attack(8)  # every seat (the student beside left its own), 6 refused
        await asyncio.sleep(11.0)  # they have drawn nothing for ACK_STALE
        t0 = time.monotonic()
        new = await student(workers, "10.7.2.3", 20.0)
        got_new = await until(lambda: has_lab(new[1]), 10)
        took = time.monotonic() - t0
        mate = await student(workers, "10.7.2.66", 20.0)  # behind the attacker's address
        got_mate = await until(lambda: has_lab(mate[1]), 10)
        await asyncio.sleep(4.0)
        now = time.monotonic()
        out = dict(base=base, beside=rate_beside, got_new=got_new, took=took, got_mate=got_mate,
                   rate_new=rate(new[1], now - 3.5, now), refused=text(new[1]) + text(mate[1]))
        await finish(new[1], mate[1], *[a for a, _t in attackers])
        await asyncio.gather(new[2], mate[2], *[t for _a, t in attackers], return_exceptions=True)
        return out

    r = asyncio.run(main())
    print(f"\nalone {r['base']:.1f} frames/s; beside 6 non-reading clients {r['beside']:.1f}; beside 8 of them, a new"
          f" student got a lab in {r['took']:.1f} s, {r['rate_new']:.1f} frames/s")
    assert r["got_new"], f"the student was kept out: {r['refused']!r}"
    assert r["took"] < 8.0, r
    assert r["got_mate"], f"a student behind the attackers' address was kept out: {r['refused']!r}"
    assert r["beside"] >= 0.8 * r["base"], r
    assert r["rate_new"] >= 0.8 * r["base"], r


# ---------------------------------------------------------------------------------------------------------
# one process
# ---------------------------------------------------------------------------------------------------------
def test_a_viewer_that_reads_nothing_is_paused_resumes_and_gives_its_seat_first(single):
    """Two clients on this machine (not held for acknowledging nothing: they get every frame) stop reading;
    once the sockets between them and viser are full and 10 s pass, each session is paused (not stepped).
    One reads again and resumes. The service full, a newcomer takes the seat of the one that still
    reads nothing, never a reading one's: not a hidden tab's (reads, draws nothing) nor a student's."""

    async def main():
        await until(lambda: single.labs.live_count() == 0, 20)
        n1_sid, url, h = lab(single)
        n1 = NonReader(url, h, tiny_buffer=True)
        n2_sid, url, h = lab(single)
        n2 = NonReader(url, h, tiny_buffer=True)
        tasks = [asyncio.create_task(n1.run()), asyncio.create_task(n2.run())]
        hidden_sid, hidden, ht = await student(single, "10.7.3.9", 120.0, ack=False)  # reads, draws nothing
        students = [await student(single, f"10.7.3.{k}", 120.0) for k in (1, 2)]
        paused = await until(lambda: all((state(single, s) or {}).get("viewers_unread") == 1 for s in (n1_sid, n2_sid)),
                             75)
        st = [state(single, s) for s in (n1_sid, n2_sid, hidden_sid)]
        t_a = [x["time"] for x in st[:2]]
        await asyncio.sleep(2.0)
        t_b = [state(single, s)["time"] for s in (n1_sid, n2_sid)]
        n1.resume()  # reads again: its backlog drains and it is resumed
        resumed = await until(lambda: (state(single, n1_sid) or {}).get("viewers_unread") == 0, 20)
        t_c = state(single, n1_sid)["time"]
        await asyncio.sleep(1.5)
        t_d = state(single, n1_sid)["time"]
        hidden_state = state(single, hidden_sid)
        # full: n1, n2, hidden, 2 students = 5 of 6; one more student fills it, then a newcomer
        students.append(await student(single, "10.7.3.3", 120.0))
        await until(lambda: all(has_lab(p) for _s, p, _t in students), 30)
        newcomer = await student(single, "10.7.3.4", 30.0)
        got = await until(lambda: has_lab(newcomer[1]), 15)
        after = {k: state(single, s) is not None for k, s in
                 (("n1", n1_sid), ("n2", n2_sid), ("hidden", hidden_sid), *((f"s{i}", s) for i, (s, _p, _t) in
                                                                            enumerate(students)))}
        out = dict(paused=paused, st=st, t_a=t_a, t_b=t_b, resumed=resumed, t_c=t_c, t_d=t_d, read=n1.read,
                   hidden=hidden_state, got=got, after=after, refused=text(newcomer[1]))
        await finish(n1, n2, hidden, newcomer[1], *[p for _s, p, _t in students])
        await asyncio.gather(*tasks, ht, newcomer[2], *[t for _s, _p, t in students], return_exceptions=True)
        return out

    r = asyncio.run(main())
    assert r["paused"], f"a viewer that reads nothing was not paused: {r['st']}"
    assert all(not x["stepped"] for x in r["st"][:2]), r["st"]
    assert r["t_b"] == r["t_a"], f"a paused session was stepped: {r['t_a']} -> {r['t_b']}"
    assert r["resumed"] and r["read"] > 0, r
    assert r["t_d"] > r["t_c"], "a viewer that reads again was not resumed"
    h = r["hidden"]
    assert h["viewers"] == 1 and h["viewers_drawing"] == 0 and h["viewers_unread"] == 0 and h["stepped"], h
    assert r["got"], f"the newcomer was kept out: {r['refused']!r}"
    assert r["after"] == {"n1": True, "n2": False, "hidden": True, "s0": True, "s1": True, "s2": True}, r["after"]


def test_a_class_behind_one_address_is_served_and_the_fair_share_when_full(single):
    """A class behind one NAT address opens 5 labs (one tab then hidden) and another student 1: all served
    while there is room, for longer than a tab takes to count as idle. Full, a classmate's new lab takes the
    class's hidden tab (which says so), never a student's who draws; a newcomer from elsewhere is refused
    while every lab is watched, with the service's capacity."""
    nat = "10.7.4.1"

    async def main():
        await until(lambda: single.labs.live_count() == 0, 20)
        hidden = await student(single, nat, 90.0, ack=False)
        await asyncio.sleep(0.5)
        seated = [hidden] + [await student(single, nat, 90.0) for _ in range(4)]
        seated.append(await student(single, "10.7.4.2", 90.0))
        ok = await until(lambda: all(has_lab(p) for _s, p, _t in seated), 60)
        await asyncio.sleep(11.0)  # the hidden tab has drawn nothing for ACK_STALE
        kept = [state(single, s) is not None for s, _p, _t in seated]
        mate = await student(single, nat, 30.0)
        got_mate = await until(lambda: has_lab(mate[1]), 15)
        told = await until(lambda: "Recarregue" in text(hidden[1]), 10)
        other = await student(single, "10.7.4.3", 15.0)
        await until(lambda: text(other[1]) or has_lab(other[1]), 15)
        out = dict(ok=ok, kept=kept, got_mate=got_mate, told=told, hidden_after=state(single, hidden[0]),
                   others_after=[state(single, s) is not None for s, _p, _t in seated[1:]],
                   other_lab=has_lab(other[1]), other_text=text(other[1]), mate_text=text(mate[1]))
        await finish(mate[1], other[1], *[p for _s, p, _t in seated])
        await asyncio.gather(mate[2], other[2], *[t for _s, _p, t in seated], return_exceptions=True)
        return out

    r = asyncio.run(main())
    assert r["ok"] and all(r["kept"]), r
    assert r["got_mate"], f"a classmate was kept out though the class had an idle tab: {r['mate_text']!r}"
    assert r["hidden_after"] is None and r["told"], r
    assert all(r["others_after"]), "a lab that a student watches was taken"
    assert not r["other_lab"] and f"({SINGLE_MAX} sessões)" in r["other_text"], r["other_text"]


def test_a_page_opened_in_a_background_tab_gets_every_frame_once_shown(single):
    """A remote viewer that acknowledges nothing gets one frame every 2 s after 5 s (a tab opened in the
    background draws nothing); once it draws and acknowledges (shown), it gets every frame again."""

    def rate(p: ProbeClient, t0: float, t1: float) -> float:
        ts = [t for t in p.sphere_updates if t0 <= t <= t1]
        return len(ts) / (t1 - t0)

    async def main():
        sid, p, task = await student(single, "10.7.5.1", 20.0, ack=False)
        t0 = time.monotonic()
        await asyncio.sleep(11.0)
        hidden = rate(p, t0 + 6.0, t0 + 11.0)
        kept = state(single, sid)
        p.ack = True  # shown: it draws the frame it has and acknowledges it
        await asyncio.sleep(6.0)
        now = time.monotonic()
        shown = rate(p, now - 4.0, now)
        await finish(p)
        await asyncio.gather(task, return_exceptions=True)
        return hidden, shown, kept

    hidden, shown, kept = asyncio.run(main())
    print(f"\nbackground tab: {hidden:.1f} frames/s; shown: {shown:.1f} frames/s")
    assert kept is not None and kept["viewers"] == 1 and kept["stepped"], kept
    assert hidden <= 1.0, hidden
    assert shown >= 20.0, shown
