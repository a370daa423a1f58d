"""One student's lab: a running Simulation, its record, and what the student chose (kept for a reload).

A session lives on the server keyed by its id (in the lab URL), not by viser's client: a reload or
reconnect is a new viser client that finds the same session and rebuilds the view from it.
One writer: a session's state (and its views' viser handles) is changed only by the thread that runs
it in the frame loop (:class:`app.live.manager.LabManager`). Another thread (a viser callback, the
design thread, a request over the worker's pipe) hands it the change as a message (:meth:`LabSession.post`,
or :meth:`LabSession.call` to wait for its result), run at the start of the session's next pass. What
is slow and pure is built where the request came from: a change of settings (a control law's compile,
a model) is prepared on the caller's thread and only put in place by the writer (:meth:`LabSession.apply`).
Readers on other threads (an export, a measurement, the state) take :attr:`LabSession.lock`, which the
writer holds while it steps or changes the record. A session no frame loop runs (a test's, a warm-up's)
has no writer: its messages run at once on the caller's thread.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
import time
from collections import deque
from concurrent.futures import Future
from typing import Any, Callable

import numpy as np

from app.exporting import jsonable, signals_csv, signals_json
from app.live.history import History
from app.live import i18n
import maglev
from maglev.config import ConfigError, load_config
from maglev.memo import Memo

log = logging.getLogger("maglev.session")

TIME_SCALES = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
STATUSES = ("tracking", "open_loop", "off_reference", "saturated", "on_coil", "fell", "diverged", "law_stopped")
#: least wall time between two new control laws of one session: compiling one takes ~0.1-0.3 s of the
#: lab worker's CPU (numba, under the GIL) that the other students' frames wait for
LAW_GAP = 2.0
STATUS_SECONDS = 0.005  #: a shorter chunk (one Passo) is judged on the record's last 5 ms, not on its few rows
OPEN_KEY = "__open__"  #: in a new session's overrides: the dotted keys a worksheet step leaves open
CONCEAL_KEY = "__conceal__"  #: in a new session's overrides: True hides the design panel's values (a step asks for them); a list of presets: a free lab's (open worksheets do)
PAUSED_KEY = "__paused__"  #: in a new session's overrides: True opens it paused at t = 0 (the step asks a prediction first)


_DESIGNS: Memo = Memo(128)  # the design process's last reports, by configuration


def design_of_dict(cfg_data: dict) -> dict:
    """Design report of a configuration given as its JSON dump (runs in the design process).

    A report depends on the configuration alone, so the last 128 are kept by their configuration's
    JSON: a slider moved back, a reset, a class on the same preset cost nothing.
    """
    from maglev.config import build_config

    key = json.dumps(cfg_data, sort_keys=True, separators=(",", ":"))
    return _DESIGNS.get(key, lambda: run_design(build_config(cfg_data)))


def design_process_init(parent_pid: int, niceness: int) -> None:
    """Start of the design process: end with the service, and yield the CPU to the frame loops.

    A design is tens of ms (an LMI design hundreds); many students dragging sliders would otherwise
    take the cores the live frames need. At a lower priority designs use what is left over and
    arrive later under load, while frames stay on time.
    """
    from app.live.lifeline import exit_with_parent

    exit_with_parent(parent_pid)
    if niceness:
        try:
            os.nice(niceness)
        except OSError:  # not permitted: run at the normal priority
            pass


def run_design(cfg) -> dict:
    """The design report of ``cfg`` as JSON (:func:`maglev.design_report`)."""
    return jsonable(maglev.design_report(cfg).to_json())


class LabSession:
    def __init__(self, sid: str, preset: str, settings, lang: str = "pt", overrides: dict | None = None,
                 client: str = "", addr: str = ""):
        self.sid = sid
        self.settings = settings
        self.lang = lang
        self.lock = threading.RLock()  # held by the writer while it steps or changes the record; readers take it
        # one change at a time, prepared outside the writer: a control law compiles for up to seconds (in
        # maglev.lawbuild's compiler process), and every lab of the worker waits for a writer that compiles
        self._apply_lock = threading.Lock()
        self.inbox: deque[Callable[[], Any]] = deque()  # messages for the writer (post, call)
        self.wake: Callable[[], None] | None = None  # set by the frame loop that runs this session (its writer)
        self._writing: int | None = None  # the thread running this session's pass now (its writer), if any
        self.viewers: set = set()
        self.created = time.monotonic()
        self.last_seen = self.created
        self.last_input = self.created  # the student's last input in a view (for the idle pause)
        self._last_law = -math.inf  # when this session last compiled a new law (LAW_GAP)
        self.used = False  # any input ever (a session never used expires in seconds without a browser)
        self.client = client  # the browser (its signed cookie) and the address that created it
        self.addr = addr
        self.idle_paused = False  # paused by the manager: no input for settings.idle_pause s
        self.running = True
        self.ended = False  # paused at the end of the run (a step's "duration": run_length); Rodar starts at t = 0
        self.time_scale = 1.0
        self.plot_window = 2.0  # [s] of wall time on the live plots (set_plot_window)
        self.spectrum_signal = "x"
        self.export_seconds = min(5.0, settings.history_seconds)
        self.problems: list[str] = []
        self.events: list[dict] = []
        self.status = "tracking"
        self.version = 0  # bumped on every configuration change
        self.design: dict | None = None
        self.design_error: str | None = None
        self._last_tick: float | None = None
        self._cpu_per_sim_s = 0.0  # thread CPU seconds per simulated second (smoothed), for the budget
        self.speed = 1.0  # achieved fraction of the chosen time scale (1: keeping up)
        self.cpu_limited = False  # slowed down by the per-session CPU budget
        self.restarted: float | None = None  # monotonic time this session replaced one lost with its lab worker
        overrides = dict(overrides or {})
        # a worksheet step opens only some controls: the others are locked at the step's values
        open_keys = overrides.pop(OPEN_KEY, None)
        self.open_keys: frozenset[str] | None = (frozenset(str(k) for k in open_keys)
                                                  if isinstance(open_keys, list) else None)
        conceal = overrides.pop(CONCEAL_KEY, False)
        # a list: a free lab's, the presets whose open worksheets conceal design values (app/routes/live.py);
        # kept for a switch of preset in the lab, which would otherwise reach them
        self.conceal_presets = frozenset(map(str, conceal)) if isinstance(conceal, list) else None
        self.conceal_free = self.conceal_presets is not None
        self.conceal_design = conceal is True or (self.conceal_free and preset in self.conceal_presets)
        if overrides.pop(PAUSED_KEY, False) is True:  # until the student presses Rodar (a prediction first)
            self.running = False
        self._load(preset, overrides)  # e.g. a worksheet step's settings

    # -- the writer's messages --------------------------------------------------------------
    def on_writer(self) -> bool:
        """Is this thread the session's writer now (or has the session none: a bare session)?"""
        return self.wake is None or self._writing == threading.get_ident()

    def post(self, fn: Callable[[], Any], wake: bool = True) -> None:
        """Run ``fn`` on the writer at the start of the session's next pass (at once on the writer itself,
        or when the session has none). Messages run in the order they were posted; one that raises is
        logged and the next ones run. ``wake``: the pass comes now, not at the next frame (a student's
        change); a frame's acknowledgement, ten a second from every browser, waits for the frame."""
        if self.on_writer():
            fn()
            return
        self.inbox.append(fn)
        hurry = self.wake
        if wake and hurry is not None:
            hurry()

    def call(self, fn: Callable[[], Any], timeout: float = 10.0) -> Any:
        """:meth:`post` ``fn`` and wait for its result (or its exception) from another thread."""
        if self.on_writer():
            return fn()
        fut: Future = Future()

        def run() -> None:
            try:
                fut.set_result(fn())
            except BaseException as exc:  # the caller gets it
                fut.set_exception(exc)
        self.post(run)
        return fut.result(timeout)

    def drain(self) -> None:
        """Run the messages waiting for the writer (the frame loop, before it steps the session)."""
        while self.inbox:
            fn = self.inbox.popleft()
            try:
                fn()
            except Exception:
                log.exception("session %s: message %s", self.sid, getattr(fn, "__qualname__", fn))

    def begin_pass(self) -> None:
        """The calling thread is this session's writer until :meth:`end_pass` (the frame loop's pass)."""
        self._writing = threading.get_ident()

    def end_pass(self) -> None:
        self._writing = None

    # -- configuration ----------------------------------------------------------------------
    def _load(self, preset: str, overrides: dict[str, Any]) -> None:
        rate = self.settings.record_rate
        cfg = load_config(preset, overrides=overrides)
        rate = min(rate, 1.0 / cfg.integration.dt)
        cfg = load_config(preset, overrides={**overrides, "output.sample_rate": rate})
        self.preset = preset
        self.overrides = dict(overrides)
        self.sim = maglev.Simulation(cfg)
        self.record_rate = rate
        self.history = History(tuple(self.sim.signals), int(self.settings.history_seconds * rate) + 1)
        # the first seconds after a reset stay measurable after the ring has moved on: a worksheet's
        # window [0.6, 1.0] s is still there when the student reads it a minute later
        self.head = History(tuple(self.sim.signals), int(self.settings.measure_head_seconds * rate) + 1)
        self.measure_from = 0.0  # start of the measurements' default window: the last reset or change
        self.measure_window: tuple[float, float] | None = None  # the student's window [t0, t1] s, or None
        self.status = "tracking"
        self.problems = []
        self.version += 1
        self._cpu_per_sim_s = 0.0
        self.ended = False

    @property
    def cfg(self):
        return self.sim.cfg

    @property
    def run_length(self) -> float | None:
        """Where the live clock stops [s]: the ``duration`` a worksheet step sets ("Duração da corrida:
        0,6 s", the simulated time its questions look at), None for a free lab. A preset's own
        ``duration`` is the length of its batch runs (the CLI's, the API's): the live lab of a preset runs on.

        At that time the session pauses (``ended``); Rodar or Passo then start the run again from
        t = 0 (:meth:`set_running`, :meth:`step_once`), with whatever the student changed meanwhile."""
        d = self.overrides.get("duration")
        return float(d) if isinstance(d, (int, float)) and not isinstance(d, bool) and d > 0 else None

    def _left(self) -> float | None:
        """Simulated seconds left before ``run_length`` (0 at the end, within half a step); None: no end."""
        end = self.run_length
        if end is None:
            return None
        left = end - float(self.sim.time)
        return 0.0 if left <= 0.5 * float(self.cfg.integration.dt) else left

    def _end_if_done(self) -> None:
        if self._left() == 0.0:
            self.running = False
            self.ended = True

    def switch_preset(self, preset: str) -> None:
        if self.open_keys is not None and preset != self.preset:
            return  # a worksheet step fixes the preset
        with self.lock:
            self._load(preset, {})
            self.design = None  # the other preset's: the panel waits for this one's
            if self.conceal_free:
                self.conceal_design = preset in self.conceal_presets

    def is_open(self, key: str) -> bool:
        """May the student move this control? (All are open unless a worksheet step locked some.)"""
        return self.open_keys is None or key in self.open_keys

    def apply(self, overrides: dict[str, Any] | Callable[[], dict[str, Any]]) -> list[str]:
        """Change the running simulation; returns the problems (and changes nothing) on bad input.

        From any thread but the writer: the change is built here (:meth:`maglev.engine.base.Simulation.prepare`:
        a law's compile, a model) while the simulation runs, then put in place by the writer between two
        ticks (:meth:`call`); one change of a session at a time. ``overrides`` may be a function, called
        when this change's turn comes: a widget's latest value then wins, whatever order viser's callback
        threads take the turn in (behind a law's compile, five moves of a slider waited and the third
        was applied last: tests/test_live_concurrency.py)."""
        with self._apply_lock:
            problems = self._apply(overrides() if callable(overrides) else overrides)
        if problems:
            self.post(lambda: setattr(self, "problems", problems))
        return problems

    def _apply(self, overrides: dict[str, Any]) -> list[str]:
        locked = sorted(k for k in overrides if not self.is_open(k))
        if locked:  # named by the control's label, in the student's language (never the raw key)
            from maglev.controls import label_of

            return [f"{label_of(k, self.lang, self.cfg)}: {i18n.t('locked', self.lang)}" for k in locked]
        new_law = "law.source" in overrides and overrides["law.source"] != self.cfg.law.source \
            and str(overrides["law.source"]).strip()
        if new_law and time.monotonic() - self._last_law < LAW_GAP:
            return [i18n.t("law_wait", self.lang, s=f"{LAW_GAP:g}")]
        try:
            prepared = self.sim.prepare(overrides)
        except ConfigError as exc:  # in the student's language where the lines were written so (a law's)
            pt = exc.problems_pt
            return list(pt if (pt and self.lang == "pt") else exc.problems)
        return self.call(lambda: self._commit(prepared, overrides, new_law))

    def _commit(self, prepared, overrides: dict[str, Any], new_law) -> list[str]:
        """On the writer: the prepared change in place (or, when the configuration moved since it was
        prepared, a preset switched meanwhile, built again on the new one here)."""
        with self.lock:
            try:
                self.sim.commit(prepared)
            except ValueError:
                try:
                    self.sim.update(overrides)
                except ConfigError as exc:
                    pt = exc.problems_pt
                    return list(pt if (pt and self.lang == "pt") else exc.problems)
            return self._applied(overrides, new_law)

    def _applied(self, overrides: dict[str, Any], new_law) -> list[str]:
        self.overrides.update(overrides)
        if new_law:  # compiled (a refused text cost only its check)
            self._last_law = time.monotonic()
        self.problems = []
        self.version += 1
        if not all(k.startswith("disturbance.pulse_") for k in overrides):  # a poke is not a new setting
            self.measure_from = float(self.sim.time)
        self._cpu_per_sim_s = 0.0  # measured again for the new settings
        return []

    # attach and detach take no lock: the manager calls them holding its own, which must not wait for
    # a session's tick (the frame loop holds the session's lock for a chunk of simulation); a set's
    # add/discard and a float's assignment are each atomic, and the frame loop reads a copy of viewers
    def attach(self, view) -> None:
        """A browser's view of this session opened: its time to live counts from now."""
        self.viewers.add(view)
        self.last_seen = time.monotonic()

    def detach(self, view) -> None:
        """A view closed: the session expires a time to live from now (settings.session_ttl; less if never used)."""
        self.viewers.discard(view)
        self.last_seen = time.monotonic()

    def show_design(self) -> None:
        """The design panel's values shown again (the step's questions that asked for them are answered).
        On the writer (its views then refresh their design panels)."""
        if not self.conceal_free:  # a free lab reaches every setting: what another step conceals, too
            self.conceal_design = False

    def touch(self, used: bool = True) -> None:
        """The student did something (a control, a button, a reload): note it and undo an idle pause.
        ``used=False``: a reload, which keeps a session that never had any input an unused one.
        From any thread: the time is taken now, the rest is the writer's."""
        now = time.monotonic()

        def note() -> None:
            self.last_input = max(self.last_input, now)
            self.used = self.used or used
            if self.idle_paused:
                self.idle_paused = False
                self.running = True
        self.post(note)

    def pause_if_idle(self, after: float) -> bool:
        """Pause if running with no input for ``after`` seconds (the manager's idle check); True if paused."""
        with self.lock:
            if not self.running or time.monotonic() - self.last_input <= after:
                return False
            self.running = False
            self.idle_paused = True
            return True

    def poke(self, force: float, duration: float) -> list[str]:
        """A force pulse on the sphere from now on (positive: downwards)."""
        return self.apply({"disturbance.pulse_force": float(force),
                           "disturbance.pulse_start": float(self.sim.time),
                           "disturbance.pulse_duration": float(duration)})

    def reset(self) -> None:
        with self.lock:
            self.sim.reset()
            self.history.clear()
            self.head.clear()
            self.measure_from = 0.0
            self.status = "tracking"
            self.events = []
            self._last_tick = None
            self.ended = False

    # -- time -------------------------------------------------------------------------------
    def tick(self, now: float) -> bool:
        """Advance by the wall time since the last tick times the time scale; True if it moved.

        CPU budget: a session may use ``session_cpu_budget`` of one core. From the measured CPU per
        simulated second of its last chunks, a tick that would cost more simulates less: the session
        runs slower than the wall clock (``cpu_limited``, shown to the student with the achieved
        fraction of real time) and the other students' frames keep their CPU.
        """
        with self.lock:
            last, self._last_tick = self._last_tick, now
            if not self.running or last is None:
                return False
            left = self._left()
            if left == 0.0:  # the run's end (a step's duration): paused there, the clock stays put
                self._end_if_done()
                return False
            wall = min(max(now - last, 0.0), 0.1)  # a stall never makes a huge jump
            want = wall * self.time_scale
            if left is not None:
                want = min(want, left)  # the last chunk ends at the run's end
            budget = self.settings.session_cpu_budget * wall
            seconds = want
            if self._cpu_per_sim_s > 0.0 and self._cpu_per_sim_s * want > budget:
                seconds = budget / self._cpu_per_sim_s
            limited = seconds < want * 0.999
            # the achieved fraction of the chosen speed, smoothed so the readout does not flicker
            self.speed = 0.8 * self.speed + 0.2 * (seconds / want if want > 0 else 1.0)
            self.cpu_limited = limited or self.speed < 0.98
            c0 = time.thread_time()
            moved = self._advance(seconds)
            if seconds > 0:
                cost = (time.thread_time() - c0) / seconds
                self._cpu_per_sim_s = cost if self._cpu_per_sim_s == 0.0 else 0.7 * self._cpu_per_sim_s + 0.3 * cost
            self._end_if_done()
            return moved

    def step_once(self) -> None:
        """One controller sampling period (1/f0), while paused."""
        with self.lock:
            self.running = False
            if self.ended or self._left() == 0.0:  # at the run's end: the run again, from t = 0
                self.reset()
            left = self._left()
            period = self.cfg.sampling.T0
            self._advance(period if left is None else min(period, left))
            self._end_if_done()

    def _advance(self, seconds: float) -> bool:
        if seconds <= 0:
            return False
        chunk = self.sim.advance(seconds)
        self.history.append(chunk.rows)  # the record's columns are the simulation's signals, in order
        room = self.head.capacity - self.head.n
        if room > 0:
            self.head.append(chunk.rows[:room])
        status = chunk.status
        if seconds < STATUS_SECONDS and status not in ("diverged", "law_stopped", "on_coil", "fell"):
            rows = self.history.last(STATUS_SECONDS, rate=self.record_rate)
            status = self.sim.model.describe_status(self.sim.S, rows)
        self.status = status if status in STATUSES else "tracking"
        if chunk.events:
            self.events = (self.events + list(chunk.events))[-20:]
        return len(chunk) > 0

    # -- views of the record ----------------------------------------------------------------
    def window_seconds(self) -> float:
        """Simulated seconds on the live plots: ``plot_window`` seconds of wall time at any time scale."""
        return float(min(self.settings.history_seconds, max(0.02, self.plot_window * self.time_scale)))

    def set_running(self, running: bool) -> None:
        """Run or pause the simulation (the lab's Rodar / Pausar). Rodar at the run's end (``ended``)
        starts the run again from t = 0."""
        with self.lock:
            if running and (self.ended or self._left() == 0.0):
                self.reset()
            self.running = bool(running)

    def set_time_scale(self, scale: float) -> None:
        """Simulated seconds per wall second (one of ``TIME_SCALES``: slow motion below 1)."""
        with self.lock:
            self.time_scale = float(scale)

    def set_export_seconds(self, seconds: float) -> None:
        """How many of the last seconds an export carries."""
        with self.lock:
            self.export_seconds = float(seconds)

    def set_lang(self, lang: str) -> None:
        """The session's language, 'pt' or 'en' (its views, exports and messages)."""
        with self.lock:
            self.lang = lang

    def set_spectrum_signal(self, name: str) -> None:
        """The signal the design panel's spectrum shows."""
        with self.lock:
            self.spectrum_signal = name

    def set_plot_window(self, seconds: float) -> None:
        """The live plots' window, in seconds of wall time (2, 5 or 10 in the lab)."""
        with self.lock:
            self.plot_window = float(min(max(seconds, 0.5), self.settings.history_seconds))

    def plot_block(self, max_points: int, names: tuple[str, ...]) -> np.ndarray:
        """The live plots' window as one array: a row per point, the columns ``names`` (NaN if absent)."""
        with self.lock:
            have = tuple(n for n in names if n in self.history.col)
            block = self.history.block(self.window_seconds(), max_points, rate=self.record_rate, names=have)
        if have == names:
            return block
        out = np.full((len(block), len(names)), np.nan)
        for j, n in enumerate(names):
            if n in have:
                out[:, j] = block[:, have.index(n)]
        return out

    def record_stamp(self) -> tuple:
        """Changes whenever what the live plots show may change: new samples, a setting, the window."""
        with self.lock:
            return (self.history.appended, self.version, self.time_scale, self.plot_window)

    def readout(self) -> dict[str, float]:
        with self.lock:
            last = self.history.latest()
        return {k: v for k, v in last.items() if math.isfinite(v)}

    def spectrum(self, signal: str | None = None, seconds: float | None = None) -> dict[str, np.ndarray]:
        """Amplitude spectrum of the last ``seconds`` of ``signal`` (the core's, as the CLI's).

        Only the two columns it needs are copied out of the record.
        """
        signal = signal or self.spectrum_signal
        with self.lock:
            if signal not in self.history.col:
                return {"f": np.zeros(0), "amplitude": np.zeros(0)}
            data = self.history.block(seconds or self.settings.history_seconds, rate=self.record_rate,
                                      names=("t", signal))
        t, y = data[:, 0], data[:, 1]
        ok = np.isfinite(y)
        if not ok.all():
            t, y = t[ok], y[ok]
        if len(t) < 8:
            return {"f": np.zeros(0), "amplitude": np.zeros(0)}
        from maglev.analysis import spectrum as core_spectrum  # the core's, the same as the CLI's

        s = core_spectrum(t, y)
        return {"f": np.asarray(s["f"]), "amplitude": np.asarray(s["amplitude"])}

    # -- measurements -----------------------------------------------------------------------
    def window(self) -> tuple[float, float]:
        """The measurements' window [t0, t1] in simulated seconds: the student's, else since the last change."""
        with self.lock:
            now = float(self.sim.time)
            if self.measure_window is not None:
                t0, t1 = self.measure_window
                return float(t0), float(min(t1, now))
            if self.history.n:  # since the last change, but no earlier than the record's last seconds hold
                start = (self.history.head - self.history.n) % self.history.capacity
                oldest = float(self.history.buf[start, self.history.col["t"]])
                if self.measure_from < oldest and now > self.settings.measure_head_seconds:
                    return oldest, now
            return float(self.measure_from), now

    def set_measure_window(self, t0: float | None, t1: float | None = None, *, from_now: bool = False) -> None:
        """The student's window (None: back to "since the last change", or with ``from_now`` since
        this instant); t1 None: up to now."""
        with self.lock:
            if t0 is None:
                self.measure_window = None
                if from_now:
                    self.measure_from = float(self.sim.time)
            else:
                self.measure_window = (float(t0), float(t1) if t1 is not None else math.inf)

    def record(self, t0: float, t1: float, names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """The recorded signals over [t0, t1] (the first seconds after a reset, or the last ones).

        Raises :class:`maglev.measurements.MeasureError` when the record no longer (or not yet) holds
        the window, with the reason in words a student can act on.
        """
        from maglev.measurements import MeasureError

        with self.lock:
            now = float(self.sim.time)
            slack = 1.5 / self.record_rate  # the last sample is up to one record period before now
            for h in (self.head, self.history):
                if h.n < 2:
                    continue
                t = h.times()
                if t[0] <= t0 + slack and t1 <= t[-1] + slack:
                    i0 = int(np.searchsorted(t, t0 - 1e-12))
                    i1 = int(np.searchsorted(t, t1 + 1e-12, side="right"))
                    return h.between(i0, i1, None if names is None else ("t", *names))  # the window's rows only
            if t1 > now + 1e-9:
                raise MeasureError(f"not_yet:{t1:g}")
            raise MeasureError(f"gone:{t0:g}")

    def measure(self, what: str, window: tuple[float, float] | None = None, f_min: float = 0.0) -> float:
        """``what`` (see :mod:`maglev.measurements`) on this session's own record over ``window``."""
        from maglev.measurements import measure

        t0, t1 = window if window is not None else self.window()
        return measure(self.record(t0, t1), what, (t0, t1), f_min)

    def measurements(self) -> dict[str, Any]:
        """Every line of the Measurements panel over the current window: key -> value or an error word."""
        from maglev.measurements import MeasureError, measure, readouts_for

        t0, t1 = self.window()
        out: dict[str, Any] = {"window": [t0, t1]}
        try:
            rec = self.record(t0, t1)
        except MeasureError as exc:
            out["error"] = str(exc)
            return out
        why: dict[str, str] = {}
        for r in readouts_for(self.history.names):
            try:
                out[r.key] = measure(rec, r.what, (t0, t1), r.f_min)
            except MeasureError as exc:
                out[r.key] = None
                if exc.code:  # the panel says why in words ("não acomodou na janela", "sem contato na janela")
                    why[r.key] = exc.code
            except (ValueError, FloatingPointError):
                out[r.key] = None
        if why:
            out["why"] = why
        return out

    def setting_differences(self, wanted: dict[str, Any]) -> list[tuple[str, Any, Any]]:
        """The settings of ``wanted`` this session does not run with: (key, current, wanted)."""
        out = []
        with self.lock:
            cur = self.cfg
            for k, v in wanted.items():
                obj: Any = cur
                try:
                    for part in k.split("."):
                        obj = getattr(obj, part)
                except AttributeError:
                    continue
                same = obj == v
                if k == "initial.x" and isinstance(v, str) and v.strip().lower() == "reference":
                    same = bool(cur.initial.at_reference)  # x(0) = the reference at t = 0, read as a number
                elif isinstance(obj, (int, float)) and isinstance(v, (int, float)) and not isinstance(v, bool):
                    same = math.isclose(float(obj), float(v), rel_tol=1e-9, abs_tol=1e-15)
                if not same:
                    out.append((k, obj, v))
        return out

    # -- design -----------------------------------------------------------------------------
    def redesign(self, designer=None) -> dict | None:
        """Design report of the current configuration (called off the frame loop).

        ``designer(cfg) -> dict`` computes it elsewhere (the manager's design process); default here.
        """
        cfg, version = self.cfg, self.version
        try:
            rep = designer(cfg) if designer is not None else run_design(cfg)
            err = None
        except Exception as exc:  # a design that cannot be made is shown, not raised
            rep, err = None, f"{type(exc).__name__}: {exc}"

        def ready() -> None:  # on the writer; its views show it at their next frame (LabView.push_frame)
            if version == self.version or self.design is None:
                self.design, self.design_error = rep, err
        self.post(ready)
        return rep

    # -- export -----------------------------------------------------------------------------
    def export(self, fmt: str = "csv", seconds: float | None = None) -> tuple[str, bytes]:
        seconds = float(seconds or self.export_seconds)
        with self.lock:
            data = self.history.last(seconds, rate=self.record_rate)
            names = list(self.history.names)
            meta = {"session": self.sid, "preset": self.preset, "overrides": dict(self.overrides),
                    "time": float(self.sim.time), "status": self.status, "seconds": seconds,
                    "config": self.cfg.model_dump(mode="json")}
        stamp = f"{self.preset}-t{meta['time']:.3f}s"
        units = maglev.signal_units(self.cfg)
        meta["units"] = {n: units.get(n, "") for n in names}
        if fmt == "json":
            return f"maglev-{stamp}.json", signals_json(data, names, **meta).encode()
        # with a byte-order mark, as the grades CSV: a spreadsheet then reads the accents as UTF-8
        csv = signals_csv(data, names, units, self.lang, self._export_comments(meta))
        return f"maglev-{stamp}.csv", ("\ufeff" + csv).encode("utf-8")

    def _export_comments(self, meta: dict) -> list[str]:
        """The settings of the run, as an export's leading lines: experiment, every changed setting, f0,
        seed, version, time, and what each column is."""
        from datetime import datetime, timezone

        from maglev.controls import format_number, setting_text

        L, cfg = self.lang, self.cfg
        when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S")
        changes = "; ".join(setting_text(k, v, L, cfg) for k, v in sorted(meta["overrides"].items()))
        return [i18n.t("export_head", L, version=maglev.__version__, preset=self.preset),
                i18n.t("export_when", L, when=when, time=format_number(meta["time"], L, 6),
                  f0=format_number(cfg.sampling.f0, L, 6), seed=cfg.disturbance.seed),
                i18n.t("export_changed", L, changes=changes) if changes else i18n.t("export_unchanged", L),
                i18n.t("export_columns", L, columns="; ".join(
                    f"{n} = {i18n.t('sig_' + n, L)}" for n in meta["units"] if ("sig_" + n) in i18n._T))]

    def state(self) -> dict[str, Any]:
        """What the student chose (for tests and the session API)."""
        with self.lock:
            return {"session": self.sid, "preset": self.preset, "overrides": dict(self.overrides),
                    "running": self.running, "time_scale": self.time_scale, "lang": self.lang,
                    "status": self.status, "time": float(self.sim.time), "viewers": len(self.viewers),
                    "version": self.version, "problems": list(self.problems), "idle_paused": self.idle_paused,
                    "ended": self.ended, "run_length": self.run_length,
                    "cpu_limited": bool(self.cpu_limited), "speed": round(float(self.speed), 4)}
