"""The live plots (x, i, v, u over the last seconds, the previous settings' x beside this run's) and the
spectrum of the Projeto tab.

What a record block becomes on screen is pure functions: :func:`plot_series` (the curves), :func:`overlay`
(the previous run on this run's time axis), :func:`follow_axis` (a y axis that follows its curves),
:func:`spectrum_series` and :func:`previous_label`; tested without viser in tests/test_live_panels.py.
"""

from __future__ import annotations

import math
import random
import time

import numpy as np

from app.live.i18n import t
from app.live.panels.context import ViewContext, dotted
from app.live.viser_compat import set_uplot_data

PLOT_SIGNALS = ("x", "x_ref", "i", "i_ref", "v", "u")
PLOT_COLUMNS = ("t",) + PLOT_SIGNALS
_PLOT_SCALE = np.array([1e3, 1e3, 1.0, 1.0, 1.0, 1.0])  # x in mm on its plot
PLOT_WINDOWS = (2.0, 5.0, 10.0)  #: [s] of wall time the student can show on the live plots
#: the narrowest y axis of a plot, in its unit (x in mm, i in A, u in m/s^2 or V or A^2)
MIN_SPAN = {"x": 0.5, "i": 0.05, "u": 0.5}


# -- a record block on screen (no viser) -------------------------------------------------------------
def plot_series(block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, curves) of one block of rows (columns :data:`PLOT_COLUMNS`): one contiguous row per curve of
    :data:`PLOT_SIGNALS`, x and x_ref in mm, any value that is not finite drawn as 0.

    Time stays float64 (a long session's t needs it); the curves go as float32, half the bytes
    through viser and the relay (a plot's pixel is far coarser than float32's 1e-7)."""
    if not np.isfinite(block).all():  # a signal a model does not have; never a NaN on screen
        block = np.where(np.isfinite(block), block, 0.0)
    t_ = np.ascontiguousarray(block[:, 0])
    y = (block[:, 1:] * _PLOT_SCALE).astype(np.float32).T.copy()  # one row per curve, contiguous
    return t_, y


def overlay(t_now: np.ndarray, t_prev: np.ndarray, y_prev: np.ndarray, period: float | None) -> np.ndarray:
    """The previous run's curve on this run's time axis: moved by the time between their ends, in
    whole periods of a periodic reference (so both follow the same reference phase), and sampled at
    ``t_now`` (its ends held where it is shorter)."""
    shift = float(t_now[-1] - t_prev[-1])
    if period:
        shift = round(shift / period) * period
    return np.interp(t_now, t_prev + shift, y_prev).astype(np.float32)


def reference_period(ref) -> float | None:
    """The period of a periodic reference (None for a step or a constant)."""
    return 1.0 / ref.frequency if ref.kind in ("sine", "square", "triangle") and ref.frequency > 0 else None


def follow_axis(current: tuple[float, float] | None, *curves: np.ndarray, min_span: float) -> tuple[float, float] | None:
    """The new y range of a plot around its curves, or None to keep ``current``: never narrower than
    ``min_span`` (a micrometre ripple is not drawn full height), moved only when the curves leave it or
    fill less than a quarter of it."""
    lo = float(min(np.min(c) for c in curves))
    hi = float(max(np.max(c) for c in curves))
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    span = max(hi - lo, min_span)
    if current is not None and current[0] <= lo and hi <= current[1] and (current[1] - current[0]) <= 4 * span:
        return None
    mid = 0.5 * (lo + hi)
    return (mid - 0.6 * span, mid + 0.6 * span)


def spectrum_series(f: np.ndarray, a: np.ndarray, f0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(f, |Y| in dB, the Nyquist spike) of a spectrum, thinned to ~600 points on a log axis; None with
    fewer than two points."""
    sel = (f > 0) & np.isfinite(a)
    f, a = f[sel], a[sel]
    if len(f) < 2:
        return None
    if len(f) > 600:  # thin on a log axis: keep every point at low f, fewer at high f
        idx = np.unique(np.round(np.logspace(0, np.log10(len(f) - 1), 600)).astype(int))
        f, a = f[idx], a[idx]
    db = 20 * np.log10(np.maximum(a, 1e-15))
    floor = max(float(db.min()), float(db.max()) - 120.0)
    db = np.maximum(db, floor)
    # the controller's Nyquist frequency f0/2 as a spike: what lies beyond it aliases
    nyq = np.full_like(f, floor)
    nyq[int(np.argmin(np.abs(f - f0 / 2)))] = float(db.max())
    return f, db, nyq


def previous_label(old: dict, old_cfg, new: dict, lang: str) -> str | None:
    """The name of "the previous run" after a change of settings: what it had ("antes (f0 = 2000 Hz)"),
    None when no setting changed (a reset, a preset's own change: nothing to compare)."""
    changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if not changed:
        return None
    if "law.source" in changed:  # "antes (a sua lei, 12 linhas)": what it set goes with the law
        changed = [k for k in changed if k != "law.output"]
    from maglev.controls import setting_text

    try:
        said = "; ".join(setting_text(k, dotted(old_cfg, k), lang, old_cfg) for k in changed[:3])
        return t("plot_previous_was", lang, what=said)
    except (AttributeError, TypeError, ValueError):  # a key the configuration has no field for
        return t("plot_previous", lang)


# -- on screen --------------------------------------------------------------------------------------
class PlotsPanel:
    def __init__(self, ctx: ViewContext):
        self.ctx = ctx
        self.frozen = False  # the student froze the plots (the simulation goes on)
        self.compare = True  # draw the previous settings' x beside this run's ("comparar ...")
        self.prev: dict | None = None  # that x: {"t", "x", "label"} as the plot last showed it
        self.x_drawn: tuple | None = None  # (overrides, cfg, t, x) of the last x plot drawn
        self.yrange: dict[str, tuple[float, float]] = {}  # each plot's y axis as last sent
        # what the plots and the spectrum last showed (LabSession.record_stamp): a paused session's
        # unchanged plots are not sent again 15 times a second
        self.plot_stamp: tuple | None = None
        self.spectrum_stamp: tuple | None = None
        self.vlim: tuple | None = None  # the +-v_max lines of the voltage plot (float32, reused)
        self.last_plot = 0.0
        # spectra of many students are spread over the period, not all in one frame
        self.last_spectrum = time.monotonic() - random.random() * ctx.settings.spectrum_period

    def _prev_series(self, label: str | None = None) -> dict:
        return {"label": label or self.ctx.L("plot_previous"), "stroke": "#8c959f", "width": 1.5, "dash": (6.0, 4.0)}

    def build(self, g, cfg) -> None:
        ctx = self.ctx
        self.plot_stamp = self.spectrum_stamp = None  # new plot handles: fill them at the next frame
        self.yrange.clear()
        ses = ctx.session
        freeze = g.add_checkbox(ctx.L("plots_freeze"), initial_value=self.frozen, hint=ctx.L("plots_freeze_hint"))
        ctx.handles["plots_freeze"] = freeze

        def set_frozen(v):
            self.frozen = bool(v)
            self.plot_stamp = None  # thawed: draw at once
        ctx.on(freeze, None, set_frozen)
        windows = {f"{w:g} s": w for w in PLOT_WINDOWS if w <= ctx.settings.history_seconds}
        win = g.add_dropdown(ctx.L("plots_window"), tuple(windows),
                             initial_value=next((k for k, w in windows.items() if w == ses.plot_window), tuple(windows)[0]),
                             hint=ctx.L("plots_window_hint"))
        ctx.handles["plots_window"] = win
        ctx.on(win, None, lambda v: ses.set_plot_window(windows[v]))
        comp = g.add_checkbox(ctx.L("plots_compare"), initial_value=self.compare, hint=ctx.L("plots_compare_hint"))
        ctx.handles["plots_compare"] = comp

        def set_compare(v):
            self.compare = bool(v)
            self.plot_stamp = None
        ctx.on(comp, None, set_compare)
        empty = np.zeros(2)
        # the cursor shows every curve's value where the mouse is, and a drag zooms (a frozen plot holds it)
        common = dict(scales={"x": {"time": False, "auto": True}}, height=150, padding=(6, 16, 0, 0),
                      cursor={"show": True, "drag": {"x": True, "y": False}}, legend={"show": True, "live": True})

        def series(*specs):
            return ({"label": "t [s]"},) + tuple({"label": lab, "stroke": col, "width": w} for lab, col, w in specs)

        vmax = float(cfg.limits.v_max)
        plots = ctx.plots
        plots["x"] = g.add_uplot((empty, empty, empty, empty),
                                 series(("x", "#1f5fbf", 2), ("x_ref", "#d62828", 1.5))
                                 + (self._prev_series(self.prev["label"] if self.prev else None),),
                                 title=ctx.L("plot_x"), **common)
        plots["i"] = g.add_uplot((empty, empty, empty), series(("i", "#c46a1f", 2), ("i_ref", "#7a3db8", 1.5)),
                                 title=ctx.L("plot_i"), **common)
        vcommon = dict(common)
        vcommon["scales"] = {"x": {"time": False, "auto": True}, "y": {"auto": False, "range": [-1.15 * vmax, 1.15 * vmax]}}
        plots["v"] = g.add_uplot((empty, empty, empty, empty),
                                 series(("v", "#2a9d4b", 2), ("+v_max", "#888888", 1), ("-v_max", "#888888", 1)),
                                 title=ctx.L("plot_v"), **vcommon)
        plots["u"] = g.add_uplot((empty, empty), series(("u", "#444444", 1.5)), title=ctx.L("plot_u"), **common)

    def build_spectrum(self, g) -> None:
        """The spectrum's signal and plot, at the foot of the Projeto tab."""
        ctx = self.ctx
        ses = ctx.session
        names = tuple(n for n in ("x", "i", "v", "u", "x_ref", "i_ref", "e_x", "e_i") if n in ses.history.names)
        sp = g.add_dropdown(ctx.L("spectrum_signal"), names or ("x",),
                            initial_value=ses.spectrum_signal if ses.spectrum_signal in names else names[0])
        ctx.handles["spectrum_signal"] = sp

        def set_sig(v):
            ses.set_spectrum_signal(v)
            self.last_spectrum = 0.0
        ctx.on(sp, None, set_sig)
        empty = np.ones(2)
        ctx.plots["spectrum"] = g.add_uplot(
            (np.array([1.0, 10.0]), empty, empty), ({"label": "f [Hz]"}, {"label": "|Y| [dB]", "stroke": "#c46a1f", "width": 1.5},
                                             {"label": ctx.L("nyquist"), "stroke": "#d62828", "width": 1}),
            title=ctx.L("spectrum"), height=170, scales={"x": {"time": False, "distr": 3}},
            cursor={"show": False}, legend={"show": True, "live": False})

    def due(self, now: float, period: float) -> bool:
        """Are the live plots to be drawn this frame (not frozen, their period passed, a new record)?"""
        if self.frozen or now - self.last_plot < period - 1e-3:
            return False
        stamp = self.ctx.session.record_stamp()
        if stamp == self.plot_stamp:  # nothing new to draw (paused, or a frame without a step)
            self.last_plot = now
            return False
        self.plot_stamp = stamp
        return True

    def push(self, block: np.ndarray) -> None:
        """The four live plots from one block of rows (columns :data:`PLOT_COLUMNS`)."""
        t_, y = plot_series(block)
        x, xr, i, ir, v, u = y
        ses = self.ctx.session
        plots = self.ctx.plots
        self.x_drawn = (dict(ses.overrides), ses.cfg, t_, x)
        prev = x  # no previous run: drawn under this run's x, hidden by it
        if self.compare and self.prev is not None and len(t_) > 1:
            prev = overlay(t_, self.prev["t"], self.prev["x"], reference_period(ses.cfg.reference))
        self._follow("x", x, xr, *((prev,) if prev is not x else ()), min_span=MIN_SPAN["x"])
        self._follow("i", i, ir, min_span=MIN_SPAN["i"])
        self._follow("u", u, min_span=MIN_SPAN["u"])
        set_uplot_data(plots["x"], (t_, x, xr, prev))
        set_uplot_data(plots["i"], (t_, i, ir))
        vmax = float(ses.cfg.limits.v_max)
        lim = self.vlim
        if lim is None or lim[0] != vmax or len(lim[1]) != len(t_):
            if lim is None or lim[0] != vmax:  # the axis follows the limit (at 5 V: +-5.75 V, not +-57.5)
                self._set_yrange("v", -1.15 * vmax, 1.15 * vmax)
            lim = self.vlim = (vmax, np.full(len(t_), vmax, np.float32), np.full(len(t_), -vmax, np.float32))
        set_uplot_data(plots["v"], (t_, v, lim[1], lim[2]))
        set_uplot_data(plots["u"], (t_, u))

    def _follow(self, name: str, *curves: np.ndarray, min_span: float) -> None:
        new = follow_axis(self.yrange.get(name), *curves, min_span=min_span)
        if new is not None:
            self._set_yrange(name, *new)

    def _set_yrange(self, name: str, lo: float, hi: float) -> None:
        plot = self.ctx.plots.get(name)
        if plot is None:
            return
        self.yrange[name] = (lo, hi)
        plot.scales = {"x": {"time": False, "auto": True}, "y": {"auto": False, "range": [lo, hi]}}

    def keep_previous(self) -> None:
        """A setting changed: the x the plot showed becomes "the previous run", named by what it had."""
        if self.x_drawn is None:
            return
        old, old_cfg, t_, x = self.x_drawn
        label = previous_label(old, old_cfg, self.ctx.session.overrides, self.ctx.lang)
        if label is None:
            return
        self.prev = {"t": np.array(t_), "x": np.array(x), "label": label}
        self.x_drawn = None
        plot = self.ctx.plots.get("x")
        if plot is not None:
            plot.series = tuple(plot.series[:3]) + (self._prev_series(label),)

    def push_spectrum(self) -> None:
        ses = self.ctx.session
        s = ses.spectrum(seconds=self.ctx.settings.spectrum_seconds)
        out = spectrum_series(s["f"], s["amplitude"], ses.cfg.sampling.f0)
        if out is not None:
            set_uplot_data(self.ctx.plots["spectrum"], out)

    def spectrum_due(self, now: float) -> None:
        """The spectrum, every ``spectrum_period`` when its record or its signal changed."""
        ses = self.ctx.session
        if now - self.last_spectrum >= self.ctx.settings.spectrum_period:
            self.last_spectrum = now
            stamp = (ses.record_stamp(), ses.spectrum_signal)
            if stamp != self.spectrum_stamp:
                self.spectrum_stamp = stamp
                self.push_spectrum()
