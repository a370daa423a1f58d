"""Computations of the Specht worksheet's steps on separation, digital poles and the (2n+2)/t_a rule: each
calls the design of :mod:`maglev.design.specht`, the formulas' one home."""

from __future__ import annotations

import math

import numpy as np

from maglev.design.specht import digital_loop
from maglev.labs.compute.computations import computation
from maglev.labs.compute.sources import AnswerError, cached_design
from maglev.specht import SpechtParams, linear_model


def _specht(cfg, name: str):
    if cfg.plant.model != "specht" or cfg.architecture != "state_feedback":
        raise AnswerError(f"{name} needs the Specht state feedback (preset specht-state-feedback or specht-observer)")
    return cached_design(cfg)


def _model(cfg):
    return linear_model(SpechtParams.from_config(cfg.plant, cfg.disturbance.mass_factor))


@computation("specht_loop_poles")
def _sp_loop(cfg, what: str = "max_abs"):
    """The six poles z of the whole digital loop (plant, K, observer L_d): 'max_abs' (largest |z|), 'slowest_s' (f0 ln|z| of it, 1/s) or 'separation_gap' (largest distance to the poles of K and L_d)."""
    rep = _specht(cfg, "specht_loop_poles")
    A, B, C = _model(cfg)
    T = cfg.sampling.T0
    z = np.linalg.eigvals(digital_loop(A, B, C, rep.gains["K"], rep.gains["L_d"], T))
    if what == "max_abs":
        return float(np.max(np.abs(z)))
    if what == "slowest_s":
        return float(math.log(np.max(np.abs(z))) / T)
    if what == "separation_gap":
        parts = np.concatenate([np.asarray(rep.poles["closed_loop_digital_z"]), np.asarray(rep.poles["observer_digital_z"])])
        return float(max(np.min(np.abs(parts - zz)) for zz in z))
    raise AnswerError("specht_loop_poles: what is 'max_abs', 'slowest_s' or 'separation_gap'")


@computation("specht_digital_pole")
def _sp_dig(cfg, what: str = "image"):
    """The controller's digital poles at f0: 'image' e^{λ_d T} of the designed pole, 'max_abs' (largest |z| of Φ - ΓK), 'slowest_s' / 'fastest_s' (f0 ln|z|, 1/s)."""
    rep = _specht(cfg, "specht_digital_pole")
    T = cfg.sampling.T0
    if what == "image":
        return float(math.exp(rep.gains["lambda_d"] * T))
    z = np.abs(np.asarray(rep.poles["closed_loop_digital_z"]))
    if what == "max_abs":
        return float(np.max(z))
    if what == "slowest_s":
        return float(math.log(np.max(z)) / T)
    if what == "fastest_s":
        return float(math.log(np.min(z)) / T)
    raise AnswerError("specht_digital_pole: what is 'image', 'max_abs', 'slowest_s' or 'fastest_s'")


@computation("specht_rule")
def _sp_rule(cfg, what: str = "product"):
    """The (2n+2)/t_a rule against the designed linear loop: 'product' |λ_d| t_s (t_s its exact 2 % settling time; the rule says 2n+2)."""
    rep = _specht(cfg, "specht_rule")
    if what == "product":
        return float(abs(rep.gains["lambda_d"]) * rep.figures["step"]["settling_time"])
    raise AnswerError("specht_rule: what is 'product'")
