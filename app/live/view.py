"""One browser tab's view of a lab session: the 3D scene, the controls, live plots and the design panel.

Everything here is per viser client (``client.scene`` / ``client.gui``): nothing a student does
reaches another student's view. The view holds no lab state of its own: it reads the session, and a
control writes to the session (so a reload rebuilds the same view from the session).

One writer (app/live/session.py): a view's handles are touched only by its session's writer, the frame
loop's thread that runs the session. A viser callback runs on viser's thread pool; it reads the value the
student gave, applies a change of settings (prepared there, put in place by the writer), and hands the
rest to the writer as a message (:meth:`LabView._later`). The design thread's report, a rebuild, a reveal
and the frame acknowledgements arrive the same way.
"""

from __future__ import annotations

import logging
import math
import random
import re
import time
from typing import Any, Callable, Protocol

import numpy as np
import viser

from app.live.geometry import layout_for, torus
from app.live.i18n import LANGS, name_of, t
from app.live.zplane import format_pole as _pole, largest_z as _largest_z, zplane_svg
from app.live.viser_compat import (FRAME_ACK_LABEL, FrameBatch, is_removed, send_progress, set_gui_value, set_markdown,
                                   set_position, set_uplot_data)
from app.live.session import TIME_SCALES, LabSession
from maglev.config import preset_title
from maglev.controls import DESIGNED_GAINS, GROUPS, Control, controls_for, format_number, parse_numbers
from maglev.law import example as example_law

log = logging.getLogger("maglev.view")
NUMBER_STEP = 1e-3  #: a number box's step (and so its decimals) where its control gives none, in shown units

STEEL = (170, 176, 186)
COPPER = (196, 112, 52)
CORE = (90, 94, 104)
RED = (220, 40, 40)
GREEN = (30, 160, 70)
BLUE = (40, 90, 220)
GREY = (120, 120, 120)

_SCALE_LABELS = {s: ("1" if s == 1 else f"1/{round(1 / s)}") for s in TIME_SCALES}
_PLOT_SIGNALS = ("x", "x_ref", "i", "i_ref", "v", "u")
_PLOT_COLUMNS = ("t",) + _PLOT_SIGNALS
_UNSEEN = object()  # no value shown yet (View._seen)
# the Measurements tab is recomputed every 2 s: 1.5-3.5 ms of CPU over a 10 s window (measured with
# LabSession.measurements on pabst-pid), so 60 students cost ~0.1 core instead of ~0.2 at 1 Hz
MEASURE_PERIOD = 2.0  # [s] the Medições panel's refresh while the student uses the lab
MEASURE_IDLE_PERIOD = 15.0  # [s] ... and while nobody touched it for MEASURE_ACTIVE seconds
MEASURE_ACTIVE = 120.0
_PLOT_SCALE = np.array([1e3, 1e3, 1.0, 1.0, 1.0, 1.0])  # x in mm on its plot
PLOT_WINDOWS = (2.0, 5.0, 10.0)  #: [s] of wall time the student can show on the live plots
#: the narrowest y axis of a plot, in its unit (x in mm, i in A, u in m/s^2 or V or A^2)
MIN_SPAN = {"x": 0.5, "i": 0.05, "u": 0.5}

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
# per session: 30-45 s of frames for nothing (measured on loopback, issue 23 row 7), and the frames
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
# The plots go under the controls (one column) when, docked to the right, they leave the 3D view
# narrower than half its height: the worksheet's lab beside the text at 1366x768 (847 px wide) left
# it 121 px and the plots 389 px; a phone (its first canvas taller than wide) keeps viser's own sheet.
STACK_BELOW_ASPECT = 0.5
RESTART_NOTICE = 120.0  # [s] a session that replaced one lost with its lab process says so this long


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


def _dotted(cfg, key: str) -> Any:
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _finite(v: float | None, default: float = 0.0) -> float:
    return float(v) if v is not None and math.isfinite(v) else default


def _fmt(v: float | None, digits: int = 4, lang: str = "pt") -> str:
    """A number as the student's language writes it (decimal comma in pt-BR; maglev/controls.py)."""
    return format_number(v, lang, digits)


class ViewHost(Protocol):
    """What a view asks of the lab manager that made it (:class:`app.live.manager.LabManager`), and nothing
    more: the view writes the student's controls to its session; these are the calls that concern the
    worker beyond the one session (its design queue, its frame loop, its presets, its shared budgets)."""

    settings: Any

    def design_soon(self, session: LabSession) -> None: ...
    def rebuild_views(self, session: LabSession) -> None: ...
    def switch_preset(self, session: LabSession, preset: str) -> None: ...
    def presets(self) -> list[str]: ...
    def measure_period(self, base: float) -> float: ...
    def note_measure_cost(self, seconds: float) -> None: ...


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
        self.built = False  # its GUI and scene exist (built on the writer before its first frame)
        self._handles: dict[str, Any] = {}
        self._locked: dict[str, Any] = {}  # locked controls (text showing the value): key -> handle
        self._pending: dict[str, Any] = {}  # "computing the design..." notes of gains shown once designed
        self._plots: dict[str, Any] = {}
        self._built_version = -1
        # the value each control last showed from the configuration: a sync writes a widget only when
        # the configuration moved since (a change from elsewhere), never over a student's move whose
        # callback has not run yet (it runs in viser's thread pool, after the widget took the value)
        self._seen: dict[str, Any] = {}
        self._last_readout = 0.0
        self._design_shown: Any = _UNSEEN  # the report (and error) the design panel shows
        self._error_shown: str | None = None
        self.frames = 0
        self.narrow: bool | None = None  # the screen is taller than wide (a phone); None until its camera reports
        self.closed = False
        self._last_plot = 0.0
        # spectra of many students are spread over the period, not all in one frame
        self._last_spectrum = time.monotonic() - random.random() * manager.settings.spectrum_period
        self._last_x = self._last_xr = math.nan
        self._last_measure = time.monotonic() - random.random() * MEASURE_PERIOD  # spread, as the spectra
        self._measure_stamp: tuple | None = None
        self._vlim: tuple | None = None  # the +-v_max lines of the voltage plot (float32, reused)
        self._frozen = False  # the student froze the plots (the simulation goes on)
        self._compare = True  # draw the previous settings' x beside this run's ("comparar ...")
        self._prev: dict | None = None  # that x: {"t", "x", "label"} as the plot last showed it
        self._x_drawn: tuple | None = None  # (overrides, cfg, t, x) of the last x plot drawn
        self._yrange: dict[str, tuple[float, float]] = {}  # each plot's y axis as last sent
        # what the plots and the spectrum last showed (LabSession.record_stamp): a paused session's
        # unchanged plots are not sent again 15 times a second
        self._plot_stamp: tuple | None = None
        self._spectrum_stamp: tuple | None = None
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

    # ------------------------------------------------------------------------------------
    # building
    # ------------------------------------------------------------------------------------
    def _later(self, fn: Callable[[], Any], wake: bool = True, source: Any = None) -> None:
        """Run ``fn`` on the session's writer (at once if this is it), unless this view has closed by then.

        ``source``: the widget whose callback posts it. A student's click on a widget a rebuild has removed
        since (the rebuild's message ran first) still acts on the session; its writes to the removed
        build's other widgets (a law's status, the problems line) are dropped."""
        def run() -> None:
            if self.closed:
                return
            try:
                fn()
            except RuntimeError:
                if source is None or not is_removed(source):
                    raise
                log.debug("a message of a removed widget wrote to another removed one", exc_info=True)
        run.__qualname__ = getattr(fn, "__qualname__", "view message")
        self.session.post(run, wake)

    def build(self) -> None:
        """The GUI and the scene, from the session (on the writer: the manager posts it)."""
        c = self.client
        c.gui.configure_theme(show_share_button=False, show_logo=False, control_width="large",
                              brand_color=(30, 90, 170))
        with c.atomic():
            self._build_scene()
            self._build_gui()
        self._built_version = self.session.version
        self._sync_controls(write=False)
        self.refresh_design()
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
        self._handles.clear()
        self._locked.clear()
        self._pending.clear()
        self._seen.clear()
        self._plots.clear()
        self._design_shown = _UNSEEN
        self._last_x = self._last_xr = math.nan  # new scene: send the positions again
        self.build()

    def _L(self, key: str, **fmt) -> str:
        return t(key, self.lang, **fmt)

    def _build_scene(self) -> None:
        s = self.client.scene
        cfg = self.session.cfg
        lay = layout_for(cfg, self.session.design)
        self.layout = lay
        # coil: iron core and windings (stacked torus turns) above the face z = 0
        h, Rc, rc = lay.coil_height, lay.coil_radius, lay.core_radius
        s.add_cylinder("/coil/core", radius=rc, height=h * 1.1, color=CORE, position=(0, 0, h * 0.55))
        turns = 9
        tube = (Rc - rc) / 4.5
        vt, ft = torus((Rc + rc) / 2, tube, nu=40, nv=12)
        for k in range(turns):
            z = h * (k + 0.5) / turns
            s.add_mesh_simple(f"/coil/turn{k}", vt, ft, color=COPPER, position=(0, 0, z), flat_shading=False)
        s.add_label("/coil/label", self._L("coil"), position=(Rc * 1.2, 0, h * 0.8), font_screen_scale=0.9)
        # sphere at true scale
        x0 = _finite(self.session.readout().get("x"), cfg.initial.x if hasattr(cfg, "initial") else lay.x_max / 2)
        self._sphere = s.add_icosphere("/sphere", radius=lay.radius, color=STEEL, subdivisions=3,
                                       position=(0, 0, -lay.depth(x0)))
        # reference and equilibrium markers: thin rings around the sphere's path
        vr, fr = torus(lay.radius * 2.2, lay.radius * 0.12, nu=40, nv=8)
        self._ref = s.add_mesh_simple("/markers/reference", vr, fr, color=RED,
                                      position=(0, 0, -lay.depth(_finite(cfg.reference.mean, x0))))
        # shown once the design (computed off the frame loop) gives the equilibrium x_e
        ve, fe = torus(lay.radius * 2.6, lay.radius * 0.08, nu=40, nv=8)
        self._eq = s.add_mesh_simple("/markers/equilibrium", ve, fe, color=GREEN, visible=lay.x_e is not None,
                                     position=(0, 0, -lay.depth(lay.x_e if lay.x_e is not None else lay.face)))
        self._eq_label = s.add_label("/markers/equilibrium/label", self._L("eq_marker"),
                                     position=(lay.radius * 2.8, 0, 0), font_screen_scale=0.8,
                                     visible=lay.x_e is not None)
        s.add_label("/markers/reference/label", self._L("ref_marker"), position=(-lay.radius * 2.4, 0, 0),
                    anchor="top-right", font_screen_scale=0.8)
        # floor (end of travel)
        depth_max = lay.depth(lay.x_max) + lay.radius
        s.add_box("/floor", color=(205, 205, 205), dimensions=(Rc * 2.4, Rc * 2.4, 0.001),
                  position=(0, 0, -depth_max - 0.0005))
        # distance scale: a ruler beside the path, ticks every 5 mm, labels every 10 mm
        yoff = -Rc * 1.25
        top, bottom = 0.0, -depth_max
        pts = [[[0, yoff, top], [0, yoff, bottom]]]
        step = 0.005 if depth_max <= 0.1 else 0.01  # minor ticks; a label every other tick
        n = int(math.floor((depth_max + 1e-9) / step))
        for k in range(n + 1):
            z = -k * step
            w = 0.004 if k % 2 == 0 else 0.002
            pts.append([[0, yoff, z], [0, yoff + w, z]])
            if k % 2 == 0:
                s.add_label(f"/scale/l{k}", f"{round(k * step * 1e3)} mm", position=(0, yoff - 0.001, z),
                            anchor="center-right", font_screen_scale=0.7)
        s.add_line_segments("/scale/ruler", np.asarray(pts, dtype=np.float32), colors=(60, 60, 60),
                            thickness=1.5, thickness_units="screen")
        # camera: from the side, the whole travel in view
        mid = -depth_max / 2 + h / 4
        span = depth_max + h
        cam = self.client.camera
        cam.near = 0.001
        cam.far = 10.0
        cam.up_direction = (0.0, 0.0, 1.0)

        def frame(narrow: bool) -> None:
            # position first: viser moves look_at along with it; then the point to look at. On a
            # screen taller than wide (a phone: viser's panel covers the right two thirds of its lower
            # 60 %) the camera looks lower, so the coil and the first ~30 mm, where the sphere floats,
            # sit in the upper part, and to the right of the scene (side), so the scale beside the path
            # stays left of the panel down to the floor (it covered 30-80 mm: issue 26, row 25)
            down, dist, side = (0.2 * span, 1.4, 1.3 * Rc) if narrow else (0.0, 1.05, 0.0)
            cam.position = (span * dist, span * 0.3 * dist / 1.05 + side, mid - down + span * 0.1)
            cam.look_at = (0.0, side, mid - down)
        frame(False)

        @cam.on_update
        def _(c) -> None:  # the client's aspect arrives with its first camera message
            if self.narrow is None and c.aspect:
                self.narrow = c.aspect < 0.8
                if self.narrow:
                    self._later(lambda: frame(True))
            elif self.narrow is False and not self.stacked and c.aspect and c.aspect < STACK_BELOW_ASPECT:
                self._later(self._stack_plots)

    def _build_gui(self) -> None:
        g = self.client.gui
        ses = self.session
        cfg = ses.cfg
        g.main_panel.dock_left()
        g.main_panel.set_width(360)
        self._handles["header"] = g.add_markdown(f"**{self._L('title')}**")
        self._handles["readout"] = g.add_markdown(self._readout_text())
        self._handles["problems"] = g.add_markdown("", visible=False)
        tabs = g.add_tab_group()
        with tabs.add_tab(self._L("tab_lab"), viser.Icon.FLASK):
            self._build_lab_tab(g)
        with tabs.add_tab(self._L("tab_controller"), viser.Icon.ADJUSTMENTS):
            self._build_controls(g, cfg, "controller")
        with tabs.add_tab(self._L("tab_reference"), viser.Icon.TARGET):
            self._build_reference_tab(g, cfg)
        with tabs.add_tab(self._L("tab_disturbance"), viser.Icon.BOLT):
            self._build_disturbance_tab(g, cfg)
        panel = g.add_panel()
        with panel.add_tab(self._L("tab_plots"), viser.Icon.CHART_LINE):
            self._build_plots(g, cfg)
        with panel.add_tab(self._L("tab_measure"), viser.Icon.RULER_MEASURE):
            self._build_measure_panel(g)
        with panel.add_tab(self._L("tab_design"), viser.Icon.MATH_FUNCTION):
            self._build_design_panel(g, cfg)
        self._panel = panel
        if self.stacked:
            panel.dock_below(g.main_panel)
        else:
            panel.dock_right()
            panel.set_width(470)
        # the frame stamp (FRAME_WINDOW): hidden; the page's script finds it by its label
        self._ack = g.add_number(FRAME_ACK_LABEL, initial_value=0.0, visible=False)
        self._ack.on_update(self._on_ack)
        if ses.open_keys is not None and "preset" in self._handles:  # a worksheet step fixes the preset
            self._handles["preset"].disabled = True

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
    def _on(self, handle, c: Control | None, convert: Callable[[Any], Any]):
        """On a student's move: the converted value goes to the session; a refusal puts the widget back.

        A configuration control's change is applied here (prepared on this callback thread, put in place
        by the writer); everything else (a view's own setting, the widgets' answer) runs on the writer."""
        @handle.on_update
        def _(event) -> None:
            if event.client is None:  # a value the server set (never a student's move)
                return
            given = handle.value  # what the student gave (viser set it before this callback)
            self.session.touch()
            try:
                if c is None:
                    self._later(lambda: convert(given), source=handle)
                    return
                if c.kind == "slider" and not (handle.min <= float(given) <= handle.max):
                    # a value typed into the slider's box passes through its first digits (200 Hz is
                    # typed 2, 20, 200): one outside the slider's range is not applied (the walk saw
                    # f0 = 2 Hz applied and the rest of the typing lost); the box clamps it on leaving
                    return
                try:
                    value = convert(given)
                except ValueError as exc:
                    said = [f"{self._label(c)}: {exc}"]
                    self._later(lambda: self._show_problems(said), source=handle)
                    return
                def latest() -> dict[str, Any]:  # the widget's value when this change's turn comes (the last move)
                    now = handle.value
                    if now == given or (c.kind == "slider" and not (handle.min <= float(now) <= handle.max)):
                        return {c.key: value}
                    try:
                        return {c.key: convert(now)}
                    except ValueError:
                        return {c.key: value}
                problems = self._apply(latest, source=handle)

                def answered() -> None:
                    if problems:
                        self._restore(c, handle)
                    elif c.rebuild:
                        self.manager.rebuild_views(self.session)
                self._later(answered, source=handle)
            except Exception:  # never let a callback take the lab down
                log.exception("control %s", getattr(handle, "label", "?"))
        return handle

    def _restore(self, c: Control, handle) -> None:
        """Show the value the simulation runs with again (after a refused input)."""
        value = _dotted(self.session.cfg, c.key)
        try:
            if c.kind in ("slider", "number"):
                v = value if value is not None else self._designed(c)
                if v is not None:
                    handle.value = float(v) * c.scale
            elif c.kind == "choice":
                handle.value = c.choice_label(value, self.lang)
            elif c.kind == "toggle":
                handle.value = bool(value)
            elif c.kind == "numbers":
                handle.value = self._numbers_text(value)
        except Exception:  # a removed handle (a rebuild in between)
            pass

    def _apply(self, overrides: dict[str, Any] | Callable[[], dict[str, Any]], source: Any = None) -> list[str]:
        """A change of settings from a callback thread; the problems shown by the writer (the frame that
        shows the change follows at once: the writer's message wakes the frame loop)."""
        self.session.touch()  # the buttons that apply (designed gains) come here without _on
        problems = self.session.apply(overrides)
        self._later(lambda: self._show_problems(problems), source=source)
        if not problems:
            self.manager.design_soon(self.session)
        return problems

    def _show_problems(self, problems: list[str]) -> None:
        h = self._handles.get("problems")
        if h is None:
            return
        if problems:
            h.content = f"**{self._L('problem')}:** " + "; ".join(problems)
            h.visible = True
        else:
            h.visible = False

    # -- tabs ---------------------------------------------------------------------------------
    def _build_lab_tab(self, g) -> None:
        ses = self.session
        lang = g.add_dropdown(self._L("language"), tuple(LANGS.values()), initial_value=LANGS[self.lang],
                              hint=self._L("language_hint"))
        self._handles["lang"] = lang
        self._on(lang, None, lambda v: self._set_lang(next(k for k, name in LANGS.items() if name == v)))
        presets = tuple(self.manager.presets())
        if ses.preset not in presets:
            presets = (ses.preset,) + presets
        # the experiments by their titles in the student's language (a preset id is a file name)
        titles = preset_titles(presets, self.lang)
        locked = ses.open_keys is not None
        pre = g.add_dropdown(self._L("preset"), tuple(titles.values()), initial_value=titles[ses.preset],
                             hint=self._L("preset_locked_hint" if locked else "preset_hint"))
        self._handles["preset"] = pre
        self._on(pre, None, lambda v: self.manager.switch_preset(
            ses, next((k for k, title in titles.items() if title == v), ses.preset)))
        tb = g.add_button_group(self._L("time"), (self._L("run"), self._L("pause"), self._L("step"), self._L("reset")),
                                hint=self._L("step_hint"))
        self._handles["time_buttons"] = tb

        @tb.on_click
        def _(event) -> None:
            ses.touch()  # before the button: Pause after an idle pause stays a plain pause
            v = event.target.value

            def pressed() -> None:
                if v == self._L("run"):
                    ses.set_running(True)
                elif v == self._L("pause"):
                    ses.set_running(False)
                elif v == self._L("step"):
                    ses.step_once()
                elif v == self._L("reset"):
                    ses.reset()
            self._later(pressed, source=tb)

        ts = g.add_dropdown(self._L("time_scale"), tuple(_SCALE_LABELS.values()),
                            initial_value=_SCALE_LABELS.get(ses.time_scale, "1"), hint=self._L("time_scale_hint"))
        self._handles["time_scale"] = ts

        def set_scale(v):
            ses.set_time_scale(next(s for s, lab in _SCALE_LABELS.items() if lab == v))
        self._on(ts, None, set_scale)
        with g.add_folder(self._L("export"), expand_by_default=False):
            secs = g.add_slider(self._L("export_seconds"), min=0.1, max=float(self.settings.history_seconds),
                                step=0.1, initial_value=float(ses.export_seconds))
            self._handles["export_seconds"] = secs
            self._on(secs, None, lambda v: ses.set_export_seconds(float(v)))
            for fmt in ("csv", "json"):
                b = g.add_button(self._L(f"export_{fmt}"), icon=viser.Icon.DOWNLOAD)
                b.on_click(lambda event, fmt=fmt: self._export(event, fmt))

    def _export(self, event, fmt: str) -> None:
        """Built here, off the frame loop (it reads the record under the session's lock); sent by the writer."""
        name, data = self.session.export(fmt)
        self._later(lambda: (event.client or self.client).send_file_download(name, data, save_immediately=True),
                    source=event.target)

    def _set_lang(self, lang: str) -> None:
        self.session.set_lang(lang)
        self.lang = lang
        self.rebuild()

    # -- the controls, from maglev.controls (one table for the view, the locks and labs check) -------
    def _build_controls(self, g, cfg, tab: str) -> None:
        """Every control of ``tab`` that acts in this configuration, grouped in folders."""
        groups: dict[str, list[Control]] = {}
        for c in controls_for(cfg):
            if c.tab == tab:
                groups.setdefault(c.group, []).append(c)
        for group, items in groups.items():
            pt, en = GROUPS.get(group, (group, group))
            if group == "law":
                # open when a law runs, or when a worksheet step opens the editor (the step is about it)
                asked = self.session.open_keys is not None and self.session.is_open("law.source")
                with g.add_folder(en if self.lang == "en" else pt, expand_by_default=bool(cfg.law.source.strip()) or asked):
                    self._build_law_editor(g, items)
                continue
            with g.add_folder(en if self.lang == "en" else pt):
                for c in items:
                    self._control(g, c)
                if group in DESIGNED_GAINS and any(k in {c.key for c in items} for k in DESIGNED_GAINS[group]):
                    self._designed_button(g, group)
        if tab == "reference" and not any(c.tab == "reference" for c in controls_for(cfg)):
            if cfg.architecture == "ts_fuzzy":  # Elias et al.: regulation at the operating point y0
                g.add_markdown(self._L("ref_regulation", y0=format_number(cfg.plant.y0 * 1e3, self.lang)))
            else:
                g.add_markdown(self._L("ref_none"))

    def _control(self, g, c: Control):
        """One widget for one control: enabled if the worksheet step leaves it open, else shown locked."""
        cfg = self.session.cfg
        label = self._label(c)
        value = _dotted(cfg, c.key)
        hint = c.hint(self.lang) or None
        if not self.session.is_open(c.key):
            # a locked control is text that cannot be edited: a disabled slider still takes typing in
            # its number box in viser's client (the value shown then differs from the one simulated)
            h = g.add_text(label, initial_value=self._locked_text(c, value), disabled=True,
                           hint=self._L("locked_hint"), multiline=c.kind == "law")
            self._handles[c.key] = h
            self._locked[c.key] = h

            @h.on_update
            def _(event) -> None:  # a client that edits it anyway: the session refuses, the text comes back
                if event.client is None:
                    return
                problems = self.session.apply({c.key: _dotted(self.session.cfg, c.key)})

                def refused() -> None:
                    self._show_problems(problems)
                    h.value = self._locked_text(c, _dotted(self.session.cfg, c.key))
                self._later(refused, source=h)
            return h
        if c.kind == "slider":
            lo, hi = c.range(cfg)
            cur = _finite(value, lo / c.scale if lo is not None else 0.0) * c.scale
            lo2, hi2 = min(lo, cur), max(hi, cur)
            step = c.step or (hi2 - lo2) / 100
            cur = min(max(round(cur / step) * step, lo2), hi2)
            h = g.add_slider(label, min=lo2, max=hi2, step=step, initial_value=cur, hint=hint)
            self._on(h, c, lambda v: float(v) / c.scale)
        elif c.kind == "choice":
            labels = tuple(ch.label(self.lang) for ch in c.choices)
            h = g.add_dropdown(label, labels, initial_value=c.choice_label(value, self.lang), hint=hint)
            self._on(h, c, lambda v: next(ch.value for ch in c.choices if ch.label(self.lang) == v))
        elif c.kind == "toggle":
            h = g.add_checkbox(label, initial_value=bool(value), hint=hint)
            self._on(h, c, bool)
        elif c.kind == "number":
            shown = value if value is not None else self._designed(c)
            # the box's step sets its decimals (viser: precision from the step): left to viser, a box made while
            # the design was computed (value 0) kept 0 decimals and showed K_p 191,62 as 192 and T_i 2,735 ms as 3
            h = g.add_number(label, _finite(shown) * c.scale, hint=hint, step=c.step or NUMBER_STEP,
                             visible=shown is not None)  # hidden while the design is computed
            if shown is None:
                wait = (("design_hidden_free" if self.session.conceal_free else "design_hidden")
                        if self.session.conceal_design else "design_wait")
                self._pending[c.key] = g.add_markdown(f"{label}: *{self._L(wait)}*")
            self._on(h, c, lambda v: float(v) / c.scale)
        elif c.kind == "numbers":
            shown = value if value is not None else None
            h = g.add_text(label, initial_value=self._numbers_text(shown), hint=hint or self._L("numbers_hint"))

            def parse(text: str, c=c):
                vals = parse_numbers(text, c.count)
                if not vals:
                    return None
                if c.count == 1:
                    if len(vals) != 1:
                        raise ValueError(self._L("one_number"))
                    return vals[0]
                return vals
            self._on(h, c, parse)
        else:  # pragma: no cover - the table's kinds are checked by tests
            raise ValueError(f"unknown control kind {c.kind!r}")
        self._handles[c.key] = h
        return h

    # -- the student's own controller ----------------------------------------------------------
    def _build_law_editor(self, g, items: list[Control]) -> None:
        """The law's editor: the text, what it sets, Apply / Example / Back, and its refusal inline.

        Nothing is applied while the student types: Apply compiles the text (a refused law changes
        nothing and the previous controller keeps running) and shows the line it refuses.
        """
        ses = self.session
        by_key = {c.key: c for c in items}
        src_c, out_c = by_key["law.source"], by_key.get("law.output")
        g.add_markdown(self._L("law_help"))
        if not ses.is_open("law.source"):  # a worksheet step shows its law, locked
            for c in (out_c, src_c):
                if c is not None:
                    self._control(g, c)
            return
        out = None
        if out_c is not None:
            out = g.add_dropdown(self._label(out_c), tuple(ch.label(self.lang) for ch in out_c.choices),
                                 initial_value=out_c.choice_label(ses.cfg.law.output, self.lang),
                                 hint=out_c.hint(self.lang) or self._L("law_output_hint"))
            self._handles["law.output"] = out
        text = g.add_text(self._label(src_c), initial_value=ses.cfg.law.source, multiline=True,
                          hint=src_c.hint(self.lang))
        self._handles["law.source"] = text
        actions = (self._L("law_apply"), self._L("law_example"), self._L("law_remove"))
        buttons = g.add_button_group(self._L("law_actions"), actions)
        self._handles["law_buttons"] = buttons
        status = g.add_markdown(self._law_status())
        self._handles["law_status"] = status

        @buttons.on_click
        def _(event) -> None:
            ses.touch()
            try:
                which = event.target.value
                if which == actions[0]:  # compiled here, on the callback thread (seconds at most), not on the writer
                    output = "v"
                    if out is not None and out_c is not None:
                        output = next(ch.value for ch in out_c.choices if ch.label(self.lang) == out.value)
                    code = text.value
                    problems = self._apply({"law.source": code, "law.output": output}, source=buttons)
                    self._later(lambda: setattr(status, "content", self._law_status(problems, code)), source=buttons)
                elif which == actions[1]:
                    def example() -> None:
                        text.value = example_law(ses.preset)
                        status.content = self._law_status() + "  \n" + self._L("law_example_loaded")
                    self._later(example, source=buttons)
                elif which == actions[2]:
                    self._apply({"law.source": ""}, source=buttons)
                    self._later(lambda: setattr(status, "content", self._law_status()), source=buttons)
            except Exception:  # never let a callback take the lab down; the student learns it did nothing
                log.exception("law editor")
                self._later(lambda: setattr(status, "content", self._law_status() + "  \n" + self._L("law_failed")),
                            source=buttons)

    def _law_status(self, problems: list[str] | None = None, source: str = "") -> str:
        """What runs now, or why the text was refused: the line quoted, a caret under the column."""
        if problems:
            lines = [self._L("law_refused")]
            code = source.split("\n")
            for p in problems:
                p = p.removeprefix("law.source: ")
                lines.append(f"- {p}")
                m = re.match(r"(?:line|linha) (\d+), (?:column|coluna) (\d+)", p)
                if m and 1 <= int(m.group(1)) <= len(code):
                    n, col = int(m.group(1)), int(m.group(2))
                    quoted = code[n - 1][:120]
                    lines.append(f"\n```\n{n:>3} | {quoted}\n      {' ' * (col - 1)}^\n```")
            return "\n".join(lines)
        law = self.session.cfg.law
        if law.source.strip():
            return self._L("law_in_use", n=len(law.source.strip().splitlines()), out=law.output)
        return self._L("law_builtin")

    def _locked_text(self, c: Control, value) -> str:
        """What a locked control shows: its value as read (a law: its whole text, to read, not to edit)."""
        return (value or "") if c.kind == "law" else self._shown(c, value)

    def _label(self, c: Control) -> str:
        return f"{c.label(self.lang)} [{c.unit}]" if c.unit else c.label(self.lang)

    def _shown(self, c: Control, value) -> str:
        if value is None and c.designed:
            value = self._designed(c)
            if value is None:
                return self._L("design_wait")
        return c.shown(value, self.lang)

    def _numbers_text(self, vals) -> str:
        if vals is None:
            return ""
        vals = vals if isinstance(vals, (list, tuple)) else [vals]
        return "; ".join(format_number(float(v), self.lang, 6) for v in vals)

    def _designed(self, c: Control):
        """The value a control shows while its field is None: the design's (or the plant's) value."""
        if not c.designed or (self.session.conceal_design and not c.designed.startswith("plant.")):
            return None
        if c.designed.startswith("plant."):
            return _dotted(self.session.cfg, c.designed)
        cur: Any = self.session.design
        for part in ("gains." + c.designed if c.designed == "prefilter_tau" else c.designed).split("."):
            if part == "prefilter_tau":
                cur = ((cur or {}).get("prefilter") or {}).get("tau")
                break
            if not isinstance(cur, dict):
                return None
            cur = cur.get(part)
        if isinstance(cur, (int, float)) and not isinstance(cur, bool) and math.isfinite(cur):
            return float(cur)
        if isinstance(cur, list) and all(isinstance(v, (int, float)) for v in cur):
            return cur
        return None

    def _paper_check_lines(self, entries: list) -> list[str]:
        """The check against the source: ✔/✘, quantity, printed, ours, and why where they differ."""
        if not entries:
            return []
        L = self.lang
        out = ["", f"**{self._L('paper_check')}**", "",
               f"| | {self._L('pc_quantity')} | {self._L('pc_printed')} | {self._L('pc_ours')} | {self._L('pc_why')} |",
               "|---|---|---|---|---|"]
        for e in entries:
            if not isinstance(e, dict):
                continue
            ok = e.get("agrees")
            mark = "✔" if ok else ("✘" if ok is False else "·")
            printed = str(e.get("paper", "")).replace(",", ".") if L == "en" else str(e.get("paper", ""))
            comp = e.get("computed")
            ours = format_number(comp, L, 5) if isinstance(comp, (int, float)) and not isinstance(comp, bool) else str(comp)
            unit = e.get("unit") or ""
            note = (_entry_text(e, "note", L) or "").replace("|", "/")
            q = str(_entry_text(e, "quantity", L) or "").replace("|", chr(92) + "|")  # a |z| would split the cell
            out.append(f"| {mark} | {q} | {printed} {unit} | {ours} {unit} | {note} |")
        return out

    def reveal_design(self) -> None:
        """The step's concealed values may be shown now: the design panel and the gains again (on the writer)."""
        self._design_shown = _UNSEEN
        self.refresh_design()  # also fills the gains that showed "hidden in this step"

    def _show_designed_values(self) -> None:
        """Controls whose field is None show the design's value once it is known."""
        cfg = self.session.cfg
        for c in controls_for(cfg):
            if not c.designed or _dotted(cfg, c.key) is not None:
                continue
            h = self._handles.get(c.key)
            v = self._designed(c)
            if h is None or v is None or is_removed(h):
                continue
            if c.key in self._locked:
                h.value = c.shown(v, self.lang)
            elif c.kind == "number":
                h.value = float(v) * c.scale
                h.visible = True
                note = self._pending.pop(c.key, None)
                if note is not None:
                    note.visible = False

    def _designed_button(self, g, group: str) -> None:
        keys = DESIGNED_GAINS[group]
        b = g.add_button(self._L("designed_gains"), icon=viser.Icon.REFRESH,
                         disabled=not all(self.session.is_open(k) for k in keys))
        self._handles[f"designed:{group}"] = b

        @b.on_click
        def _(_e) -> None:
            if all(self.session.is_open(k) for k in keys):
                self._apply({k: None for k in keys}, source=b)

    def _build_reference_tab(self, g, cfg) -> None:
        if not any(c.tab == "reference" for c in controls_for(cfg)):  # a regulator, or the open loop
            g.add_markdown(self._L("no_reference_regulator" if cfg.architecture == "ts_fuzzy" else "no_reference_open"))
            return
        self._build_controls(g, cfg, "reference")

    def _build_disturbance_tab(self, g, cfg) -> None:
        ses = self.session
        poke_keys = ("disturbance.pulse_force", "disturbance.pulse_start", "disturbance.pulse_duration")
        if controls_for(cfg) and any(c.key == "disturbance.vibration_amplitude" for c in controls_for(cfg)):
            with g.add_folder(self._L("poke")):
                f = g.add_slider(self._L("pulse_force"), min=-50.0, max=50.0, step=0.5, initial_value=10.0)
                d = g.add_slider(self._L("pulse_duration"), min=1.0, max=100.0, step=1.0, initial_value=10.0)
                self._handles["pulse_force"], self._handles["pulse_duration"] = f, d
                locked = not all(ses.is_open(k) for k in poke_keys)
                b = g.add_button(self._L("poke"), icon=viser.Icon.HAND_FINGER, disabled=locked,
                                 hint=self._L("locked_hint") if locked else None)
                self._handles["poke"] = b

                @b.on_click
                def _(_e) -> None:
                    ses.touch()
                    problems = ses.poke(f.value * 1e-3, d.value * 1e-3)
                    self._later(lambda: self._show_problems(problems), source=b)
        self._build_controls(g, cfg, "disturbance")

    # -- plots ------------------------------------------------------------------------------------
    def _build_plots(self, g, cfg) -> None:
        self._plot_stamp = self._spectrum_stamp = None  # new plot handles: fill them at the next frame
        self._yrange.clear()
        ses = self.session
        freeze = g.add_checkbox(self._L("plots_freeze"), initial_value=self._frozen, hint=self._L("plots_freeze_hint"))
        self._handles["plots_freeze"] = freeze

        def set_frozen(v):
            self._frozen = bool(v)
            self._plot_stamp = None  # thawed: draw at once
        self._on(freeze, None, set_frozen)
        windows = {f"{w:g} s": w for w in PLOT_WINDOWS if w <= self.settings.history_seconds}
        win = g.add_dropdown(self._L("plots_window"), tuple(windows),
                             initial_value=next((k for k, w in windows.items() if w == ses.plot_window), tuple(windows)[0]),
                             hint=self._L("plots_window_hint"))
        self._handles["plots_window"] = win
        self._on(win, None, lambda v: ses.set_plot_window(windows[v]))
        comp = g.add_checkbox(self._L("plots_compare"), initial_value=self._compare, hint=self._L("plots_compare_hint"))
        self._handles["plots_compare"] = comp

        def set_compare(v):
            self._compare = bool(v)
            self._plot_stamp = None
        self._on(comp, None, set_compare)
        empty = np.zeros(2)
        # the cursor shows every curve's value where the mouse is, and a drag zooms (a frozen plot holds it)
        common = dict(scales={"x": {"time": False, "auto": True}}, height=150, padding=(6, 16, 0, 0),
                      cursor={"show": True, "drag": {"x": True, "y": False}}, legend={"show": True, "live": True})
        xs = {"label": "t [s]"}

        def series(*specs):
            return ({"label": "t [s]"},) + tuple({"label": lab, "stroke": col, "width": w} for lab, col, w in specs)

        vmax = float(cfg.limits.v_max)
        current = cfg.architecture == "cascade" and cfg.outer.kind == "none"
        xunit = "x [m]" if not current else "x [mm]"
        del xs, xunit
        self._plots["x"] = g.add_uplot((empty, empty, empty, empty),
                                       series(("x", "#1f5fbf", 2), ("x_ref", "#d62828", 1.5))
                                       + (self._prev_series(self._prev["label"] if self._prev else None),),
                                       title=self._L("plot_x"), **common)
        self._plots["i"] = g.add_uplot((empty, empty, empty), series(("i", "#c46a1f", 2), ("i_ref", "#7a3db8", 1.5)),
                                       title=self._L("plot_i"), **common)
        vcommon = dict(common)
        vcommon["scales"] = {"x": {"time": False, "auto": True}, "y": {"auto": False, "range": [-1.15 * vmax, 1.15 * vmax]}}
        self._plots["v"] = g.add_uplot((empty, empty, empty, empty),
                                       series(("v", "#2a9d4b", 2), ("+v_max", "#888888", 1), ("-v_max", "#888888", 1)),
                                       title=self._L("plot_v"), **vcommon)
        self._plots["u"] = g.add_uplot((empty, empty), series(("u", "#444444", 1.5)), title=self._L("plot_u"), **common)

    def _build_measure_panel(self, g) -> None:
        """The Measurements tab: the eq. 80 powers, peaks, means, frequencies, step figures and
        contacts over a window the student sees and sets (default: since the last change or reset)."""
        ses = self.session
        self._measure_stamp = None
        self._handles["measure_md"] = g.add_markdown(self._L("measure_wait"))
        t0 = g.add_number(self._L("window_from"), 0.0, min=0.0, step=0.001)  # 1 ms: a window like 0.12-0.165 s (pabst-1) was rounded to 0.16
        t1 = g.add_number(self._L("window_to"), 0.0, min=0.0, step=0.001, hint=self._L("window_to_hint"))
        self._handles["window_from"], self._handles["window_to"] = t0, t1
        b = g.add_button_group(self._L("window"), (self._L("window_set"), self._L("window_now"), self._L("window_all")))
        self._handles["window_buttons"] = b

        @b.on_click
        def _(event) -> None:
            ses.touch()
            v, a, z = event.target.value, float(t0.value), float(t1.value)

            def pressed() -> None:
                if v == self._L("window_set"):
                    if z and z <= a:
                        self._show_problems([self._L("window_bad")])
                        return
                    ses.set_measure_window(a, z or None)
                elif v == self._L("window_now"):
                    ses.set_measure_window(None, from_now=True)
                else:
                    ses.set_measure_window(0.0, None)
                self._show_problems([])
                self._measure_stamp = None
                self._push_measurements()
            self._later(pressed, source=b)

    def _push_measurements(self) -> None:
        from maglev.measurements import READOUT_BY_KEY

        md = self._handles.get("measure_md")
        if md is None:
            return
        m = self.session.measurements()
        t0, t1 = m.pop("window")
        why = m.pop("why", {})
        L = self.lang
        head = self._L("window_shown", t0=format_number(t0, L, 4), t1=format_number(t1, L, 4))
        if "error" in m:
            kind, _, at = m["error"].partition(":")
            lines = [head, "", self._L("window_" + kind if kind in ("gone", "not_yet") else "measure_wait",
                                       t=format_number(float(at or 0), L, 4))]
        else:
            lines = [head, "", f"| {self._L('measure_what')} | {self._L('measure_value')} |", "|---|---|"]
            for key, v in m.items():
                r = READOUT_BY_KEY[key]
                val = (self._L("why_" + why[key]) if key in why else "—") if v is None else \
                    f"{format_number(v * r.scale, L, 4)} {r.unit}".strip()
                lines.append(f"| {r.label(L).replace('|', chr(92) + '|')} | <span data-measure='{key}'>{val}</span> |")
        set_markdown(md, "\n".join(lines))

    def _build_design_panel(self, g, cfg) -> None:
        self._handles["design_md"] = g.add_markdown(self._L("design_wait"))
        empty = np.ones(2)
        self._plots["bode"] = g.add_uplot(
            (np.array([1.0, 10.0]), empty * 0), ({"label": "f [Hz]"}, {"label": "|L| [dB]", "stroke": "#1f5fbf", "width": 2}),
            title=self._L("bode"), height=170, scales={"x": {"time": False, "distr": 3}},
            cursor={"show": True}, legend={"show": True, "live": True})
        self._plots["bode_phase"] = g.add_uplot(
            (np.array([1.0, 10.0]), empty * 0, empty * -180.0),
            ({"label": "f [Hz]"}, {"label": "∠L [°]", "stroke": "#1f5fbf", "width": 2},
             {"label": "−180°", "stroke": "#d62828", "width": 1}),
            title=self._L("bode_phase"), height=150, scales={"x": {"time": False, "distr": 3}},
            cursor={"show": True}, legend={"show": True, "live": True})
        self._handles["zplane"] = g.add_html("", visible=False)
        names = tuple(n for n in ("x", "i", "v", "u", "x_ref", "i_ref", "e_x", "e_i") if n in self.session.history.names)
        sp = g.add_dropdown(self._L("spectrum_signal"), names or ("x",),
                            initial_value=self.session.spectrum_signal if self.session.spectrum_signal in names else names[0])
        self._handles["spectrum_signal"] = sp

        def set_sig(v):
            self.session.set_spectrum_signal(v)
            self._last_spectrum = 0.0
        self._on(sp, None, set_sig)
        self._plots["spectrum"] = g.add_uplot(
            (np.array([1.0, 10.0]), empty, empty), ({"label": "f [Hz]"}, {"label": "|Y| [dB]", "stroke": "#c46a1f", "width": 1.5},
                                             {"label": self._L("nyquist"), "stroke": "#d62828", "width": 1}),
            title=self._L("spectrum"), height=170, scales={"x": {"time": False, "distr": 3}},
            cursor={"show": False}, legend={"show": True, "live": False})

    # ------------------------------------------------------------------------------------
    # per frame
    # ------------------------------------------------------------------------------------
    def _readout_text(self) -> str:
        ses = self.session
        r = ses.readout()
        st = ses.status
        if getattr(ses, "ended", False) and not ses.running:  # a step's run length reached: Rodar starts again
            paused = self._L("run_ended", s=_fmt(ses.run_length, lang=self.lang))
        else:
            paused = self._L("idle_paused" if ses.idle_paused else "paused")
        word = self._L(st) if ses.running or st in ("diverged", "law_stopped") else f"{self._L(st)} · {paused}"
        color = {"tracking": "green", "open_loop": "gray", "off_reference": "orange", "saturated": "orange", "on_coil": "orange", "fell": "red",
                 "diverged": "red", "law_stopped": "red"}.get(st, "gray")
        x = r.get("x")
        xr = r.get("x_ref")
        xs = _fmt(x * 1e3 if x is not None else None, lang=self.lang) + " mm"
        xrs = _fmt(xr * 1e3 if xr is not None else None, lang=self.lang) + " mm"
        if st == "open_loop" or (st in ("on_coil", "fell") and getattr(ses.cfg.inner, "open_loop_x_e", None) is not None
                                 and ses.cfg.architecture == "cascade"):
            xrs = self._L("no_reference")  # the open loop holds a voltage: the x_ref column is not a reference
        text = (f"{self._L('status')}: <b style='color:{color}' data-status='{st}'>{word}</b>  \n"
                f"t = {_fmt(ses.sim.time, 5, lang=self.lang)} s · x = {xs} · x_ref = {xrs}")
        if not ses.conceal_design:  # at rest i, v and u are the equilibrium values questions ask to compute
            text += (f"  \ni = {_fmt(r.get('i'), lang=self.lang)} A · v = {_fmt(r.get('v'), lang=self.lang)} V"
                     f" · u = {_fmt(r.get('u'), lang=self.lang)}")
        if ses.cpu_limited and ses.running:
            text += f"  \n<span data-cpu-limited='1'>{self._L('cpu_limited', pct=f'{ses.speed:.0%}')}</span>"
        if ses.restarted is not None and time.monotonic() - ses.restarted < RESTART_NOTICE:
            text += f"  \n<span data-restarted='1'>{self._L('restarted')}</span>"
        if self.slow is not None and ses.running:
            rate = format_number(round(self.slow), self.lang)
            text += (f"  \n<span data-slow-client='{self.slow:.1f}'>"
                     f"{self._L('slow_client', rate=rate, full=format_number(self.settings.frame_rate, self.lang))}</span>")
        return text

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
        self._count_rate(now)
        undrawn = (self.frames - self._acked >= FRAME_WINDOW if self._acked is not None
                   else not self.local and now - self.opened >= NO_ACK_GRACE)
        if undrawn and now - self._last_sent < ACK_PROBE:
            self.held += 1  # the browser has not drawn the last frames: this one would queue behind them
            return
        self._last_sent = now
        ses = self.session
        if self._built_version != ses.version:
            self._keep_previous()
            self._sync_controls()
        if ses.design is not self._design_shown or ses.design_error is not self._error_shown:  # a design finished
            self.refresh_design()
        plot_period, readout_period = 1.0 / self.settings.plot_rate, 1.0 / self.settings.readout_rate
        if self.slow is not None:  # a lagging browser: its frames go to the sphere, the dearer plots and text less often
            plot_period = max(plot_period, SLOW_PLOT_FRAMES / max(self.slow, 0.5))
            readout_period = max(readout_period, SLOW_READOUT_FRAMES / max(self.slow, 0.5))
        plots_due = not self._frozen and now - self._last_plot >= plot_period - 1e-3
        if plots_due:
            stamp = ses.record_stamp()
            if stamp == self._plot_stamp:  # nothing new to draw (paused, or a frame without a step)
                plots_due = False
                self._last_plot = now
            else:
                self._plot_stamp = stamp
        with batch.frame(self.client) if batch is not None else self.client.atomic():
            lay = self.layout
            if plots_due:
                block = ses.plot_block(self.settings.plot_points, _PLOT_COLUMNS)
                self._last_plot = now
                last = dict(zip(_PLOT_COLUMNS, map(float, block[-1]))) if len(block) else {}
            else:
                last = ses.readout()
            x = last.get("x", math.nan)
            if math.isfinite(x) and x != self._last_x:
                self._last_x = x
                set_position(self._sphere, (0.0, 0.0, -lay.depth(x)))
            xr = last.get("x_ref", math.nan)
            if math.isfinite(xr) and xr != self._last_xr and not self._current_ref:
                self._last_xr = xr
                set_position(self._ref, (0.0, 0.0, -lay.depth(xr)))
            if plots_due and len(block):
                self._push_plots(block)
            if now - self._last_readout >= readout_period:
                self._last_readout = now
                set_markdown(self._handles["readout"], self._readout_text())
            # a lab a student is using refreshes its Medições every MEASURE_PERIOD, one only watched every
            # MEASURE_IDLE_PERIOD, and all the panels of this process share a CPU budget (manager): a
            # refresh over a 10 s window costs 15-25 ms, 60 sessions every 2 s would take 0.6 of a core
            active = time.monotonic() - ses.last_input < MEASURE_ACTIVE
            base = MEASURE_PERIOD if active else MEASURE_IDLE_PERIOD
            # the budget's period (it counts the sessions under the manager's lock) only once the base one passed
            if now - self._last_measure >= base and now - self._last_measure >= self.manager.measure_period(base):
                self._last_measure = now
                stamp = (ses.record_stamp(), ses.window())
                if stamp != self._measure_stamp:
                    self._measure_stamp = stamp
                    c0 = time.thread_time()
                    self._push_measurements()
                    self.manager.note_measure_cost(time.thread_time() - c0)
            if now - self._last_spectrum >= self.settings.spectrum_period:
                self._last_spectrum = now
                stamp = (ses.record_stamp(), ses.spectrum_signal)
                if stamp != self._spectrum_stamp:
                    self._spectrum_stamp = stamp
                    self._push_spectrum()
            self.frames += 1
            if self._ack is not None:
                set_gui_value(self._ack, self.frames)

    def _push_plots(self, block: np.ndarray) -> None:
        """The four live plots from one block of rows (columns :data:`_PLOT_COLUMNS`).

        Time stays float64 (a long session's t needs it); the curves go as float32, half the bytes
        through viser and the relay (a plot's pixel is far coarser than float32's 1e-7).
        """
        if not np.isfinite(block).all():  # a signal a model does not have; never a NaN on screen
            block = np.where(np.isfinite(block), block, 0.0)
        t_ = np.ascontiguousarray(block[:, 0])
        y = (block[:, 1:] * _PLOT_SCALE).astype(np.float32).T.copy()  # one row per curve, contiguous
        x, xr, i, ir, v, u = y
        ses = self.session
        self._x_drawn = (dict(ses.overrides), ses.cfg, t_, x)
        prev = x  # no previous run: drawn under this run's x, hidden by it
        if self._compare and self._prev is not None and len(t_) > 1:
            ref = ses.cfg.reference
            period = 1.0 / ref.frequency if ref.kind in ("sine", "square", "triangle") and ref.frequency > 0 else None
            prev = overlay(t_, self._prev["t"], self._prev["x"], period)
        self._follow_axis("x", x, xr, *((prev,) if prev is not x else ()), min_span=MIN_SPAN["x"])
        self._follow_axis("i", i, ir, min_span=MIN_SPAN["i"])
        self._follow_axis("u", u, min_span=MIN_SPAN["u"])
        set_uplot_data(self._plots["x"], (t_, x, xr, prev))
        set_uplot_data(self._plots["i"], (t_, i, ir))
        vmax = float(self.session.cfg.limits.v_max)
        lim = self._vlim
        if lim is None or lim[0] != vmax or len(lim[1]) != len(t_):
            if lim is None or lim[0] != vmax:  # the axis follows the limit (at 5 V: +-5.75 V, not +-57.5)
                self._set_yrange("v", -1.15 * vmax, 1.15 * vmax)
            lim = self._vlim = (vmax, np.full(len(t_), vmax, np.float32), np.full(len(t_), -vmax, np.float32))
        set_uplot_data(self._plots["v"], (t_, v, lim[1], lim[2]))
        set_uplot_data(self._plots["u"], (t_, u))

    def _prev_series(self, label: str | None = None) -> dict:
        return {"label": label or self._L("plot_previous"), "stroke": "#8c959f", "width": 1.5, "dash": (6.0, 4.0)}

    def _keep_previous(self) -> None:
        """A setting changed: the x the plot showed becomes "the previous run", named by what it had."""
        if self._x_drawn is None:
            return
        old, old_cfg, t_, x = self._x_drawn
        new = self.session.overrides
        changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        if not changed:
            return  # a reset, a preset's own change: nothing to compare
        if "law.source" in changed:  # "antes (a sua lei, 12 linhas)": what it set goes with the law
            changed = [k for k in changed if k != "law.output"]
        from maglev.controls import setting_text

        try:
            said = "; ".join(setting_text(k, _dotted(old_cfg, k), self.lang, old_cfg) for k in changed[:3])
            label = self._L("plot_previous_was", what=said)
        except (AttributeError, TypeError, ValueError):  # a key the configuration has no field for
            label = self._L("plot_previous")
        self._prev = {"t": np.array(t_), "x": np.array(x), "label": label}
        self._x_drawn = None
        plot = self._plots.get("x")
        if plot is not None:
            plot.series = tuple(plot.series[:3]) + (self._prev_series(label),)

    def _follow_axis(self, name: str, *curves: np.ndarray, min_span: float) -> None:
        """The y axis of a plot around its curves, never narrower than ``min_span`` (a micrometre
        ripple is not drawn full height), sent only when the curves leave it or fill less than a quarter."""
        lo = float(min(np.min(c) for c in curves))
        hi = float(max(np.max(c) for c in curves))
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return
        span = max(hi - lo, min_span)
        cur = self._yrange.get(name)
        if cur is not None and cur[0] <= lo and hi <= cur[1] and (cur[1] - cur[0]) <= 4 * span:
            return
        mid = 0.5 * (lo + hi)
        self._set_yrange(name, mid - 0.6 * span, mid + 0.6 * span)

    def _set_yrange(self, name: str, lo: float, hi: float) -> None:
        plot = self._plots.get(name)
        if plot is None:
            return
        self._yrange[name] = (lo, hi)
        plot.scales = {"x": {"time": False, "auto": True}, "y": {"auto": False, "range": [lo, hi]}}

    def _push_spectrum(self) -> None:
        s = self.session.spectrum(seconds=self.settings.spectrum_seconds)
        f, a = s["f"], s["amplitude"]
        sel = (f > 0) & np.isfinite(a)
        f, a = f[sel], a[sel]
        if len(f) < 2:
            return
        if len(f) > 600:  # thin on a log axis: keep every point at low f, fewer at high f
            idx = np.unique(np.round(np.logspace(0, np.log10(len(f) - 1), 600)).astype(int))
            f, a = f[idx], a[idx]
        db = 20 * np.log10(np.maximum(a, 1e-15))
        floor = max(float(db.min()), float(db.max()) - 120.0)
        db = np.maximum(db, floor)
        # the controller's Nyquist frequency f0/2 as a spike: what lies beyond it aliases
        nyq = np.full_like(f, floor)
        nyq[int(np.argmin(np.abs(f - self.session.cfg.sampling.f0 / 2)))] = float(db.max())
        set_uplot_data(self._plots["spectrum"], (f, db, nyq))

    def _sync_controls(self, write: bool = True) -> None:
        """After a change from elsewhere (another tab of this session, a reset), show the current values.

        Only a control whose configured value moved since it was last shown is written: under load a
        student's move sat in the widget while the frame thread synced the other control's change, and
        writing the old value over it made its callback apply the old value (a 2 mm amplitude ran as 5).
        ``write=False`` (a fresh build) only notes what the widgets show.
        """
        self._built_version = self.session.version
        cfg = self.session.cfg
        for c in controls_for(cfg):
            h = self._handles.get(c.key)
            if h is None or is_removed(h):
                continue  # no widget, or removed by a rebuild (a preset switch)
            v = _dotted(cfg, c.key)
            try:
                if c.key in self._locked:
                    want: Any = self._locked_text(c, v)
                elif c.kind in ("slider", "number"):
                    v = v if v is not None else self._designed(c)
                    if v is None:
                        continue
                    want = float(v) * c.scale
                elif c.kind == "choice":
                    want = c.choice_label(v, self.lang)
                elif c.kind == "toggle":
                    want = bool(v)
                elif c.kind == "law":
                    want = v or ""
                else:
                    want = self._numbers_text(v)
                if self._seen.get(c.key, _UNSEEN) == want:
                    continue  # the configuration did not move: the widget may hold a move in flight
                self._seen[c.key] = want
                if not write:
                    continue
                if c.kind in ("slider", "number") and c.key not in self._locked:
                    if abs(float(h.value) - want) <= 0.5 * (c.step or 0.0) + 1e-12 * abs(float(h.value)):
                        continue
                if h.value != want:
                    h.value = want
            except Exception:  # a value the widget cannot show: leave it
                log.debug("sync %s", c.key, exc_info=True)

    # ------------------------------------------------------------------------------------
    # design panel
    # ------------------------------------------------------------------------------------
    def refresh_design(self) -> None:
        ses = self.session
        rep, err = ses.design, ses.design_error
        if rep is self._design_shown and err is self._error_shown:
            return
        self._design_shown, self._error_shown = rep, err
        md = self._handles.get("design_md")
        if md is None:
            return
        if rep is None:
            md.content = (f"*{self._L('design_failed')}*: `{err}`") if err else f"*{self._L('design_wait')}*"
            return
        zp = self._handles.get("zplane")
        if ses.conceal_design:  # a question of this step asks for these values: the student computes them
            md.content = f"*{self._L('design_concealed_free' if ses.conceal_free else 'design_concealed')}*"
            if zp is not None:
                zp.visible = False
            return
        if zp is not None:
            g_ = rep.get("gains") or {}  # the T0 the report was designed at (the config may be newer)
            T0 = (g_.get("inner") or {}).get("T0") or g_.get("T0") or ses.cfg.sampling.T0
            svg = zplane_svg(rep.get("poles") or {}, T0, self.lang)
            zp.content = f"<b>{self._L('zplane_title')}</b>{svg}" if svg else ""
            zp.visible = svg is not None
        x_e = ((rep.get("gains") or {}).get("inner_spec") or {}).get("x_e")
        if isinstance(x_e, (int, float)) and math.isfinite(x_e):
            self.layout.x_e = float(x_e)
            self._eq.position = (0.0, 0.0, -self.layout.depth(float(x_e)))
            self._eq.visible = self._eq_label.visible = True
        lines = []
        poles = rep.get("poles") or {}
        if poles:
            lines.append(f"**{self._L('poles')}**")
            for name, ps in poles.items():
                vals = [_pole(p, self.lang) for p in (ps if isinstance(ps, (list, tuple)) else [ps])[:6]]
                vals = [v for v in vals if v is not None]
                if vals:
                    sep = "; " if self.lang == "pt" else ", "  # a decimal comma inside each pole
                    lines.append(f"- {name_of(name, self.lang)}: {sep.join(vals)}")
                    z = _largest_z(ps) if name.endswith("_z") else None
                    if z is not None:
                        verdict = self._L("z_stable") if z < 1.0 else self._L("z_unstable")
                        lines.append(f"  - {self._L('z_max', z=_fmt(z, 4, lang=self.lang), verdict=verdict)}")
        figs = rep.get("figures") or {}
        steps = {k: v for k, v in figs.items() if isinstance(v, dict) and "overshoot" in v}
        for name, f in steps.items():
            lines.append("")
            lines.append(f"**{self._L('step_figures')}** ({name_of(name, self.lang)}): "
                         f"Mp = {_fmt(_pct(f.get('overshoot')), 3, lang=self.lang)} %, t_r = {_fmt(_ms(f.get('rise_time')), 3, lang=self.lang)} ms, "
                         f"t_s = {_fmt(_ms(f.get('settling_time')), 3, lang=self.lang)} ms")
        gains = rep.get("gains") or {}
        lines.append("")
        for loop in ("inner", "outer"):
            gl = gains.get(loop)
            if isinstance(gl, dict) and "kp" in gl:
                lines.append(f"- {self._L('loop_' + loop)}: K_p = {_fmt(gl.get('kp'), lang=self.lang)}, T_i = {_fmt(_ms(gl.get('ti')), lang=self.lang)} ms,"
                             f" T_d = {_fmt(_ms(gl.get('td')), lang=self.lang)} ms")
        self._show_designed_values()
        if rep.get("problems"):
            said = rep.get("problems_pt") if self.lang == "pt" and len(rep.get("problems_pt") or []) == len(rep["problems"]) \
                else rep["problems"]
            lines.append("⚠ " + "; ".join(map(str, said)))
        bode_name, bode = next(((k, v) for k, v in figs.items() if isinstance(v, dict) and "omega" in v
                                and "magnitude_db" in v), (None, None))
        if bode is not None:
            lines.append("")
            lines.append(f"**Bode** ({name_of(bode_name, self.lang)})")
            lines += [f"- {line}" for line in self._margin_lines(bode)]
        lines += self._as_built_lines(figs, bode, poles)
        lines += self._paper_check_lines(rep.get("paper_check") or [])
        md.content = "\n".join(lines) or "—"
        if bode is not None:
            w = np.asarray(bode["omega"], dtype=float) / (2 * np.pi)
            m = np.asarray([v if v is not None else np.nan for v in bode["magnitude_db"]], dtype=float)
            ph = np.asarray([v if v is not None else np.nan for v in bode.get("phase_deg") or [np.nan] * len(w)],
                            dtype=float)
            ok = np.isfinite(w) & np.isfinite(m) & (w > 0)
            if ok.sum() >= 2:
                self._plots["bode"].data = (w[ok], m[ok])
                okp = ok & np.isfinite(ph)
                if okp.sum() >= 2:
                    self._plots["bode_phase"].data = (w[okp], ph[okp], np.full(int(okp.sum()), -180.0))

    def _as_built_lines(self, figs: dict, bode: dict | None, poles: dict) -> list[str]:
        """The outer loop as designed (on 1/s^2) beside the loop as simulated (maglev/design/as_built.py): a
        table, then what differs in words."""
        built = figs.get("outer_as_built")
        if not isinstance(built, dict) or not bode:
            return []
        L = self.lang
        samp = built.get("outer_sampled") or {}

        def margin(pm, f):
            ok = isinstance(pm, (int, float)) and math.isfinite(pm)
            return f"{_fmt(pm, 3, lang=L)}° @ {_fmt(f, 3, lang=L)} Hz" if ok else "—"

        def ms(v):
            ok = isinstance(v, (int, float)) and math.isfinite(v)
            return f"{_fmt(v * 1e3, 3, lang=L)} ms" if ok else "—"

        def pair(ps):
            cs = [complex(v) if not isinstance(v, dict) else complex(v.get("re", 0), v.get("im", 0)) for v in ps or []
                  if v is not None]
            cs = [c for c in cs if c.imag > 1e-9]
            if not cs:
                return "—"
            c = max(cs, key=lambda v: v.real)
            return f"{_pole(c, L)} (ζ = {_fmt(-c.real / abs(c), 2, lang=L)})"

        step_d = figs.get("outer_step") or {}
        step_b = built.get("step") or {}
        wgc = bode.get("w_gain_crossover")
        designed_pm = margin(bode.get("phase_margin_deg"), wgc / (2 * math.pi) if isinstance(wgc, (int, float)) else None)
        law = built.get("law") or {}
        at_v = law.get("output") == "v"  # a law that is the whole controller: its one loop, broken at v
        rows = [(self._L("ab_pm_v" if at_v else "ab_pm"), "—" if at_v else designed_pm,
                 margin(samp.get("phase_margin_deg"), samp.get("crossover_hz"))),
                (self._L("ab_pair"), pair(poles.get("outer_analog")), pair([built.get("outer_pair")])),
                (self._L("ab_ts"), ms(step_d.get("settling_time")), ms(step_b.get("settling_time")))]
        zs = [abs(complex(v) if not isinstance(v, dict) else complex(v.get("re", 0), v.get("im", 0)))
              for v in built.get("poles_z") or [] if v is not None]
        if zs and max(zs) >= 1.0:  # the table's other rows would look like a working loop
            rows.append((self._L("ab_zmax"), "—", f"{_fmt(max(zs), 4, lang=L)} ({self._L('ab_unstable')})"))
        inner = built.get("inner_sampled") or {}
        if inner:  # the current loop as sampled (designed by its poles, not by a margin: no left-hand figure)
            rows.append((self._L("ab_pm_inner"), "—", margin(inner.get("phase_margin_deg"), inner.get("crossover_hz"))))
        out = ["", f"**{self._L('ab_title')}**", "",
               f"| | {self._L('ab_designed')} | {self._L('ab_built_law' if law else 'ab_built')} |", "|---|---|---|"]
        out += [f"| {a} | {b} | {c} |" for a, b, c in rows]
        out.append("")
        out += [f"- ⚠ {v.get(L) or v.get('en')}" for v in built.get("verdict") or []]
        return out

    def _margin_lines(self, bode: dict) -> list[str]:
        """The margins in words: where each is read and what it means for this loop."""
        L = self.lang

        def hz(w):
            return _fmt(w / (2 * math.pi), 4, lang=L) if isinstance(w, (int, float)) and math.isfinite(w) else "—"
        pm, gm = bode.get("phase_margin_deg"), bode.get("gain_margin_db")
        out = []
        if isinstance(pm, (int, float)) and math.isfinite(pm):
            out.append(self._L("pm_line", pm=_fmt(pm, 3, lang=L), fc=hz(bode.get("w_gain_crossover"))))
        else:
            out.append(self._L("pm_none"))
        if not isinstance(gm, (int, float)) or not math.isfinite(gm):
            out.append(self._L("gm_inf"))
        else:
            key = "gm_neg" if gm < 0 else "gm_pos"
            wpc = bode.get("w_phase_crossover")  # none with a finite margin: the crossing is at f = 0
            out.append(self._L(key, gm=_fmt(gm, 3, lang=L), agm=_fmt(abs(gm), 3, lang=L),
                               fp=hz(wpc) if isinstance(wpc, (int, float)) and math.isfinite(wpc) else "0"))
        return out


#: preset -> (title_pt, title_en): a preset's titles, read once per process
_TITLES: dict[str, tuple[str, str]] = {}


def preset_titles(presets, lang: str) -> dict[str, str]:
    """``{preset id: its title in lang}``, in the order given: the lab's "Experimento" dropdown shows
    titles, never file names (a preset that does not load, or has no title, by its id); two presets of
    one title are told apart by their ids."""
    out: dict[str, str] = {}
    for name in presets:
        key = name
        if key not in _TITLES:
            pt, en = preset_title(name, "pt"), preset_title(name, "en")
            if pt == en == name:  # a preset being written: by its id (not kept: it may load next time)
                out[name] = name
                continue
            _TITLES[key] = (pt, en)
        pt, en = _TITLES[key]
        out[name] = en if lang == "en" else pt
    seen: dict[str, int] = {}
    for title in out.values():
        seen[title] = seen.get(title, 0) + 1
    return {k: (f"{v} ({k})" if seen[v] > 1 else v) for k, v in out.items()}


def _entry_text(entry: dict, name: str, lang: str) -> str:
    """A paper check entry's ``quantity`` or ``note`` in ``lang`` (its ``*_pt`` field in pt-BR)."""
    return (entry.get(f"{name}_pt") if lang == "pt" else None) or entry.get(name) or ""


def overlay(t_now: np.ndarray, t_prev: np.ndarray, y_prev: np.ndarray, period: float | None) -> np.ndarray:
    """The previous run's curve on this run's time axis: moved by the time between their ends, in
    whole periods of a periodic reference (so both follow the same reference phase), and sampled at
    ``t_now`` (its ends held where it is shorter)."""
    shift = float(t_now[-1] - t_prev[-1])
    if period:
        shift = round(shift / period) * period
    return np.interp(t_now, t_prev + shift, y_prev).astype(np.float32)


def _pct(v):
    return None if v is None else v * 100


def _ms(v):
    return None if v is None else v * 1e3
