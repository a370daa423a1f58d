"""Expected answers and reproduced figures, computed from a worksheet's reference configuration.

Nothing in a worksheet file is ever executed. An answer names one source, resolved here:

``design``       a path into :func:`maglev.design_report` (``gains.inner.kp``, ``figures.inner_max_abs_z``);
``paper_check``  an entry of the source's paper check by its quantity name (``computed``/``paper``/``agrees``);
``simulate``     a metric of :func:`maglev.simulate` (``P_ei``, ``contacts``, ``step.overshoot``) or a
                 whitelisted statistic of one recorded signal, ``std(x)``, ``dominant_frequency(c)``;
``compute``      a named computation of :data:`COMPUTATIONS` (plain Python registered below) with
                 keyword ``args`` that are numbers, text or booleans.

Figures and tables of the sources that a step can show beside the student's run are the functions
of :data:`REPRODUCTIONS`. Designs and runs are cached by their configuration, so a worksheet whose
questions share a configuration designs/simulates it once.
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable

import numpy as np

from maglev.config import Config, ConfigError, load_config
from maglev.jsonable import jsonable
from maglev.memo import Memo

# ------------------------------------------------------------------------------------------
# caches
# ------------------------------------------------------------------------------------------
# a worksheet's reference runs and designs, by configuration: 96 of each (a class's worksheets hold
# about 110 questions, most sharing a few configurations)
_runs: Memo = Memo(96)
_designs: Memo = Memo(96)


def _key(cfg: Config) -> str:
    return cfg.model_dump_json()


def cached_simulate(cfg: Config, duration: float | None = None):
    import maglev

    d = float(duration if duration is not None else cfg.duration)
    return _runs.get((_key(cfg), d), lambda: maglev.simulate(cfg, duration=d))


def cached_design(cfg: Config):
    import maglev

    return _designs.get(_key(cfg), lambda: maglev.design_report(cfg))


def clear_caches() -> None:
    _runs.clear()
    _designs.clear()


class AnswerError(ValueError):
    """An answer specification that cannot be computed (unknown path, metric, computation ...)."""


# ------------------------------------------------------------------------------------------
# resolving the four sources
# ------------------------------------------------------------------------------------------
def resolve_path(data: Any, path: str) -> Any:
    """Follow a dotted path through dicts and lists; a key may itself contain dots (``theorem_2.1``)."""
    parts = [p for p in path.split(".") if p != ""]
    cur = data
    i = 0
    while i < len(parts):
        if isinstance(cur, dict):
            for j in range(len(parts), i, -1):  # longest key first
                k = ".".join(parts[i:j])
                if k in cur:
                    cur = cur[k]
                    i = j
                    break
            else:
                keys = ", ".join(sorted(map(str, cur)))[:300]
                raise AnswerError(f"'{'.'.join(parts[:i + 1])}' not found (known here: {keys})")
        elif isinstance(cur, (list, tuple)) or hasattr(cur, "tolist"):
            seq = cur.tolist() if hasattr(cur, "tolist") else cur
            try:
                cur = seq[int(parts[i])]
            except (ValueError, IndexError):
                raise AnswerError(f"'{'.'.join(parts[:i + 1])}': index {parts[i]!r} not in a list of {len(seq)}") from None
            i += 1
        else:
            raise AnswerError(f"'{'.'.join(parts[:i])}' is a value, not a section")
    return cur


def design_value(cfg: Config, path: str) -> Any:
    rep = cached_design(cfg)
    data = rep.to_json()
    root = path.split(".", 1)[0]
    if root not in ("gains", "figures", "poles", "realizable", "problems"):
        # shorthand: inner.kp = gains.inner.kp, inner_max_abs_z = figures.inner_max_abs_z
        for sect in ("gains", "figures"):
            try:
                return resolve_path(data[sect], path)
            except AnswerError:
                pass
        raise AnswerError(f"design: '{path}' is neither in gains nor in figures of the {cfg.architecture} design"
                          f" (gains: {', '.join(data['gains'])}; figures: {', '.join(data['figures'])})")
    try:
        return resolve_path(data, path)
    except AnswerError as exc:
        raise AnswerError(f"design: {exc}") from None


def paper_entries(cfg: Config) -> list:
    if cfg.architecture == "cascade":
        from maglev.design.pabst_paper import paper_check
        from maglev.plant import PabstParams

        return paper_check(PabstParams.from_config(cfg.plant))
    return cached_design(cfg).paper_check


def paper_value(cfg: Config, quantity: str, field: str) -> Any:
    entries = paper_entries(cfg)
    for e in entries:
        if e.quantity == quantity:
            if field == "paper":
                from maglev.design.report import printed_value

                return printed_value(e.paper)[0]
            return e.agrees if field == "agrees" else e.computed
    names = "; ".join(e.quantity for e in entries)[:600]
    raise AnswerError(f"paper_check: no entry '{quantity}' (entries: {names})")


from maglev.measurements import STAT_RE as _STAT_RE, STATS as _STATS  # noqa: E402 - one home for a statistic


def simulate_value(cfg: Config, what: str, duration: float | None, window, f_min: float) -> Any:
    return run_value(cached_simulate(cfg, duration), what, window, f_min)


def run_value(res, what: str, window, f_min: float) -> Any:
    """A run metric (``P_ex``) or a statistic of a signal (``std(x)``) over ``window`` of a result."""
    m = _STAT_RE.match(what)
    if not m:
        try:
            val = resolve_path(res.metrics, what.strip())
        except AnswerError as exc:
            raise AnswerError(f"simulate: metric {exc}; or a statistic like std(x)"
                              f" ({', '.join(_STATS)})") from None
        return val
    stat, sig = m.groups()
    if stat not in _STATS:
        raise AnswerError(f"simulate: unknown statistic '{stat}'; allowed: {', '.join(_STATS)}")
    if sig not in res.signals:
        raise AnswerError(f"simulate: unknown signal '{sig}'; signals of this run: {', '.join(res.signals)}")
    t, y = res.signals["t"], res.signals[sig]
    if window:
        t0 = window[0]
        t1 = window[1] if len(window) > 1 else t[-1] + 1.0
        sel = (t >= t0) & (t <= t1)
        t, y = t[sel], y[sel]
    if len(t) < 2:
        raise AnswerError(f"simulate: the window {window} holds no samples of a {res.signals['t'][-1]:.3g} s run")
    return _STATS[stat](t, y, f_min)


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
    from maglev.plant import PabstParams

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
    from maglev.plant import drag_coefficient

    return drag_coefficient(_re(cfg, c))


@computation("drag_force")
def _fd(cfg, c: float, model: str = "morrison"):
    """Drag force [N] at speed c [m/s]: model 'morrison' (eqs. 26-29) or 'stokes' (eq. 25, 3 pi eta c D)."""
    from maglev.plant import drag_force_direct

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
    from maglev.design.cascade import compensator_current, compensator_model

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
    from maglev.linear import gxi_gain

    p = _pabst(cfg)
    return gxi_gain(p, p.x_min if x_e is None else float(x_e))


@computation("sampling_period")
def _T0(cfg):
    """T_0 = 1/f_0 [s]."""
    return 1.0 / cfg.sampling.f0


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
    T0 = 1.0 / cfg.sampling.f0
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
    from maglev.design.cascade import pid_discrete

    rep = cached_design(cfg)
    g = rep.gains.get(loop)
    if not g or "kp" not in g:
        raise AnswerError(f"pid_coefficient: no {loop} loop in this design")
    form = int(form)
    pid = pid_discrete(g["kp"], g["ti"], g["td"] or 0.0, 1.0 / cfg.sampling.f0, form, cfg.inner.t1_ratio,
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
    from maglev.design.cascade import zeta_from_overshoot

    return zeta_from_overshoot(float(overshoot))


@computation("overshoot_from_zeta")
def _osz(cfg, zeta: float):
    """Overshoot (fraction) of w_n^2/(s^2 + 2 zeta w_n s + w_n^2): exp(-pi zeta / sqrt(1 - zeta^2))."""
    z = float(zeta)
    return math.exp(-math.pi * z / math.sqrt(1 - z * z)) if z < 1 else 0.0


@computation("specht_printed_k")
def _sp_k(cfg, what: str = "settling_time"):
    """The printed K of Specht (2025) on the configured model: 'settling_time' [s], 'slowest_pole' [1/s] or 'alpha'."""
    import control as ct

    from maglev.design import loop
    from maglev.design.specht import PRINTED_K, reference_gain
    from maglev.specht import SpechtParams, linear_model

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
    from maglev.elias import PRINTED_GAINS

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


def _band_power(res, signal: str, f_lo: float, f_hi: float, t0: float) -> float:
    """Power of ``signal`` (its mean removed) in [f_lo, f_hi) Hz from ``t0`` on: Parseval on the
    Hann-windowed amplitude spectrum of :func:`maglev.analysis.spectrum` (the lab's spectrum)."""
    from maglev.analysis import spectrum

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
    i_mean = float(np.mean(res.signals["i"][res.signals["t"] >= t0]))
    x_e = i_mean / math.sqrt((p.m * p.g - p.f_e) / p.k)
    from maglev.config import with_overrides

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


def evaluate(spec, cfg: Config, duration: float | None = None) -> Any:
    """The value of one :class:`~maglev.labs.schema.AnswerSpec` on ``cfg`` (its ``set`` already applied)."""
    if spec.design is not None:
        val = design_value(cfg, spec.design)
    elif spec.paper_check is not None:
        val = paper_value(cfg, spec.paper_check, spec.field)
    elif spec.simulate is not None:
        val = simulate_value(cfg, spec.simulate, spec.duration or duration, spec.window, spec.f_min)
    else:
        fn = COMPUTATIONS.get(spec.compute)
        if fn is None:
            raise AnswerError(f"compute: unknown computation '{spec.compute}'; registered: {', '.join(sorted(COMPUTATIONS))}")
        try:
            val = fn(cfg, **{k: _setting_arg(cfg, k, v) for k, v in spec.args.items()})
        except TypeError as exc:
            raise AnswerError(f"compute: {spec.compute}: {exc}") from None
        except KeyError as exc:
            raise AnswerError(f"compute: {spec.compute}: the design of this configuration has no {exc}") from None
    if isinstance(val, dict) and set(val) == {"re", "im"}:
        val = complex(val["re"], val["im"])
    if isinstance(val, complex):
        val = abs(val)
    if isinstance(val, (bool, np.bool_)):
        return bool(val)
    if isinstance(val, str):
        return val
    if isinstance(val, (int, float, np.integer, np.floating)):
        v = float(val) * spec.scale
        if not math.isfinite(v):
            raise AnswerError(f"the computed value is {v} (not finite): the configuration does not give this quantity")
        if spec.greater_than is not None or spec.less_than is not None:
            return bool((spec.greater_than is None or v > spec.greater_than)
                        and (spec.less_than is None or v < spec.less_than))
        return v
    if val is None:
        raise AnswerError("the computed value is empty (null): the configuration does not give this quantity")
    raise AnswerError(f"the computed value is a {type(val).__name__}, not a number, text or true/false; "
                      "give a longer path (e.g. '.0' for the first item)")


def _setting_arg(cfg: Config, name: str, value: Any) -> Any:
    """An argument of a computation: ``"@reference.mean"`` is that setting's value in the configuration the
    answer runs on (a student's own, where the worksheet varies it), anything else itself."""
    if not (isinstance(value, str) and value.startswith("@")):
        return value
    obj: Any = cfg
    for part in value[1:].split("."):
        if not hasattr(obj, part):
            raise AnswerError(f"args.{name} = '{value}': '{value[1:]}' is not a setting of the configuration")
        obj = getattr(obj, part)
    return obj


def config_with(preset: str, *layers: dict) -> Config:
    merged: dict = {}
    for layer in layers:
        merged.update(layer or {})
    return load_config(preset, overrides=merged)


# ------------------------------------------------------------------------------------------
# reproductions of the sources' figures and tables
# ------------------------------------------------------------------------------------------
REPRODUCTIONS: dict[str, Callable[[Config], dict]] = {}
REPRODUCTION_TITLES: dict[str, dict] = {}


def reproduction(name: str, pt: str, en: str):
    def deco(fn):
        REPRODUCTIONS[name] = fn
        REPRODUCTION_TITLES[name] = {"pt": pt, "en": en}
        return fn
    return deco


def _thin(t: np.ndarray, n: int = 1500) -> slice:
    step = max(1, int(math.ceil(len(t) / n)))
    return slice(None, None, step)


def _series(res, names: list[str], scale: dict | None = None) -> dict:
    from maglev.engine import signal_units

    t = res.signals["t"]
    sl = _thin(t)
    scale = scale or {}
    units = signal_units(res.config)
    return {"x": {"name": "t", "unit": "s", "values": t[sl].tolist()},
            "series": [{"name": n, "unit": scale.get(n, (1.0, units.get(n, "")))[1],
                        "values": (res.signals[n][sl] * scale.get(n, (1.0, ""))[0]).tolist()} for n in names]}


def _with(cfg: Config, **ov) -> Config:
    from maglev.config import with_overrides

    return with_overrides(cfg, {k.replace("__", "."): v for k, v in ov.items()})


@reproduction("pabst-figure-11", "Figura 11: malha aberta", "Figure 11: open loop")
def _fig11(cfg):
    res = cached_simulate(cfg)
    out = _series(res, ["x", "i"])
    out.update(kind="series", note={"pt": "x(t) e i(t) com a tensão de equilíbrio de x_e mantida na bobina",
                                    "en": "x(t) and i(t) with the equilibrium voltage of x_e held on the coil"})
    return out


from maglev.design.pabst_paper import KIND_PT, TABLE_2, TABLE_3, table_3_config, thesis_start  # noqa: E402  (the printed tables' one home)


@reproduction("pabst-table-2", "Tabela 2: potência de e_i(t)", "Table 2: power of e_i(t)")
def _tab2(cfg):
    rows = []
    base = _with(cfg, outer__kind="none") if cfg.outer.kind != "none" else cfg
    # the thesis's start, its x excepted: the current loop alone drives x (Figure 16), so x(0) stays the
    # config's; with no prefilter and no x filter here, "zero" changes only i_f(0), which is i(0) = 0 anyway
    base = _with(base, **{k.replace(".", "__"): v for k, v in thesis_start(base, position=False).items()})
    for (disc, f0), printed in TABLE_2.items():
        c = _with(base, inner__discretization=disc, sampling__f0=f0)
        lit = {1: {"inner.literal_eq41": True}, 2: None, 3: {"inner.literal_eq53": True}}[disc]
        ours = cached_simulate(c).metrics["P_ei"]
        ours_lit = cached_simulate(_with(c, **{k.replace(".", "__"): v for k, v in lit.items()})).metrics["P_ei"] if lit else None
        rows.append([disc, f0 / 1000, printed, ours, ours_lit, bool(cached_design(c).figures["inner_discrete_stable"])])
    return {"kind": "table",
            "columns": [{"pt": "Discretização", "en": "Discretization"}, {"pt": "f0 (kHz)", "en": "f0 (kHz)"},
                        {"pt": "Tese: P_ei (A²)", "en": "Thesis: P_ei (A²)"}, {"pt": "Nosso: P_ei (A²)", "en": "Ours: P_ei (A²)"},
                        {"pt": "Nosso, eq. 41/53 como impressas", "en": "Ours, eq. 41/53 as printed"},
                        {"pt": "malha amostrada estável", "en": "sampled loop stable"}],
            "rows": rows}


@reproduction("pabst-figure-21", "Figuras 17 e 21: espectro da corrente em malha aberta e fechada",
              "Figures 17 and 21: spectrum of the current in open and closed loop")
def _fig21(cfg):
    from maglev.analysis import spectrum

    t0 = 0.03
    closed = cached_simulate(cfg, 0.5)
    opened = cached_simulate(_open_loop_twin(cfg, closed, t0), 0.5)
    sp_c = spectrum(closed.signals["t"], closed.signals["i"], t0)
    sp_o = spectrum(opened.signals["t"], opened.signals["i"], t0)
    sel = (sp_c["f"] > 0) & (sp_c["f"] <= 5000.0)
    sl = _thin(sp_c["f"][sel])
    return {"kind": "series", "x": {"name": "f", "unit": "Hz", "values": sp_c["f"][sel][sl].tolist()},
            "series": [{"name": "i, malha aberta / open loop (dB)", "unit": "dB A", "values": sp_o["amplitude_db"][sel][sl].tolist()},
                       {"name": "i, malha fechada / closed loop (dB)", "unit": "dB A", "values": sp_c["amplitude_db"][sel][sl].tolist()}],
            "note": {"pt": "A mesma posição aleatória (Figura 16); em malha aberta a bobina fica na tensão de equilíbrio"
                           " da corrente média da malha fechada. Espectro de 30 a 500 ms, média removida.",
                     "en": "The same random position (Figure 16); in open loop the coil is held at the equilibrium"
                           " voltage of the closed loop's mean current. Spectrum from 30 to 500 ms, mean removed."}}


@reproduction("pabst-table-3", "Tabela 3: potências dos sinais de erro e de perturbação",
              "Table 3: powers of the error and disturbance signals")
def _tab3(cfg):
    rows = []
    for (kind, f0), printed in TABLE_3.items():
        # started as the thesis starts (filters at 0, x(0) = D/2): see pabst_paper.thesis_start
        m = cached_simulate(table_3_config(cfg, kind, f0), 1.0).metrics
        rows.append([{"pt": KIND_PT[kind], "en": kind}, f0 / 1000, *printed, m["P_ex"], m["P_ei"], m["P_fd"], m["P_ea"]])
    cols = ["P_ex (m²)", "P_ei (A²)", "P_fd (N²)", "P_ea (V²)"]
    return {"kind": "table",
            "columns": [{"pt": "Referência", "en": "Reference"}, {"pt": "f0 (kHz)", "en": "f0 (kHz)"}]
            + [{"pt": f"Tese: {c}", "en": f"Thesis: {c}"} for c in cols]
            + [{"pt": f"Nosso, início da tese: {c}", "en": f"Ours, thesis's start: {c}"} for c in cols],
            "note": {"pt": "Como na tese (seção 3), os filtros e controladores partem de zero e a esfera de x(0) = D/2,"
                           " encostada na bobina.",
                     "en": "As in the thesis (section 3), the filters and controllers start at zero and the sphere at"
                           " x(0) = D/2, resting on the coil."},
            "rows": rows}


@reproduction("pabst-figure-27", "Figura 27: controle PD discretizado", "Figure 27: discretized PD control")
def _fig27(cfg):
    out = _series(cached_simulate(cfg), ["x_ref", "x"])
    out["kind"] = "series"
    return out


@reproduction("pabst-figure-33", "Figuras 33-34: faixas de operação a 1 kHz",
              "Figures 33-34: operating ranges at 1 kHz")
def _fig33(cfg):
    runs = []
    t_ref = None
    for ref in (0.006, 0.02, 0.03, 0.04, 0.05, 0.06):
        res = cached_simulate(_with(cfg, sampling__f0=1000.0, reference__kind="constant", reference__mean=ref,
                                    initial__x=ref), 1.0)
        t = res.signals["t"]
        sl = _thin(t)
        t_ref = t[sl]
        runs.append({"name": f"x (x_ref = {ref * 1e3:g} mm)", "unit": "m", "values": res.signals["x"][sl].tolist()})
    return {"kind": "series", "x": {"name": "t", "unit": "s", "values": t_ref.tolist()}, "series": runs}


@reproduction("pabst-figure-35", "Figuras 35-36: perfis de referência a 2 kHz",
              "Figures 35-36: reference profiles at 2 kHz")
def _fig35(cfg):
    series = []
    t_ref = None
    for kind in ("square", "triangle", "sine"):
        res = cached_simulate(_with(cfg, reference__kind=kind), 1.0)
        t = res.signals["t"]
        sl = _thin(t)
        t_ref = t[sl]
        series.append({"name": f"x ({kind})", "unit": "m", "values": res.signals["x"][sl].tolist()})
        series.append({"name": f"i ({kind})", "unit": "A", "values": res.signals["i"][sl].tolist()})
    return {"kind": "series", "x": {"name": "t", "unit": "s", "values": t_ref.tolist()}, "series": series}


def _paper_rows(entries) -> dict:
    return {"kind": "table",
            "columns": [{"pt": "Grandeza", "en": "Quantity"}, {"pt": "Onde", "en": "Where"},
                        {"pt": "Impresso", "en": "Printed"}, {"pt": "Calculado", "en": "Computed"},
                        {"pt": "Unidade", "en": "Unit"}, {"pt": "Confere", "en": "Agrees"}, {"pt": "Nota", "en": "Note"}],
            "rows": [[_en_pt(e, "quantity"), _en_pt(e, "where"), e.paper, e.computed, e.unit, e.agrees, _en_pt(e, "note")]
                     for e in entries]}


def _en_pt(entry, name: str) -> dict:
    return {"pt": entry.text(name, "pt"), "en": entry.text(name, "en")}


@reproduction("paper-check", "Conferência dos números impressos", "Paper check of the printed numbers")
def _pc(cfg):
    return _paper_rows(paper_entries(cfg))


@reproduction("specht-figure-2", "Figura 2: resposta ao degrau de referência", "Figure 2: response to the reference step")
def _sp2(cfg):
    out = _series(cached_simulate(cfg), ["x_ref", "x", "v"])
    out["kind"] = "series"
    return out


@reproduction("specht-figure-4", "Figura 4: erros de estimação do observador", "Figure 4: observer estimation errors")
def _sp4(cfg):
    out = _series(cached_simulate(cfg), ["x", "e_x", "e_i", "e_c"])
    out["kind"] = "series"
    return out


@reproduction("elias-figure-3", "Figuras 2-3: estado e sinal de controle", "Figures 2-3: state and control signal")
def _el3(cfg):
    out = _series(cached_simulate(cfg), ["x1", "c", "u", "w"])
    out["kind"] = "series"
    return out


@reproduction("elias-table-1", "Tabela 1: ganhos dos Teoremas 2.1 e 2.2", "Table 1: gains of Theorems 2.1 and 2.2")
def _el_t1(cfg):
    from maglev.elias import PRINTED_GAINS

    rep = cached_design(cfg).to_json()["gains"]
    rows = []
    for th in ("2.1", "2.2"):
        ours = rep.get(f"theorem_{th}", {}).get("K") or []
        for j, printed in enumerate(np.asarray(PRINTED_GAINS[th]).reshape(-1, 2).tolist()):
            o = ours[j] if j < len(ours) else [None, None]
            o = np.asarray(o, dtype=float).ravel().tolist() if o is not None else [None, None]
            rows.append([th, f"K{j + 1}", printed[0], printed[1], o[0], o[1]])
    return {"kind": "table",
            "columns": [{"pt": "Teorema", "en": "Theorem"}, {"pt": "Regra", "en": "Rule"},
                        {"pt": "Impresso k1", "en": "Printed k1"}, {"pt": "Impresso k2", "en": "Printed k2"},
                        {"pt": "Nosso k1", "en": "Ours k1"}, {"pt": "Nosso k2", "en": "Ours k2"}],
            "rows": rows}


def reproduce(name: str, cfg: Config) -> dict:
    fn = REPRODUCTIONS.get(name)
    if fn is None:
        raise AnswerError(f"reproduce: unknown figure or table '{name}'; registered: {', '.join(sorted(REPRODUCTIONS))}")
    data = fn(cfg)
    data = jsonable(data)
    data["id"] = name
    data["title"] = REPRODUCTION_TITLES[name]
    return data


__all__ = ["COMPUTATIONS", "REPRODUCTIONS", "AnswerError", "cached_design", "cached_simulate", "clear_caches",
           "config_with", "evaluate", "reproduce", "ConfigError"]
