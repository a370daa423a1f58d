"""Compiled kernel of the Elias et al. (2016) robust TS fuzzy (PDC) control on the plant of eq. 7.

Per integration step ``h``:

1. at each sampling instant ``n T_0`` the controller samples ``x = (y - y0, ẏ)`` (position with
   sensor noise), computes the PDC law ``u = -sum_r h_r(x1) K_r x`` [A^2] and the offset
   ``i0^2`` of eq. 9 (with the base force ``w`` at that instant when ``fuzzy.offset_w``, as in the
   paper; with the true mass, or ``fuzzy.offset_mass``); the coil gets ``i^2 = u + i0^2`` clamped to
   ``[0, i_max^2]`` (a clamped sample counts as saturated) and held (ZOH);
2. the plant of eq. 7 advances by Euler or RK4 with ``i^2`` held and ``w(t)`` (``disturbance.
   vibration_*``: Elias's ``w(t) = 0.03 sin(10 π t)`` from 1 s is amplitude 0.03 N, 5 Hz, start 1 s)
   plus any force pulse; contact at the magnet face and the floor is inelastic; a non-finite state
   stops the run (status diverged).

Signals (SI): ``t, x`` (absolute ``y``), ``x_ref`` (= ``y0``: the paper regulates to the operating
point), ``c, i, i_ref`` (= ``i0`` of the undisturbed equilibrium), ``v`` (0: the model is current
driven and has no coil voltage), ``u`` (applied ``i^2 - i0^2`` [A^2]), ``u_cmd`` (PDC output before
the clamp), ``i_sq`` [A^2], ``x1`` [m], ``w`` [N] and ``contact``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from maglev.config import Config
from maglev.design.elias import design_elias, model_from_config, solve_lmi
from maglev.design.report import DesignReport
from maglev.elias import N_RULES, PRINTED_GAINS, EliasParams, derivatives, pdc
from maglev.engine import layout as L
from maglev.engine.base import Model, register
from maglev.engine.common import external_force, forces_set, free_flight, pack_forces, stop_diverged, travel_limits
from maglev.engine.rng import normal, seed_state
from maglev.memo import Memo

SIGNALS = ("t", "x", "x_ref", "c", "i", "i_ref", "v", "u", "u_cmd", "i_sq", "x1", "w", "contact")
#: unit of each signal (SI; ``u``, ``u_cmd`` and ``i_sq`` are squared currents, ``contact`` a code)
UNITS = {"t": "s", "x": "m", "x_ref": "m", "c": "m/s", "i": "A", "i_ref": "A", "v": "V", "u": "A^2", "u_cmd": "A^2",
         "i_sq": "A^2", "x1": "m", "w": "N", "contact": ""}

(P_M, P_G, P_FR, P_LAM, P_MU, P_Y0, P_YMIN, P_YMAX, P_OFF_M, P_OFF_W, P_ISQ_MAX, P_T0S, P_DT, P_METHOD,
 P_VIB_A, P_VIB_W, P_VIB_T0, P_PULSE_F, P_PULSE_T0, P_PULSE_T1, P_NOISE_X, P_METRIC_T0, P_ZMIN, _z1, _z2,
 P_ZMAX, _z4, _z5, P_KGAIN, *_free) = range(256)  # written once, not counted
NP = P_KGAIN + 2 * N_RULES

S_Y, S_C, S_ISQ, S_U, S_UCMD, S_NEXT, S_W = range(L.HEADER, L.HEADER + 7)
NS = L.HEADER + 7


@njit(cache=True, nogil=True)
def kernel(P, S, out, events, n_steps, decim):
    """Advance the TS fuzzy loop ``n_steps`` steps; write a row of ``out`` every ``decim`` steps."""
    m, g, fr, lam, mu, y0 = P[P_M], P[P_G], P[P_FR], P[P_LAM], P[P_MU], P[P_Y0]
    ymin, ymax = P[P_YMIN], P[P_YMAX]
    h = P[P_DT]
    rk4 = P[P_METHOD] == 1.0
    zmin = P[P_ZMIN:P_ZMIN + 3].copy()
    zmax = P[P_ZMAX:P_ZMAX + 3].copy()
    K = P[P_KGAIN:P_KGAIN + 2 * N_RULES].copy().reshape((N_RULES, 2))
    hw = np.empty(N_RULES)
    d0sq = (1.0 + mu * y0) ** 2
    i0_nom = math.sqrt(2.0 * P[P_OFF_M] * g * d0sq / (lam * mu))
    forces = forces_set(P, P_VIB_A)  # else the external force is 0 all chunk
    rows = 0
    for _ in range(n_steps):
        t = S[L.T]
        y, c = S[S_Y], S[S_C]
        w = external_force(t, P, P_VIB_A) if forces else 0.0
        S[S_W] = w
        if S[L.STEP] >= S[S_NEXT] - 0.5:
            S[S_NEXT] += P[P_T0S]
            S[L.N_SAMPLES] += 1.0
            x1 = y - y0
            if P[P_NOISE_X] > 0.0:
                x1 += P[P_NOISE_X] * normal(S, L.RNG)
            u = pdc(x1, c, K, mu, y0, g, zmin, zmax, hw)
            i0sq = 2.0 * (P[P_OFF_M] * g + (w if P[P_OFF_W] == 1.0 else 0.0)) * d0sq / (lam * mu)
            isq = u + i0sq
            if isq < 0.0:
                isq = 0.0
                S[L.N_SATURATED] += 1.0
            elif isq > P[P_ISQ_MAX]:
                isq = P[P_ISQ_MAX]
                S[L.N_SATURATED] += 1.0
            S[S_ISQ] = isq
            S[S_U] = isq - i0sq
            S[S_UCMD] = u
        isq = S[S_ISQ]
        if S[L.DECIM] <= 0.0:
            if rows < out.shape[0]:
                o = out[rows]
                o[0], o[1], o[2], o[3], o[4], o[5] = t, y, y0, c, math.sqrt(isq), i0_nom
                o[6], o[7], o[8], o[9], o[10], o[11], o[12] = 0.0, S[S_U], S[S_UCMD], isq, y - y0, w, S[L.CONTACT]
                rows += 1
            S[L.DECIM] = decim
        S[L.DECIM] -= 1.0
        if t >= P[P_METRIC_T0]:
            ex = y0 - y
            ei = i0_nom - math.sqrt(isq)
            S[L.ACC_T] += h
            S[L.ACC_EX] += ex * ex * h
            S[L.ACC_EI] += ei * ei * h
        if rk4:
            w2 = external_force(t + 0.5 * h, P, P_VIB_A) if forces else 0.0
            w3 = external_force(t + h, P, P_VIB_A) if forces else 0.0
            a1, b1 = derivatives(y, c, isq, w, m, g, fr, lam, mu)
            a2, b2 = derivatives(y + 0.5 * h * a1, c + 0.5 * h * b1, isq, w2, m, g, fr, lam, mu)
            a3, b3 = derivatives(y + 0.5 * h * a2, c + 0.5 * h * b2, isq, w2, m, g, fr, lam, mu)
            a4, b4 = derivatives(y + h * a3, c + h * b3, isq, w3, m, g, fr, lam, mu)
            yn = y + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
            cn = c + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
        else:
            dy, dc = derivatives(y, c, isq, w, m, g, fr, lam, mu)
            yn, cn = y + h * dy, c + h * dc
        # ---- limits of travel (inelastic)
        if not free_flight(yn, ymin, ymax, S):
            yn, cn = travel_limits(yn, cn, ymin, ymax, S, events, t + h)
        if not (math.isfinite(yn) and math.isfinite(cn)):
            stop_diverged(S, events, t + h, 0.0)
            break
        S[S_Y], S[S_C] = yn, cn
        S[L.T] = t + h
        S[L.STEP] += 1.0
    return rows


_GAINS: Memo = Memo(32)  # by the design data: a live change of the plant mass does not re-solve the LMIs


def controller_gains(cfg: Config) -> np.ndarray:
    """K1..K8 (8 x 2) the kernel uses: Table 1 (``fuzzy.gains = "printed"``) or our LMI design.

    Cached by the design data, so a live change of the plant mass does not re-solve the LMIs.
    ``nan`` gains (infeasible LMI) are returned as zeros; :meth:`TSFuzzyModel.design` reports why.
    """
    fz, p = cfg.fuzzy, cfg.plant
    if fz.gains == "printed":
        return PRINTED_GAINS[fz.theorem].copy()
    key = (fz.theorem, fz.gamma, fz.beta, fz.sigma, fz.mass_min, fz.mass_max, fz.y_lo, fz.y_hi, fz.output,
           p.g, p.friction, p.lam, p.mu, p.y0)
    def solve():
        res = solve_lmi(model_from_config(cfg), fz.theorem, fz.gamma, fz.beta, fz.sigma, fz.output)
        return np.nan_to_num(res["K"], nan=0.0)
    return _GAINS.get(key, solve).copy()


@register("ts_fuzzy")
class TSFuzzyModel(Model):
    """Elias et al. (2016) PDC control with LMI gains on the plant of eq. 7."""

    signals = SIGNALS
    units = UNITS
    kernel = kernel

    def __init__(self, cfg: Config):
        super().__init__(cfg)
        self.plant = EliasParams.from_config(cfg.plant, cfg.disturbance.mass_factor)
        self._report: DesignReport | None = None

    def design(self) -> DesignReport:
        if self._report is None:
            self._report = design_elias(self.cfg)
        return self._report

    def params(self) -> np.ndarray:
        cfg, p = self.cfg, self.plant
        fz, d = cfg.fuzzy, cfg.disturbance
        ts = model_from_config(cfg)
        h = cfg.integration.dt
        P = np.zeros(NP)
        P[P_M], P[P_G], P[P_FR], P[P_LAM], P[P_MU], P[P_Y0] = p.m, p.g, p.friction, p.lam, p.mu, p.y0
        P[P_YMIN], P[P_YMAX] = p.y_min, p.y_max
        P[P_OFF_M] = fz.offset_mass if fz.offset_mass is not None else p.m
        P[P_OFF_W] = 1.0 if fz.offset_w else 0.0
        P[P_ISQ_MAX] = fz.i_max ** 2
        P[P_T0S] = 1.0 / (cfg.sampling.f0 * h)
        P[P_DT] = h
        P[P_METHOD] = 1.0 if cfg.integration.method == "rk4" else 0.0
        pack_forces(P, P_VIB_A, d)
        P[P_NOISE_X] = d.noise_x
        P[P_METRIC_T0] = cfg.metrics.t_start
        P[P_ZMIN:P_ZMIN + 3] = ts.zmin
        P[P_ZMAX:P_ZMAX + 3] = ts.zmax
        P[P_KGAIN:] = controller_gains(cfg).ravel()
        return P

    def initial_state(self) -> np.ndarray:
        cfg, p = self.cfg, self.plant
        S = np.zeros(NS)
        y = p.y0 + cfg.initial.x if cfg.fuzzy.relative else cfg.initial.x
        S[S_Y] = min(max(y, p.y_min), p.y_max)
        S[S_C] = cfg.initial.c
        S[S_ISQ] = p.i0_sq()
        S[L.RNG] = seed_state(cfg.disturbance.seed)
        return S

    def input_saturated(self, chunk: dict) -> bool:
        """The input is i^2, clamped to [0, i_max^2]."""
        isq = chunk.get("i_sq")
        return isq is not None and len(isq) > 0 and \
            np.mean((isq <= 0.0) | (isq >= self.cfg.fuzzy.i_max ** 2 * (1 - 1e-12))) > 0.5
