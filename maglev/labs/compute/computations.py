"""The registry of named computations (``compute = "..."`` in a worksheet): each a small function of the
configuration and keyword arguments, calling the formula's one home (:mod:`maglev.plant`,
:mod:`maglev.design.cascade`, ...); its docstring's first line is the author's reference.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import control as ct
import numpy as np

from maglev.analysis import spectrum
from maglev.config import Config, load_config, with_overrides
from maglev.design import loop
from maglev.design.cascade import compensator_current, compensator_model, pid_discrete, zeta_from_overshoot
from maglev.design.specht import PRINTED_K, reference_gain
from maglev.elias import PRINTED_GAINS
from maglev.labs.compute.sources import AnswerError, cached_design, cached_simulate
from maglev.linear import gxi_gain
from maglev.plant import PabstParams, drag_coefficient, drag_force_direct
from maglev.specht import SpechtParams, linear_model


# ------------------------------------------------------------------------------------------
# named computations
# ------------------------------------------------------------------------------------------
COMPUTATIONS: dict[str, Callable[..., Any]] = {}
COMPUTATION_DOCS: dict[str, str] = {}


def computation(name: str):
    """Register ``fn(cfg, **args)`` under ``name`` (its docstring is the author's reference)."""

    def deco(fn):
        COMPUTATIONS[name] = fn
        COMPUTATION_DOCS[name] = (fn.__doc__ or "").strip().splitlines()[0] if fn.__doc__ else ""
        return fn
    return deco


def _pabst(cfg: Config):
    if cfg.plant.model != "pabst":
        raise AnswerError(f"this computation needs the Pabst plant (plant.model = 'pabst'), not '{cfg.plant.model}'")
    return PabstParams.from_config(cfg.plant)


@computation("weight")
def _weight(cfg):
    """Weight of the sphere m g [N]."""
    return _pabst(cfg).weight


@computation("buoyancy_force")
def _buoy(cfg):
    """Buoyancy f_e = rho g pi D^3 / 6 [N]."""
    return _pabst(cfg).f_e


@computation("inductance")
def _ind(cfg, x: float):
    """L(x) = L1 + 2k/x [H] (eq. 56) at the position x [m]."""
    return _pabst(cfg).L(float(x))


@computation("inductance_slope")
def _dldx(cfg, x: float):
    """dL/dx = -2k/x^2 [H/m] at x [m]."""
    return _pabst(cfg).dL_dx(float(x))


@computation("magnetic_force")
def _fmag(cfg, i: float, x: float):
    """Magnitude of the magnetic force k (i/x)^2 [N] (eqs. 16, 24) for current i [A] at x [m]."""
    return _pabst(cfg).magnetic_force(float(i), float(x))


@computation("coenergy")
def _coen(cfg, i: float, x: float):
    """Co-energy W' = L(x) i^2 / 2 [J] (eq. 15)."""
    return _pabst(cfg).coenergy(float(i), float(x))


@computation("equilibrium_current")
def _ie(cfg, x_e: float):
    """i_e = x_e sqrt((m g - f_e)/k) [A] (eq. 60)."""
    return _pabst(cfg).i_e(float(x_e))


@computation("equilibrium_voltage")
def _ve(cfg, x_e: float):
    """v_e = R i_e(x_e) [V]."""
    return _pabst(cfg).v_e(float(x_e))


@computation("equilibrium_range")
def _xrange(cfg, v: float | None = None):
    """Largest x_e whose equilibrium voltage R i_e(x_e) fits in v [V] (default limits.v_max) [m], eq. 60."""
    return _pabst(cfg).x_e_for_voltage(cfg.limits.v_max if v is None else float(v))


@computation("reynolds")
def _re(cfg, c: float):
    """Reynolds number rho |c| D / eta of the sphere at speed c [m/s] (eq. 21)."""
    return _pabst(cfg).reynolds(float(c))


@computation("drag_coefficient")
def _cd(cfg, c: float):
    """Morrison's C_d(Re) (eqs. 26-29) at speed c [m/s]."""
    return drag_coefficient(_re(cfg, c))


@computation("drag_force")
def _fd(cfg, c: float, model: str = "morrison"):
    """Drag force [N] at speed c [m/s]: model 'morrison' (eqs. 26-29) or 'stokes' (eq. 25, 3 pi eta c D)."""
    p = _pabst(cfg)
    if model == "stokes":
        return p.stokes_drag(float(c))
    if model != "morrison":
        raise AnswerError("drag_force: model is 'morrison' or 'stokes'")
    return abs(drag_force_direct(float(c), p))


@computation("drag_regime")
def _regime(cfg, c: float):
    """'stokes' (Re < 2, Morrison 2013), 'transition' (2 <= Re < 1000) or 'pressure' (Re >= 1000) at speed c."""
    re_ = _re(cfg, c)
    return "stokes" if re_ < 2.0 else ("transition" if re_ < 1000.0 else "pressure")


@computation("stokes_speed_limit")
def _cstokes(cfg, re: float = 2.0):
    """Speed [m/s] at which Re reaches the given value (default 2, the end of the Stokes regime)."""
    return _pabst(cfg).speed_at_reynolds(float(re))


@computation("stokes_pole")
def _sp(cfg):
    """3 pi eta D / m [1/s] (eq. 94)."""
    return _pabst(cfg).stokes_pole


@computation("hover_acceleration")
def _u_e(cfg):
    """u at equilibrium: the magnetic acceleration that balances gravity and buoyancy, -(g - f_e/m) [m/s^2]."""
    return _pabst(cfg).hover_acceleration


@computation("compensator_current")
def _iref(cfg, x: float, u: float | None = None):
    """Feedback linearization i_ref = x sqrt(-m u / k) [A] (eq. 36); u [m/s^2] defaults to the hover value."""
    p = _pabst(cfg)
    u = p.hover_acceleration if u is None else float(u)
    if u > 0:
        raise AnswerError("compensator_current: u must be <= 0 (the magnet only pulls)")
    return compensator_current(float(x), u, *compensator_model(cfg.compensator, p))


@computation("gvi_gain")
def _gvi_k(cfg, x_e: float | None = None):
    """High-frequency gain 1/L(x_e) of G_vi = 1/(s L + R) [1/H] (eq. 71); x_e defaults to D/2."""
    p = _pabst(cfg)
    return 1.0 / p.L(p.x_min if x_e is None else float(x_e))


@computation("gvi_pole")
def _gvi_p(cfg, x_e: float | None = None):
    """Pole R / L(x_e) of G_vi and G_xi [rad/s] (eq. 74); x_e defaults to D/2."""
    p = _pabst(cfg)
    return p.R / p.L(p.x_min if x_e is None else float(x_e))


@computation("gxi_gain")
def _gxi_k(cfg, x_e: float | None = None):
    """High-frequency gain 2 sqrt(m g k)/(x_e L(x_e)) of G_xi [A/m] (eq. 70, without buoyancy)."""
    p = _pabst(cfg)
    return gxi_gain(p, p.x_min if x_e is None else float(x_e))


@computation("sampling_period")
def _T0(cfg):
    """T_0 = 1/f_0 [s]."""
    return cfg.sampling.T0


@computation("nyquist_frequency")
def _fn(cfg):
    """Half the sampling frequency f_0/2 [Hz]: the highest frequency a sampled signal represents."""
    return cfg.sampling.f0 / 2.0


@computation("alias_frequency")
def _alias(cfg, f: float):
    """Apparent frequency [Hz] of a sinusoid of f [Hz] sampled at f_0: folded into [0, f_0/2]."""
    f0 = cfg.sampling.f0
    r = math.fmod(abs(float(f)), f0)
    return min(r, f0 - r)


@computation("zoh_gain_db")
def _zoh_db(cfg, f: float):
    """|H_ZOH(j 2 pi f)| / T_0 in dB (eq. 55): the hold's attenuation at f [Hz]."""
    T0 = cfg.sampling.T0
    w = 2 * math.pi * float(f)
    mag = abs(math.sin(w * T0 / 2) / (w * T0 / 2)) if w > 0 else 1.0
    return 20 * math.log10(max(mag, 1e-300))


@computation("zoh_delay")
def _zoh_delay(cfg):
    """Mean delay of the zero-order hold T_0/2 [s] (its phase is -w T_0/2)."""
    return 0.5 / cfg.sampling.f0


@computation("filter_gain_db")
def _lp_db(cfg, f: float, tau: float):
    """Gain of 1/(tau s + 1) at f [Hz] in dB (eq. 75)."""
    w = 2 * math.pi * float(f)
    return -10 * math.log10(1 + (w * float(tau)) ** 2)


@computation("pid_coefficient")
def _pidq(cfg, form: int, coefficient: str, loop: str = "inner", literal: bool = False):
    """A coefficient (q0, q1, q2, p1, p2) of the discrete PID of the given form (1, 2, 3) of the designed loop.

    ``literal = true`` uses eq. 53 as printed (gamma from T_i) for form 3.
    """
    rep = cached_design(cfg)
    g = rep.gains.get(loop)
    if not g or "kp" not in g:
        raise AnswerError(f"pid_coefficient: no {loop} loop in this design")
    form = int(form)
    pid = pid_discrete(g["kp"], g["ti"], g["td"] or 0.0, cfg.sampling.T0, form, cfg.inner.t1_ratio,
                       literal_eq53=bool(literal))
    table = {"q0": pid.num[0], "q1": pid.num[1], "q2": pid.num[2], "p1": pid.den[1], "p2": pid.den[2]}
    if coefficient not in table:
        raise AnswerError(f"pid_coefficient: coefficient is one of {', '.join(table)}")
    return table[coefficient]


@computation("pd_steady_error")
def _pd_err(cfg):
    """Steady-state position error of the PD on 1/s^2 under gravity: -(g - f_e/m) / K_p [m]."""
    rep = cached_design(cfg)
    return _u_e(cfg) / rep.gains["outer"]["kp"]


@computation("zeta_from_overshoot")
def _zos(cfg, overshoot: float):
    """Damping ratio of a second-order step with the given overshoot (fraction)."""
    return zeta_from_overshoot(float(overshoot))


@computation("overshoot_from_zeta")
def _osz(cfg, zeta: float):
    """Overshoot (fraction) of w_n^2/(s^2 + 2 zeta w_n s + w_n^2): exp(-pi zeta / sqrt(1 - zeta^2))."""
    z = float(zeta)
    return math.exp(-math.pi * z / math.sqrt(1 - z * z)) if z < 1 else 0.0


@computation("specht_printed_k")
def _sp_k(cfg, what: str = "settling_time"):
    """The printed K of Specht (2025) on the configured model: 'settling_time' [s], 'slowest_pole' [1/s] or 'alpha'."""
    if cfg.plant.model != "specht":
        raise AnswerError("specht_printed_k needs the Specht plant")
    A, B, C = linear_model(SpechtParams.from_config(cfg.plant, cfg.disturbance.mass_factor))
    a = reference_gain(A, B, C, PRINTED_K)
    if what == "alpha":
        return a
    poles = np.linalg.eigvals(A - B @ PRINTED_K)
    if what == "slowest_pole":
        return float(max(poles.real))
    if what == "settling_time":
        return loop.step_figures(ct.ss(A - B @ PRINTED_K, B * a, C, 0))["settling_time"]
    raise AnswerError("specht_printed_k: what is 'settling_time', 'slowest_pole' or 'alpha'")


@computation("specht_operating_point")
def _sp_op(cfg, what: str = "p0"):
    """Operating point of the Specht plant: 'p0' [m], 'i0' [A], 'v0' [V]."""
    rep = cached_design(cfg)
    op = rep.gains["operating_point"]
    if what not in op:
        raise AnswerError(f"specht_operating_point: what is one of {', '.join(op)}")
    return op[what]


@computation("elias_equilibrium_current")
def _el_i0(cfg, w: float = 0.0):
    """i0 of eq. 9 of Elias et al. (2016) [A]: sqrt(2/(lambda mu) (m g + w) (1 + mu y0)^2)."""
    pl = cfg.plant
    if pl.model != "elias":
        raise AnswerError("elias_equilibrium_current needs the Elias plant")
    return math.sqrt(2 / (pl.lam * pl.mu) * (pl.mass * pl.g + float(w)) * (1 + pl.mu * pl.y0) ** 2)


@computation("elias_gain_norm")
def _el_kn(cfg, theorem: str = "2.2", gains: str = "designed"):
    """Largest |K_j| entry over the eight rules of Theorem 2.1 or 2.2: 'designed' (ours) or 'printed' (Table 1)."""
    if gains == "printed":
        return float(np.max(np.abs(np.asarray(PRINTED_GAINS[str(theorem)]))))
    rep = cached_design(cfg)
    key = f"theorem_{theorem}_max_abs"
    return rep.figures["gain_size"][key]


@computation("shannon_rate")
def _shannon(cfg, f_b: float | None = None):
    """Smallest sampling rate 2 f_b [Hz] of Shannon's theorem; f_b defaults to inner.bandwidth_hz."""
    return 2.0 * (cfg.inner.bandwidth_hz if f_b is None else float(f_b))


@computation("stability_limit_f0")
def _f0_limit(cfg, f_lo: float = 200.0, f_hi: float = 10000.0):
    """Smallest sampling rate [Hz] in [f_lo, f_hi] from which the designed current loop's largest |z| is
    below 1 (bisection to 1 Hz; the design at each f0, gains and filters as the lab designs them)."""
    def stable(f0: float) -> bool:
        c = load_config(base=cfg.model_dump(mode="json"), overrides={"sampling.f0": f0})
        return bool(cached_design(c).figures.get("inner_discrete_stable"))
    lo, hi = float(f_lo), float(f_hi)
    if stable(lo) or not stable(hi):
        raise AnswerError(f"stability_limit_f0: the loop must be unstable at f_lo = {lo:g} Hz and stable at f_hi = {hi:g} Hz")
    while hi - lo > 1.0:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    return hi


@computation("discrete_time_constant")
def _tau_z(cfg):
    """Time constant -T0 / ln(max |z|) [s] of the slowest pole of the designed sampled current loop
    (a pole z = e^{s T0} decays as |z|^n = e^{-n T0 / tau}); the loop must be stable."""
    zmax = cached_design(cfg).figures.get("inner_max_abs_z")
    if not isinstance(zmax, float) or not 0.0 < zmax < 1.0:
        raise AnswerError("discrete_time_constant: the sampled current loop is not stable here (max |z| >= 1)")
    return -1.0 / (cfg.sampling.f0 * math.log(zmax))


@computation("anti_aliasing_gain_db")
def _aa_db(cfg, f: float):
    """Gain in dB at f [Hz] of the designed anti-aliasing filter 1/(tau_f s + 1) of the current (eq. 75)."""
    tau = cached_design(cfg).gains["inner"]["tau_f"]
    return _lp_db(cfg, f, tau)


@computation("outcome")
def _outcome(cfg, duration: float | None = None):
    """Where the sphere is at the end of a run: 'coil' (on the magnet face), 'floor' (out of range) or 'free'."""
    res = cached_simulate(cfg, duration)
    last = int(res.signals["contact"][-1]) if len(res.signals["contact"]) else 0
    return {0: "free", 1: "coil", 2: "floor"}.get(last, "free")


@computation("contact_time")
def _tcontact(cfg, duration: float | None = None):
    """First time [s] the sphere touches the coil or leaves the range (nan-free: error if it never does)."""
    res = cached_simulate(cfg, duration)
    hit = np.nonzero(res.signals["contact"] != 0)[0]
    if not hit.size:
        raise AnswerError("contact_time: the sphere never touches the coil nor leaves the range in this run")
    return float(res.signals["t"][hit[0]])


@computation("linear_contact_time")
def _tcontact_linear(cfg):
    """Contact time [s] the linearization predicts: delta x(t) = delta x0 cosh(lambda t) from x(0) to the coil
    face D/2, lambda^2 = 2 (g - f_e/m) / x_e (the open loop's x_e); the nonlinear run touches earlier."""
    p = _pabst(cfg)
    x_e = cfg.inner.open_loop_x_e if cfg.inner.open_loop_x_e is not None else cfg.reference.mean
    dx0, reach = cfg.initial.x - x_e, p.x_min - x_e
    if dx0 >= 0 or reach >= 0:
        raise AnswerError("linear_contact_time: x(0) must lie between the coil face and x_e")
    return math.acosh(reach / dx0) / p.open_loop_pole(x_e)


def _band_power(res, signal: str, f_lo: float, f_hi: float, t0: float) -> float:
    """Power of ``signal`` (its mean removed) in [f_lo, f_hi) Hz from ``t0`` on: Parseval on the
    Hann-windowed amplitude spectrum of :func:`maglev.analysis.spectrum` (the lab's spectrum)."""
    if signal not in res.signals:
        raise AnswerError(f"unknown signal '{signal}'; signals of this run: {', '.join(res.signals)}")
    sp = spectrum(res.signals["t"], res.signals[signal], t0)
    sel = (sp["f"] >= f_lo) & (sp["f"] < f_hi)
    return float(np.sum(sp["amplitude"][sel] ** 2) / 2.0)


@computation("band_power_fraction")
def _band_fraction(cfg, signal: str, f: float, t0: float = 0.0, duration: float | None = None):
    """Fraction of a signal's spectral power (mean removed, from t0 [s]) above f [Hz] in the run."""
    res = cached_simulate(cfg, duration)
    total = _band_power(res, signal, 0.0, math.inf, t0)
    if total <= 0.0:
        raise AnswerError(f"band_power_fraction: '{signal}' is constant in this run")
    return _band_power(res, signal, float(f), math.inf, t0) / total


def _open_loop_twin(cfg: Config, res, t0: float) -> Config:
    """The same run with the coil held at the equilibrium voltage of the closed loop's mean current
    (eq. 60 inverted: x_e = i / sqrt((m g - f_e)/k)), so both carry the same current (e_a ~ i)."""
    p = _pabst(cfg)
    if cfg.architecture != "cascade" or cfg.inner.open_loop_x_e is not None:
        raise AnswerError("disturbance_gain_db needs the closed current loop of the cascade")
    x_e = p.x_e_for_current(float(np.mean(res.signals["i"][res.signals["t"] >= t0])))

    return with_overrides(cfg, {"inner.open_loop_x_e": x_e})


@computation("disturbance_gain_db")
def _dist_gain(cfg, f_lo: float, f_hi: float, signal: str = "i", t0: float = 0.03, duration: float | None = None):
    """Closed loop against open loop [dB]: power of i in [f_lo, f_hi) Hz, the coil held open-loop at the same mean current."""
    res = cached_simulate(cfg, duration)
    ol = cached_simulate(_open_loop_twin(cfg, res, t0), duration)
    closed, open_ = _band_power(res, signal, f_lo, f_hi, t0), _band_power(ol, signal, f_lo, f_hi, t0)
    if closed <= 0.0 or open_ <= 0.0:
        raise AnswerError(f"disturbance_gain_db: no power of '{signal}' between {f_lo:g} and {f_hi:g} Hz")
    return 10.0 * math.log10(closed / open_)

