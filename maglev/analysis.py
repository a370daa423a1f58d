"""Analysis of recorded signals: signal power (eq. 80), spectra, tracking figures.

Signal power over a window ``[t0, t1]`` (Lathi 2007, eq. 80 of Pabst 2018)::

    P_e = 1/(t1 - t0) * integral_{t0}^{t1} e(t)^2 dt

The thesis labels these in "A^2/s", "m^2/s"; the unit of a power of ``e`` is the square of the
unit of ``e`` (the integral over time divided by the time).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import fft as sp_fft


def signal_power(t: np.ndarray, e: np.ndarray, t0: float | None = None, t1: float | None = None) -> float:
    """Mean of ``e^2`` over ``[t0, t1]`` by the trapezoidal rule (eq. 80)."""
    t = np.asarray(t, float)
    e = np.asarray(e, float)
    sel = np.ones(t.shape, bool)
    if t0 is not None:
        sel &= t >= t0
    if t1 is not None:
        sel &= t <= t1
    t, e = t[sel], e[sel]
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    return float(np.trapezoid(e * e, t) / (t[-1] - t[0]))


@lru_cache(maxsize=8)
def _hann(n: int) -> np.ndarray:
    """The Hann window of ``n`` samples, read-only (a live panel asks for the same length every refresh)."""
    w = np.hanning(n)
    w.flags.writeable = False
    return w


def spectrum(t: np.ndarray, y: np.ndarray, t0: float | None = None, detrend: bool = True,
             window: str = "hann") -> dict:
    """One-sided amplitude spectrum of ``y`` sampled at ``t`` (uniform), from ``t0`` on.

    The mean is removed first (``detrend``), as for Figures 17, 21, 26 and 30. Returns ``f`` [Hz],
    ``amplitude`` (same unit as ``y``: the amplitude of a sinusoid at that frequency) and
    ``amplitude_db`` (20 log10 of it, floored at -300 dB).

    The windowed samples are zero-padded to the next length the FFT factors into small primes
    (``scipy.fft.next_fast_len``): a record's length is whatever the window holds, and 50001 samples
    (3 x 7 x 2381) took 27 ms against 1.6 ms for 50000. The padding only samples the same spectrum
    on a slightly finer grid (the window's sum, hence each line's amplitude, is unchanged).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if t0 is not None:
        sel = t >= t0
        t, y = t[sel], y[sel]
    n = len(y)
    if n < 4:
        return {"f": np.zeros(0), "amplitude": np.zeros(0), "amplitude_db": np.zeros(0)}
    dt = float(np.median(np.diff(t)))
    if detrend:
        y = y - y.mean()
    w = _hann(n) if window == "hann" else np.ones(n)
    n_fft = sp_fft.next_fast_len(n, real=True)
    Y = sp_fft.rfft(y * w, n=n_fft)
    amp = 2.0 * np.abs(Y) / w.sum()
    amp[0] /= 2.0
    f = sp_fft.rfftfreq(n_fft, dt)
    return {"f": f, "amplitude": amp, "amplitude_db": 20 * np.log10(np.maximum(amp, 1e-15))}


def dominant_frequency(t: np.ndarray, y: np.ndarray, t0: float | None = None, f_min: float = 0.0) -> float:
    """Frequency [Hz] of the largest spectral line above ``f_min``."""
    sp = spectrum(t, y, t0)
    sel = sp["f"] > f_min
    if not np.any(sel):
        return 0.0
    return float(sp["f"][sel][np.argmax(sp["amplitude"][sel])])


def peak_error(t: np.ndarray, e: np.ndarray, t0: float) -> float:
    """Largest |e| from ``t0`` on (after the transient)."""
    t = np.asarray(t)
    sel = t >= t0
    return float(np.max(np.abs(np.asarray(e)[sel]))) if np.any(sel) else 0.0


def run_metrics(signals: dict[str, np.ndarray], cfg) -> dict:
    """Figures of a whole run beyond the kernel's power integrals: peak error after the transient,
    step figures (for step references), mean error of the last 20 %."""
    t = signals.get("t")
    if t is None or len(t) < 2:
        return {}
    out = {}
    T = t[-1] - t[0]
    transient_end = t[0] + min(max(cfg.metrics.t_start, 0.2 * T), 0.8 * T)
    for name in ("e_x", "e_i"):
        if name in signals:
            out[f"peak_{name}"] = peak_error(t, signals[name], transient_end)
            tail = t >= t[0] + 0.8 * T
            out[f"mean_{name}_tail"] = float(np.mean(signals[name][tail]))
    y = signals.get("i") if cfg.current_loop_only else signals.get("x")
    if y is not None and cfg.reference.kind == "step":
        sel = t >= cfg.reference.step_time
        if np.count_nonzero(sel) > 2:
            from maglev.design.loop import response_figures  # lazy: python-control, for a step only

            ref_after = cfg.reference.mean + cfg.reference.amplitude
            fig = response_figures(t[sel], y[sel], y_final=ref_after)
            out["step"] = {k: (v if math.isfinite(v) else None) for k, v in fig.items()}
    return out


def converter_span(cfg, quantity: str) -> float:
    """Input span of the lab's converter of ``quantity``: the ADC of x over [0, x_range] [m], of i over
    [-i_range, i_range] [A], the DAC of v over [-v_max, v_max] [V] (the kernels' converters, and the answers
    about them, read it here)."""
    if quantity == "x":
        return cfg.digital.x_range
    if quantity == "i":
        return 2.0 * cfg.digital.i_range
    if quantity == "v":
        return 2.0 * cfg.limits.v_max
    raise ValueError(f"quantity must be 'x', 'i' or 'v' (got {quantity!r})")


def quantization_step(span: float, bits: int) -> float:
    """Step (one code, the LSB) of a converter of ``bits`` bits over an input span ``span``: span / 2^bits
    (the lab's ADC: x over [0, x_range], i over [-i_range, i_range]; its DAC: v over [-v_max, v_max])."""
    return span / 2 ** bits


def quantization_rms(step: float) -> float:
    """RMS of the rounding error of a converter of step ``step`` on a signal that moves over many codes: a
    uniform error in [-step/2, step/2], so step / sqrt(12)."""
    return step / math.sqrt(12.0)
