"""The live lab's machinery: the internal viser server, the sessions, and the frame loop.

- viser listens on an internal loopback port only; browsers reach it through our relay
  (:mod:`app.live.relay`) on the public port, at ``/lab/<preset>/<session id>``.
- A session is keyed by the id in the lab URL; a new viser client (first load, reload, reconnect)
  finds its session through the path the relay asked viser for.
- The frame loop runs in its own thread, never on an event loop: every ``1/frame_rate`` s it steps
  each session that has a browser open (in ``step_workers`` threads; the compiled kernel releases
  the GIL) and pushes the new frame to that session's views.
"""

from __future__ import annotations

import gc
import logging
import multiprocessing
import os
import re
import sys
import threading
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from urllib.parse import parse_qs, quote, urlsplit

import viser

import maglev
from app.exporting import jsonable
from app.heap import pause_log
from app.live import viser_compat
from app.live.i18n import t
from app.live.session import LabSession, design_of_dict, design_process_init
from app.live.view import LabView

log = logging.getLogger("maglev.live")

# a frame in flight when a tab closes is dropped by viser with this warning: expected, not news
warnings.filterwarnings("ignore", message="Queued a .* on a closed connection")

SID_RE = re.compile(r"^[A-Za-z0-9_-]{6,64}$")
PRESET_RE = re.compile(r"^[A-Za-z0-9_.-]{1,80}$")


def new_session_id(client: str = "") -> str:
    """A session id this service signed for the browser ``client`` (app/security.py: any replica verifies it)."""
    from app.security import new_session_id as signed

    return signed(client)


def parse_lab_path(path: str | None) -> tuple[str, str, str] | None:
    """``/maglev/<preset>/<sid>?lang=..`` -> (preset, sid, lang)."""
    if not path:
        return None
    parts = urlsplit(path)
    seg = [s for s in parts.path.split("/") if s]
    if len(seg) != 3 or seg[0] != "maglev" or not PRESET_RE.match(seg[1]) or not SID_RE.match(seg[2]):
        return None
    lang = (parse_qs(parts.query).get("lang") or ["pt"])[0]
    return seg[1], seg[2], ("en" if lang == "en" else "pt")


PREPARED_TTL = 60.0  # seconds a prepared session waits for its websocket (the relay connects at once)


#: [bytes] kernel send buffer of viser's socket to the relay (loopback), locked: autotuned it grew to ~4 MB,
#: seconds of frames parked for a browser that had stopped reading before viser saw its queue stand still
#: (measured). 128 kB is ~0,5 s of one session's frames and no limit to a reading one on loopback.
VISER_SEND_BUFFER = 128 * 1024


class LabManager:
    def __init__(self, settings, capacity: int | None = None):
        self.settings = settings
        #: the service's sessions at most (settings.max_sessions of the service, which a worker's settings
        #: split between the workers): what the refusal "the lab is full (N sessions)" names
        self.capacity = int(capacity or settings.max_sessions)
        self.sessions: dict[str, LabSession] = {}
        self.views: dict[int, LabView] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        # a message for a session's writer (LabSession.post) wakes the frame loop: its session runs at once,
        # not at the next frame (a slider's effect on the screen within a pass, as a tick on the callback
        # thread used to give it, but on the one writer)
        self._wake = threading.Event()
        self._stats_lock = threading.Lock()  # frames, cpu, measure_cost: summed from the step threads
        self._thread: threading.Thread | None = None
        self._pool: ThreadPoolExecutor | None = None
        self._design_pool: ThreadPoolExecutor | None = None
        self._design_proc: ProcessPoolExecutor | None = None
        # sid -> [due, first asked]: a design is due at the debounced time, and at the latest design_max_wait
        # after its first request; the scheduler thread hands due ones to the design thread
        self._design_pending: dict[str, list[float]] = {}
        self._design_queued: set[str] = set()
        self._design_cv = threading.Condition(self._lock)
        self._design_sched: threading.Thread | None = None
        # sid -> what the relay told this manager before the websocket came: the only way a session is
        # created (its settings, the browser and the address that asked); see prepare()
        self._prepared: dict[str, dict] = {}
        self.server: viser.ViserServer | None = None
        self.viser_port: int | None = None
        self.frame_times: list[float] = []  # wall seconds per frame-loop pass (last 200)
        self.frames = 0  # session frames drawn since start (/metrics: maglev_frames_total, its rate is frames/s)
        self.cpu = {"step": 0.0, "push": 0.0}  # thread CPU seconds of stepping and of building frames
        self.measure_cost = 0.0  # thread CPU seconds of one Medições refresh (smoothed)
        self._presets: list[str] | None = None
        #: viser internals the start-up check found missing (viser_compat.check_internals; /healthz)
        self.viser_missing: list[str] = []
        self.unsafe_events = 0  # clients left with viser's own message event (make_message_event_thread_safe)
        self.design_losses: list[float] = []  # monotonic times the design process was found dead (and replaced)
        self._left_early: dict[int, float] = {}  # viser client id -> time it disconnected before its view existed
        self._retiring: list[LabView] = []  # views of sessions just dropped, told so by _finish_drops
        self.dropped = 0  # sessions dropped since the start (expired or reclaimed)
        self._collected_at_drops = 0
        self._last_full_collect = 0.0

    # -- lifecycle ------------------------------------------------------------------------------
    def start(self) -> None:
        # Many short GIL holders (frame loop, viser's loop, the relay) and a kernel that releases the
        # GIL on every chunk: with the default 5 ms switch interval each re-acquire can wait 5 ms and
        # a frame of 60 sessions takes hundreds of ms (measured). A short interval keeps frames on time.
        if self.settings.gil_switch_interval:
            sys.setswitchinterval(self.settings.gil_switch_interval)
        self.server = viser.ViserServer(host="127.0.0.1", port=self.settings.viser_port, verbose=False)
        self.viser_port = self.server.get_port()
        self.viser_missing = viser_compat.check_internals(self.server)
        if self.viser_missing:
            log.warning("viser %s lacks what the live lab's fast paths rely on; they use viser's public API "
                        "(slower) or viser's own message event instead: %s", viser.__version__,
                        "; ".join(self.viser_missing))
        self.server.gui.configure_theme(show_share_button=False, show_logo=False)
        cam = self.server.initial_camera  # the Pabst lab's framing; each view sets its own on connect
        cam.position = (0.17, 0.045, -0.005)
        cam.look_at = (0.0, 0.0, -0.025)
        cam.near = 0.001
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._pool = ThreadPoolExecutor(max_workers=self.settings.step_workers, thread_name_prefix="maglev-step")
        self._design_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="maglev-design")
        # Designs (python-control, cvxpy: tens of ms of pure Python each) run in a process of their own,
        # so a student's slider never holds the service's GIL for them while others' frames wait.
        self._design_proc = None
        if self.settings.design_process:
            self._design_proc = self._new_design_process()
        self._warm_frame_path()
        self._stop.clear()
        self._thread = threading.Thread(target=self._frame_loop, name="maglev-frames", daemon=True)
        self._thread.start()
        self._design_sched = threading.Thread(target=self._design_scheduler, name="maglev-design-sched", daemon=True)
        self._design_sched.start()
        log.info("live lab: viser on 127.0.0.1:%s (internal)", self.viser_port)

    def _warm_frame_path(self) -> None:
        """Run what a session's frames run, once, before any student: the lazy imports it makes (the
        Medições' step figures import python-control, scipy.signal and matplotlib: 2-3 s holding this
        process's GIL, measured with py-spy under benchmarks/bench_live.py) then stall nobody's frames."""
        try:
            ses = LabSession("warm-up", self.settings.default_preset, self.settings)
            ses.step_once()
            ses.step_once()
            ses.measurements()
            ses.spectrum()
        except Exception:  # a warm-up that fails costs only the time it saves
            log.exception("warm-up of the frame path")

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        with self._design_cv:
            self._design_cv.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self.server is not None:
            self.server.stop()
        if self._design_proc is not None:
            # A design still running is of no use now, and the first one (the warm-up: imports and kernel
            # compiles) runs for seconds after a start: end the process rather than wait for it. Then the
            # executor's thread sees it gone, fails what was waiting (the design threads return) and closes
            # its queues, whose semaphores this process unlinks (a worker that waited here instead was
            # terminated by the router after 10 s: "resource_tracker: ... leaked semaphore objects").
            for proc in list((getattr(self._design_proc, "_processes", None) or {}).values()):
                if proc.is_alive():
                    proc.terminate()
            self._design_proc.shutdown(wait=True, cancel_futures=True)
        for pool in (self._pool, self._design_pool):
            if pool is not None:
                pool.shutdown(wait=False, cancel_futures=True)

    def upstream_url(self, preset: str, sid: str, lang: str) -> str:
        return f"ws://127.0.0.1:{self.viser_port}/maglev/{quote(preset)}/{quote(sid)}?lang={quote(lang)}"

    def presets(self) -> list[str]:
        if self._presets is None:
            self._presets = list(maglev.list_presets())
        return self._presets

    # -- the interface the routes use (also served by app.live.workers.LabRouter) ---------------
    def session_state(self, sid: str) -> dict | None:
        ses = self.sessions.get(sid)
        if ses is None:
            return None
        out = ses.state()
        now = time.monotonic()
        views = list(ses.viewers)
        # how its viewers read it: drawing = acknowledged a frame lately; unread = reads nothing
        out["viewers_drawing"] = sum(1 for v in views if v.drawing(now))
        out["viewers_unread"] = sum(1 for v in views if v.unread is not None)
        out["stepped"] = bool(views) and any(v.unread is None for v in views)
        return out

    def session_export(self, sid: str, fmt: str, seconds: float | None) -> tuple[str, bytes] | None:
        ses = self.sessions.get(sid)
        return ses.export(fmt, seconds) if ses is not None else None

    def session_measure(self, sid: str, what: str, window: list[float] | None, f_min: float = 0.0,
                        wanted: dict | None = None) -> dict | None:
        """A measurement on a session's own record, for checking a student's answer (None: no session).

        ``{"value": float | None, "error": str | None, "differs": [[key, current, wanted], ...],
        "time": now, "since": t}``: ``differs`` lists the settings of ``wanted`` the session does not run with;
        ``since`` is the simulated time of its last change of settings (its record before ran with others).
        """
        from maglev.measurements import MeasureError

        ses = self.sessions.get(sid)
        if ses is None:
            return None
        out: dict = {"value": None, "error": None, "time": float(ses.sim.time), "since": float(ses.measure_from),
                     "differs": [[k, jsonable(a), jsonable(b)] for k, a, b in ses.setting_differences(wanted or {})]}
        try:
            out["value"] = ses.measure(what, tuple(window) if window else None, f_min)
        except (MeasureError, ValueError) as exc:
            out["error"] = str(exc)
        return out

    def session_reveal(self, sid: str) -> bool:
        """Show the design panel's values again in a session whose step concealed them (its student has
        answered the questions that asked for them). False if there is no such session."""
        ses = self.sessions.get(sid)
        if ses is None:
            return False
        def reveal() -> None:
            ses.show_design()
            for v in list(ses.viewers):
                v.reveal_design()
        ses.call(reveal, timeout=10.0)  # done when the answer's response leaves: the student's panel shows it
        return True

    def stats(self) -> dict:
        from app.heap import rss_bytes

        return {"live_sessions": self.live_count(), "frame_times": list(self.frame_times), "frames": self.frames,
                "cpu": {**self.cpu, "process": time.process_time()}, "gc_pauses": pause_log(),
                "viser_missing": self.viser_problems(), "problems": self.problems(),
                "rss_bytes": rss_bytes(), "design_losses": len(self.design_losses)}

    def problems(self) -> list[str]:
        """What /healthz reports as degraded for this process: a design process lost in the last minute."""
        now = time.monotonic()
        return [f"design process died {now - t:.0f} s ago (replaced)" for t in self.design_losses if now - t < 60]

    def viser_problems(self) -> list[str]:
        """What of viser's internals this process's live lab runs without ([]: every fast path in use)."""
        out = viser_compat.problems()
        if self.unsafe_events:
            out.append(f"make_message_event_thread_safe failed for {self.unsafe_events} client(s)")
        return out

    # -- sessions -------------------------------------------------------------------------------
    def live_count(self) -> int:
        with self._lock:
            return len(self.sessions)

    def prepare(self, sid: str, preset: str, lang: str, overrides: dict | None = None, client: str = "",
                addr: str = "", restarted: bool = False) -> None:
        """The relay checked ``sid`` (signed for ``client``) and is about to connect: a session of this id may be
        created, with these settings. Settings reach a session only this way (over the worker's pipe), never
        in a URL a client can write."""
        now = time.monotonic()
        with self._lock:
            for k, v in list(self._prepared.items()):
                if now - v["t"] > PREPARED_TTL:
                    del self._prepared[k]
            self._prepared[sid] = {"preset": preset, "lang": lang, "overrides": dict(overrides or {}),
                                   "client": client or "", "addr": addr or "", "t": now, "restarted": restarted}

    def get_or_create(self, sid: str, preset: str, lang: str, overrides: dict | None = None, client: str = "",
                      addr: str = "") -> LabSession | str:
        """The session ``sid`` (a reload finds it), or a new one; a string says why not ("full", "browser",
        "address": the i18n key of the refusal shown to the student)."""
        try:
            with self._lock:
                ses = self.sessions.get(sid)
                if ses is not None:
                    ses.touch(used=False)  # a reload or a second tab: someone is there (undoes an idle pause)
                    return ses
                self._expire(time.monotonic())
                s = self.settings
                if client and not self._make_room(lambda x: x.client == client, s.sessions_per_browser):
                    return "browser"
                if addr and s.sessions_per_address and not self._make_room(lambda x: x.addr == addr,
                                                                           s.sessions_per_address):
                    return "address"
                if not self._make_room(lambda x: True, s.max_sessions, fair_to=addr or ""):
                    return "full"
                ses = LabSession(sid, preset, self.settings, lang=lang, overrides=overrides,
                                 client=client or "", addr=addr or "")
                ses.wake = self._wake.set  # from now on its writer is this frame loop
                self.sessions[sid] = ses
        finally:
            if self._retiring:  # the tabs of sessions dropped to make room: told by the frame loop at once
                self._wake.set()
        self.design_soon(ses, delay=0.0)  # the view opens now; its design panel fills in when ready
        return ses

    @staticmethod
    def _unwatched_since(x: LabSession) -> float | None:
        """Since when nobody reads session ``x``: it has no viewer (since it left), or every viewer of it
        reads nothing (since the last of them stopped); None: someone reads it."""
        views = list(x.viewers)
        if not views:
            return x.last_seen
        since = [v.unread for v in views]
        return None if None in since else max(x.last_seen, max(since))

    @staticmethod
    def _idle_since(x: LabSession, now: float) -> float | None:
        """Since when session ``x`` is idle for the fair share (:meth:`_make_room`): none of its viewers has
        drawn a frame for ACK_STALE s (a hidden tab, a client that draws nothing), or it was paused for
        no input (``idle_pause``); None: a student is looking at it."""
        views = list(x.viewers)
        out = []
        if views and not any(v.drawing(now) for v in views):
            out.append(max(v.drawn_at() for v in views))
        if x.idle_paused:
            out.append(x.last_input)
        return min(out) if out else None

    def _make_room(self, mine, cap: int, fair_to: str | None = None) -> bool:
        """Room for one more session among those ``mine`` selects (lock held): when they are ``cap`` already,
        drop theirs nobody reads, never used first, then the longest unread. False: all are read.

        Nobody reads a session without a browser (a slot is reclaimed before a student is refused:
        else 70 sessions opened and closed in 3 s kept a class of 60 out for an hour) or one
        whose every viewer reads nothing (LabView.check_reading; else 60 websockets that said hello and
        never read held every seat).

        ``fair_to`` (the whole service's cap; the new session's address): then, when all are still read,
        the fair share. The address with the most sessions gives its longest idle one (:meth:`_idle_since`),
        if it is the new session's own address or has at least two more sessions than it: one address
        cannot keep a class out, and a class behind one NAT address is served while there is room (this
        applies only when the service is full; ``sessions_per_address`` is the hard cap)."""
        group = [x for x in self.sessions.values() if mine(x)]
        spare = sorted((x.used, since, x.sid) for x in group if (since := self._unwatched_since(x)) is not None)
        while len(group) >= cap and spare:
            sid = spare.pop(0)[2]
            x = self.sessions[sid]
            group.remove(x)
            log.info("session %s reclaimed for a new one (nobody read it for %.0f s)", sid,
                     time.monotonic() - (self._unwatched_since(x) or time.monotonic()))
            self._drop(sid)
        if len(group) < cap:
            return True
        if fair_to is None:
            return False
        now = time.monotonic()
        counts: dict[str, int] = {}
        for x in group:
            counts[x.addr] = counts.get(x.addr, 0) + 1
        mine_n = counts.get(fair_to, 0)
        for addr, n in sorted(counts.items(), key=lambda kv: -kv[1]):
            if addr != fair_to and n < mine_n + 2:
                continue
            idle = sorted((since, x.sid) for x in group
                          if x.addr == addr and (since := self._idle_since(x, now)) is not None)
            if idle:
                sid = idle[0][1]
                log.info("session %s reclaimed for a new one from %s (fair share: its address has %d of %d; idle "
                         "for %.0f s)", sid, fair_to or "?", n, cap, now - idle[0][0])
                self._drop(sid)
                return True
        return False

    def _drop(self, sid: str) -> None:
        ses = self.sessions.pop(sid, None)
        if ses is not None:
            self.dropped += 1
            for v in list(ses.viewers):  # taken back while a tab still shows it
                self.views.pop(v.client.client_id, None)
                ses.detach(v)
                v.closed = True  # no frame more; the frame loop tells the tab between two passes (_finish_drops)
                self._retiring.append(v)
            self._wake.set()
        self._design_pending.pop(sid, None)  # a design still waiting for it is of no use

    def _finish_drops(self) -> None:
        """Tell the tabs of the sessions just dropped (the frame loop's thread, between two passes, without
        the lock): a tab that reads says so and offers a reload; the connection to one that reads nothing is
        closed (it would read nothing of a notice)."""
        with self._lock:
            views, self._retiring = self._retiring, []
        for v in views:
            if v.unread is not None:
                viser_compat.close_client(self.server, v.client)
            else:
                v.retire(t("reclaimed", v.lang))

    #: [s] least time between two full collections made for dropped sessions
    FULL_COLLECT_PERIOD = 30.0

    def _collect_dropped(self, now: float) -> None:
        """A full collection once sessions were dropped (at most every FULL_COLLECT_PERIOD seconds).

        A session, its views, viser's client, GUI handles and their callbacks are one web of reference
        cycles: only the cyclic collector frees them, and with the young-generation threshold raised and
        the start-up heap frozen (app/heap.py) a full collection almost never comes by itself. Every
        closed session stayed, ~8.7 MB each: a lab worker grew 260-290 MB per round of 30 sessions, and
        its viser connections' tasks with it (measured: benchmarks/soak_live.py --rounds). The
        start-up heap is frozen, so the pause is the live sessions' share (in /healthz, gc_pauses).
        """
        if self.dropped == self._collected_at_drops:
            return
        with self._lock:
            quiet = not self.sessions  # nothing live: the collection walks almost nothing (the end of a class)
        if not quiet and now - self._last_full_collect < self.FULL_COLLECT_PERIOD:
            return
        self._collected_at_drops = self.dropped
        self._last_full_collect = now
        gc.collect()

    def _expire(self, now: float) -> None:
        """Drop the sessions without a browser for ``session_ttl`` s (called with the lock held).

        This dict holds the only lasting reference to a session (views leave ``self.views`` and the
        session's viewers on disconnect; a queued design names its session by id), so a dropped
        session's record and simulation are freed (tests/test_app_session_lifecycle.py).
        """
        ttl, unused = self.settings.session_ttl, self.settings.unused_session_ttl
        for sid, ses in list(self.sessions.items()):
            since = self._unwatched_since(ses)  # no browser, or none of its viewers reads (then it is dropped too)
            if since is not None and now - since > (ttl if ses.used else min(ttl, unused)):
                self._drop(sid)

    def _pause_idle(self) -> None:
        """Pause the sessions whose tab is open but whose student gave no input for ``idle_pause`` s.

        A forgotten tab would otherwise be stepped for hours; any input (or Run) resumes it.
        """
        after = self.settings.idle_pause
        if after <= 0:
            return
        with self._lock:
            watched = [s for s in self.sessions.values() if s.viewers and s.running]
        for ses in watched:
            if ses.pause_if_idle(after):
                log.info("session %s paused: no input for %g s", ses.sid, after)

    def switch_preset(self, ses: LabSession, preset: str) -> None:
        if preset == ses.preset:
            return
        ses.switch_preset(preset)
        self.rebuild_views(ses)
        self.design_soon(ses, delay=0.0)

    def rebuild_views(self, ses: LabSession) -> None:
        """Every view of ``ses`` built again (each on the session's writer)."""
        for v in list(ses.viewers):
            v.rebuild()

    # -- viser clients --------------------------------------------------------------------------
    def _on_connect(self, client: viser.ClientHandle) -> None:
        if not viser_compat.make_message_event_thread_safe(client):  # before this client's first frame
            self.unsafe_events += 1
            log.warning("viser client %s keeps viser's own message event (its internals differ): its frames may "
                        "stop for good under load (see /healthz)", client.client_id)
        path = viser_compat.request_path(self.server, client)
        parsed = parse_lab_path(path)
        if parsed is None:
            # not through our relay (or an unknown path): a fresh session of the default preset
            parsed = (self.settings.default_preset, new_session_id(), "pt")
        preset, sid, lang = parsed
        with self._lock:
            meta = self._prepared.pop(sid, None)
            known = sid in self.sessions
        if meta is None and not known:
            # not through our relay (which prepares every session it lets through): no session
            client.gui.configure_theme(show_share_button=False, show_logo=False)
            client.gui.add_markdown(t("not_issued", lang))
            return
        meta = meta or {}
        try:
            ses = self.get_or_create(sid, preset, meta.get("lang", lang), overrides=meta.get("overrides"),
                                     client=meta.get("client", ""), addr=meta.get("addr", ""))
        except Exception as exc:
            log.exception("session %s (%s) could not start", sid, preset)
            client.gui.configure_theme(show_share_button=False, show_logo=False)
            client.gui.add_markdown(f"**Maglev Lab**: `{preset}`: {exc}")
            return
        if isinstance(ses, str):
            client.gui.configure_theme(show_share_button=False, show_logo=False)
            n = {"full": self.capacity, "browser": self.settings.sessions_per_browser,
                 "address": self.settings.sessions_per_address}[ses]
            client.gui.add_markdown(t(ses if ses == "full" else f"full_{ses}", lang, n=n))
            return
        if meta.get("restarted") and not known:  # its worker died: this is a new session, and it says so
            ses.restarted = time.monotonic()
        viser_compat.limit_send_buffer(self.server, client, VISER_SEND_BUFFER)
        view = LabView(client, ses, self)
        with self._lock:
            if self._left_early.pop(client.client_id, None) is not None:
                # its browser left while the session was being made: a view registered now would never be
                # removed, keep its session alive and queue every frame into a closed connection's buffer,
                # which viser keeps (~230 MB a worker per round of 50-60 sessions)
                return
            self.views[client.client_id] = view
            ses.attach(view)  # the frame loop draws it once built (LabView.built)

        def open_view() -> None:  # on the session's writer: the first frame follows the build in its pass
            if view.closed:
                return
            try:
                view.build()
            except Exception:
                log.exception("view of session %s", sid)
        ses.post(open_view)

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            view = self.views.pop(client.client_id, None)
            if view is None:
                # gone before its connect callback registered a view (both run in viser's thread pool; with 30
                # students arriving at once a connect takes seconds): that callback must not register one
                self._left_early[client.client_id] = time.monotonic()
                while len(self._left_early) > 1000:  # bounded: the oldest go
                    self._left_early.pop(next(iter(self._left_early)))
                return
            view.closed = True
            view.session.detach(view)

    # -- design (off the frame loop, debounced) --------------------------------------------------
    def _new_design_process(self) -> ProcessPoolExecutor:
        from app.live.lifeline import sigint_blocked

        proc = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=design_process_init, initargs=(os.getpid(), self.settings.design_niceness))
        with sigint_blocked():  # the first submit starts the process: deaf to a Ctrl-C from its birth
            proc.submit(design_of_dict, maglev.load_config(self.settings.default_preset)
                        .model_dump(mode="json"))  # warm: imports and compiles now
        return proc

    def designer(self, cfg) -> dict:
        proc = self._design_proc
        if proc is not None:
            try:
                return proc.submit(design_of_dict, cfg.model_dump(mode="json")).result(timeout=60)
            except BrokenProcessPool:  # the design process died (killed, out of memory): replaced off this design
                self._replace_design_process(proc)
        from app.live.session import run_design

        # no design process (none configured, or its replacement still starting): this design here, at once
        return run_design(cfg)

    @staticmethod
    def _design_dead(proc: ProcessPoolExecutor | None) -> bool:
        """The design executor's process died (its executor marks itself broken when it sees that)."""
        if proc is None:
            return False
        procs = getattr(proc, "_processes", None) or {}
        return bool(getattr(proc, "_broken", False)) or any(not p.is_alive() for p in list(procs.values()))

    def _replace_design_process(self, proc: ProcessPoolExecutor) -> None:
        """The design process ``proc`` died: note the loss (/healthz) and start a new one in a thread; designs
        are made in this process until it is up (a start is seconds of imports and a warm-up design)."""
        with self._lock:
            if self._design_proc is not proc:
                return  # replaced already
            self._design_proc = None
            self.design_losses.append(time.monotonic())
        log.warning("live lab: the design process died; a new one is started")
        proc.shutdown(wait=False, cancel_futures=True)

        def start() -> None:
            new = self._new_design_process()
            try:
                new.submit(int, 0).result(timeout=180)  # after the warm-up the new process runs first
            except Exception:
                log.exception("live lab: the new design process did not start; designs stay in this process")
                new.shutdown(wait=False, cancel_futures=True)
                return
            with self._lock:
                if not self._stop.is_set():
                    self._design_proc, new = new, None
            if new is not None:  # stopped meanwhile
                new.shutdown(wait=False, cancel_futures=True)
        threading.Thread(target=start, name="maglev-design-restart", daemon=True).start()

    def design_soon(self, ses: LabSession, delay: float = 0.2) -> None:
        """A design of ``ses`` after ``delay`` s without another request, and at most ``design_max_wait`` s
        after the first one: a slider moved 10 times a second is designed about once a second.

        Measured without the scheduler: the one design thread slept in one session's job while that
        session's slider kept pushing its due time forward; the other sessions of its worker got no design
        for 20 s (0.25 s without the slider). Now the waiting is the scheduler's (its own thread, which
        only waits), and the design thread computes the due designs in the order they fell due."""
        now = time.monotonic()
        with self._design_cv:
            p = self._design_pending.get(ses.sid)
            if p is None:
                self._design_pending[ses.sid] = [now + delay, now]
            else:
                p[0] = now + delay
            self._design_cv.notify()

    def _design_scheduler(self) -> None:
        max_wait = self.settings.design_max_wait
        while not self._stop.is_set():
            proc = self._design_proc  # a design process that died while nobody asked for a design: seen within 1 s
            if self._design_dead(proc):
                self._replace_design_process(proc)
            with self._design_cv:
                now = time.monotonic()
                due, nxt = [], None
                for sid, (at, first) in self._design_pending.items():
                    when = min(at, first + max_wait)
                    if when <= now:
                        due.append((first, sid))
                    elif nxt is None or when < nxt:
                        nxt = when
                for _first, sid in sorted(due):
                    del self._design_pending[sid]
                    if sid not in self._design_queued and self._design_pool is not None:
                        self._design_queued.add(sid)
                        # by id: a job queued behind slow designs must not keep an expired session alive
                        self._design_pool.submit(self._design_job, sid)
                if not due:
                    self._design_cv.wait(timeout=1.0 if nxt is None else min(1.0, max(0.0, nxt - now)))

    def _design_job(self, sid: str) -> None:
        with self._lock:
            self._design_queued.discard(sid)
            ses = self.sessions.get(sid)
        if ses is None:  # expired while it waited
            return
        ses.redesign(self.designer)  # its views show the report at their next frame (posted to the writer)

    # -- frames ---------------------------------------------------------------------------------
    def measure_period(self, base: float) -> float:
        """Seconds between two refreshes of one Medições panel: ``base``, or longer when the panels of
        every viewed session together would use more than ``measure_cpu_budget`` (a refresh over a
        10 s window costs 15-25 ms: 30 sessions every 2 s took 0.3 of a core; benchmarks/bench_live.py)."""
        with self._lock:
            viewed = sum(1 for s in self.sessions.values() if s.viewers)
        return max(base, viewed * self.measure_cost / self.settings.measure_cpu_budget)

    def note_measure_cost(self, seconds: float) -> None:
        with self._stats_lock:  # from the step threads, several at once
            self.measure_cost = seconds if self.measure_cost == 0.0 else 0.8 * self.measure_cost + 0.2 * seconds

    def _tick_session(self, ses: LabSession, now: float, batch: viser_compat.FrameBatch, active: bool,
                      cpu: list[float]) -> None:
        """One pass of one session on its writer (this step thread): its messages, then (``active``: one of
        its viewers reads it) a step and a frame for each view. ``cpu`` sums [stepping, building frames]."""
        ses.begin_pass()
        try:
            c0 = time.thread_time()
            ses.drain()
            if not active:
                return
            ses.tick(now)
            c1 = time.thread_time()
            for v in list(ses.viewers):
                v.push_frame(now, batch)
            cpu[0] += c1 - c0
            cpu[1] += time.thread_time() - c1
        except Exception:
            log.exception("frame of session %s", ses.sid)
        finally:
            ses.end_pass()

    def _tick_group(self, group: list[tuple[LabSession, bool]], now: float) -> list[float]:
        """Run a share of the sessions; their frames go to viser together at the end. Returns the CPU
        seconds [stepping, building frames] it spent."""
        batch = viser_compat.FrameBatch()
        cpu = [0.0, 0.0]
        try:
            for ses, active in group:
                self._tick_session(ses, now, batch, active, cpu)
        finally:
            batch.release()
        return cpu

    def _run_pass(self, todo: list[tuple[LabSession, bool]], now: float) -> None:
        """The sessions of ``todo`` on the step threads, each wholly on one of them (its writer for the pass)."""
        k = self.settings.step_workers
        futs = [self._pool.submit(self._tick_group, todo[i::k], now) for i in range(min(k, len(todo)))]
        wait(futs)
        step = push = 0.0
        for f in futs:
            if f.exception() is None:
                step, push = step + f.result()[0], push + f.result()[1]
        with self._stats_lock:
            self.cpu["step"] += step
            self.cpu["push"] += push

    def _frame_loop(self) -> None:
        period = 1.0 / self.settings.frame_rate
        next_t = time.monotonic()
        last_gc = next_t
        while not self._stop.is_set():
            now = time.monotonic()
            self._wake.clear()
            if self._retiring:
                self._finish_drops()
            with self._lock:
                sessions = list(self.sessions.values())
            if now < next_t:  # woken early by a message: only the sessions that have one (a student's change)
                todo = [(s, any(v.unread is None for v in list(s.viewers))) for s in sessions if s.inbox]
                del sessions
                if todo:
                    self._run_pass(todo, now)
                del todo
                self._wake.wait(max(0.0, next_t - time.monotonic()))
                continue
            # a session is stepped while one of its viewers reads it (LabView.check_reading: every viewer is
            # asked, each pass; a viewer that reads nothing is paused, and resumes when its socket drains);
            # one nobody reads runs its messages all the same (an RPC's reveal, a touch)
            # (comprehensions, not a for loop: a loop variable would keep the last session alive while the loop
            # waits, after the session was dropped: tests/test_app_session_lifecycle.py)
            reading = [bool(s.viewers) and bool([v for v in list(s.viewers) if v.check_reading(now)]) for s in sessions]
            todo = [(s, r) for s, r in zip(sessions, reading) if r or s.inbox]
            del sessions, reading
            if todo:
                self._run_pass(todo, now)
                drawn = sum(1 for _s, reading in todo if reading)
                if drawn:
                    self.frame_times = (self.frame_times + [time.monotonic() - now])[-200:]
                    self.frames += drawn
            del todo  # before the housekeeping below drops and collects sessions
            if now - last_gc > 5.0:
                last_gc = now
                with self._lock:
                    self._expire(now)
                self._finish_drops()
                self._pause_idle()
                self._collect_dropped(now)
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:  # fell behind: do not try to catch up with a burst
                next_t = time.monotonic()
                delay = 0.0
            if delay > 0:
                self._wake.wait(delay)
