"""Measurements on a record of signals: the lab's "Medições" panel and the check of a measured answer.

One home for what a measurement is. A measurement is an expression on a record (``t`` and the
signals, SI units) over a time window ``[t0, t1]``:

* a statistic of one signal: ``mean(i)``, ``peak(e_x)``, ``p2p(x1)``, ``dominant_frequency(c)``,
  ``settling_time(x)`` ... (:data:`STATS`);
* a figure of the run, as :meth:`maglev.engine.base.Simulation.metrics` and
  :func:`maglev.analysis.run_metrics` report it: the powers of eq. 80 ``P_ex``, ``P_ei``, ``P_fd``,
  ``P_ea`` (mean of e^2 over the window), ``peak_e_x``/``peak_e_i`` (largest |e| after the transient),
  ``contacts`` (touches of the coil face) and ``contact_time`` (the first one).

The same function measures a worksheet's reference run (:mod:`maglev.labs.compute`) and the
student's own live session (the web service), so an answer read in the lab is checked against the
very number the lab showed. :data:`READOUTS` lists what the panel shows, with labels and units.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Callable

import numpy as np

from maglev.analysis import dominant_frequency, signal_power
from maglev.design.loop import response_figures


class MeasureError(ValueError):
    """A measurement that cannot be made on this record (no such signal, an empty window). ``code``: why, for
    the panel's words (``"unsettled"``, ``"no_contact"``; "" for the rest)."""

    def __init__(self, message: str, code: str = ""):
        super().__init__(message)
        self.code = code


#: a settling time or an overshoot needs the response settled in its window: the final value is the mean of
#: the window's last tenth, and the tenth before it must agree with it within this fraction of the step.
#: A slow pole still moving at the window's end (Elias's 0,95 s read as 0,80 s over [0, 1] s; Specht's slow
#: -4,8 1/s over [1, 2] s) fails it instead of giving a number that depends on where the window ends.
SETTLED_FRACTION = 0.005


def settled_final(t, y) -> float:
    """The final value of a response in its window, or :class:`MeasureError` ``"unsettled"`` (module text)."""
    n = max(1, len(y) // 10)
    last = float(np.mean(y[-n:]))
    before = float(np.mean(y[-2 * n:-n])) if len(y) >= 2 * n + 1 else last
    step = abs(last - float(y[0]))
    scale = max(step, float(np.max(np.abs(y - last))) * 1e-3, 1e-15)
    if abs(last - before) > SETTLED_FRACTION * scale:
        raise MeasureError(f"the response has not settled in the window [{t[0]:g}, {t[-1]:g}] s: its last tenth"
                           f" ({last:.6g}) and the tenth before ({before:.6g}) differ by more than"
                           f" {SETTLED_FRACTION:.1%} of the step; take a longer window", "unsettled")
    return last


def _settling(t, y, f_min):
    return response_figures(t - t[0], y, y_start=float(y[0]), y_final=settled_final(t, y))["settling_time"]


def _overshoot(t, y, f_min):
    return response_figures(t - t[0], y, y_start=float(y[0]), y_final=settled_final(t, y))["overshoot"]


def _dominant(t, y, f_min):
    return dominant_frequency(t, y, None, f_min=f_min)


def _power(t, y, f_min):
    return signal_power(t, y)


#: statistics of one signal over a window: name -> f(t, y, f_min)
STATS: dict[str, Callable] = {
    "mean": lambda t, y, f: float(np.mean(y)),
    "std": lambda t, y, f: float(np.std(y)),
    "min": lambda t, y, f: float(np.min(y)),
    "max": lambda t, y, f: float(np.max(y)),
    "peak": lambda t, y, f: float(np.max(np.abs(y))),
    "final": lambda t, y, f: float(y[-1]),
    "rms": lambda t, y, f: float(math.sqrt(np.mean(np.asarray(y) ** 2))),
    "p2p": lambda t, y, f: float(np.max(y) - np.min(y)),
    "power": _power,
    "dominant_frequency": _dominant,
    "settling_time": _settling,
    "overshoot": _overshoot,
}

STAT_RE = re.compile(r"^\s*([a-z_][a-z0-9_]*)\s*\(\s*([A-Za-z_][A-Za-z0-9_]*)\s*\)\s*$")

#: figures of a run written as statistics (the powers of eq. 80 and the peaks after the transient)
FIGURES = {"P_ex": "power(e_x)", "P_ei": "power(e_i)", "P_fd": "power(f_d)", "P_ea": "power(e_a)",
           "peak_e_x": "peak(e_x)", "peak_e_i": "peak(e_i)"}
EVENTS = ("contacts", "contact_time")


def transient_end(t0: float, t1: float, t_start: float = 0.0) -> float:
    """Where :func:`maglev.analysis.run_metrics` starts its peaks: after 20 % of the run (or ``t_start``)."""
    T = t1 - t0
    return t0 + min(max(t_start, 0.2 * T), 0.8 * T)


def default_window(what: str, duration: float, t_start: float = 0.0) -> tuple[float, float]:
    """The window a run's figure is taken over: a power from ``metrics.t_start``, a peak after the
    transient, everything else the whole run ``[0, duration]``."""
    what = what.strip()
    if what in ("P_ex", "P_ei", "P_fd", "P_ea"):
        return (min(t_start, duration), duration)
    if what in ("peak_e_x", "peak_e_i"):
        return (transient_end(0.0, duration, t_start), duration)
    return (0.0, duration)


def known(what: str) -> bool:
    what = what.strip()
    if what in FIGURES or what in EVENTS:
        return True
    m = STAT_RE.match(what)
    return bool(m) and m.group(1) in STATS


def measure(signals: dict[str, np.ndarray], what: str, window: tuple[float, float] | None = None,
            f_min: float = 0.0) -> float:
    """The value of ``what`` on the record ``signals`` over ``window = (t0, t1)`` (seconds; None: all).

    Raises :class:`MeasureError` for an unknown measurement or signal, or a window without samples.
    """
    what = what.strip()
    t = np.asarray(signals["t"])
    sel = slice(None)  # a record cut to the window already (the live session's) is not cut again
    if window is not None and len(t) and not (t[0] >= window[0] - 1e-12 and t[-1] <= window[1] + 1e-12):
        t0, t1 = window
        sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    if len(t[sel]) < 2:
        raise MeasureError(f"the window {_window_text(window)} holds no samples of this record")
    if what in EVENTS:
        c = np.asarray(signals.get("contact", np.zeros_like(t)))[sel]
        on = (c == 1).astype(np.int8)
        if what == "contacts":
            starts = np.count_nonzero(np.diff(on) == 1) + int(on[0] == 1 and window is not None and window[0] <= t[0])
            return float(starts)
        hit = np.nonzero(c != 0)[0]
        if not hit.size:
            raise MeasureError("the sphere never touches the coil nor leaves the range in this window", "no_contact")
        if hit[0] == 0 and float(t[sel][0]) > 1e-9:
            # in contact when the window opens: the first contact was before it (a sliding window showed its own
            # start, 108,2 s, for a contact at 0,17 s)
            raise MeasureError("the sphere is already in contact when the window opens: the first contact came"
                               " before it; open the window at the run's start", "contact_before")
        return float(t[sel][hit[0]])
    expr = FIGURES.get(what, what)
    m = STAT_RE.match(expr)
    if not m or m.group(1) not in STATS:
        raise MeasureError(f"unknown measurement '{what}'; known: {', '.join(list(FIGURES) + list(EVENTS))}, or"
                           f" a statistic like mean(x) ({', '.join(STATS)})")
    stat, sig = m.groups()
    if sig not in signals:
        raise MeasureError(f"unknown signal '{sig}'; signals of this record: {', '.join(signals)}")
    y = np.asarray(signals[sig])[sel]
    if stat == "dominant_frequency" and sig in ("x", "c") and "contact" in signals \
            and np.any(np.asarray(signals["contact"])[sel] != 0):
        # a sphere lying on the coil (or the floor) has no motion to analyse: 20,05 Hz was read off one at rest
        raise MeasureError("the sphere touches the coil (or lies on the floor) in this window: its motion has no"
                           " dominant frequency", "in_contact")
    ok = np.isfinite(y)
    if not ok.all():
        raise MeasureError(f"{sig} is not finite in this window (the run diverged)")
    return float(STATS[stat](t[sel], y, f_min))


def _window_text(window) -> str:
    return "[all]" if window is None else f"[{window[0]:g}, {window[1]:g}] s"


# ------------------------------------------------------------------------------------------
# what the lab's Measurements panel shows
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Readout:
    """One line of the lab's "Medições" panel: ``what`` over the student's window, shown in ``unit``."""

    key: str
    pt: str
    en: str
    what: str
    unit: str = ""
    scale: float = 1.0
    f_min: float = 0.0
    signals: tuple[str, ...] = ()  #: the record must have these (else the line is not shown)

    def label(self, lang: str) -> str:
        return self.en if lang == "en" else self.pt


def _R(key, pt, en, what, unit="", scale=1.0, f_min=0.0, signals=None):
    m = STAT_RE.match(FIGURES.get(what, what))
    sig = signals if signals is not None else ((m.group(2),) if m else ("contact",))
    return Readout(key, pt, en, what, unit, scale, f_min, tuple(sig))


READOUTS: tuple[Readout, ...] = (
    _R("P_ex", "Potência do erro de posição P_ex (eq. 80)", "Position error power P_ex (eq. 80)", "P_ex", "m²"),
    _R("P_ei", "Potência do erro de corrente P_ei (eq. 80)", "Current error power P_ei (eq. 80)", "P_ei", "A²"),
    _R("P_fd", "Potência da força de arrasto P_fd (eq. 80)", "Drag force power P_fd (eq. 80)", "P_fd", "N²"),
    _R("P_ea", "Potência da f.e.m. de movimento P_ea (eq. 80)", "Motional EMF power P_ea (eq. 80)", "P_ea", "V²"),
    _R("peak_e_x", "Pico de |e_x| na janela", "Peak |e_x| in the window", "peak(e_x)", "mm", 1e3),
    _R("peak_e_i", "Pico de |e_i| na janela", "Peak |e_i| in the window", "peak(e_i)", "A"),
    _R("mean_e_x", "Erro de posição médio e_x", "Mean position error e_x", "mean(e_x)", "mm", 1e3),
    _R("mean_e_i", "Erro de corrente médio e_i", "Mean current error e_i", "mean(e_i)", "A"),
    _R("mean_x", "Posição média x", "Mean position x", "mean(x)", "mm", 1e3),
    _R("mean_i", "Corrente média i", "Mean current i", "mean(i)", "A"),
    _R("mean_u", "Sinal de controle médio u", "Mean control signal u", "mean(u)", "m/s²"),
    _R("p2p_x1", "Pico a pico de x_1 (desvio de y0)", "Peak to peak of x_1 (deviation from y0)", "p2p(x1)", "mm", 1e3),
    _R("peak_f_d", "Pico de |f_d| (arrasto)", "Peak |f_d| (drag)", "peak(f_d)", "mN", 1e3),
    _R("freq_c", "Frequência dominante de c acima de 20 Hz", "Dominant frequency of c above 20 Hz",
       "dominant_frequency(c)", "Hz", f_min=20.0),
    _R("freq_i", "Frequência dominante de i acima de 20 Hz", "Dominant frequency of i above 20 Hz",
       "dominant_frequency(i)", "Hz", f_min=20.0),
    _R("std_v", "Desvio padrão da tensão v na janela", "Standard deviation of the voltage v in the window", "std(v)", "V"),
    _R("settling_x", "Tempo de acomodação (2 %) de x na janela", "Settling time (2 %) of x in the window",
       "settling_time(x)", "s"),
    _R("overshoot_x", "Sobressinal de x na janela", "Overshoot of x in the window", "overshoot(x)", "%", 100.0),
    _R("contacts", "Contatos com a bobina", "Contacts with the coil", "contacts"),
    _R("contact_time", "Instante do primeiro contato (ou saída da faixa)", "Time of the first contact (or leaving the range)",
       "contact_time", "s"),
)

READOUT_BY_KEY = {r.key: r for r in READOUTS}


def readouts_for(names) -> list[Readout]:
    """The panel's lines for a record with these signal names."""
    have = set(names)
    return [r for r in READOUTS if set(r.signals) <= have]


def readout_of(what: str, f_min: float = 0.0) -> Readout | None:
    """The panel line that shows ``what`` (a measure question's answer), or None."""
    what = FIGURES.get(what.strip(), what.strip())
    for r in READOUTS:
        if FIGURES.get(r.what, r.what) == what:
            if r.f_min == f_min or not r.what.startswith("dominant_frequency"):
                return r
    return None
