"""Loop analysis shared by every design: closed-loop poles, step-response figures, Bode data.

One function per question, the same for the cascade (Pabst 2018), the state feedback (Specht 2025)
and the TS fuzzy design (Elias et al. 2016). The inputs are python-control systems
(``control.StateSpace`` or ``control.TransferFunction``, continuous or discrete); the outputs are
plain floats, numpy arrays and dictionaries ready for a :class:`maglev.design.report.DesignReport`.

=======================================  ===================================================
question                                 function
=======================================  ===================================================
where are the closed-loop poles?         :func:`closed_loop_poles`
is the loop stable?                      :func:`is_stable`
overshoot, rise and settling time?       :func:`step_figures` (of a system)
... of a recorded/simulated response?    :func:`response_figures` (of samples ``t, y``)
Bode plot, margins, crossover?           :func:`bode_data` (of an open loop ``L``)
... the margins alone?                   :func:`margins` (from the state space, on a grid)
loop broken at the plant input?          :func:`input_loop` (state feedback ``u = -K x``)
the plant sampled with a held input?     :func:`zoh` (``(e^{A T}, int_0^T e^{A s} ds B)``)
=======================================  ===================================================

Conventions
-----------
* Settling time ``t_s`` is the last instant the response is outside the band
  ``|y(t) - y_inf| <= band * |y_inf - y(0)|`` (``band = 0.02``: the 2 % settling time).
* Overshoot is the fraction ``(y_peak - y_inf) / (y_inf - y(0))`` (0 when the response never passes
  ``y_inf``); multiply by 100 for percent.
* Rise time is the 10 %-90 % rise time.
* An unstable system has ``settling_time = inf`` and ``stable = False`` (the report turns ``inf``
  into JSON ``null``).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import control as ct
from numba import njit
import numpy as np
import scipy.linalg
from scipy.optimize import brentq

__all__ = ["closed_loop_poles", "is_stable", "step_figures", "step_samples", "response_figures", "bode_data", "margins",
           "input_loop"]


def zoh(A, B, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretization of ``dx/dt = A x + B u`` with ``u`` held over ``T`` [s] (zero-order hold).

    Returns ``(Phi, Gamma) = (e^{A T}, int_0^T e^{A s} ds B)``, from one matrix exponential of
    ``[[A, B], [0, 0]] T``. ``B`` a vector (one input) gives ``Gamma`` a vector; a matrix, a matrix.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Bm = B.reshape(-1, 1) if B.ndim == 1 else B
    n, m = Bm.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, Bm
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], (E[:n, n] if B.ndim == 1 else E[:n, n:])


def closed_loop_poles(sys) -> np.ndarray:
    """Poles of a (closed-loop) system, slowest first.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Continuous (poles ``s`` in 1/s) or discrete (poles ``z``, dimensionless).

    Returns
    -------
    numpy.ndarray of complex
        Continuous: sorted by real part, largest (slowest / least stable) first.
        Discrete: sorted by modulus ``|z|``, largest first.
    """
    p = np.asarray(ct.poles(sys), dtype=complex)
    if sys.isdtime(strict=True):
        key = -np.abs(p)
    else:
        key = -p.real
    return p[np.lexsort((p.imag, key))]


def is_stable(sys, margin: float = 0.0) -> bool:
    """True if every pole is strictly stable.

    Continuous: ``Re s < -margin``; discrete: ``|z| < 1 - margin``.
    """
    p = np.asarray(ct.poles(sys), dtype=complex)
    if p.size == 0:
        return True
    if sys.isdtime(strict=True):
        return bool(np.all(np.abs(p) < 1.0 - margin))
    return bool(np.all(p.real < -margin))


def response_figures(t, y, *, y_start: float | None = None, y_final: float | None = None,
                     band: float = 0.02) -> dict[str, float]:
    """Overshoot, rise and settling time of a sampled step-like response.

    Use it for a simulated (e.g. nonlinear) run as well as for a linear step response.

    Parameters
    ----------
    t, y : array_like
        Sample times [s] (increasing) and the response samples (any unit).
    y_start : float, optional
        Value before the step (default ``y[0]``).
    y_final : float, optional
        Steady value ``y_inf`` (default: the last sample).
    band : float
        Settling band as a fraction of the step size ``|y_inf - y_start|`` (default 0.02).

    Returns
    -------
    dict
        ``final_value``, ``peak`` (extreme value in the direction of the step), ``peak_time`` [s],
        ``overshoot`` (fraction), ``undershoot`` (fraction: initial move against the step),
        ``rise_time`` [s] (10-90 %, ``inf`` if never reached), ``settling_time`` [s] from ``t[0]``
        (``inf`` if the last sample is still outside the band).
    """
    t = np.asarray(t, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if t.size != y.size or t.size < 2:
        raise ValueError("response_figures: t and y need the same length >= 2")
    y0 = float(y[0] if y_start is None else y_start)
    yf = float(y[-1] if y_final is None else y_final)
    step = yf - y0
    if step == 0.0 or not np.all(np.isfinite(y)):
        return {"final_value": yf, "peak": float(np.nanmax(np.abs(y))) if y.size else 0.0, "peak_time": 0.0,
                "overshoot": 0.0, "undershoot": 0.0, "rise_time": math.inf,
                "settling_time": math.inf if not np.all(np.isfinite(y)) else 0.0}
    s = (y - y0) / step  # normalized: 0 -> 1
    k_peak = int(np.argmax(s))
    overshoot = max(0.0, float(s[k_peak]) - 1.0)
    undershoot = max(0.0, -float(np.min(s[: k_peak + 1])))
    t10 = _first_crossing(t, s, 0.1)
    t90 = _first_crossing(t, s, 0.9)
    outside = np.nonzero(np.abs(s - 1.0) > band)[0]
    if outside.size == 0:
        ts = 0.0
    elif outside[-1] == s.size - 1:
        ts = math.inf
    else:
        k = outside[-1]
        # interpolate the instant the response enters the band for the last time
        e0, e1 = abs(s[k] - 1.0) - band, abs(s[k + 1] - 1.0) - band
        frac = e0 / (e0 - e1) if e0 != e1 else 0.0
        ts = float(t[k] + frac * (t[k + 1] - t[k]) - t[0])
    return {"final_value": yf, "peak": float(y0 + step * s[k_peak]), "peak_time": float(t[k_peak] - t[0]),
            "overshoot": overshoot, "undershoot": undershoot,
            "rise_time": (t90 - t10) if math.isfinite(t10) and math.isfinite(t90) else math.inf,
            "settling_time": ts}


def _first_crossing(t, s, level) -> float:
    idx = np.nonzero(s >= level)[0]
    if idx.size == 0:
        return math.inf
    k = int(idx[0])
    if k == 0:
        return float(t[0])
    f = (level - s[k - 1]) / (s[k] - s[k - 1])
    return float(t[k - 1] + f * (t[k] - t[k - 1]))


@njit(cache=True)
def _propagate(Ad, bd, c, d, n):  # pragma: no cover - compiled
    x = np.zeros(Ad.shape[0])
    y = np.empty(n)
    for k in range(n):
        y[k] = c @ x + d
        x = Ad @ x + bd
    return y


def step_samples(sys, T: np.ndarray) -> np.ndarray:
    """Unit-step response of a SISO system at the uniform times ``T`` (from rest at ``T[0] = 0``).

    The same samples as ``control.step_response(sys, T=T).outputs``, ~20x faster: a step is constant
    between samples, so the zero-order-hold discretization ``x[k+1] = A_d x[k] + b_d`` with
    ``[[A_d, b_d], [0, 1]] = expm([[A, b], [0, 0]] dt)`` is exact (a discrete system uses its own
    matrices); the recurrence runs compiled. Live design panels recompute this on every slider move.
    """
    ss = ct.ss(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    n = A.shape[0]
    if n == 0:
        return np.full(len(T), float(D[0, 0]))
    if ss.isdtime(strict=True):
        Ad, bd = A, B[:, 0]
    else:
        dt = float(T[1] - T[0]) if len(T) > 1 else 0.0
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n] = A * dt, B[:, 0] * dt
        E = scipy.linalg.expm(M)
        Ad, bd = E[:n, :n], E[:n, n]
    return _propagate(np.ascontiguousarray(Ad), np.ascontiguousarray(bd), np.ascontiguousarray(C[0]),
                      float(D[0, 0]), len(T))


def step_figures(sys, *, t_final: float | None = None, band: float = 0.02, n_points: int = 4000,
                 input: int = 0, output: int = 0) -> dict[str, Any]:
    """Step-response figures of a linear system (unit step on one input, one output).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        The closed loop from reference to output (continuous or discrete).
    t_final : float, optional
        Length of the response [s]; default ``20 / |Re p_slowest|`` (twenty time constants of the
        slowest pole, so the response has settled); discrete: from ``|z|`` through ``s = ln z / T``.
    band : float
        Settling band (default 0.02).
    n_points : int
        Samples of a continuous response.
    input, output : int
        Which input and output of a MIMO system.

    Returns
    -------
    dict
        Everything of :func:`response_figures` (``y_final`` is the DC gain, not the last sample)
        plus ``stable`` (bool), ``dc_gain`` and ``t_final`` [s]. An unstable system returns
        ``stable = False`` with ``settling_time = inf`` and ``overshoot = inf``.
    """
    poles = closed_loop_poles(sys)
    stable = is_stable(sys)
    dt = sys.dt if sys.isdtime(strict=True) else 0.0
    if not stable:
        return {"stable": False, "dc_gain": math.nan, "t_final": 0.0, "final_value": math.nan, "peak": math.inf,
                "peak_time": math.inf, "overshoot": math.inf, "undershoot": math.nan, "rise_time": math.inf,
                "settling_time": math.inf}
    if t_final is None:
        if poles.size == 0:
            slow = 1.0
        elif dt:
            z = np.maximum(np.abs(poles), 1e-300)
            slow = float(np.min(-np.log(z))) / dt
        else:
            slow = float(np.min(-poles.real))
        t_final = 20.0 / max(slow, 1e-9)  # twenty time constants of the slowest pole
    sub = sys[output, input] if (sys.ninputs > 1 or sys.noutputs > 1) else sys
    dc = float(np.real(ct.dcgain(sub)))
    if dt:
        T = np.arange(0.0, t_final + dt / 2, dt)
    else:
        T = np.linspace(0.0, t_final, n_points)
    y = step_samples(sub, T)
    fig = response_figures(T, y, y_start=0.0, y_final=dc, band=band)
    fig.update(stable=True, dc_gain=dc, t_final=float(t_final))
    return fig


MARGIN_GRID = 1000  #: log-spaced points on which :func:`margins` looks for crossings before refining them


def _response(A, B, C, D, s: np.ndarray) -> np.ndarray:
    """``C (s I - A)^-1 B + D`` at each complex ``s`` (``z`` for a discrete loop), one LU solve per point."""
    n = A.shape[0]
    if n == 0:
        return np.full(s.shape, D[0, 0], dtype=complex)
    M = s[:, None, None] * np.eye(n) - A[None]
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (s.size, n, 1)))
    return (C.astype(complex) @ X)[:, 0, 0] + D[0, 0]


def margins(loop, w_min: float = 1e-2, w_max: float | None = None, n_points: int = MARGIN_GRID) -> dict[str, float]:
    """Gain and phase margins of an open loop ``L`` (SISO, unity negative feedback), from its state space.

    ``L(jw)`` (or ``L(e^{jwT})``) is evaluated on ``n_points`` log-spaced frequencies from ``w_min`` to
    ``w_max`` [rad/s] (default: the Nyquist frequency ``pi / T`` of a discrete loop, else 10^6 rad/s or 100
    times its fastest pole); each crossing of ``|L| = 1`` and of the negative real axis between two points is then
    refined to ``1e-10`` relative (Brent); ``w = 0`` counts as a phase crossover where ``L(0)`` is real and
    negative (an unstable plant's loop: the gain may not fall below ``1 / |L(0)|``). Of several, the phase margin is the one smallest in size and
    the gain margin the one nearest 0 dB, python-control's rule.

    Why not ``control.stability_margins``: it works on the transfer function's polynomials, and on the
    cascade's sampled loops (order 6-9, poles near ``z = 1``) 13 of 40 of them come out wrong
    (``benchmarks/bench_design.py``): pabst-pid at 5 kHz without the x filter, 33-39 deg at a frequency
    where ``|L|`` is 1,06, for a loop whose response crosses 1 at 149,6 rad/s with 57,5 deg (this
    function; the same loop unsampled: 57,6 deg); the inner loops' figures at frequencies where ``|L|`` is
    200-570. Where python-control sees the risk it falls back to splines: 40-130 ms a loop, 3 ms here.

    Returns
    -------
    dict
        ``gain_margin`` [1] (``inf``: the phase never crosses -180 deg), ``phase_margin_deg`` [deg] (``inf``:
        ``|L|`` never crosses 1), ``w_gain_crossover`` and ``w_phase_crossover`` [rad/s] (``nan``: none),
        ``stability_margin`` [1] (the minimum of ``|1 + L|`` on the grid).
    """
    sys = ct.ss(loop)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    dt = sys.dt if sys.isdtime(strict=True) else None
    if w_max is None:
        if dt:
            w_max = math.pi / dt * (1 - 1e-9)
        else:
            fastest = max((abs(v) for v in np.linalg.eigvals(A)), default=0.0) if A.size else 0.0
            w_max = max(1e6, 100 * fastest)
    w = np.geomspace(w_min, w_max, n_points)

    def at(wv):
        wv = np.atleast_1d(np.asarray(wv, dtype=float))
        return _response(A, B, C, D, np.exp(1j * wv * dt) if dt else 1j * wv)

    out = {"gain_margin": math.inf, "phase_margin_deg": math.inf, "w_gain_crossover": math.nan,
           "w_phase_crossover": math.nan, "stability_margin": math.nan}
    with np.errstate(all="ignore"):
        try:
            h = at(w)
        except np.linalg.LinAlgError:  # a pole on the grid (a degenerate loop): nothing to say
            return {k: math.nan for k in out}
        ok = np.isfinite(h)
        if not ok.all():
            return {k: math.nan for k in out}
        out["stability_margin"] = float(np.min(np.abs(1.0 + h)))

        def refine(f, i):
            return brentq(lambda x: f(at(x)[0]), w[i], w[i + 1], xtol=1e-10 * w[i])

        mag = np.abs(h) - 1.0
        wc = np.array([refine(lambda v: abs(v) - 1.0, i) for i in np.nonzero(np.diff(np.sign(mag)))[0]])
        # -180 deg: Im L changes sign where Re L < 0 (no phase unwrapping)
        im = np.sign(h.imag)
        cross = [i for i in np.nonzero(np.diff(im))[0] if h[i].real + h[i + 1].real < 0]
        w180 = [refine(lambda v: v.imag, i) for i in cross]
        try:  # at w = 0 too, as python-control counts it: an unstable plant's L(0) < -1 limits a gain reduction
            h0 = complex(_response(A, B, C, D, np.array([1.0 if dt else 0.0]))[0])
        except np.linalg.LinAlgError:  # an integrator: |L(0)| infinite
            h0 = complex(math.nan)
        if math.isfinite(h0.real) and h0.real < 0 and abs(h0.imag) <= 1e-9 * abs(h0.real):
            w180.insert(0, 0.0)
        w180 = np.array(w180)
        if wc.size:
            pm = np.remainder(np.angle(at(wc), deg=True), 360.0) - 180.0
            k = int(np.argmin(np.abs(pm)))
            out["phase_margin_deg"], out["w_gain_crossover"] = float(pm[k]), float(wc[k])
        if w180.size:
            gm = 1.0 / np.abs(at(w180))
            k = int(np.argmin(np.abs(np.log(gm))))
            out["gain_margin"], out["w_phase_crossover"] = float(gm[k]), float(w180[k])
    return out


def bode_data(loop, omega=None, *, n_points: int = 400) -> dict[str, Any]:
    """Bode data and margins of an open loop ``L`` (SISO), for unity negative feedback.

    Parameters
    ----------
    loop : control.StateSpace or control.TransferFunction
        The open loop ``L(s)`` (or ``L(z)``): controller times plant, broken at one point
        (e.g. :func:`input_loop` for state feedback).
    omega : array_like, optional
        Frequencies [rad/s]. Default: ``n_points`` log-spaced over python-control's range for this
        system (up to the Nyquist frequency ``pi / T`` of a discrete loop).

    Returns
    -------
    dict
        ``omega`` [rad/s], ``magnitude`` [1], ``magnitude_db`` [dB], ``phase_deg`` [deg] (unwrapped),
        ``gain_margin`` [1] and ``gain_margin_db`` [dB] (``inf`` if the phase never crosses -180 deg),
        ``phase_margin_deg`` [deg], ``w_gain_crossover`` and ``w_phase_crossover`` [rad/s] (``nan``
        when there is none), ``stability_margin`` (the minimum of ``|1 + L|`` over ``omega``), and ``bandwidth``
        [rad/s]: the first frequency where the closed loop ``T = L / (1 + L)`` falls 3 dB below
        its DC gain ``T(0)`` (``nan`` if it does not within ``omega``).
    """
    if omega is None:
        r = ct.frequency_response(loop)
        w = np.asarray(r.omega, dtype=float)
        w = np.logspace(np.log10(w[0]), np.log10(w[-1]), n_points)
    else:
        w = np.asarray(omega, dtype=float)
    if loop.isdtime(strict=True):
        w = w[w < math.pi / loop.dt]
    r = ct.frequency_response(loop, w)
    mag = np.abs(np.asarray(r.complex).ravel())
    Lj = np.asarray(r.complex).ravel()
    phase = np.degrees(np.unwrap(np.angle(Lj)))
    try:
        m = margins(loop, w_min=min(1e-2, float(w[0])) if w.size else 1e-2)
    except (np.linalg.LinAlgError, ValueError):  # a degenerate loop (e.g. a student's extreme gains)
        m = dict.fromkeys(("gain_margin", "phase_margin_deg", "w_gain_crossover", "w_phase_crossover"), math.nan)
    gm, pm, wpc, wgc = m["gain_margin"], m["phase_margin_deg"], m["w_phase_crossover"], m["w_gain_crossover"]
    with np.errstate(all="ignore"):
        Tj = Lj / (1.0 + Lj)
    Tmag = np.abs(Tj)
    bw = math.nan
    if Tmag.size:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                ref = abs(complex(np.squeeze(ct.dcgain(ct.feedback(loop, 1)))))
            except Exception:  # pragma: no cover - improper or singular loops
                ref = math.nan
        if not math.isfinite(ref) or ref == 0.0:
            ref = Tmag[0]
        below = np.nonzero(Tmag < ref / math.sqrt(2.0))[0]
        if below.size and ref > 0:
            k = int(below[0])
            if k == 0:
                bw = float(w[0])
            else:  # interpolate the dB level in log frequency
                lv = 20 * math.log10(ref / math.sqrt(2.0))
                m0, m1 = 20 * math.log10(Tmag[k - 1]), 20 * math.log10(max(Tmag[k], 1e-300))
                f = (lv - m0) / (m1 - m0) if m1 != m0 else 0.0
                bw = float(10 ** (math.log10(w[k - 1]) + f * (math.log10(w[k]) - math.log10(w[k - 1]))))

    def _f(v):
        v = float(v)
        return v if math.isfinite(v) else (math.inf if v > 0 else math.nan)

    gm = _f(gm)
    return {"omega": w, "magnitude": mag, "magnitude_db": 20 * np.log10(np.maximum(mag, 1e-300)), "phase_deg": phase,
            "gain_margin": gm, "gain_margin_db": 20 * math.log10(gm) if gm > 0 and math.isfinite(gm) else gm,
            "phase_margin_deg": _f(pm), "w_gain_crossover": _f(wgc) if float(wgc) > 0 else math.nan,
            "w_phase_crossover": _f(wpc) if float(wpc) > 0 else math.nan,
            "stability_margin": float(np.min(np.abs(1.0 + Lj))) if Lj.size else math.nan,
            "bandwidth": bw}


def input_loop(A, B, K, dt=None):
    """Loop of a state feedback ``u = -K x`` broken at the plant input: ``L = K (sI - A)^-1 B``.

    With unity negative feedback ``1 + L`` its closed loop has the poles of ``A - B K``; give it to
    :func:`bode_data` for the margins at the plant input.

    Parameters
    ----------
    A, B : array_like
        Plant matrices (n x n, n x 1).
    K : array_like
        Gain row (1 x n), same state order as ``A``.
    dt : float, optional
        Sampling period [s] for a discrete plant ``x[k+1] = A x[k] + B u[k]`` (``L = K (zI - A)^-1 B``).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    K = np.asarray(K, dtype=float).reshape(B.shape[1], A.shape[0])
    D = np.zeros((K.shape[0], B.shape[1]))
    return ct.ss(A, B, K, D) if dt is None else ct.ss(A, B, K, D, dt)
