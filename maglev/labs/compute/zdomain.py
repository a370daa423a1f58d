"""Computations of the worksheet on margins and design in z (``labs/pabst-5b-margens-e-projeto-em-z.md``): the
formulas live in :mod:`maglev.design.zdomain` and :mod:`maglev.design.as_built`; these read them on the
worksheet's configuration (imported once, at the end of :mod:`.computations`).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from maglev.config import with_overrides
from maglev.design import zdomain as zd
from maglev.design.loop import response_figures
from maglev.labs.compute.computations import _pabst, _osz, computation
from maglev.labs.compute.sources import AnswerError, cached_design, cached_simulate

_POLES = ("deadbeat", "cancel")


def _plant_z(cfg) -> tuple[float, float]:
    p = _pabst(cfg)
    x_e = cfg.inner.design_x or p.x_min
    return zd.first_order_zoh(p.R, p.L(x_e), cfg.sampling.T0)


def _pi(cfg, poles: str) -> tuple[float, float]:
    if poles not in _POLES:
        raise AnswerError(f"poles is one of {', '.join(_POLES)}, not '{poles}'")
    a, b = _plant_z(cfg)
    z1 = a if poles == "cancel" else 0.0
    return zd.pi_pole_placement(a, b, z1, 0.0)


@computation("zdomain_plant")
def _zplant(cfg, what: str = "a"):
    """G_vi = 1/(L(x_e) s + R) with the hold, b/(z - a): what = 'a' (the pole [1]), '1-a' or 'b' (the gain [A/V])."""
    a, b = _plant_z(cfg)
    out = {"a": a, "1-a": 1.0 - a, "b": b}
    if what not in out:
        raise AnswerError("zdomain_plant: what is 'a', '1-a' or 'b'")
    return out[what]


@computation("zdomain_pi")
def _zpi(cfg, poles: str = "deadbeat", coefficient: str = "q0"):
    """PI placed in z on b/(z - a): poles 'deadbeat' (0, 0) or 'cancel' (a, 0); coefficient 'q0' or 'q1' [V/A]."""
    q0, q1 = _pi(cfg, poles)
    if coefficient not in ("q0", "q1"):
        raise AnswerError("zdomain_pi: coefficient is 'q0' or 'q1'")
    return q0 if coefficient == "q0" else q1


@computation("zdomain_max_abs_z")
def _zmax(cfg, poles: str = "deadbeat", delay: int = 0):
    """Largest |z| of the closed loop of the PI placed in z on b/(z - a), with delay samples of computation delay."""
    a, b = _plant_z(cfg)
    return float(np.max(np.abs(zd.pi_closed_loop_poles(a, b, *_pi(cfg, poles), delay=int(delay)))))


def _law_run(cfg, poles: str, predictor: bool):
    c = with_overrides(cfg, {"law.source": zd.pi_law(poles, bool(predictor)), "law.output": "v"})
    return cached_simulate(c)


@computation("zdomain_law_step")
def _zstep(cfg, poles: str = "deadbeat", predictor: bool = False, what: str = "settling_samples"):
    """The law of the PI placed in z run on the step's configuration: what = 'settling_samples' (2 % settling of i,
    in samples T0), 'overshoot' (of i, fraction), 'saturated_fraction' or 'max_v' [V]."""
    if poles not in _POLES:
        raise AnswerError(f"poles is one of {', '.join(_POLES)}, not '{poles}'")
    res = _law_run(cfg, poles, predictor)
    t, i, v = res.signals["t"], res.signals["i"], res.signals["v"]
    ref = cfg.reference.mean + cfg.reference.amplitude
    if what in ("settling_samples", "overshoot"):
        sel = t >= cfg.reference.step_time
        f = response_figures(t[sel] - t[sel][0], i[sel], y_start=float(i[sel][0]), y_final=ref)
        if what == "overshoot":
            return f["overshoot"]
        if not math.isfinite(f["settling_time"]):
            raise AnswerError("zdomain_law_step: the current does not settle in this run")
        return f["settling_time"] * cfg.sampling.f0
    if what == "saturated_fraction":
        return float(res.metrics["saturated_fraction"])
    if what == "max_v":
        return float(np.max(np.abs(v)))
    raise AnswerError("zdomain_law_step: what is 'settling_samples', 'overshoot', 'saturated_fraction' or 'max_v'")


@computation("derivative_pole")
def _dpole(cfg, method: str = "tustin", lag: bool = True):
    """Pole in z of the designed inner derivative T_d s/(1 + T_1 s) (lag = false: T_d s) by c2d with method [1]."""
    g = cached_design(cfg).gains.get("inner") or {}
    if "td" not in g:
        raise AnswerError("derivative_pole: no inner PID in this design")
    Td = float(g["td"])
    T1 = cfg.inner.t1_ratio * Td if lag else 0.0
    try:
        return zd.derivative_pole(Td, T1, cfg.sampling.T0, method)
    except ValueError as exc:
        raise AnswerError(str(exc)) from None


@computation("sampling_zero")
def _szero(cfg, f0: float | None = None, anti_aliasing: bool = True):
    """The zero [1] (the largest |z|) of G_vi H_f (anti_aliasing = false: G_vi alone) sampled with the hold at f0 [Hz]."""
    p = _pabst(cfg)
    x_e = cfg.inner.design_x or p.x_min
    G = ct.tf([1.0], [p.L(x_e), p.R])
    if anti_aliasing:
        G = G * ct.tf([1.0], [cached_design(cfg).gains["inner"]["tau_f"], 1.0])
    z = zd.sampling_zeros(G, 1.0 / float(f0 or cfg.sampling.f0))
    if not z.size:
        raise AnswerError("sampling_zero: this sampled plant has no zero")
    return float(np.real(z[0]))


def _as_built(cfg, x_filter: bool) -> dict:
    ab = cached_design(with_overrides(cfg, {"outer.x_filter": bool(x_filter)})).figures.get("outer_as_built")
    if not ab or not ab.get("outer_sampled"):
        raise AnswerError("this computation needs the cascade with an outer loop (the as-built margins)")
    return ab


@computation("x_filter_margin_change")
def _xf_change(cfg, what: str = "phase", loop: str = "outer_sampled"):
    """Margin without the x filter minus with it (as built; loop 'outer_sampled' or 'outer_continuous'):
    what = 'phase' [deg] or 'gain' [dB]."""
    key = {"phase": "phase_margin_deg", "gain": "gain_margin_db"}.get(what)
    if key is None or loop not in ("outer_sampled", "outer_continuous"):
        raise AnswerError("x_filter_margin_change: what is 'phase' or 'gain', loop 'outer_sampled' or 'outer_continuous'")
    return _as_built(cfg, False)[loop][key] - _as_built(cfg, True)[loop][key]


@computation("overshoot_from_phase_margin")
def _os_pm(cfg):
    """Overshoot (fraction) the rule zeta ~ PM/100 predicts from the outer loop's phase margin as built (sampled)."""
    pm = cached_design(cfg).figures.get("outer_as_built", {}).get("outer_sampled", {}).get("phase_margin_deg")
    if pm is None or not math.isfinite(pm):
        raise AnswerError("overshoot_from_phase_margin: no outer phase margin as built here")
    return _osz(cfg, zd.zeta_from_phase_margin(pm))


@computation("sampling_margin_cost")
def _samp_cost(cfg, x_filter: bool | None = None):
    """Phase the sampling takes from the outer loop as built: PM without sampling minus PM sampled [deg]
    (x_filter: the step's setting when not given)."""
    ab = _as_built(cfg, cfg.outer.x_filter if x_filter is None else bool(x_filter))
    return ab["outer_continuous"]["phase_margin_deg"] - ab["outer_sampled"]["phase_margin_deg"]
