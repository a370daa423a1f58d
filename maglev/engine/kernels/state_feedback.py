"""Compiled kernel of the Specht (2025) state feedback, with or without the Luenberger observer.

Per integration step ``h``:

1. the reference ``r(t)`` (constant, step, square, triangle, sine; a deviation from ``p0`` when
   ``state_feedback.relative``) gives ``x_ref = p0 + r``;
2. at each sampling instant ``n T_0`` (``T_0 = 1/f0``) the controller samples the position (plus
   sensor noise) and either the whole state (``[Δp, Δi, Δṗ]``, current with its own noise) or, with
   the observer, uses the estimate ``x̂``; it computes ``Δu = -K x̂ + α r``, the voltage
   ``v = v0 + Δu`` saturated to ``±v_max`` and held (ZOH); the observer advances as the discrete
   predictor ``x̂ ← Φ x̂ + Γ Δu_applied + L_d (Δp_meas - x̂_1)`` with the applied (saturated) input;
3. the nonlinear plant of :mod:`maglev.specht` advances by Euler or RK4 with ``v`` held and the
   external force (pulse, base vibration ``w(t)``); contact with the magnet face and the floor is
   inelastic. A non-finite state or a current beyond ``limits.i_diverge`` stops the run (status
   diverged); no NaN is ever written.

Signals (SI): ``t, x`` (absolute position), ``x_ref, c, i, i_ref`` (the model's equilibrium current
for ``x_ref``, ``i0 x_ref / p0``), ``v, u`` (the applied deviation Δu), ``x_hat, i_hat, c_hat``
(absolute estimates; the true state when the observer is off), ``e_x, e_i, e_c`` (estimation errors
``x - x̂``), ``w`` (external force on the ball) and ``contact``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from maglev.config import Config
from maglev.design.report import DesignReport
from maglev.design.loop import zoh
from maglev.design.specht import design_specht
from maglev.engine import layout as L
from maglev.engine.base import Model, register
from maglev.engine.common import (REF_CODES, external_force, forces_set, free_flight, pack_forces, pack_rotation,
                                  reference_step, stop_diverged, travel_limits)
from maglev.engine.rng import normal, seed_state
from maglev.specht import SpechtParams, derivatives, linear_model

SIGNALS = ("t", "x", "x_ref", "c", "i", "i_ref", "v", "u", "x_hat", "i_hat", "c_hat", "e_x", "e_i", "e_c", "w",
           "contact")
#: unit of each signal (SI; ``u`` is the applied voltage deviation Δu, ``contact`` a code)
UNITS = {"t": "s", "x": "m", "x_ref": "m", "c": "m/s", "i": "A", "i_ref": "A", "v": "V", "u": "V", "x_hat": "m",
         "i_hat": "A", "c_hat": "m/s", "e_x": "m", "e_i": "A", "e_c": "m/s", "w": "N", "contact": ""}
# ---- P layout
(P_R, P_L, P_K, P_M, P_G, P_XMIN, P_XMAX, P_VMAX, P_V0, P_P0, P_I0, P_K1, P_K2, P_K3, P_ALPHA, P_OBS,
 P_PHI, _p1, _p2, _p3, _p4, _p5, _p6, _p7, _p8, P_GAM, _g1, _g2, P_LD, _l1, _l2, P_T0S, P_DT, P_METHOD,
 P_REF_KIND, P_REF_MEAN, P_REF_AMP, P_REF_FREQ, P_REF_TSTEP, P_VIB_A, P_VIB_W, P_VIB_T0,
 P_PULSE_F, P_PULSE_T0, P_PULSE_T1, P_NOISE_X, P_NOISE_I, P_IDIV, P_METRIC_T0, P_REF_CW, P_REF_SW,
 NP, *_free) = range(256)  # the layout, written once: NP (the first free index) counts the slots

# ---- S slots after the common header
S_X, S_C, S_I, S_XH0, S_XH1, S_XH2, S_DU, S_V, S_NEXT, S_XREF, S_R, S_W, S_XP0, S_XP1, S_XP2 = \
    range(L.HEADER, L.HEADER + 15)
NS = L.HEADER + 15  # S_XH*: estimate x̂[k] of the current sample; S_XP*: the prediction x̂[k+1]


@njit(cache=True, nogil=True)
def kernel(P, S, out, events, n_steps, decim):
    """Advance the Specht loop ``n_steps`` steps; write a row of ``out`` every ``decim`` steps."""
    R, Lc, k, m, g = P[P_R], P[P_L], P[P_K], P[P_M], P[P_G]
    xmin, xmax, vmax, v0, p0, i0 = P[P_XMIN], P[P_XMAX], P[P_VMAX], P[P_V0], P[P_P0], P[P_I0]
    h = P[P_DT]
    rk4 = P[P_METHOD] == 1.0
    obs = P[P_OBS] == 1.0
    ref_kind = int(P[P_REF_KIND])
    forces = forces_set(P, P_VIB_A)  # else the external force is 0 all chunk
    rows = 0
    for _ in range(n_steps):
        t = S[L.T]
        x, c, i = S[S_X], S[S_C], S[S_I]
        r = reference_step(t, S[L.STEP], ref_kind, P[P_REF_MEAN], P[P_REF_AMP], P[P_REF_FREQ], P[P_REF_TSTEP],
                           P[P_REF_CW], P[P_REF_SW], S)
        S[S_R] = r
        S[S_XREF] = p0 + r
        # ---- sampling instant
        if S[L.STEP] >= S[S_NEXT] - 0.5:
            S[S_NEXT] += P[P_T0S]
            S[L.N_SAMPLES] += 1.0
            dp = x - p0
            if P[P_NOISE_X] > 0.0:
                dp += P[P_NOISE_X] * normal(S, L.RNG)
            if obs:
                S[S_XH0], S[S_XH1], S[S_XH2] = S[S_XP0], S[S_XP1], S[S_XP2]
                e0, e1, e2 = S[S_XH0], S[S_XH1], S[S_XH2]
            else:
                di = i - i0
                if P[P_NOISE_I] > 0.0:
                    di += P[P_NOISE_I] * normal(S, L.RNG)
                e0, e1, e2 = dp, di, c
            du = -(P[P_K1] * e0 + P[P_K2] * e1 + P[P_K3] * e2) + P[P_ALPHA] * r
            v = v0 + du
            if v > vmax:
                v = vmax
                S[L.N_SATURATED] += 1.0
            elif v < -vmax:
                v = -vmax
                S[L.N_SATURATED] += 1.0
            du = v - v0
            S[S_V] = v
            S[S_DU] = du
            if obs:
                innov = dp - e0
                n0 = P[P_PHI] * e0 + P[P_PHI + 1] * e1 + P[P_PHI + 2] * e2 + P[P_GAM] * du + P[P_LD] * innov
                n1 = P[P_PHI + 3] * e0 + P[P_PHI + 4] * e1 + P[P_PHI + 5] * e2 + P[P_GAM + 1] * du + P[P_LD + 1] * innov
                n2 = P[P_PHI + 6] * e0 + P[P_PHI + 7] * e1 + P[P_PHI + 8] * e2 + P[P_GAM + 2] * du + P[P_LD + 2] * innov
                S[S_XP0], S[S_XP1], S[S_XP2] = n0, n1, n2
        v = S[S_V]
        # ---- record
        if S[L.DECIM] <= 0.0:
            if rows < out.shape[0]:
                if obs:
                    xh, ih, ch = p0 + S[S_XH0], i0 + S[S_XH1], S[S_XH2]
                else:
                    xh, ih, ch = x, i, c
                o = out[rows]
                o[0], o[1], o[2], o[3], o[4] = t, x, S[S_XREF], c, i
                o[5], o[6], o[7] = i0 * S[S_XREF] / p0, v, S[S_DU]
                o[8], o[9], o[10] = xh, ih, ch
                o[11], o[12], o[13] = x - xh, i - ih, c - ch
                o[14], o[15] = S[S_W], S[L.CONTACT]
                rows += 1
            S[L.DECIM] = decim
        S[L.DECIM] -= 1.0
        # ---- metrics
        if t >= P[P_METRIC_T0]:
            ex = S[S_XREF] - x
            ei = i0 * S[S_XREF] / p0 - i
            S[L.ACC_T] += h
            S[L.ACC_EX] += ex * ex * h
            S[L.ACC_EI] += ei * ei * h
        # ---- plant step
        f = external_force(t, P, P_VIB_A) if forces else 0.0
        S[S_W] = f
        if rk4:
            f2 = external_force(t + 0.5 * h, P, P_VIB_A) if forces else 0.0
            f3 = external_force(t + h, P, P_VIB_A) if forces else 0.0
            a1, b1, c1 = derivatives(x, c, i, v, f, R, Lc, k, m, g)
            a2, b2, c2 = derivatives(x + 0.5 * h * a1, c + 0.5 * h * b1, i + 0.5 * h * c1, v, f2, R, Lc, k, m, g)
            a3, b3, c3 = derivatives(x + 0.5 * h * a2, c + 0.5 * h * b2, i + 0.5 * h * c2, v, f2, R, Lc, k, m, g)
            a4, b4, c4 = derivatives(x + h * a3, c + h * b3, i + h * c3, v, f3, R, Lc, k, m, g)
            xn = x + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
            cn = c + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
            i_n = i + h / 6.0 * (c1 + 2 * c2 + 2 * c3 + c4)
        else:
            dx, dc, di = derivatives(x, c, i, v, f, R, Lc, k, m, g)
            xn, cn, i_n = x + h * dx, c + h * dc, i + h * di
        # ---- limits of travel (inelastic)
        if not free_flight(xn, xmin, xmax, S):
            xn, cn = travel_limits(xn, cn, xmin, xmax, S, events, t + h)
        # ---- divergence: never write a non-finite state
        if not (math.isfinite(xn) and math.isfinite(cn) and math.isfinite(i_n)) or abs(i_n) > P[P_IDIV]:
            stop_diverged(S, events, t + h, i_n)
            break
        S[S_X], S[S_C], S[S_I] = xn, cn, i_n
        S[L.T] = t + h
        S[L.STEP] += 1.0
    return rows


@register("state_feedback")
class StateFeedbackModel(Model):
    """Specht (2025) state feedback (and observer) on the nonlinear plant of :mod:`maglev.specht`."""

    signals = SIGNALS
    units = UNITS
    kernel = kernel

    def __init__(self, cfg: Config):
        super().__init__(cfg)
        self.plant = SpechtParams.from_config(cfg.plant, cfg.disturbance.mass_factor)
        self.model = SpechtParams.from_config(cfg.plant)  # what the controller assumes
        self._report: DesignReport | None = None

    def design(self) -> DesignReport:
        if self._report is None:
            self._report = design_specht(self.cfg)
        return self._report

    def params(self) -> np.ndarray:
        cfg, p, mo = self.cfg, self.plant, self.model
        rep = self.design()
        K = np.asarray(rep.gains["K"], dtype=float)
        A, B, _C = linear_model(mo)
        T = cfg.sampling.T0
        Phi, Gam = zoh(A, B, T)
        h = cfg.integration.dt
        P = np.zeros(NP)
        P[P_R], P[P_L], P[P_K], P[P_M], P[P_G] = p.R, p.L, p.k, p.mass, p.g
        P[P_XMIN], P[P_XMAX], P[P_VMAX] = p.x_min, p.x_max, cfg.limits.v_max
        P[P_V0], P[P_P0], P[P_I0] = mo.v0, mo.p0, mo.i0
        P[P_K1], P[P_K2], P[P_K3] = K
        P[P_ALPHA] = rep.gains["alpha"]
        P[P_OBS] = 1.0 if cfg.observer.enabled else 0.0
        P[P_PHI:P_PHI + 9] = Phi.ravel()
        P[P_GAM:P_GAM + 3] = Gam.ravel()
        P[P_LD:P_LD + 3] = np.asarray(rep.gains["L_d"], dtype=float)
        P[P_T0S] = T / h
        P[P_DT] = h
        P[P_METHOD] = 1.0 if cfg.integration.method == "rk4" else 0.0
        rc = cfg.reference
        off = 0.0 if cfg.state_feedback.relative else -mo.p0
        P[P_REF_KIND], P[P_REF_MEAN], P[P_REF_AMP] = REF_CODES[rc.kind], rc.mean + off, rc.amplitude
        P[P_REF_FREQ], P[P_REF_TSTEP] = rc.frequency, rc.step_time
        pack_rotation(P, P_REF_CW, rc.frequency, h)
        d = cfg.disturbance
        pack_forces(P, P_VIB_A, d)
        P[P_NOISE_X], P[P_NOISE_I] = d.noise_x, d.noise_i
        P[P_IDIV] = cfg.limits.i_diverge
        P[P_METRIC_T0] = cfg.metrics.t_start
        return P

    def initial_state(self) -> np.ndarray:
        cfg, mo = self.cfg, self.model
        S = np.zeros(NS)
        rel = cfg.state_feedback.relative
        x = mo.p0 + cfg.initial.x if rel else cfg.initial.x
        i = mo.i0 + cfg.initial.i if rel else cfg.initial.i
        S[S_X] = min(max(x, self.plant.x_min), self.plant.x_max)
        S[S_C] = cfg.initial.c
        S[S_I] = i
        if cfg.observer.initial == "plant":
            S[S_XH0], S[S_XH1], S[S_XH2] = S[S_X] - mo.p0, i - mo.i0, cfg.initial.c
            S[S_XP0], S[S_XP1], S[S_XP2] = S[S_XH0], S[S_XH1], S[S_XH2]
        S[S_V] = mo.v0
        S[L.RNG] = seed_state(cfg.disturbance.seed)
        return S
