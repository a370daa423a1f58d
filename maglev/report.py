"""The design report of a configuration (:func:`design_report`, ``maglev.design_report``), assembled here,
above the designs (``maglev/design/``) and the engine (``maglev/engine/``): the cascade's report checks its
design against the thesis's printed numbers (:mod:`maglev.design.pabst_paper`, whose Table 3 runs the
engine) and the outer loop as the engine runs it (:mod:`maglev.design.as_built`). The engine's kernels take
a design's gains; they never ask for its report.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from maglev.config import Config
from maglev.design import loop  # shared loop-analysis functions
from maglev.design.as_built import as_built, verdict
from maglev.design.cascade import CascadeDesign, discrete_inner_poles, inner_closed_loop_poles
from maglev.design.pabst_paper import paper_check
from maglev.design.report import DesignReport, pt_number
from maglev.engine import make_model
from maglev.plant import PabstParams


def design_report(cfg: Config) -> DesignReport:
    """Design report (gains, closed-loop poles, paper check) of a configuration's controller."""
    model = make_model(cfg)
    if cfg.architecture == "cascade":
        return cascade_report(cfg, model.plant, model.decided)
    return model.design()  # the state-feedback and fuzzy models keep the report their gains come from


def cascade_report(cfg: Config, p: PabstParams, d: CascadeDesign) -> DesignReport:
    """The design report of the cascade (:class:`~maglev.design.report.DesignReport`): gains, the sampled
    loops' poles, the outer step and Bode figures, the paper check and the thesis's misprints."""
    g = d.inner_gains
    rep = DesignReport(architecture="cascade")
    rep.problems, rep.problems_pt = list(d.problems), list(d.problems_pt)
    if d.inner is not None:
        rep.gains["inner_spec"] = {"zeta": d.inner.zeta, "wn": d.inner.wn, "x_e": d.inner.x_e,
                                   "L_e": d.inner.L_e}
    ip = d.inner_pid
    rep.gains["inner"] = {**g, "discretization": ip.form, "T0": ip.T0, "q": list(ip.num), "p": list(ip.den[1:])}
    x_e = cfg.inner.design_x or p.x_min
    rep.poles["inner_analog"] = list(inner_closed_loop_poles(p, g["kp"], g["ti"], max(g["td"], 0.0), g["tau_f"], x_e))
    zp = discrete_inner_poles(p, ip, g["tau_f"], x_e, cfg.inner.anti_aliasing, cfg.digital.delay)
    rep.poles["inner_discrete_z"] = list(zp)
    rep.figures["inner_max_abs_z"] = float(np.max(np.abs(zp))) if len(zp) else 0.0
    rep.figures["inner_discrete_stable"] = bool(rep.figures["inner_max_abs_z"] < 1.0)
    if not rep.figures["inner_discrete_stable"]:
        zmax = rep.figures["inner_max_abs_z"]
        rep.problem(f"inner: the sampled current loop is unstable at f0 = {cfg.sampling.f0:g} Hz"
                    f" (a closed-loop pole at |z| = {zmax:.4f} > 1)",
                    f"malha interna: a malha de corrente amostrada é instável a f0 = {pt_number(cfg.sampling.f0, 'g')} Hz"
                    f" (um polo de malha fechada em |z| = {pt_number(zmax, '.4f')} > 1)")
    if d.outer is not None:
        o = d.outer
        rep.gains["outer"] = {"kind": o.kind, "kp": o.kp, "ti": o.ti, "td": o.td, "K": o.K, "a": o.a,
                              "zeta": o.zeta, "wn": o.wn, "tau_x": d.tau_x,
                              "q": list(d.outer_pid.num)}
        rep.poles["outer_analog"] = list(o.poles)
        rep.figures["outer_step"] = loop.step_figures(o.closed_loop())
        bode = loop.bode_data(o.controller() * ct.tf([1.0], [1.0, 0.0, 0.0]), np.logspace(0, 4, 200))
        rep.figures["outer_bode"] = bode
        rep.figures["outer_bandwidth_hz"] = bode["bandwidth"] / (2 * math.pi)
        # the same loop as the engine runs it (x filter, AA filter, sampling, delay): maglev/design/as_built.py
        try:
            built = as_built(cfg, p, d)
        except Exception as exc:  # noqa: BLE001 - a loop python-control cannot assemble: said, not fatal
            rep.problem(f"as built: {type(exc).__name__}: {exc}", f"como simulado: {type(exc).__name__}: {exc}")
        else:
            rep.figures["outer_as_built"] = {**built.as_dict(),
                                             "verdict": verdict(bode["phase_margin_deg"], o.poles, built)}
    rep.gains["prefilter"] = {"kind": d.prefilter_kind, "tau": d.prefilter_tau}
    rep.paper_check = paper_check()
    rep.notes = [
        "Eq. 41 as printed has no running sum in its integral term: no integral action. With "
        "inner.literal_eq41 = true the lab runs it so; this explains the steady-state error the thesis"
        " reports for Discretization 1.",
        "Eq. 53 prints gamma = -exp(-T0/Ti); the Z transform of eq. 47 gives the lag of the derivative,"
        " gamma = -exp(-T0/T1). inner.literal_eq53 = true runs the printed form.",
        "The thesis's K_p = 4.7772e8 of the outer PID is a misprint of K a^2 (x 1000); we use K_p = 2 a K.",
    ]
    rep.realizable = not rep.problems
    return rep
