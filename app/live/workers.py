"""Sessions spread over worker processes: one GIL per core instead of one for the whole class.

Measured on 2 cores (benchmarks/bench_live.py): one process stepping and drawing 60 sessions spends
its time waiting for its own GIL (about one core busy, frames late), not computing. With
``lab_workers = N`` the service starts N worker processes; each runs its own viser server on a
loopback port and a :class:`~app.live.manager.LabManager` for its share of the sessions. The public
process keeps the one port: pages, REST API and the relay, which sends each session's websocket to
the worker that holds it (sticky by session id, so a reload finds its session).

The control channel to a worker is a pipe: state, export and measurements of a session, and frame
statistics. Several requests are in flight at once (each answer carries its request's number): an
export answered from a worker's thread never holds back another student's start.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any
from urllib.parse import quote

from app.live.lifeline import sigint_blocked

log = logging.getLogger("maglev.workers")


def _worker_main(settings_data: dict, conn, parent_pid: int) -> None:
    """Entry point of one worker process."""
    from app.heap import tune_malloc
    from app.live.lifeline import exit_with_parent

    tune_malloc()  # before the sessions' buffers: their memory goes back to the system when they expire
    exit_with_parent(parent_pid)
    from app.live.manager import LabManager
    from app.settings import Settings

    settings = Settings(**settings_data)
    # its settings' max_sessions is this worker's share; the refusal names the service's (LabRouter)
    labs = LabManager(settings, capacity=settings_data.get("service_max_sessions"))
    labs.start()
    from app.heap import freeze_startup_heap

    freeze_startup_heap()  # short collector pauses for this worker's sessions (app/heap.py)
    conn.send({"ok": True, "viser_port": labs.viser_port})
    send_lock = threading.Lock()  # answers go back from this thread and from the slow requests' threads

    def answer(req: dict) -> None:
        op = req.get("op")
        try:
            out = _serve(labs, op, req)
            msg = {"ok": True, "result": out, "seq": req.get("seq")}
        except Exception as exc:  # answer, never die on one bad request
            msg = {"ok": False, "error": f"{type(exc).__name__}: {exc}", "seq": req.get("seq")}
        with send_lock:
            try:
                conn.send(msg)
            except (OSError, ValueError):  # the service end closed: it is stopping
                pass

    # an export or a measurement reads seconds of record (tens to hundreds of ms): answered from threads
    # of their own, so a new student's "prepare" (the relay waits for it) never queues behind them
    slow = ThreadPoolExecutor(max_workers=2, thread_name_prefix="maglev-rpc")
    try:
        while True:
            try:
                req = conn.recv()
            except (EOFError, OSError):
                break
            if req.get("op") == "stop":
                break
            if req.get("op") in SLOW_OPS:
                slow.submit(answer, req)
            else:
                answer(req)
    finally:
        slow.shutdown(wait=False, cancel_futures=True)
        labs.stop()


#: the requests a worker answers from other threads than its pipe's reader (see _worker_main)
SLOW_OPS = frozenset({"export", "measure"})


def _serve(labs, op: str | None, req: dict) -> Any:
    """One request of the service to a worker's LabManager: its answer."""
    if op == "state":
        return labs.session_state(req["sid"])
    if op == "prepare":
        return labs.prepare(req["sid"], req["preset"], req["lang"], req.get("overrides"),
                            req.get("client", ""), req.get("addr", ""), restarted=req.get("restarted", False))
    if op == "sids":
        return list(labs.sessions)
    if op == "export":
        return labs.session_export(req["sid"], req["fmt"], req.get("seconds"))
    if op == "measure":
        return labs.session_measure(req["sid"], req["what"], req.get("window"), req.get("f_min", 0.0),
                                    req.get("wanted"))
    if op == "reveal":
        return labs.session_reveal(req["sid"])
    if op == "stats":
        return labs.stats()
    return None


class LabRestarting(RuntimeError):
    """Every lab worker is starting again: the websocket is closed with 1013 (try again later)."""


class _Worker:
    def __init__(self, index: int, settings_data: dict, ctx):
        self.index = index
        self.conn, child = ctx.Pipe()
        # not a daemon: it has a child of its own (its design process); it ends when this pipe closes
        self.proc = ctx.Process(target=_worker_main, args=(settings_data, child, os.getpid()),
                                name=f"maglev-lab-{index}")
        self.lock = threading.Lock()  # one sender at a time
        self.viser_port: int | None = None
        self.assigned = 0
        self._seq = 0  # number of the last request sent (under ``lock``)
        # requests in flight by number: a reader thread hands each answer to its caller, so a slow request
        # (an export) does not hold the pipe while another caller's "prepare" or "stats" waits
        self._waiting: dict[int, Future] = {}
        self._ended: str | None = None  # why the pipe ended (then every call fails at once)

    def start(self) -> None:
        with sigint_blocked():
            self.proc.start()

    def wait_ready(self, timeout: float) -> None:
        if not self.conn.poll(timeout):
            raise RuntimeError(f"lab worker {self.index} did not start within {timeout:g} s")
        hello = self.conn.recv()
        self.viser_port = hello["viser_port"]
        threading.Thread(target=self._read_answers, name=f"maglev-lab-{self.index}-answers", daemon=True).start()

    def _read_answers(self) -> None:
        """Each answer to the caller waiting for its number; a late answer (its caller gave up) is dropped."""
        while True:
            try:
                ans = self.conn.recv()
            except (EOFError, OSError, ValueError) as exc:  # the worker ended (or this end was closed)
                with self.lock:
                    self._ended = f"lab worker {self.index} ended ({type(exc).__name__})"
                    waiting, self._waiting = self._waiting, {}
                for fut in waiting.values():
                    fut.set_exception(EOFError(self._ended))
                return
            with self.lock:
                fut = self._waiting.pop(ans.get("seq"), None)
            if fut is not None:
                fut.set_result(ans)

    def request_stop(self) -> None:
        """Tell the worker to stop (it answers nothing: it stops its sessions and exits)."""
        try:
            if self.proc.pid is None:  # never started
                return
        except ValueError:  # its process object closed: it has ended
            return
        with self.lock:
            try:
                self.conn.send({"op": "stop"})
            except (OSError, ValueError):  # already gone, or this end closed
                pass

    def close(self) -> None:
        with self.lock:
            self.conn.close()
        try:
            if self.proc.pid is not None and not self.proc.is_alive():
                self.proc.close()
        except ValueError:  # closed already (a stop and a respawn both closing it)
            pass

    def call(self, op: str, timeout: float = 10.0, **kw) -> Any:
        """One request and its answer. Each request carries a number its answer repeats: the late answer
        to a request that timed out (a busy worker still sends it) is dropped, never taken for another
        request's (which shifted every later answer by one: a session's state read as frame statistics).
        Requests of several callers are in flight at once; EOFError once the worker has ended."""
        fut: Future = Future()
        with self.lock:
            if self._ended is not None:
                raise EOFError(self._ended)
            self._seq += 1
            seq = self._seq
            self._waiting[seq] = fut
            try:
                self.conn.send({"op": op, "seq": seq, **kw})
            except BaseException:
                self._waiting.pop(seq, None)
                raise
        try:
            ans = fut.result(timeout)
        except TimeoutError:
            with self.lock:
                self._waiting.pop(seq, None)
            raise TimeoutError(f"lab worker {self.index}: no answer to {op}") from None
        if not ans.get("ok"):
            raise RuntimeError(ans.get("error"))
        return ans.get("result")


class LabRouter:
    """The public process's view of the worker processes (same interface as LabManager)."""

    def __init__(self, settings, n_workers: int):
        self.settings = settings
        self.n = n_workers
        per = max(1, math.ceil(settings.max_sessions / n_workers))
        data = settings.model_dump(mode="json")
        # a worker refuses past its share, and says the service's capacity ("cheio (60 sessões)", not the 30 of
        # its share); Settings ignores the extra key, LabManager takes it as ``capacity``
        data.update(max_sessions=per, lab_workers=0, service_max_sessions=settings.max_sessions)
        # the secrets stay in the public process (the relay checks the signed ids; a worker needs neither): their
        # JSON dump is the mask '**********', which a worker's Settings would take for a 10-character token
        data.update(instructor_token=None, secret=None)
        self._data = data
        self._ctx = multiprocessing.get_context("spawn")
        self.workers = [_Worker(i, data, self._ctx) for i in range(n_workers)]
        # a worker that dies is replaced (_supervise): while it starts again it is "down" and new sessions go
        # to the others; its sessions are lost, and their students get a new one with a notice (restarted)
        self.down: dict[int, float] = {}  # worker index -> monotonic time it was found dead
        self.respawned: list[tuple[float, int, int]] = []  # (time, worker, sessions lost) of each replacement
        self.restarts = 0  # workers replaced since start (/metrics: maglev_lab_worker_restarts_total)
        self._restarted: dict[str, float] = {}  # sid -> time its worker died (its next session says so)
        self._stopping = threading.Event()
        self._supervisor: threading.Thread | None = None
        self.assign: dict[str, int] = {}
        self._client_worker: dict[str, int] = {}  # a browser's sessions go to one worker (its cap is there)
        self._assigned_at: dict[str, float] = {}
        self._lock = threading.Lock()
        self.viser_port: int | None = None

    def start(self) -> None:
        for w in self.workers:
            w.start()
        for w in self.workers:
            w.wait_ready(timeout=180)
        self.viser_port = self.workers[0].viser_port
        log.info("live lab: %d worker processes (viser ports %s)", self.n, [w.viser_port for w in self.workers])
        self._stopping.clear()
        self._supervisor = threading.Thread(target=self._supervise, name="maglev-lab-supervisor", daemon=True)
        self._supervisor.start()

    #: seconds between two looks at the workers' processes
    SUPERVISE_PERIOD = 0.5

    def _supervise(self) -> None:
        while not self._stopping.wait(self.SUPERVISE_PERIOD):
            for k, w in enumerate(list(self.workers)):
                if w.proc.pid is not None and not w.proc.is_alive() and not self._stopping.is_set():
                    try:
                        self._respawn(k)
                    except Exception:  # try again at the next look
                        log.exception("lab worker %d could not be started again", k)

    def _respawn(self, k: int) -> None:
        """Worker ``k`` died (kill -9, out of memory): forget its sessions, start a new one in its place."""
        old = self.workers[k]
        now = time.monotonic()
        with self._lock:
            lost = [sid for sid, i in self.assign.items() if i == k]
            for sid in lost:
                del self.assign[sid]
                self._assigned_at.pop(sid, None)
                self._restarted[sid] = now
            while len(self._restarted) > 4 * self.settings.max_sessions:  # bounded: the oldest go
                self._restarted.pop(next(iter(self._restarted)))
            for c, i in list(self._client_worker.items()):
                if i == k:
                    del self._client_worker[c]
            self.down.setdefault(k, now)
        log.warning("lab worker %d (pid %s) died with exit code %s: %d sessions lost; starting a new one",
                    k, old.proc.pid, old.proc.exitcode, len(lost))
        new = _Worker(k, self._data, self._ctx)
        new.start()
        new.wait_ready(timeout=180)
        with self._lock:
            self.workers[k] = new
            self.down.pop(k, None)
            self.respawned = (self.respawned + [(time.monotonic(), k, len(lost))])[-20:]
            self.restarts += 1
        # the dead one's process object is closed only once it is out of the list: stop() (or a reader) that
        # ran meanwhile found it closed ("process object is closed" ended a stop during a respawn)
        try:
            old.close()
        except Exception:  # noqa: BLE001 - its pipe is gone already
            pass
        log.info("lab worker %d started again (viser port %s)", k, new.viser_port)
        if self._stopping.is_set():  # the service stopped while this one started: it ends with the others
            new.request_stop()
            new.proc.join(timeout=8)
            new.close()

    def stop(self, timeout: float = 8.0) -> None:
        """Ask every worker to stop at once, give them ``timeout`` s together to end in order (a worker ended
        by force leaves its design executor's semaphores to the resource tracker's warning), then close."""
        self._stopping.set()
        if self._supervisor is not None:
            self._supervisor.join(timeout=2)
        workers = list(self.workers)
        for w in workers:
            w.request_stop()
        deadline = time.monotonic() + timeout
        for w in workers:
            try:
                w.proc.join(timeout=max(0.1, deadline - time.monotonic()))
                if w.proc.is_alive():
                    log.warning("lab worker %d did not stop within %g s: terminated", w.index, timeout)
                    w.proc.terminate()
                    w.proc.join(timeout=5)
            except ValueError:  # a dead one closed by a respawn that ended meanwhile
                pass
            w.close()

    def _worker_of(self, sid: str, create: bool, client: str = "") -> _Worker | None:
        with self._lock:
            k = self.assign.get(sid)
            if k is None:
                if not create:
                    return None
                k = self._client_worker.get(client) if client else None
                if k is None or k in self.down:
                    up = [i for i in range(self.n) if i not in self.down]
                    if not up:
                        raise LabRestarting()
                    k = min(up, key=lambda i: self.workers[i].assigned)
                if client:
                    self._client_worker[client] = k
                    if len(self._client_worker) > 20 * self.settings.max_sessions:  # bounded: the oldest go
                        self._client_worker.pop(next(iter(self._client_worker)))
                self.assign[sid] = k
                self._assigned_at[sid] = time.monotonic()
                self.workers[k].assigned += 1
            return self.workers[k]

    def prune(self, min_age: float = 120.0) -> int:
        """Forget the sessions the workers no longer hold (expired); returns how many.

        An assignment younger than ``min_age`` seconds is kept: its websocket may still be on its way
        to the worker. Without this the map grew by one entry per session ever opened, and a worker's
        count (which new sessions are balanced on) never went down.
        """
        held: dict[int, set[str]] = {}
        for w in self.workers:
            try:
                held[w.index] = set(w.call("sids", timeout=5))
            except Exception:  # a busy or ended worker: ask again next time
                return 0
        now, gone = time.monotonic(), 0
        with self._lock:
            for sid, k in list(self.assign.items()):
                if sid not in held[k] and now - self._assigned_at.get(sid, 0.0) >= min_age:
                    del self.assign[sid]
                    self._assigned_at.pop(sid, None)
                    self.workers[k].assigned -= 1
                    gone += 1
        return gone

    def prepare(self, sid: str, preset: str, lang: str, overrides: dict | None = None, client: str = "",
                addr: str = "") -> None:
        """Tell the session's worker, over its pipe, what the relay checked (see LabManager.prepare)."""
        if len(self.assign) > 2 * self.settings.max_sessions:  # bounded: forget expired sessions
            self.prune()
        w = self._worker_of(sid, create=True, client=client)
        with self._lock:
            restarted = self._restarted.pop(sid, None) is not None
        w.call("prepare", sid=sid, preset=preset, lang=lang, overrides=overrides or {}, client=client, addr=addr,
               restarted=restarted)

    def upstream_url(self, preset: str, sid: str, lang: str) -> str:
        w = self._worker_of(sid, create=True)
        return f"ws://127.0.0.1:{w.viser_port}/maglev/{quote(preset)}/{quote(sid)}?lang={quote(lang)}"

    def session_state(self, sid: str) -> dict | None:
        w = self._worker_of(sid, create=False)
        return w.call("state", sid=sid) if w else None

    def session_export(self, sid: str, fmt: str, seconds: float | None):
        w = self._worker_of(sid, create=False)
        return w.call("export", sid=sid, fmt=fmt, seconds=seconds) if w else None

    def session_measure(self, sid: str, what: str, window, f_min: float = 0.0, wanted: dict | None = None):
        w = self._worker_of(sid, create=False)
        return w.call("measure", sid=sid, what=what, window=window, f_min=f_min, wanted=wanted) if w else None

    def session_reveal(self, sid: str) -> bool:
        w = self._worker_of(sid, create=False)
        return bool(w.call("reveal", sid=sid)) if w else False

    def stats(self) -> dict:
        live, ft, cpu, pauses, missing, problems, frames, rss, dl = 0, [], {}, [], [], [], 0, {}, 0
        for w in list(self.workers):
            if w.index in self.down:
                continue
            try:
                st = w.call("stats", timeout=2)
            except Exception:
                continue
            live += st["live_sessions"]
            ft += st["frame_times"]
            frames += st.get("frames", 0)
            rss[w.index] = st.get("rss_bytes", 0)
            dl += st.get("design_losses", 0)
            for k, v in st.get("cpu", {}).items():
                cpu[k] = cpu.get(k, 0.0) + v
            pauses += st.get("gc_pauses", [])
            missing += [f"worker {w.index}: {m}" for m in st.get("viser_missing", [])]
            problems += [f"lab worker {w.index}: {p}" for p in st.get("problems", [])]
        now = time.monotonic()
        with self._lock:
            problems += [f"lab worker {k} died {now - t:.0f} s ago: starting again (new sessions go to the others)"
                         for k, t in sorted(self.down.items())]
            problems += [f"lab worker {k} died and was started again {now - t:.0f} s ago ({n} sessions lost)"
                         for t, k, n in self.respawned if now - t < 60]
        return {"live_sessions": live, "frame_times": ft, "cpu": cpu, "gc_pauses": pauses, "viser_missing": missing,
                "problems": problems, "frames": frames, "rss_by_worker": rss, "design_losses": dl,
                "worker_restarts": self.restarts, "workers_down": len(self.down)}

    def live_count(self) -> int:
        return self.stats()["live_sessions"]
