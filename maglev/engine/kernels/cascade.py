"""Compiled kernel of the Pabst (2018) digital cascade (section 3.2, Figures 12-13).

Per integration step ``h`` (10 us by default):

1. the analog reference ``r(t)`` (step, square, triangle, sine) passes its prefilter (exact ZOH
   discretization at ``h``) to give ``x_ref``;
2. at each sampling instant ``n T_0`` the controller samples ``x_s`` (x, or x through its low-pass
   filter) and ``i_s`` (i through the anti-aliasing filter, eq. 75) synchronously, plus sensor noise
   (a sensor tone, ``disturbance.tone_x``/``tone_i``, enters before those filters, so it is aliased as
   a real pickup would be);
   the outer PD/PID (velocity form, eqs. 42-45) gives the magnetic acceleration ``u <= 0``; the
   feedback linearization gives ``i_ref = x_s sqrt(-m u / k)`` (eq. 36); the inner PID (one of the
   three discretizations) gives ``v``, saturated to ``+-v_max`` and held (ZOH) until the next sample;
3. the plant (eqs. 57-59) advances by Euler or RK4 with ``v`` held; contact at the coil face and
   the floor are inelastic; the analog filters advance exactly.

With ``outer.kind = "none"`` the reference drives ``i_ref`` directly (the current loop alone,
section 3.2.1) and ``x`` is a Gaussian random position (Figure 16) or follows the mechanics.
Anti-windup (``inner.anti_windup``, on by default): the velocity forms store the saturated output;
form 1 integrates conditionally. Off, the textbook without protection: form 1 integrates always and
forms 2-3 keep the unsaturated output in their recursion, so both wind up while v is clipped.

Identification experiments (``[excitation]``, :mod:`maglev.engine.excitation`; off by default, and then none
of it runs): at each sample a test signal is computed and held; it is added to ``x_ref`` (target
``reference``), to ``i_ref`` before the inner PID (``i_ref``) or to the controller's ``v`` before the
``+-v_max`` clip (``v``; the PID's own recursion keeps its own output). With the sphere held
(``excitation.held``) x stays at ``held_x``, c = 0, only eq. 59 advances and v is the test signal alone.
``reference.kind = "staircase"`` is evaluated by :func:`~maglev.engine.common.staircase`.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit, types

from maglev.analysis import converter_span, quantization_step
from maglev.config import Config
from maglev.design import cascade as dc
from maglev.engine import layout as L
from maglev.engine.base import Model, register
from maglev.engine import excitation as exc
from maglev.engine.common import (REF_CODES, REF_STAIRCASE, event, external_force, forces_set, free_flight, pack_forces,
                                  pack_rotation, reference, reference_step, staircase, stop_diverged, travel_limits)
from maglev.engine.rng import normal, seed_state
from maglev import law as law_lang
from maglev.plant import DRAG_CODES, DRAG_TABLE_SIZE, PabstParams, derivatives, drag_table

_TABLE = None


def _drag_table() -> np.ndarray:
    """phi(Re) nodes (they depend on nothing but Re, so one table serves every run)."""
    global _TABLE
    if _TABLE is None:
        _TABLE = drag_table()
    return _TABLE

# ---- P: parameters (the Morrison drag table follows them, from index NP) -------------------
(P_R, P_L1, P_K, P_INV_M, P_G, P_FE, P_KSTOKES, P_KRE, P_DRAG, P_XMIN, P_XMAX,
 P_DT, P_METHOD, P_T0S, P_VMAX, P_IDIV, P_REF_KIND, P_REF_MEAN, P_REF_AMP, P_REF_FREQ, P_REF_TSTEP,
 P_PF_ON, P_PF_A00, P_PF_A01, P_PF_A10, P_PF_A11, P_PF_B0, P_PF_B1, P_PF_C0, P_PF_C1,
 P_IN_FORM, P_IN_Q0, P_IN_Q1, P_IN_Q2, P_IN_P1, P_IN_P2, P_IN_KP, P_IN_T0TI, P_IN_TDT0, P_IN_AA, P_IN_AA_ALPHA,
 P_IN_OPEN, P_IN_VOPEN, P_IN_AW, P_OUT_KIND, P_OUT_Q0, P_OUT_Q1, P_OUT_Q2, P_OUT_AW, P_XF_ON, P_XF_ALPHA, P_U_FF,
 P_COMP_M, P_COMP_K, P_DRV_MODE, P_DRV_MEAN, P_DRV_STD, P_DRV_STEPS,
 P_FORCES, _f1, _f2, _f3, _f4, _f5, P_NOISE_X, P_NOISE_I, P_METRIC_T0, P_REF_CW, P_REF_SW,
 P_LAW, P_LAW_T0, _l1, _l2, _l3, _l4, _l5, _l6, _l7, _l8, _l9,
 P_ADC_QX, P_ADC_XR, P_ADC_QI, P_ADC_IR, P_DAC_QV, P_DELAY, P_JITTER,
 P_TONE_ON, P_TONE_X, P_TONE_I, P_TONE_W, P_TONE_T0, P_REF_STAIRS,
 NP, *_free) = range(256)  # the layout, written once: NP (the first free index) counts the slots
P_EXC = NP + DRAG_TABLE_SIZE  #: the excitation's block (maglev.engine.excitation) follows the drag table

# ---- S: state beyond the common header ----------------------------------------------------
S_X, S_C, S_I, S_XF, S_IF, S_PF0, S_PF1, S_XREF, S_NEXT = range(L.HEADER, L.HEADER + 9)
S_V, S_U, S_IREF = range(L.HEADER + 9, L.HEADER + 12)
S_IE1, S_IE2, S_IU1, S_IU2, S_ISUM = range(L.HEADER + 12, L.HEADER + 17)
S_OE1, S_OE2, S_OU1 = range(L.HEADER + 17, L.HEADER + 20)
S_DPREV, S_DNEXT, S_DK = range(L.HEADER + 20, L.HEADER + 23)
S_LAW_STOP = L.HEADER + 23  #: 1 once a control law's output was not finite (the run stopped)
S_NOMINAL = L.HEADER + 24  #: the nominal step of the next sample (with jitter, S_NEXT is this one moved)
S_VPEND = L.HEADER + 25  #: with a computation delay: the v computed at the last sample, applied at this one
S_EXC, S_EXC_REG, S_EXC_N = range(L.HEADER + 26, L.HEADER + 29)  #: the excitation held, its register, its samples
NS = L.HEADER + 29  #: a control law's states follow, from S[NS] on

#: a law's inputs, in the order of the vector the kernel hands it: sampled x, i, r, t, then T0 and
#: the parameters, which sit in P from P_LAW_T0 on in the same order
LAW_INPUTS = law_lang.INPUTS
N_LAW_IN = len(LAW_INPUTS)
LAW_OFF, LAW_ON_V, LAW_ON_U = 0.0, 1.0, 2.0  #: P[P_LAW]: no law; the law sets v; the law sets u

SIGNALS = ("t", "x", "x_ref", "c", "i", "i_ref", "v", "u", "x_f", "i_f", "f_d", "e_a", "e_x", "e_i", "contact")
#: unit of each signal (SI; ``u`` is the outer loop's acceleration command, ``contact`` a code)
UNITS = {"t": "s", "x": "m", "x_ref": "m", "c": "m/s", "i": "A", "i_ref": "A", "v": "V", "u": "m/s^2", "x_f": "m",
         "i_f": "A", "f_d": "N", "e_a": "V", "e_x": "m", "e_i": "A", "contact": ""}

@njit(law_lang.numba_signature(), cache=True, nogil=True)
def no_law(inp, S):
    """The law argument of a run without a law (never called: ``P[P_LAW] = 0``)."""
    return 0.0


@njit(cache=True, nogil=True)
def _advance(P, S, out, events, n_steps, decim, law):
    """Advance the cascade ``n_steps`` steps, the digital controller ``law`` when ``P[P_LAW] > 0`` (compiled
    twice: ``law`` a function-typed argument in :func:`run`, None in :func:`run_builtin`)."""
    R, L1, k, inv_m, g, f_e = P[P_R], P[P_L1], P[P_K], P[P_INV_M], P[P_G], P[P_FE]
    ks, kre, drag = P[P_KSTOKES], P[P_KRE], int(P[P_DRAG])
    xmin, xmax = P[P_XMIN], P[P_XMAX]
    h = P[P_DT]
    rk4 = P[P_METHOD] == 1.0
    vmax, idiv = P[P_VMAX], P[P_IDIV]
    ref_kind = int(P[P_REF_KIND])
    in_form = int(P[P_IN_FORM])
    in_aw = P[P_IN_AW] == 1.0
    out_kind = int(P[P_OUT_KIND])
    driven = P[P_DRV_MODE] == 1.0
    forces = forces_set(P, P_FORCES)  # else the external force is 0 all chunk
    law_mode = P[P_LAW]
    exc_on = P[P_EXC + exc.E_KIND] != 0.0  # an identification experiment's test signal (else none of it runs)
    exc_target = int(P[P_EXC + exc.E_TARGET])
    held = P[P_EXC + exc.E_HELD] == 1.0  # the sphere held: x fixed, the coil voltage the excitation alone
    exc_v = exc_on or held
    inp = np.empty(N_LAW_IN)
    for j in range(N_LAW_IN - 4):
        inp[4 + j] = P[P_LAW_T0 + j]
    rows = 0
    for _ in range(n_steps):
        t = S[L.T]
        step = S[L.STEP]
        x, c, i = S[S_X], S[S_C], S[S_I]
        # what the sensors put out: x and i plus the sensor tone, a pickup before their analog filters (off, x + 0.0
        # is x: a run without it is the same bit for bit)
        x_meas, i_meas = x, i
        if P[P_TONE_ON] == 1.0 and t >= P[P_TONE_T0]:
            tone = math.sin(P[P_TONE_W] * (t - P[P_TONE_T0]))
            x_meas, i_meas = x + P[P_TONE_X] * tone, i + P[P_TONE_I] * tone

        # 1. reference and its prefilter
        if ref_kind == REF_STAIRCASE:
            r = staircase(t, P[P_REF_MEAN], P[P_REF_AMP], P[P_REF_FREQ], P[P_REF_TSTEP], P[P_REF_STAIRS])
        else:
            r = reference_step(t, step, ref_kind, P[P_REF_MEAN], P[P_REF_AMP], P[P_REF_FREQ], P[P_REF_TSTEP],
                               P[P_REF_CW], P[P_REF_SW], S)
        if P[P_PF_ON] == 1.0:
            z0, z1 = S[S_PF0], S[S_PF1]
            S[S_XREF] = P[P_PF_C0] * z0 + P[P_PF_C1] * z1
            S[S_PF0] = P[P_PF_A00] * z0 + P[P_PF_A01] * z1 + P[P_PF_B0] * r
            S[S_PF1] = P[P_PF_A10] * z0 + P[P_PF_A11] * z1 + P[P_PF_B1] * r
        else:
            S[S_XREF] = r
        xref = S[S_XREF]
        if exc_on:  # the test signal's new sample at a sampling instant, held in between
            if step >= S[S_NEXT] - 0.5:
                S[S_EXC] = exc.next_value(P, P_EXC, S, S_EXC_REG, S_EXC_N, S[L.N_SAMPLES])
            if exc_target == 2:
                xref = xref + S[S_EXC]

        # 2. sampling instant: outer loop, feedback linearization, inner loop
        if step >= S[S_NEXT] - 0.5:
            S[S_NOMINAL] += P[P_T0S]
            if P[P_JITTER] > 0.0:  # the next instant off its grid point, within half a period
                half = 0.5 * P[P_T0S]
                S[S_NEXT] = max(step + 1.0, S[S_NOMINAL] + round(min(max(P[P_JITTER] * normal(S, L.RNG), -half), half)))
            else:
                S[S_NEXT] = S[S_NOMINAL]
            S[L.N_SAMPLES] += 1.0
            xs = S[S_XF] if P[P_XF_ON] == 1.0 else x_meas
            i_s = S[S_IF] if P[P_IN_AA] == 1.0 else i_meas
            if P[P_NOISE_X] > 0.0:
                xs += P[P_NOISE_X] * normal(S, L.RNG)
            if P[P_NOISE_I] > 0.0:
                i_s += P[P_NOISE_I] * normal(S, L.RNG)
            if P[P_ADC_QX] > 0.0:  # the converters: round to the nearest code, clip to the range
                xs = min(max(round(xs / P[P_ADC_QX]) * P[P_ADC_QX], 0.0), P[P_ADC_XR])
                i_s = min(max(round(i_s / P[P_ADC_QI]) * P[P_ADC_QI], -P[P_ADC_IR]), P[P_ADC_IR])
            if law_mode == LAW_ON_V and out_kind == 0:
                S[S_IREF] = xref  # the current loop alone: the reference is the current's (a law may say otherwise)
            if law_mode != LAW_OFF:
                inp[0], inp[1], inp[2], inp[3] = xs, i_s, xref, t
                if law is None:  # run_builtin: pruned when compiled (P[P_LAW] is 0 there anyway)
                    y = 0.0
                else:
                    y = law(inp, S)
                if not (math.isfinite(y) and math.isfinite(S[S_U]) and math.isfinite(S[S_IREF])):
                    S[S_LAW_STOP] = 1.0
                    event(events, S, L.EV_LAW_NOT_FINITE, t, 0.0)
                    stop_diverged(S, events, t, 0.0)
                    break
            if law_mode == LAW_ON_V:
                v_raw = y
                sat = v_raw > vmax or v_raw < -vmax
                v = min(max(v_raw, -vmax), vmax)
            elif law_mode == LAW_ON_U:
                u = min(y, 0.0)
                S[S_U] = u
                S[S_IREF] = max(xs, 0.0) * math.sqrt(-P[P_COMP_M] * u / P[P_COMP_K])
                if not math.isfinite(S[S_IREF]):  # a finite u so large that eq. 36 overflows
                    S[S_IREF] = 0.0
                    S[S_LAW_STOP] = 1.0
                    event(events, S, L.EV_LAW_NOT_FINITE, t, 0.0)
                    stop_diverged(S, events, t, 0.0)
                    break
            elif out_kind > 0:
                ex = xref - xs
                u_raw = S[S_OU1] + P[P_OUT_Q0] * ex + P[P_OUT_Q1] * S[S_OE1] + P[P_OUT_Q2] * S[S_OE2]
                u = u_raw + P[P_U_FF]
                if u > 0.0:
                    u = 0.0
                S[S_OU1] = (u - P[P_U_FF]) if P[P_OUT_AW] == 1.0 else u_raw
                S[S_OE2] = S[S_OE1]
                S[S_OE1] = ex
                S[S_U] = u
                S[S_IREF] = max(xs, 0.0) * math.sqrt(-P[P_COMP_M] * u / P[P_COMP_K])
            else:
                S[S_U] = 0.0
                S[S_IREF] = xref
            if exc_on and exc_target == 1:
                S[S_IREF] += S[S_EXC]
            ei = S[S_IREF] - i_s
            if law_mode == LAW_ON_V:
                pass
            elif P[P_IN_OPEN] == 1.0:
                v_raw = P[P_IN_VOPEN]
                sat = v_raw > vmax or v_raw < -vmax
                v = min(max(v_raw, -vmax), vmax)
            elif in_form == 1:
                isum = S[S_ISUM] + P[P_IN_T0TI] * (ei + S[S_IE1]) * 0.5
                v_raw = P[P_IN_KP] * (ei + isum + P[P_IN_TDT0] * (ei - S[S_IE1]))
                sat = v_raw > vmax or v_raw < -vmax
                if not (in_aw and sat and ei * v_raw > 0.0):  # anti-windup: no sum while the error drives v further out
                    S[S_ISUM] = isum
                v = min(max(v_raw, -vmax), vmax)
            else:
                v_raw = (-P[P_IN_P1] * S[S_IU1] - P[P_IN_P2] * S[S_IU2] + P[P_IN_Q0] * ei
                         + P[P_IN_Q1] * S[S_IE1] + P[P_IN_Q2] * S[S_IE2])
                sat = v_raw > vmax or v_raw < -vmax
                v = min(max(v_raw, -vmax), vmax)
                S[S_IU2] = S[S_IU1]
                S[S_IU1] = v if in_aw else v_raw  # anti-windup: the recursion remembers what the coil got
            if exc_v and exc_target == 0:  # added to the controller's output (held: in its place), then clipped
                v_raw = S[S_EXC] if held else v + S[S_EXC]
                sat = v_raw > vmax or v_raw < -vmax
                v = min(max(v_raw, -vmax), vmax)
            if sat:
                S[L.N_SATURATED] += 1.0
            if law_mode != LAW_ON_V:
                S[S_IE2] = S[S_IE1]
                S[S_IE1] = ei
            if P[P_DAC_QV] > 0.0:
                v = min(max(round(v / P[P_DAC_QV]) * P[P_DAC_QV], -vmax), vmax)
            if P[P_DELAY] == 1.0:  # computed now, applied from the next sample on
                v, S[S_VPEND] = S[S_VPEND], v
            S[S_V] = v
        v = S[S_V]

        # 3. external force: base vibration and force pulse
        f_ext = external_force(t, P, P_FORCES) if forces else 0.0

        # 4. plant
        if held:  # x fixed at the held gap, c = 0: eq. 59 alone
            c = 0.0
            dx1, dc1, di1, f_d, e_a = derivatives(x, c, i, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
            if rk4:
                _, _, di2, _, _ = derivatives(x, c, i + 0.5 * h * di1, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                _, _, di3, _, _ = derivatives(x, c, i + 0.5 * h * di2, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                _, _, di4, _, _ = derivatives(x, c, i + h * di3, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                i_new = i + h / 6.0 * (di1 + 2.0 * di2 + 2.0 * di3 + di4)
            else:
                i_new = i + h * di1
            x_new, c_new = x, c
        elif driven:
            steps = P[P_DRV_STEPS]
            kk = S[S_DK]
            if kk >= steps:
                S[S_DPREV] = S[S_DNEXT]
                nxt = P[P_DRV_MEAN] + P[P_DRV_STD] * normal(S, L.RNG)
                S[S_DNEXT] = min(max(nxt, xmin), xmax)
                kk = 0.0
            slope = (S[S_DNEXT] - S[S_DPREV]) / steps
            x = S[S_DPREV] + slope * kk
            c = slope / h
            S[S_DK] = kk + 1.0
            dx1, dc1, di1, f_d, e_a = derivatives(x, c, i, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
            if rk4:
                x2 = S[S_DPREV] + slope * (kk + 0.5)
                x3 = S[S_DPREV] + slope * (kk + 1.0)
                _, _, di2, _, _ = derivatives(x2, c, i + 0.5 * h * di1, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                _, _, di3, _, _ = derivatives(x2, c, i + 0.5 * h * di2, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                _, _, di4, _, _ = derivatives(x3, c, i + h * di3, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                i_new = i + h / 6.0 * (di1 + 2.0 * di2 + 2.0 * di3 + di4)
            else:
                i_new = i + h * di1
            x_new = S[S_DPREV] + slope * (kk + 1.0)
            c_new = c
        else:
            dx1, dc1, di1, f_d, e_a = derivatives(x, c, i, v, f_ext, R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
            if rk4:
                dx2, dc2, di2, _, _ = derivatives(x + 0.5 * h * dx1, c + 0.5 * h * dc1, i + 0.5 * h * di1, v, f_ext,
                                                  R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                dx3, dc3, di3, _, _ = derivatives(x + 0.5 * h * dx2, c + 0.5 * h * dc2, i + 0.5 * h * di2, v, f_ext,
                                                  R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                dx4, dc4, di4, _, _ = derivatives(x + h * dx3, c + h * dc3, i + h * di3, v, f_ext,
                                                  R, L1, k, inv_m, g, f_e, ks, kre, drag, P, NP)
                x_new = x + h / 6.0 * (dx1 + 2.0 * dx2 + 2.0 * dx3 + dx4)
                c_new = c + h / 6.0 * (dc1 + 2.0 * dc2 + 2.0 * dc3 + dc4)
                i_new = i + h / 6.0 * (di1 + 2.0 * di2 + 2.0 * di3 + di4)
            else:
                x_new = x + h * dx1
                c_new = c + h * dc1
                i_new = i + h * di1

        # 5. output row (state at the start of the step, with the controls applied over it);
        # x_ref is always a position: with the current loop alone and x driven, the centre of the drive
        x_pos_ref = P[P_DRV_MEAN] if driven else xref
        if S[L.DECIM] == 0.0 and rows < out.shape[0]:
            out[rows, 0] = t
            out[rows, 1] = x
            out[rows, 2] = x_pos_ref
            out[rows, 3] = c
            out[rows, 4] = i
            out[rows, 5] = S[S_IREF]
            out[rows, 6] = v
            out[rows, 7] = S[S_U]
            out[rows, 8] = S[S_XF]
            out[rows, 9] = S[S_IF]
            out[rows, 10] = f_d
            out[rows, 11] = e_a
            out[rows, 12] = x_pos_ref - x
            out[rows, 13] = S[S_IREF] - i
            out[rows, 14] = S[L.CONTACT]
            rows += 1
        S[L.DECIM] = S[L.DECIM] + 1.0
        if S[L.DECIM] >= decim:
            S[L.DECIM] = 0.0

        # 6. metric integrals (eq. 80)
        if t >= P[P_METRIC_T0]:
            ex = x_pos_ref - x
            ei = S[S_IREF] - i
            S[L.ACC_T] += h
            S[L.ACC_EX] += ex * ex * h
            S[L.ACC_EI] += ei * ei * h
            S[L.ACC_FD] += f_d * f_d * h
            S[L.ACC_EA] += e_a * e_a * h

        # 7. analog filters before the samplers (exact for a first-order section)
        S[S_XF] += P[P_XF_ALPHA] * (x_meas - S[S_XF])
        S[S_IF] += P[P_IN_AA_ALPHA] * (i_meas - S[S_IF])

        # 8. limits of travel (inelastic), 9. divergence: stop before a non-finite number is stored
        t_new = t + h
        if not free_flight(x_new, xmin, xmax, S):
            x_new, c_new = travel_limits(x_new, c_new, xmin, xmax, S, events, t_new)
        if not (math.isfinite(x_new) and math.isfinite(c_new) and math.isfinite(i_new)) or abs(i_new) > idiv \
                or abs(c_new) > 1.0e3:
            stop_diverged(S, events, t_new, i_new)
            break
        S[S_X], S[S_C], S[S_I] = x_new, c_new, i_new
        S[L.T] = t_new
        S[L.STEP] = step + 1.0
    return rows


# Compiled once, for every law: a law is a function-typed argument, called through its address at
# each sample, so a student's edit compiles only the law (~0.1 s), never this kernel (~3 s).
@njit(types.int64(types.float64[::1], types.float64[::1], types.float64[:, ::1], types.float64[:, ::1], types.int64,
                  types.int64, types.FunctionType(law_lang.numba_signature())), cache=True, nogil=True)
def run(P, S, out, events, n_steps, decim, law):
    """Advance the cascade ``n_steps`` steps with the control law ``law`` (see :func:`_advance`)."""
    return _advance(P, S, out, events, n_steps, decim, law)


@njit(types.int64(types.float64[::1], types.float64[::1], types.float64[:, ::1], types.float64[:, ::1], types.int64,
                  types.int64), cache=True, nogil=True)
def run_builtin(P, S, out, events, n_steps, decim):
    """Advance the cascade with the built-in controller, no law argument at all: from Python a
    function-typed argument costs numba's dispatcher ~50 us a call (a one-step call: 51 us against 0.8 us
    for this one; ``benchmarks/bench_engine.py`` prints both), a quarter of a live session's step per frame."""
    return _advance(P, S, out, events, n_steps, decim, None)


def kernel(P, S, out, events, n_steps, decim):
    """Advance the cascade ``n_steps`` steps; write a row of ``out`` every ``decim`` steps (no law)."""
    return run_builtin(P, S, out, events, n_steps, decim)


@register("cascade")
class CascadeModel(Model):
    """Pabst (2018) cascade: outer PD/PID on the feedback-linearized plant, inner PID on the current."""

    signals = SIGNALS
    units = UNITS
    kernel = kernel

    def __init__(self, cfg: Config):
        super().__init__(cfg)
        self.plant = PabstParams.from_config(cfg.plant)
        self._design()
        self.law = None  #: the compiled control law that replaces the digital controller, if any
        if cfg.law.source.strip():
            self.law = law_lang.compile_law(cfg.law.source, cfg.law.output, NS, (("u", S_U), ("i_ref", S_IREF)))

    def run_kernel(self, P, S, out, events, n_steps, decim) -> int:
        if self.law is None:
            return run_builtin(P, S, out, events, n_steps, decim)
        return run(P, S, out, events, n_steps, decim, self.law.fn)

    @property
    def compensator(self) -> tuple[float, float]:
        """(m, k) the feedback linearization (eq. 36) assumes: the compensator's, else the plant's."""
        return dc.compensator_model(self.cfg.compensator, self.plant)

    def law_parameters(self) -> dict[str, float]:
        """T0 and the parameters a control law reads (:data:`maglev.law.PARAMETERS`), as the controller knows them."""
        return law_lang.parameters(self.cfg, self.plant, self.compensator)

    # -- design: gains from the specification, or the user's overrides (maglev/design/cascade.py) -----
    def _design(self) -> None:
        d = self.decided = dc.cascade_design(self.cfg, self.plant)
        self.problems, self.inner, self.inner_gains, self.inner_pid = d.problems, d.inner, d.inner_gains, d.inner_pid
        self.outer, self.outer_pid, self.tau_x = d.outer, d.outer_pid, d.tau_x
        self.prefilter_kind, self.prefilter_tau = d.prefilter_kind, d.prefilter_tau

    # -- vectors ------------------------------------------------------------------------------
    def params(self) -> np.ndarray:
        cfg, p = self.cfg, self.plant
        h = cfg.integration.dt
        P = np.zeros(NP + DRAG_TABLE_SIZE + exc.BLOCK)
        P[P_R], P[P_L1], P[P_K] = p.R, p.L1, p.k
        P[P_INV_M] = 1.0 / (p.m * cfg.disturbance.mass_factor)
        P[P_G], P[P_FE] = p.g, p.f_e
        P[P_KSTOKES] = 3 * math.pi * p.eta * p.D
        P[P_KRE] = p.rho * p.D / p.eta if p.eta > 0 else 0.0
        P[P_DRAG] = DRAG_CODES[cfg.plant.drag]
        P[NP:P_EXC] = _drag_table()
        P[P_XMIN], P[P_XMAX] = p.x_min, p.x_max
        P[P_DT] = h
        P[P_METHOD] = 1.0 if cfg.integration.method == "rk4" else 0.0
        P[P_T0S] = 1.0 / (cfg.sampling.f0 * h)
        P[P_VMAX], P[P_IDIV] = cfg.limits.v_max, cfg.limits.i_diverge
        rc = cfg.reference
        P[P_REF_KIND], P[P_REF_MEAN], P[P_REF_AMP] = REF_CODES[rc.kind], rc.mean, rc.amplitude
        P[P_REF_FREQ], P[P_REF_TSTEP] = rc.frequency, rc.step_time
        P[P_REF_STAIRS] = rc.stairs
        pack_rotation(P, P_REF_CW, rc.frequency, h)
        Ad, Bd, Cd, on = self.prefilter
        P[P_PF_ON] = 1.0 if on else 0.0
        P[P_PF_A00], P[P_PF_A01], P[P_PF_A10], P[P_PF_A11] = Ad.ravel()
        P[P_PF_B0], P[P_PF_B1] = Bd
        P[P_PF_C0], P[P_PF_C1] = Cd
        ip = self.inner_pid
        # 1: position form with its running sum; 0: the recursive (IIR) forms 2, 3 and the printed eq. 41
        P[P_IN_FORM] = 1.0 if (ip.form == 1 and ip.integral) else 0.0
        P[P_IN_Q0], P[P_IN_Q1], P[P_IN_Q2] = ip.num
        P[P_IN_P1], P[P_IN_P2] = ip.den[1], ip.den[2]
        P[P_IN_KP], P[P_IN_T0TI], P[P_IN_TDT0] = ip.position
        P[P_IN_AA] = 1.0 if cfg.inner.anti_aliasing else 0.0
        P[P_IN_AA_ALPHA] = 1.0 - math.exp(-h / self.inner_gains["tau_f"]) if cfg.inner.anti_aliasing else 1.0
        P[P_IN_AW] = 1.0 if cfg.inner.anti_windup else 0.0
        if self.outer is not None:
            op = self.outer_pid
            P[P_OUT_KIND] = 2.0 if self.outer.kind == "pid" else 1.0
            P[P_OUT_Q0], P[P_OUT_Q1], P[P_OUT_Q2] = op.num
            P[P_OUT_AW] = 1.0 if op.integral else 0.0
        P[P_XF_ON] = 1.0 if (cfg.outer.x_filter and self.outer is not None) else 0.0
        P[P_XF_ALPHA] = 1.0 - math.exp(-h / self.tau_x) if P[P_XF_ON] == 1.0 else 1.0
        comp_m, comp_k = self.compensator
        P[P_COMP_M], P[P_COMP_K] = comp_m, comp_k
        P[P_U_FF] = -(p.g - p.f_e / comp_m) if cfg.outer.gravity_feedforward else 0.0
        dv = cfg.drive
        P[P_DRV_MODE] = 1.0 if (self.outer is None and dv.mode == "random" and not cfg.excitation.held) else 0.0
        P[P_DRV_MEAN] = dv.mean if dv.mean is not None else p.D
        P[P_DRV_STD] = dv.std if dv.std is not None else p.D / 2
        P[P_DRV_STEPS] = self.drive_steps
        ds = cfg.disturbance
        pack_forces(P, P_FORCES, ds)
        P[P_NOISE_X], P[P_NOISE_I] = ds.noise_x, ds.noise_i
        exc.pack(P, P_EXC, cfg.excitation, cfg.sampling.f0)
        if ds.has_tone():
            P[P_TONE_ON], P[P_TONE_X], P[P_TONE_I] = 1.0, ds.tone_x, ds.tone_i
            P[P_TONE_W], P[P_TONE_T0] = 2.0 * math.pi * ds.tone_frequency, ds.tone_start
        P[P_METRIC_T0] = cfg.metrics.t_start
        if cfg.inner.open_loop_x_e is not None and self.law is None:
            P[P_IN_OPEN], P[P_IN_VOPEN] = 1.0, p.v_e(cfg.inner.open_loop_x_e)
        dg = cfg.digital
        if dg.adc_bits > 0:
            P[P_ADC_QX], P[P_ADC_XR] = quantization_step(converter_span(cfg, "x"), dg.adc_bits), dg.x_range
            P[P_ADC_QI], P[P_ADC_IR] = quantization_step(converter_span(cfg, "i"), dg.adc_bits), dg.i_range
        if dg.dac_bits > 0:
            P[P_DAC_QV] = quantization_step(converter_span(cfg, "v"), dg.dac_bits)
        P[P_DELAY] = 1.0 if dg.delay else 0.0
        P[P_JITTER] = dg.jitter * P[P_T0S]  # in integration steps
        if self.law is not None:
            P[P_LAW] = LAW_ON_V if self.law.law.output == "v" else LAW_ON_U
            values = self.law_parameters()
            P[P_LAW_T0:P_LAW_T0 + N_LAW_IN - 4] = [values[name] for name in LAW_INPUTS[4:]]
        return P

    @functools.cached_property
    def prefilter(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """(A_d, B_d, C_d, on): the reference prefilter discretized at the integration step."""
        o = self.outer
        return dc.prefilter_discrete(self.prefilter_kind, self.cfg.integration.dt, self.prefilter_tau,
                                     o.ti if o else None, o.td if o else None)

    @property
    def drive_steps(self) -> float:
        """Integration steps between two random targets of the current loop's drive (Figure 16)."""
        return max(1.0, round(1.0 / (self.cfg.drive.rate * self.cfg.integration.dt)))

    def _prefilter_steady(self, y: float) -> tuple[float, float]:
        Ad, Bd, Cd, on = self.prefilter
        if not on:
            return 0.0, 0.0
        z = np.linalg.solve(np.eye(2) - Ad, Bd * y)
        return float(z[0]), float(z[1])

    def initial_state(self) -> np.ndarray:
        """``S`` at t = 0: the plant at ``initial.x, c, i``; the filters as ``initial.filters`` says.

        ``"steady"``: the reference prefilter at rest at r(0) (state ``(I - A_d)^-1 B_d r(0)``, so
        x_ref(0) = r(0)), the x filter at x(0) and the anti-aliasing filter at i(0): no start-up
        transient of their own. ``"zero"``: every filter and controller state at 0 (x_ref(0) = 0,
        x_f(0) = 0, i_f(0) = 0, integrators and held outputs 0), as Pabst (2018, section 3) runs its
        simulations. The controller states (integrators, past errors, held v) are 0 in both. It is a
        start, decided here once: the kernel has no branch for it.
        """
        cfg, p = self.cfg, self.plant
        S = np.zeros(NS + (len(self.law.law.states) if self.law is not None else 0))
        if self.law is not None:
            S[NS:] = self.law.law.initial_state(self.law_parameters())
        S[L.RNG] = seed_state(cfg.disturbance.seed)
        x0 = cfg.excitation.held_x if cfg.excitation.held else min(max(cfg.initial.x, p.x_min), p.x_max)
        i0 = cfg.initial.i if cfg.inner.open_loop_x_e is None else p.i_e(cfg.inner.open_loop_x_e)
        S[S_X], S[S_C], S[S_I] = x0, (0.0 if cfg.excitation.held else cfg.initial.c), i0
        S[S_EXC_REG] = exc.initial_register(cfg.excitation.seed, cfg.excitation.prbs_order)
        if cfg.initial.filters == "steady":
            rc = cfg.reference
            r0 = float(staircase(0.0, rc.mean, rc.amplitude, rc.frequency, rc.step_time, rc.stairs)
                       if rc.kind == "staircase" else
                       reference(0.0, REF_CODES[rc.kind], rc.mean, rc.amplitude, rc.frequency, rc.step_time))
            S[S_PF0], S[S_PF1] = self._prefilter_steady(r0)
            S[S_XREF] = r0
            S[S_XF], S[S_IF] = x0, i0
        S[S_DPREV] = S[S_DNEXT] = x0
        S[S_DK] = self.drive_steps  # draw a new random target on the first step
        if x0 <= p.x_min:
            S[L.CONTACT] = 1.0
        elif x0 >= p.x_max:
            S[L.CONTACT] = 2.0
        return S

    def carry_state(self, old_S: np.ndarray, old_model: "Model") -> np.ndarray:
        S = old_S[:NS]
        old_ex, ex = old_model.cfg.excitation, self.cfg.excitation
        if (old_ex.kind, old_ex.seed, old_ex.prbs_order, old_ex.start) != (ex.kind, ex.seed, ex.prbs_order, ex.start):
            S[S_EXC], S[S_EXC_N] = 0.0, 0.0  # a new experiment starts its signal from its beginning
            S[S_EXC_REG] = exc.initial_register(ex.seed, ex.prbs_order)
        if ex.held and (not old_ex.held or old_ex.held_x != ex.held_x):
            S[S_X], S[S_C] = ex.held_x, 0.0
        if self.law is not None:  # the same law keeps its states; a new one starts from its declared values
            same = old_model.law is not None and old_model.law.law.source == self.law.law.source \
                and old_model.law.law.output == self.law.law.output
            S = np.concatenate([S, old_S[NS:] if same else self.law.law.initial_state(self.law_parameters())])
        if (self.law is None) != (old_model.law is None):  # the built-in controller starts again from rest
            S[S_OE1] = S[S_OE2] = S[S_OU1] = S[S_IE1] = S[S_IE2] = S[S_ISUM] = 0.0
            S[S_IU1] = S[S_IU2] = S[S_V]
        old_pf = getattr(old_model, "prefilter", None)
        if old_pf is None or any(not np.array_equal(a, b) for a, b in zip(old_pf[:3], self.prefilter[:3])) \
                or old_pf[3] != self.prefilter[3]:
            S[S_PF0], S[S_PF1] = self._prefilter_steady(float(S[S_XREF]))
        if (self.outer is None) != (old_model.outer is None):
            S[S_OE1] = S[S_OE2] = S[S_OU1] = 0.0
        if self.inner_pid.form != old_model.inner_pid.form:
            S[S_ISUM] = 0.0
            S[S_IU1] = S[S_IU2] = S[S_V]
        elif self.cfg.inner.anti_windup and not old_model.cfg.inner.anti_windup:  # a wound recursion, clipped as it would have been
            vmax = self.cfg.limits.v_max
            S[S_IU1], S[S_IU2] = min(max(S[S_IU1], -vmax), vmax), min(max(S[S_IU2], -vmax), vmax)
        return S

    def describe_status(self, S: np.ndarray, chunk: dict) -> str:
        """As every model's, and ``law_stopped`` when a control law's output was not finite."""
        if S[S_LAW_STOP] == 1.0:
            return "law_stopped"
        word = super().describe_status(S, chunk)
        if word in ("tracking", "off_reference") and self.cfg.inner.open_loop_x_e is not None and self.law is None:
            return "open_loop"  # a held voltage and no position reference: nothing to track (Figure 11)
        return word
