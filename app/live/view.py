"""One browser tab's view of a lab session: a coordinator over the panels of app/live/panels/.

Everything here is per viser client (``client.scene`` / ``client.gui``): nothing a student does
reaches another student's view. The view holds no lab state of its own: it reads the session, and a
control writes to the session (so a reload rebuilds the same view from the session).

One writer (app/live/session.py): a view's handles are touched only by its session's writer, the frame
loop's thread that runs the session. A viser callback runs on viser's thread pool; it reads the value the
student gave, applies a change of settings (prepared there, put in place by the writer), and hands the
rest to the writer as a message (:meth:`LabView._later`). The design thread's report, a rebuild, a reveal
and the frame acknowledgements arrive the same way.

The panels (app/live/panels/) share one :class:`~app.live.panels.context.ViewContext` (the client, the
session, the manager, the language, the handles) and import it, never this module:

- ``scene``: the 3D scene (coil, sphere, markers, ruler, camera);
- ``controls``: the Laboratório tab and every control, their binding and sync; ``law``: the law editor;
- ``plots``: the live plots and the spectrum; ``measurements``: the Medições tab;
- ``design``: the Projeto tab; ``readout``: the text above the tabs.

What needs no viser (a report to markdown, a record block to plot series, a readout to text) is pure
functions there, tested in tests/test_live_panels.py. This module builds the GUI tree from the panels and
runs the frame: flow control (what a browser has drawn), then what each panel sends.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable

import viser

from app.live.panels.context import ViewContext, ViewHost, fmt as _fmt  # noqa: F401  (re-exported)
from app.live.panels.controls import ControlsPanel, preset_titles  # noqa: F401  (re-exported)
from app.live.panels.design import DesignPanel, as_built_lines
from app.live.panels.measurements import MEASURE_ACTIVE, MEASURE_IDLE_PERIOD, MEASURE_PERIOD, MeasurePanel  # noqa: F401
from app.live.panels.plots import MIN_SPAN, PLOT_COLUMNS, PLOT_WINDOWS, PlotsPanel, overlay  # noqa: F401
from app.live.panels.readout import RESTART_NOTICE, readout_text  # noqa: F401
from app.live.panels.scene import STACK_BELOW_ASPECT, ScenePanel  # noqa: F401
from app.live.i18n import t
from app.live.zplane import format_pole as _pole, largest_z as _largest_z  # noqa: F401  (re-exported)
from app.live.viser_compat import FRAME_ACK_LABEL, FrameBatch, send_progress, set_gui_value, set_markdown
from app.live.session import LabSession

log = logging.getLogger("maglev.view")

# Flow control (app/live/viser_compat.py, CLIENT_PATCH): a browser sends back the stamp of the newest
# frame it has drawn; a view sends a new frame only while fewer than FRAME_WINDOW are undrawn, so a
# slow browser gets fewer frames (the newest state each), never a backlog. 8 frames at 36 frames/s are
# 0,22 s: a page acknowledging every 100 ms over a LAN keeps the full rate. A browser that stops
# acknowledging gets one frame every ACK_PROBE seconds (a lost stamp or acknowledgement cannot stop
# its frames for good).
FRAME_WINDOW = 8
ACK_PROBE = 2.0  # [s]
# A viewer from another machine that has acknowledged no frame NO_ACK_GRACE seconds after it connected is
# held the same way: the lab page acknowledges within ~0,1 s of drawing (a page opened in a background tab
# only once shown, and then it gets every frame again). Without this, a client that said hello and never
# read got every frame until the sockets' buffers between it and viser were full, 6-10 MB at ~230 kB/s
# per session: 30-45 s of frames for nothing (measured on loopback), and the frames
# other students waited for meanwhile (a victim fell to 6-15 frames/s beside 10-30 such clients).
# Clients on this machine (loopback: the load benchmarks, the tests' probes) are not held: they read
# every frame and speak no flow control.
NO_ACK_GRACE = 5.0  # [s]
# A viewer that has acknowledged nothing for ACK_STALE seconds draws nothing: a hidden tab, an iframe
# off screen, or a client that does not read. When the service is full, such sessions of the address
# with the most sessions give their seat first (LabManager._make_room).
ACK_STALE = 10.0  # [s]
# ... and one whose websocket has also taken nothing viser queued for it for UNREAD_AFTER seconds reads
# nothing (``unread``): its session is paused (neither stepped nor drawn for it) and it holds no seat; it
# resumes as soon as its socket drains again. A hidden tab reads its socket (the page's worker does):
# it is never ``unread``. 10 s: a school Wi-Fi that stalls for a few seconds does not pause a student.
UNREAD_AFTER = 10.0  # [s]
SLOW_CLIENT_RATIO = 0.75  # frames drawn / frames made below which the readout says the browser lags
RATE_WINDOW = 3.0  # [s] over which that ratio is counted
# A lagging browser's plots come with at most one in SLOW_PLOT_FRAMES of the frames it draws, its readout
# one in SLOW_READOUT_FRAMES: redrawing four uPlot charts and re-rendering the readout's Markdown are its
# longest tasks (a CPU profile at 4x CPU throttling: React's commit of the plots ~19 % of the main thread,
# three.js 6 %); the sphere's move, one matrix, goes with every frame.
SLOW_PLOT_FRAMES = 3
SLOW_READOUT_FRAMES = 5


def on_this_machine(addr: str) -> bool:
    """A loopback address (or none known: a viewer that did not come through the relay's checks)."""
    import ipaddress

    if not addr:
        return True
    try:
        ip = ipaddress.ip_address(addr)
    except ValueError:
        return addr == "localhost"
    return ip.is_loopback or bool(getattr(ip, "ipv4_mapped", None) and ip.ipv4_mapped.is_loopback)


def _alias(panel: str, name: str) -> property:
    """A panel's attribute read (and written) through the view, as the tests and the manager know it."""
    return property(lambda self: getattr(getattr(self, panel), name),
                    lambda self, v: setattr(getattr(self, panel), name, v))


class LabView:
    slow: float | None = None  #: frames/s this browser draws when it lags (None: it keeps up); see _count_rate
    unread: float | None = None  #: since when this viewer reads nothing (None: it reads); see check_reading
    opened = 0.0  #: when it connected (monotonic)
    local = True  #: a client on this machine (not held for acknowledging nothing)

    def __init__(self, client: viser.ClientHandle, session: LabSession, manager: ViewHost):
        self.client = client
        self.session = session
        self.manager = manager
        self.lang = session.lang
        self.settings = manager.settings
        self.ctx = ViewContext(client, session, manager)
        self.scene = ScenePanel(self.ctx)
        self.controls = ControlsPanel(self.ctx, self._set_lang)
        self.plots = PlotsPanel(self.ctx)
        self.measure = MeasurePanel(self.ctx)
        self.design = DesignPanel(self.ctx, self.scene, self.controls.show_designed_values)
        self.built = False  # its GUI and scene exist (built on the writer before its first frame)
        self._built_version = -1
        self._last_readout = 0.0
        self.frames = 0
        self._ack = None  # the hidden number carrying the frame stamps (built with the GUI)
        self._acked: int | None = None  # the newest frame the browser says it drew (None: it never said)
        self._last_sent = self._last_ack = 0.0
        self.held = 0  # frames not sent because the browser had not drawn the earlier ones
        self.opened = time.monotonic()
        # a client on this machine (the benchmarks' and tests' probes) is not held for acknowledging nothing
        self.local = on_this_machine(getattr(session, "addr", "") or "")
        self._drain_mark = (-2, self.opened)  # (viser's cursor for this client, when it last moved)
        self.unread = None
        self._rate_mark = (time.monotonic(), 0, 0)  # (t, frames, held) at the start of the current count
        self.stacked = False  # the plots panel sits under the controls (a narrow lab)

    closed = _alias("ctx", "closed")
    _handles = _alias("ctx", "handles")
    _plots = _alias("ctx", "plots")
    narrow = _alias("scene", "narrow")
    _frozen = _alias("plots", "frozen")
    _prev = _alias("plots", "prev")
    _x_drawn = _alias("plots", "x_drawn")
    _yrange = _alias("plots", "yrange")
    _plot_stamp = _alias("plots", "plot_stamp")

    # ------------------------------------------------------------------------------------
    # building
    # ------------------------------------------------------------------------------------
    def _later(self, fn: Callable[[], Any], wake: bool = True, source: Any = None) -> None:
        """Run ``fn`` on the session's writer (at once if this is it), unless this view has closed by then
        (:meth:`ViewContext.later`)."""
        self.ctx.later(fn, wake, source)

    def build(self) -> None:
        """The GUI and the scene, from the session (on the writer: the manager posts it)."""
        c = self.client
        c.gui.configure_theme(show_share_button=False, show_logo=False, control_width="large",
                              brand_color=(30, 90, 170))
        with c.atomic():
            self.scene.build(lambda: self.stacked, self._stack_plots)
            self._build_gui()
        self._built_version = self.session.version
        self.controls.sync(write=False)
        self.design.refresh()
        self.built = True

    @property
    def _current_ref(self) -> bool:
        """The current loop alone: the reference is a current, not a position."""
        cfg = self.session.cfg
        return cfg.architecture == "cascade" and cfg.outer.kind == "none"

    def rebuild(self) -> None:
        """The view again from its session (a preset switched, a language, a control that reshapes the GUI)."""
        self._later(self._rebuild)

    def _rebuild(self) -> None:
        self.built = False
        self.client.gui.reset()
        self.client.scene.reset()
        self.ctx.clear()
        self.controls.seen.clear()
        self.design.forget()
        self.scene.forget()
        self.build()

    def _L(self, key: str, **fmt) -> str:
        return t(key, self.lang, **fmt)

    def _set_lang(self, lang: str) -> None:
        self.session.set_lang(lang)
        self.lang = self.ctx.lang = lang
        self.rebuild()

    def _build_gui(self) -> None:
        g = self.client.gui
        ses = self.session
        cfg = ses.cfg
        ctx = self.ctx
        g.main_panel.dock_left()
        g.main_panel.set_width(360)
        ctx.handles["header"] = g.add_markdown(f"**{ctx.L('title')}**")
        ctx.handles["readout"] = g.add_markdown(self._readout_text())
        ctx.handles["problems"] = g.add_markdown("", visible=False)
        tabs = g.add_tab_group()
        with tabs.add_tab(ctx.L("tab_lab"), viser.Icon.FLASK):
            self.controls.build_lab_tab(g)
        with tabs.add_tab(ctx.L("tab_controller"), viser.Icon.ADJUSTMENTS):
            self.controls.build_controls(g, cfg, "controller")
        with tabs.add_tab(ctx.L("tab_reference"), viser.Icon.TARGET):
            self.controls.build_reference_tab(g, cfg)
        with tabs.add_tab(ctx.L("tab_disturbance"), viser.Icon.BOLT):
            self.controls.build_disturbance_tab(g, cfg)
        panel = g.add_panel()
        with panel.add_tab(ctx.L("tab_plots"), viser.Icon.CHART_LINE):
            self.plots.build(g, cfg)
        with panel.add_tab(ctx.L("tab_measure"), viser.Icon.RULER_MEASURE):
            self.measure.build(g)
        with panel.add_tab(ctx.L("tab_design"), viser.Icon.MATH_FUNCTION):
            self.design.build(g)
            self.plots.build_spectrum(g)
        self._panel = panel
        if self.stacked:
            panel.dock_below(g.main_panel)
        else:
            panel.dock_right()
            panel.set_width(470)
        # the frame stamp (FRAME_WINDOW): hidden; the page's script finds it by its label
        self._ack = g.add_number(FRAME_ACK_LABEL, initial_value=0.0, visible=False)
        self._ack.on_update(self._on_ack)
        if ses.open_keys is not None and "preset" in ctx.handles:  # a worksheet step fixes the preset
            ctx.handles["preset"].disabled = True

    def _stack_plots(self) -> None:
        """The plots, measurements and design under the controls, in one column on the left."""
        if self.stacked or not self.built:
            return
        self.stacked = True
        self._panel.dock_below(self.client.gui.main_panel)

    def _on_ack(self, event) -> None:
        if event.client_id is None:
            return
        try:
            n = -int(event.target.value)
        except (TypeError, ValueError, OverflowError):
            return
        now = time.monotonic()

        def acked() -> None:
            if 0 < n <= self.frames:
                if now - self._last_ack > ACK_PROBE:  # back from hidden (a tab or an iframe off screen draws nothing)
                    self._rate_mark = (now, self.frames, self.held)
                    self.slow = None
                self._last_ack = now
                self._acked = n
        self._later(acked, wake=False)

    # -- one control, bound to a dotted configuration key -------------------------------------

    # ------------------------------------------------------------------------------------
    # per frame
    # ------------------------------------------------------------------------------------
    def _count_rate(self, now: float) -> None:
        """Every RATE_WINDOW seconds: does this browser draw the frames it is sent (``slow``)?"""
        t0, f0, h0 = self._rate_mark
        if now - t0 < RATE_WINDOW:
            return
        sent, held = self.frames - f0, self.held - h0
        self._rate_mark = (now, self.frames, self.held)
        lag = held > 0 and sent < SLOW_CLIENT_RATIO * (sent + held)
        self.slow = sent / (now - t0) if lag else None

    def drawn_at(self) -> float:
        """When the browser last acknowledged a frame (when it connected, if it never did)."""
        return self._last_ack if self._acked is not None else self.opened

    def drawing(self, now: float) -> bool:
        """Has the browser acknowledged a frame in the last ACK_STALE seconds (or connected since)?"""
        return now - self.drawn_at() < ACK_STALE

    def check_reading(self, now: float) -> bool:
        """Does this viewer read its websocket? False once it has acknowledged nothing for ACK_STALE s and
        its socket has taken nothing of what viser queued for it for UNREAD_AFTER s (``unread`` notes
        since when); True again as soon as either moves. Called by the frame loop at every pass."""
        prog = send_progress(self.client)
        if prog is None:  # unknown (viser's sender has not started, or its internals differ): it reads
            taken, newest = self._drain_mark[0], self._drain_mark[0]
        else:
            taken, newest = prog
        if taken != self._drain_mark[0] or taken >= newest:  # it moved, or nothing waits for it
            self._drain_mark = (taken, now)
        stuck = now - self._drain_mark[1] >= UNREAD_AFTER and not self.drawing(now)
        if stuck and self.unread is None:
            self.unread = now
            log.info("viewer of session %s reads nothing (no frame acknowledged for %.0f s, its socket has taken"
                     " nothing for %.0f s): paused", self.session.sid, now - self.drawn_at(), now - self._drain_mark[1])
        elif not stuck and self.unread is not None:
            log.info("viewer of session %s reads again after %.0f s: resumed", self.session.sid, now - self.unread)
            self.unread = None
        return self.unread is None

    def retire(self, text: str) -> None:
        """This viewer's session was taken back for another student: the page says so, and nothing more.
        (The frame loop's thread calls it, between two passes: the session has no writer any more.)"""
        self.closed = True
        c = self.client
        try:
            c.gui.reset()
            c.scene.reset()
            c.gui.configure_theme(show_share_button=False, show_logo=False)
            c.gui.add_markdown(text)
        except Exception:  # a connection that is gone already
            log.debug("retire", exc_info=True)

    def push_frame(self, now: float, batch: FrameBatch | None = None) -> None:
        """Send this frame: sphere and markers, plots, and (at ``readout_rate``) the readout.

        With a ``batch`` the frame is released to viser with the others of the batch (one wake-up of
        its loop for a pass of the frame loop), else at once.
        """
        if self.closed or not self.built or self.unread is not None:  # a viewer that reads nothing gets nothing
            return
        if self.design.changed():  # a design finished: sent even to a browser held by flow control (once per
            self.design.refresh()  # design, not per frame: the design thread used to send it at once)
        self._count_rate(now)
        undrawn = (self.frames - self._acked >= FRAME_WINDOW if self._acked is not None
                   else not self.local and now - self.opened >= NO_ACK_GRACE)
        if undrawn and now - self._last_sent < ACK_PROBE:
            self.held += 1  # the browser has not drawn the last frames: this one would queue behind them
            return
        self._last_sent = now
        ses = self.session
        if self._built_version != ses.version:
            self.plots.keep_previous()
            self._built_version = ses.version
            self.controls.sync()
        plot_period, readout_period = 1.0 / self.settings.plot_rate, 1.0 / self.settings.readout_rate
        if self.slow is not None:  # a lagging browser: its frames go to the sphere, the dearer plots and text less often
            plot_period = max(plot_period, SLOW_PLOT_FRAMES / max(self.slow, 0.5))
            readout_period = max(readout_period, SLOW_READOUT_FRAMES / max(self.slow, 0.5))
        plots_due = self.plots.due(now, plot_period)
        with batch.frame(self.client) if batch is not None else self.client.atomic():
            if plots_due:
                block = ses.plot_block(self.settings.plot_points, PLOT_COLUMNS)
                self.plots.last_plot = now
                last = dict(zip(PLOT_COLUMNS, map(float, block[-1]))) if len(block) else {}
            else:
                last = ses.readout()
            self.scene.push(last, self._current_ref)
            if plots_due and len(block):
                self.plots.push(block)
            if now - self._last_readout >= readout_period:
                self._last_readout = now
                set_markdown(self.ctx.handles["readout"], self._readout_text())
            self.measure.due(now)
            self.plots.spectrum_due(now)
            self.frames += 1
            if self._ack is not None:
                set_gui_value(self._ack, self.frames)

    def reveal_design(self) -> None:
        """The step's concealed values may be shown now: the design panel and the gains again (on the writer)."""
        self.design.forget()
        self.design.refresh()  # also fills the gains that showed "hidden in this step"

    # -- the panels' texts by their old names (tests/test_as_built.py and test_run_length_session.py call
    # them on stubs; new code calls the pure functions of app/live/panels/) ------------------------------
    def _readout_text(self) -> str:
        slow = self.slow
        return readout_text(self.session, self.lang, slow, self.settings.frame_rate if slow is not None else None)

    def _as_built_lines(self, figs: dict, bode: dict | None, poles: dict) -> list[str]:
        return as_built_lines(figs, bode, poles, self.lang)
