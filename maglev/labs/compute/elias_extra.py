"""Computations of the Elias et al. (2016) worksheet's primer, trade-offs and baseline.

Each calls the formula's one home (:mod:`maglev.design.elias`, the engine); registered in the same
table as :mod:`maglev.labs.compute.computations` (imported by the package, :mod:`maglev.labs.compute`).
:mod:`maglev.design.elias` is imported inside each computation: it imports cvxpy (~1 s), which loading the
worksheets, or any worksheet but this one, does not need.
"""

from __future__ import annotations

import math

import numpy as np

from maglev.config import with_overrides
from maglev.elias import PRINTED_GAINS
from maglev.engine.base import Simulation
from maglev.labs.compute.computations import computation
from maglev.labs.compute.sources import AnswerError, cached_design, cached_simulate, run_value

#: ids of a change's direction (the choices of a prediction): relative change beyond ``band``
_DIRECTIONS = ("up", "same", "down")


def _elias(cfg):
    if cfg.architecture != "ts_fuzzy":
        raise AnswerError("this computation needs the Elias TS fuzzy preset (architecture ts_fuzzy)")


@computation("elias_lmi_gamma_for_l2_gain")
def _lmi_gamma(cfg, bound: float):
    """The γ to write into LMI (3) as printed so that it certifies the L2 gain bound of eq. (2) (γ_LMI = bound^2)."""
    from maglev.design.elias import lmi_gamma_for_l2_gain

    return lmi_gamma_for_l2_gain(float(bound))


@computation("elias_component_ratio")
def _ratio(cfg, gains: str = "printed"):
    """Largest |k| ratio Theorem 2.1 / Theorem 2.2 over the 16 gain components: 'printed' (Table 1) or 'designed' (ours)."""
    from maglev.design.elias import component_ratio

    if gains == "printed":
        return component_ratio(PRINTED_GAINS["2.1"], PRINTED_GAINS["2.2"])
    if gains != "designed":
        raise AnswerError("elias_component_ratio: gains is 'printed' or 'designed'")
    _elias(cfg)
    g = cached_design(cfg).gains
    if not (g["theorem_2.1"]["feasible"] and g["theorem_2.2"]["feasible"]):
        raise AnswerError("elias_component_ratio: both theorems must be feasible here")
    return component_ratio(g["theorem_2.1"]["K"], g["theorem_2.2"]["K"])


def _quantity(cfg, what: str):
    """A quantity the lab shows, for a prediction: None when the selected theorem is infeasible."""
    rep = cached_design(cfg)
    if not rep.gains[f"theorem_{cfg.fuzzy.theorem}"]["feasible"]:
        return None
    if what == "settling_time":
        return run_value(cached_simulate(cfg), "settling_time(x)", [0.0, cfg.duration], 0.0)
    if what == "p2p_x1":
        return run_value(cached_simulate(cfg), "p2p(x1)", [2.0, 3.0], 0.0)
    if what == "max_gain":
        return rep.gains[f"theorem_{cfg.fuzzy.theorem}"]["max_gain_norm"]
    raise AnswerError("elias_change: what is 'settling_time', 'p2p_x1' or 'max_gain'")


@computation("elias_change")
def _change(cfg, what: str, key: str, value, band: float = 0.05):
    """Direction of a change when one setting moves: 'up', 'same' (within band, default 5 %), 'down' or 'infeasible';
    what is 'settling_time' (x, whole run), 'p2p_x1' (2-3 s) or 'max_gain' (largest |K_j| row norm)."""
    _elias(cfg)
    before = _quantity(cfg, what)
    after = _quantity(with_overrides(cfg, {key: value}), what)
    if after is None:
        return "infeasible"
    if before is None or not (math.isfinite(before) and before > 0):
        raise AnswerError(f"elias_change: '{what}' is not defined in the reference setting")
    r = after / before - 1.0
    return "same" if abs(r) <= band else ("up" if r > 0 else "down")


@computation("elias_commanded_negative_isq")
def _neg_isq(cfg):
    """Which theorems' PDC commands i^2 = u + i0^2 < 0 in this run: 'both', 't21', 't22' or 'none'."""
    _elias(cfg)
    neg = {}
    for th in ("2.1", "2.2"):
        res = cached_simulate(with_overrides(cfg, {"fuzzy.theorem": th}))
        s = res.signals
        neg[th] = bool(np.any(s["u_cmd"] < s["u"] - 1e-12))  # u was raised to -i0^2: i^2 clamped at 0
    return {(True, True): "both", (True, False): "t21", (False, True): "t22", (False, False): "none"}[(neg["2.1"], neg["2.2"])]


@computation("elias_clamped_time")
def _clamped(cfg):
    """Time [s] during which the coil's i^2 is clamped at 0 (the PDC asked for i^2 < 0), in the recorded samples."""
    _elias(cfg)
    s = cached_simulate(cfg).signals
    t = s["t"]
    return float(np.count_nonzero(s["u_cmd"] < s["u"] - 1e-12) * (t[1] - t[0]))


@computation("elias_baseline_gain")
def _baseline_gain(cfg, component: int = 0):
    """k1 (component 0) or k2 (1) of one linear gain placed at the poles of the PDC loop at x1 = 0 (eq. 11 linearized there)."""
    from maglev.design.elias import single_gain_baseline

    _elias(cfg)
    return float(single_gain_baseline(cfg)["K"][0, int(component)])


@computation("elias_baseline_gamma")
def _baseline_gamma(cfg):
    """Smallest γ of LMI (3) with that one linear gain in all eight rules, over both mass vertices (inf: no common X)."""
    from maglev.design.elias import single_gain_baseline

    _elias(cfg)
    return float(single_gain_baseline(cfg)["gamma_certified"])


@computation("elias_baseline_p2p")
def _baseline_p2p(cfg, t0: float = 2.0, t1: float = 3.0):
    """Peak-to-peak of x1 [m] in [t0, t1] with that one linear gain in place of the PDC (the engine, all rules K)."""
    from maglev.design.elias import single_gain_baseline
    from maglev.engine.kernels.ts_fuzzy import P_KGAIN  # imports maglev.design.elias: lazy as the rest

    _elias(cfg)
    K = single_gain_baseline(cfg)["K"]
    sim = Simulation(cfg)
    sim.P[P_KGAIN:] = np.tile(K.ravel(), 8)  # u = -sum_r h_r K x = -K x: one linear gain
    ch = sim.advance(max(float(t1), 0.0))
    t, x1 = ch.signals["t"], ch.signals["x1"]
    sel = (t >= float(t0)) & (t <= float(t1))
    if np.count_nonzero(sel) < 2:
        raise AnswerError(f"elias_baseline_p2p: no samples in [{t0:g}, {t1:g}] s")
    return float(np.ptp(x1[sel]))


@computation("elias_certified_vs_given")
def _cert_vs_given(cfg, rel: float = 0.01):
    """The smallest γ LMI (3) certifies with the designed gains fixed, against the γ given to the solver:
    'equal' (within rel, default 1 %), 'below' or 'above'."""
    _elias(cfg)
    g = cached_design(cfg).figures.get("gamma_attained")
    if g is None or not math.isfinite(g):
        raise AnswerError("elias_certified_vs_given: the designed gains are not certified here")
    r = g / cfg.fuzzy.gamma - 1.0
    return "equal" if abs(r) <= rel else ("below" if r < 0 else "above")


@computation("elias_ts_blend_a21")
def _blend(cfg, x1: float = 0.0):
    """A[2,1] of the eight-rule TS model at x1 [m]: sum_r h_r(x1) A_r[2,1] [1/s^2] (eq. 11's z1(x1) inside the sector range)."""
    from maglev.design.elias import model_from_config

    _elias(cfg)
    model = model_from_config(cfg)
    h = model.memberships(float(x1))
    return float(sum(h[r] * model.rule_premises(r)[0] for r in range(len(h))))
