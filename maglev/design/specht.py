"""Specht (2025): state feedback by pole placement, reference gain, Luenberger observer, paper check.

Design from the specification (sections 2.1-3.2), state order ``[Δp, Δi, Δṗ]`` of the printed
matrices (:data:`maglev.specht.STATE_ORDER`):

* desired poles: ``λ_d = -(2n + 2) / t_a`` (n-fold), ``n = 3``, ``t_a`` = ``state_feedback.settling_time``;
* ``K`` such that ``det(λI - A + BK) = (λ - λ_d)^n`` (Ackermann, the same as the source's
  comparison of coefficients), or LQR (``state_feedback.design = "lqr"``);
* reference gain ``α = [C (BK - A)^-1 B]^-1`` (zero steady error for a step, ``D = 0``);
* observer poles ``λ_obs = -(2n + 2) / t_obs``, ``t_obs = observer.time_factor * t_a``, and ``L`` with
  ``det(λI - A + LC) = (λ - λ_obs)^n``.

The controller runs digitally (sampling period ``T = 1/f0``, zero-order hold): ``K`` and ``α`` are
applied as designed (emulation); the observer runs as the discrete predictor
``x̂[k+1] = Φ x̂[k] + Γ u[k] + L_d (y[k] - C x̂[k])`` with ``Φ = e^{AT}``, ``Γ = ∫_0^T e^{As} ds B``
and ``L_d`` placing ``eig(Φ - L_d C)`` at ``e^{λ_obs T}``, the exact image of the continuous
observer poles. The report gives both ``L`` (continuous, the source's) and ``L_d`` (used).

The paper check lists every number the source prints. Two findings (computed, not assumed):

* the source's determinant has ``-524.633 k2`` in the constant term; the expansion gives
  ``-2.5 * 244.75 k2 = -611.875 k2``. With it ``k1 = -452.915`` (printed ``-412.57``); the printed K
  places the poles elsewhere (see the entry notes) and settles in about 0.9 s, not 0.5 s;
* ``(BK - A)^-1``, ``(BK - A)^-1 B`` and ``α = -76.74`` are computed correctly from the printed K,
  so they inherit its error: from the specification ``α = -117.09``.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from maglev.design import loop
from maglev.design.lqr import lqr_design
from maglev.design.report import DesignReport, PaperEntry, pt_number
from maglev.specht import STATE_ORDER, SpechtParams, linear_model

SOURCE = "Specht (2025)"

#: the numbers the source prints (text, to keep their precision); used only by the paper check
PRINTED = {
    "lambda_d": "-16", "q": ("48", "768", "4096"),
    "det": {"k2_l2": "2.5", "c_l2": "7.5", "k3_l1": "-34.9821", "c_l1": "-244.75", "k1_l0": "-34.9821",
            "k2_l0": "-524.633", "c_l0": "-1835.625"},
    "K": ("-412.57", "16.2", "-28.951"),
    "inv": (("0,3772", "-0,0052", "0,0179"), ("6,5985", "-0,0912", "0,3842"), ("-1", "0", "0")),
    "invB": ("-0,0130", "-0,2279", "0"), "CinvB": "-0,0130", "alpha": "-76,74",
    "t_obs": "0.25", "lambda_obs": "-32", "q_obs": ("96", "3072", "32768"),
    "det_obs": {"c_l2": "7.5", "l1_l1": "7.5", "c_l1": "-244.75", "l3_l0": "7.5", "l2_l0": "-13.9929",
                "c_l0": "-1835.625"},
    "L": ("88.5", "-1051.0", "2653.0"),
}
PRINTED_K = np.array([[-412.57, 16.2, -28.951]])
PRINTED_ALPHA = -76.74


def desired_pole(n: int, t_a: float) -> float:
    """The source's rule for an n-fold real pole with settling time ``t_a`` [s]: ``-(2n + 2)/t_a`` [1/s]."""
    return -(2.0 * n + 2.0) / t_a


def char_poly_affine(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``det(λI - A + BK) = λ^n + a_{n-1} λ^{n-1} + ... + a_0`` is affine in K: ``a = a_free + G K^T``.

    Returns ``(a_free, G)`` with ``a`` ordered ``[a_{n-1}, ..., a_0]`` (the source's coefficients of
    its determinant expansion, e.g. ``G[0, 1] = 2.5``: the coefficient of ``k2`` in front of ``λ^2``).
    Exact for a single input, where the coefficients are affine in K.
    """
    n = A.shape[0]
    a_free = np.poly(A)[1:]
    G = np.zeros((n, n))
    for j in range(n):
        e = np.zeros((1, n))
        e[0, j] = 1.0
        G[:, j] = np.poly(A - B @ e)[1:] - a_free
    return a_free, G


def reference_gain(A, B, C, K) -> float:
    """``α = [C (BK - A)^-1 B]^-1`` (D = 0) [V/m]; ``nan`` when ``BK - A`` is singular or the DC gain is 0."""
    M = B @ K - A
    try:
        dc = float((C @ np.linalg.solve(M, B))[0, 0])
    except np.linalg.LinAlgError:
        return math.nan
    return 1.0 / dc if dc != 0.0 else math.nan


def place(A, B, poles) -> np.ndarray:
    """Single-input pole placement (Ackermann; allows repeated poles): K with eig(A - BK) = poles."""
    return np.atleast_2d(np.asarray(ct.acker(A, B, poles), dtype=float).real)


def design_specht(cfg) -> DesignReport:
    """Design report of the ``state_feedback`` architecture (Specht 2025) for a :class:`~maglev.config.Config`.

    Gains ``K`` [V/m, V/A, V s/m] in state order ``[Δp, Δi, Δṗ]``, ``alpha`` [V/m], observer ``L``
    (continuous, [1/s, A/(m s), 1/s^2]) and ``L_d`` (discrete), the closed-loop poles (continuous and the
    digital ones ``z`` at ``f0``), step figures of the linear closed loop, margins at the plant input,
    the paper check, and whether the design can be realized.
    """
    sf, ob = cfg.state_feedback, cfg.observer
    par = SpechtParams.from_config(cfg.plant, cfg.disturbance.mass_factor)
    A, B, C = linear_model(par)
    n = A.shape[0]
    T = cfg.sampling.T0
    rep = DesignReport(architecture="state_feedback")
    rep.notes.append("state order [Δp, Δi, Δṗ] (the order of the printed A and B; the text says (Δp, Δṗ, Δi))")
    rep.gains["state_order"] = list(STATE_ORDER)
    rep.gains["operating_point"] = {"p0": par.p0, "i0": par.i0, "v0": par.v0, "L": par.L, "R": par.R, "k": par.k}

    # ---- controllability / observability
    if np.linalg.matrix_rank(ct.ctrb(A, B)) < n:
        rep.realizable = False
        rep.problem("(A, B) is not controllable: no state feedback can place all poles",
                    "(A, B) não é controlável: nenhuma realimentação de estados posiciona todos os polos")
    observable = np.linalg.matrix_rank(ct.obsv(A, C)) == n
    if ob.enabled and not observable:
        rep.realizable = False
        rep.problem("(A, C) is not observable: no observer can place all error poles",
                    "(A, C) não é observável: nenhum observador posiciona todos os polos do erro")

    # ---- state feedback
    lam_d = desired_pole(n, sf.settling_time)
    poles_d = list(sf.poles) if sf.poles is not None else [lam_d] * n
    if len(poles_d) != n:
        rep.realizable = False
        rep.problem(f"state_feedback.poles: need {n} poles (got {len(poles_d)})",
                    f"state_feedback.poles: são precisos {n} polos (vieram {len(poles_d)})")
        poles_d = [lam_d] * n
    if sf.k is not None:
        K = np.array([sf.k], dtype=float)
        if K.shape != (1, n):
            raise ValueError(f"state_feedback.k: need {n} gains in the order {STATE_ORDER}")
        how = "given (state_feedback.k)"
    elif sf.design == "lqr":
        lq = lqr_design(A, B, np.diag(sf.lqr_q), sf.lqr_r)
        K = lq["K"]
        how = "LQR"
    elif rep.realizable:
        K = place(A, B, poles_d)
        how = "pole placement"
    else:
        K = np.zeros((1, n))
        how = "none (uncontrollable)"
    alpha = sf.alpha if sf.alpha is not None else reference_gain(A, B, C, K)
    if not math.isfinite(alpha):
        rep.realizable = False
        rep.problem("BK - A is singular or C (BK - A)^-1 B = 0: no reference gain gives zero steady error",
                    "BK - A é singular ou C (BK - A)^-1 B = 0: nenhum ganho de referência zera o erro em regime")
        alpha = 0.0
    rep.gains.update(K=K.ravel(), alpha=alpha, design=how, lambda_d=lam_d, desired_poles=poles_d)
    Acl = A - B @ K
    cl = ct.ss(Acl, B * alpha, C, 0)
    rep.poles["closed_loop"] = list(loop.closed_loop_poles(cl))
    Phi, Gam = loop.zoh(A, B, T)
    rep.poles["closed_loop_digital_z"] = list(np.linalg.eigvals(Phi - Gam @ K))
    if not np.all(np.abs(rep.poles["closed_loop_digital_z"]) < 1):
        rep.realizable = False
        rep.problem(f"the digital loop at f0 = {cfg.sampling.f0:g} Hz is unstable (|z| >= 1): raise f0 or slow the poles",
                    f"a malha digital a f0 = {pt_number(cfg.sampling.f0, 'g')} Hz é instável (|z| >= 1): aumente f0 ou"
                    " torne os polos mais lentos")
    fig = loop.step_figures(cl)
    rep.figures["step"] = fig
    rep.figures["settling_time_spec"] = sf.settling_time
    rep.figures["input_loop_bode"] = loop.bode_data(loop.input_loop(A, B, K), np.logspace(-1, 4, 200))
    rep.figures["bandwidth"] = _closed_loop_bandwidth(cl)

    # ---- saturation: does the first sample already hit the voltage limit?
    x0, r0, r_step = _initial_deviation(cfg, par)
    headroom_up, headroom_dn = cfg.limits.v_max - par.v0, cfg.limits.v_max + par.v0
    du0 = float(-(K @ x0)[0] + alpha * r0)
    du_step = float(alpha * r_step)
    rep.figures["du_initial"] = du0
    rep.figures["du_reference_step"] = du_step
    for what, du in (("initial state", du0), ("reference step", du_step)):
        if du > headroom_up or -du > headroom_dn:
            rep.realizable = False
            what_pt = {"initial state": "o estado inicial", "reference step": "o degrau de referência"}[what]
            rep.problem(
                f"the {what} alone asks for Δu = {du:.4g} V, beyond the voltage limit (v0 = {par.v0:.4g} V, "
                f"v_max = {cfg.limits.v_max:g} V): the input saturates at once; slow the poles (raise "
                "state_feedback.settling_time) or raise limits.v_max",
                f"{what_pt} sozinho pede Δu = {pt_number(du, '.4g')} V, além do limite de tensão (v0 = "
                f"{pt_number(par.v0, '.4g')} V, v_max = {pt_number(cfg.limits.v_max, 'g')} V): a entrada satura de"
                " imediato; torne os polos mais lentos (aumente state_feedback.settling_time) ou aumente limits.v_max")

    # ---- observer
    t_obs = ob.time_factor * sf.settling_time
    lam_obs = desired_pole(n, t_obs)
    poles_o = list(ob.poles) if ob.poles is not None else [lam_obs] * n
    if observable and len(poles_o) == n:
        Lc = place(A.T, C.T, poles_o).T
        Ld = place(Phi.T, C.T, list(np.exp(np.asarray(poles_o, dtype=complex) * T))).T
    else:
        Lc = np.zeros((n, 1))
        Ld = np.zeros((n, 1))
    rep.gains.update(L=Lc.ravel(), L_d=Ld.ravel(), t_obs=t_obs, lambda_obs=lam_obs, T0=T)
    rep.poles["observer"] = list(np.linalg.eigvals(A - Lc @ C))
    rep.poles["observer_digital_z"] = list(np.linalg.eigvals(Phi - Ld @ C))

    # ---- paper check
    if cfg.plant.a_x == 244.75 and cfg.plant.a_i == 13.9929 and cfg.plant.r_over_l == 7.5 and cfg.plant.inv_l == 2.5 \
            and sf.settling_time == 0.5 and ob.time_factor == 0.5:
        rep.paper_check = paper_check(A, B, C)
    else:
        rep.notes.append("paper check skipped: the configuration is not the source's specification")
    return rep


def _closed_loop_bandwidth(cl) -> float:
    w = np.logspace(-2, 4, 600)
    mag = np.abs(np.asarray(ct.frequency_response(cl, w).complex).ravel())
    ref = abs(float(np.real(ct.dcgain(cl))))
    below = np.nonzero(mag < ref / math.sqrt(2))[0]
    return float(w[below[0]]) if below.size else math.nan


def _initial_deviation(cfg, par: SpechtParams):
    """Initial deviation state ``[Δp, Δi, Δṗ]``, initial reference deviation and the reference step [m]."""
    rel = cfg.state_feedback.relative
    dp = cfg.initial.x if rel else cfg.initial.x - par.p0
    di = cfg.initial.i if rel else cfg.initial.i - par.i0
    x0 = np.array([dp, di, cfg.initial.c])
    ref = cfg.reference
    r0 = ref.mean if rel else ref.mean - par.p0
    if ref.kind == "step" and ref.step_time == 0.0:
        r0 += ref.amplitude
    r_step = ref.amplitude if ref.kind != "constant" else 0.0
    return x0, r0, r_step


def _det(det: str, gain: str | None, power: str) -> tuple[str, str]:
    """The name of one term of a characteristic determinant, in English and pt-BR."""
    if gain is None:
        return f"{det}: free term of {power}", f"{det}: termo livre de {power}"
    return f"{det}: coefficient of {gain} in {power}", f"{det}: coeficiente de {gain} em {power}"


def paper_check(A, B, C) -> list[PaperEntry]:
    """Every number Specht prints beside ours from the specification (t_a = 0.5 s, n = 3)."""
    P = PRINTED
    n = 3
    E: list[PaperEntry] = []
    lam = desired_pole(n, 0.5)
    E.append(PaperEntry.check("λ_d = -(2n+2)/t_a", P["lambda_d"], lam, "1/s", "2.1"))
    q = np.poly([lam] * n)[1:]
    for name, txt, v in zip(("q2", "q1", "q0"), P["q"], q):
        E.append(PaperEntry.check((f"{name} of (λ+16)^3", f"{name} de (λ+16)^3"), txt, v, "", "2.1"))
    a_free, G = char_poly_affine(A, B)
    d = P["det"]
    right_k2 = G[2, 1]
    E.append(PaperEntry.check(_det("det(λI-A+BK)", "k2", "λ^2"), d["k2_l2"], G[0, 1], "", "2.2"))
    E.append(PaperEntry.check(_det("det(λI-A+BK)", None, "λ^2"), d["c_l2"], a_free[0], "", "2.2"))
    E.append(PaperEntry.check(_det("det(λI-A+BK)", "k3", "λ"), d["k3_l1"], G[1, 2], "", "2.2",
                              note=("2.5 * 13.9929 = 34.98225; the printed 34.9821 is a rounding slip (6th digit) "
                                    "and changes k1, k3 only in the 5th digit",
                                    "2,5 * 13,9929 = 34,98225; o 34,9821 impresso é um deslize de arredondamento (6º "
                                    "dígito) e muda k1, k3 só no 5º dígito")))
    E.append(PaperEntry.check(_det("det(λI-A+BK)", None, "λ"), d["c_l1"], a_free[1], "", "2.2"))
    E.append(PaperEntry.check(_det("det(λI-A+BK)", "k1", "λ^0"), d["k1_l0"], G[2, 0], "", "2.2",
                              note=("2.5 * 13.9929 = 34.98225 (rounding slip in the 6th digit)",
                                    "2,5 * 13,9929 = 34,98225 (deslize de arredondamento no 6º dígito)")))
    E.append(PaperEntry.check(
        _det("det(λI-A+BK)", "k2", "λ^0"), d["k2_l0"], right_k2, "", "2.2",
        note=(f"expanding the determinant gives -(B[1] A[2,0]) k2 = -2.5 * 244.75 k2 = {right_k2:.3f} k2; the printed "
              "-524.633 is an algebra slip, and it is what makes the printed k1 wrong. The source's own matrix "
              "also shows -13.9929 at (3,2) of λI-A+BK where -A[2,1] = +13.9929 (the expansion is right with +)",
              f"expandindo o determinante, -(B[1] A[2,0]) k2 = -2,5 * 244,75 k2 = {pt_number(right_k2, '.3f')} k2; o "
              "-524,633 impresso é um erro de álgebra, e é ele que torna errado o k1 impresso. A própria matriz da "
              "fonte mostra -13,9929 em (3,2) de λI-A+BK, onde -A[2,1] = +13,9929 (a expansão está certa com +)")))
    E.append(PaperEntry.check(_det("det(λI-A+BK)", None, "λ^0"), d["c_l0"], a_free[2], "", "2.2"))
    K = place(A, B, [lam] * n)
    # what the printed K really gives
    Kp = PRINTED_K
    pp = np.linalg.eigvals(A - B @ Kp)
    ap = reference_gain(A, B, C, Kp)
    fp = loop.step_figures(ct.ss(A - B @ Kp, B * ap, C, 0))
    poles = sorted(pp, key=lambda z: -z.real)
    pp_txt = ", ".join(f"{z.real:.3f}{z.imag:+.3f}j" if abs(z.imag) > 1e-9 else f"{z.real:.3f}" for z in poles)
    pp_pt = "; ".join(pt_number(z.real, ".3f") + (pt_number(z.imag, "+.3f") + "j" if abs(z.imag) > 1e-9 else "")
                      for z in poles)
    t_s = fp["settling_time"]
    k_note = (f"K from det(λI-A+BK) = (λ+16)^3 (exact expansion, Ackermann agrees). The printed K puts the closed-loop "
              f"poles at {pp_txt} 1/s, not -16 (x3), and its step response settles (2 %) in {t_s:.3f} s "
              f"instead of 0.470 s, beyond the specified 0.5 s",
              f"K de det(λI-A+BK) = (λ+16)^3 (expansão exata; Ackermann confirma). O K impresso põe os polos de malha "
              f"fechada em {pp_pt} 1/s, não em -16 (x3), e a sua resposta ao degrau se acomoda (2 %) em "
              f"{pt_number(t_s, '.3f')} s em vez de 0,470 s, além dos 0,5 s especificados")
    k3 = K[0, 2]
    k3_note = (f"k3 = -(768 + 244.75)/34.98225 = {k3:.4f}; the printed -28.951 comes from the rounded 34.9821 "
               f"(1012.75/34.9821 = {1012.75 / 34.9821:.4f}): a 5th-digit slip with no visible effect",
               f"k3 = -(768 + 244,75)/34,98225 = {pt_number(k3, '.4f')}; o -28,951 impresso vem do 34,9821 arredondado "
               f"(1012,75/34,9821 = {pt_number(1012.75 / 34.9821, '.4f')}): um deslize no 5º dígito sem efeito visível")
    for j, (txt, v) in enumerate(zip(P["K"], K.ravel())):
        E.append(PaperEntry.check(f"K[{j}] = k{j + 1} ({STATE_ORDER[j]})", txt, v, ["V/m", "V/A", "V s/m"][j], "2.2",
                                  note=k3_note if j == 2 else k_note))
    Minv = np.linalg.inv(B @ K - A)
    Minv_p = np.linalg.inv(B @ Kp - A)
    for r in range(n):
        for c in range(n):
            E.append(PaperEntry.check(
                f"(BK-A)^-1[{r},{c}]", P["inv"][r][c], Minv[r, c], "", "2.3",
                note=(f"follows from the wrong K; with the printed K the inverse is {Minv_p[r, c]:.4f} (the source's "
                      "arithmetic is right, its K is not)",
                      f"decorre do K errado; com o K impresso a inversa dá {pt_number(Minv_p[r, c], '.4f')} (a "
                      "aritmética da fonte está certa, o seu K não)")))
    invB = Minv @ B
    invB_p = Minv_p @ B
    for r in range(n):
        E.append(PaperEntry.check(f"((BK-A)^-1 B)[{r}]", P["invB"][r], invB[r, 0], "", "2.3",
                                  note=(f"from the printed K: {invB_p[r, 0]:.4f}; from the specification: {invB[r, 0]:.5f}",
                                        f"com o K impresso: {pt_number(invB_p[r, 0], '.4f')}; com a especificação: "
                                        f"{pt_number(invB[r, 0], '.5f')}")))
    cib = float((C @ invB)[0, 0])
    E.append(PaperEntry.check("C (BK-A)^-1 B", P["CinvB"], cib, "m/V", "2.3",
                              note=(f"from the printed K: {float((C @ invB_p)[0, 0]):.5f}",
                                    f"com o K impresso: {pt_number(float((C @ invB_p)[0, 0]), '.5f')}")))
    E.append(PaperEntry.check("α = [C (BK-A)^-1 B]^-1", P["alpha"], 1.0 / cib, "V/m", "2.3",
                              note=(f"the printed α = -76.74 is right for the printed K ({ap:.2f}) but K is wrong; with "
                                    f"K from the specification α = {1.0 / cib:.2f} V/m",
                                    f"o α = -76,74 impresso está certo para o K impresso ({pt_number(ap, '.2f')}), mas "
                                    f"o K está errado; com o K da especificação α = {pt_number(1.0 / cib, '.2f')} V/m")))
    t_obs = 0.5 / 2
    lam_o = desired_pole(n, t_obs)
    E.append(PaperEntry.check("t_obs = t_a/2", P["t_obs"], t_obs, "s", "3.1"))
    E.append(PaperEntry.check("λ_obs", P["lambda_obs"], lam_o, "1/s", "3.1"))
    qo = np.poly([lam_o] * n)[1:]
    for name, txt, v in zip(("q2", "q1", "q0"), P["q_obs"], qo):
        E.append(PaperEntry.check((f"observer {name} of (λ+32)^3", f"{name} do observador, de (λ+32)^3"), txt, v, "", "3.1"))
    ao_free, Go = char_poly_affine(A.T, C.T)  # det(λI - A + LC) = det(λI - A^T + C^T L^T)
    do = P["det_obs"]
    E.append(PaperEntry.check(_det("det(λI-A+LC)", None, "λ^2"), do["c_l2"], ao_free[0], "", "3.2"))
    E.append(PaperEntry.check(_det("det(λI-A+LC)", "l1", "λ"), do["l1_l1"], Go[1, 0], "", "3.2"))
    E.append(PaperEntry.check(_det("det(λI-A+LC)", None, "λ"), do["c_l1"], ao_free[1], "", "3.2"))
    E.append(PaperEntry.check(_det("det(λI-A+LC)", "l3", "λ^0"), do["l3_l0"], Go[2, 2], "", "3.2"))
    E.append(PaperEntry.check(_det("det(λI-A+LC)", "l2", "λ^0"), do["l2_l0"], Go[2, 1], "", "3.2"))
    E.append(PaperEntry.check(_det("det(λI-A+LC)", None, "λ^0"), do["c_l0"], ao_free[2], "", "3.2"))
    Lc = place(A.T, C.T, [lam_o] * n).T
    for j, (txt, v) in enumerate(zip(P["L"], Lc.ravel())):
        E.append(PaperEntry.check(f"L[{j}] = l{j + 1}", txt, v, ["1/s", "A/(m s)", "1/s^2"][j], "3.2"))
    return E


def digital_loop(A, B, C, K, L_d, T: float) -> np.ndarray:
    """The lab's whole digital loop in ``(x, x̂)``: the plant sampled with a zero-order hold
    (``Φ, Γ`` at ``T``), ``Δu[k] = -K x̂[k]`` and the predictor observer of the kernel
    ``x̂[k+1] = Φ x̂ + Γ Δu + L_d (C x - C x̂)``::

        [x ]+   [ Φ        -Γ K            ] [x ]
        [x̂ ]  = [ L_d C    Φ - Γ K - L_d C ] [x̂ ]

    In ``(x, e = x - x̂)`` it is block triangular, so its 2n eigenvalues are those of ``Φ - Γ K``
    and of ``Φ - L_d C`` (the separation principle); tests check it against this matrix.
    """
    Phi, Gam = loop.zoh(A, B, T)
    Gam = Gam.reshape(-1, 1)
    K = np.asarray(K, dtype=float).reshape(1, -1)
    L_d = np.asarray(L_d, dtype=float).reshape(-1, 1)
    C = np.asarray(C, dtype=float).reshape(1, -1)
    return np.block([[Phi, -Gam @ K], [L_d @ C, Phi - Gam @ K - L_d @ C]])
