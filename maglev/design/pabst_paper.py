"""Paper check of Pabst (2018): every design number the thesis prints, recomputed from its own specification.

The specification is what the thesis states before it prints a result: Table 1, ``x_e = D/2`` for the
inner design, ``t_a = 10 ms`` and ``f_b = 100 Hz`` (section 3.2.1), ``t_a = 50 ms`` with 3 % overshoot
for the PD, a PID ten times slower than the inner loop with all modes equally dominant (section
3.2.2), the prefilters and the x filter by the bandwidths they are said to match.
"""

from __future__ import annotations

import math
from functools import lru_cache

import control as ct
import numpy as np

from maglev.config import load_config, with_overrides
from maglev.design import cascade as dc
from maglev.design.as_built import as_built
from maglev.design.loop import margins
from maglev.design.report import PaperEntry, pt_number
from maglev.engine.base import simulate
from maglev.linear import G_vi, G_xi, cutoff_frequency, gxi_gain, monic_first_order, passband_gain_db
from maglev.plant import PabstParams

TWO_PI = 2 * math.pi


def paper_check(p: PabstParams | None = None) -> list[PaperEntry]:
    """All printed design numbers of sections 3.2.1 and 3.2.2 beside ours, then Table 3 cell by cell.

    It depends only on the plant parameters (frozen, hashable): every design report of the cascade
    carries it, so it is computed once per parameter set (the design numbers about 15 ms once python-control
    is imported, the nine 1-s runs of Table 3 0.2-0.3 s on one core) and the entries are immutable.
    """
    p = p or PabstParams()
    return list(_paper_check(p)) + list(_table_3_check(p)) + [_table_3_square_finding(p)]


@lru_cache(maxsize=8)
def _paper_check(p: PabstParams) -> tuple[PaperEntry, ...]:
    x_e = p.x_min
    out: list[PaperEntry] = []
    add = out.append
    n = pt_number

    # --- eq. 74 and Figures 14-15 -----------------------------------------------------------
    gvi, gxi = G_vi(p, x_e), G_xi(p, x_e)
    k_vi, p_vi = monic_first_order(gvi)
    k_xi, _ = monic_first_order(gxi)
    add(PaperEntry.check(("G_vi gain 1/L(D/2)", "ganho de G_vi 1/L(D/2)"), "16,211", k_vi, "1/H", "eq. 74"))
    add(PaperEntry.check(("G_vi, G_xi pole R/L(D/2)", "polo de G_vi e G_xi R/L(D/2)"), "8,1055", p_vi, "rad/s", "eq. 74"))
    add(PaperEntry.check(("G_xi gain 2 sqrt(mgk)/(x_e L)", "ganho de G_xi 2 sqrt(mgk)/(x_e L)"), "1,2781", k_xi, "A/m",
                         "eq. 74"))
    note_fc = (f"the thesis's cut-off is the 3.0 dB point (not the corner R/(2 pi L) = {p_vi / TWO_PI:.4f} Hz, which is"
               " 3.01 dB down)",
               f"a frequência de corte da tese é o ponto de 3,0 dB (não o canto R/(2 pi L) = {n(p_vi / TWO_PI, '.4f')} Hz,"
               " que fica 3,01 dB abaixo)")
    add(PaperEntry.check(("G_vi cut-off (-3 dB)", "frequência de corte de G_vi (-3 dB)"), "1,287",
                         cutoff_frequency(gvi, "lowpass") / TWO_PI, "Hz", "Figure 14", note_fc))
    add(PaperEntry.check(("G_xi cut-off (-3 dB)", "frequência de corte de G_xi (-3 dB)"), "1,293",
                         cutoff_frequency(gxi, "highpass") / TWO_PI, "Hz", "Figure 15", note_fc))
    add(PaperEntry.check(("G_vi pass-band gain", "ganho de G_vi na banda passante"), "6,021",
                         passband_gain_db(gvi, "lowpass"), "dB", "Figure 14"))
    add(PaperEntry.check(("G_xi pass-band gain", "ganho de G_xi na banda passante"), "2,131",
                         passband_gain_db(gxi, "highpass"), "dB", "Figure 15"))
    g_b = gxi_gain(p, x_e, True)
    add(PaperEntry.check(("high-frequency gain of G_xi with buoyancy in eq. 60",
                          "ganho de G_xi em alta frequência com o empuxo da eq. 60"), "1,2781", g_b, "A/m",
                         "eq. 70 vs eq. 60",
                         ("eq. 70 writes sqrt(m g k), leaving out the buoyancy that eq. 60 keeps; with it the gain is"
                          f" {g_b:.5f}. Both follow their own assumption; the model keeps buoyancy",
                          "a eq. 70 escreve sqrt(m g k), sem o empuxo que a eq. 60 mantém; com ele o ganho é"
                          f" {n(g_b, '.5f')}. Cada uma segue a sua hipótese; o modelo mantém o empuxo")))

    # --- section 3.2.1: inner loop -------------------------------------------------------------
    inner = dc.design_inner(p, 10e-3, 100.0, x_e)
    zp, wp = 0.62781, 637.14
    bw_printed = dc.bandwidth_second_order(zp, wp) / TWO_PI
    t_printed = 4 / (zp * wp) * 1e3
    note_pair = (f"t_a = 4/(zeta w_n) = 10 ms and f_b = 100 Hz give zeta = {inner.zeta:.5f}, w_n = {inner.wn:.2f} rad/s;"
                 f" the printed pair keeps the settling time (4/(zeta w_n) = {t_printed:.3f} ms) but its"
                 f" bandwidth is {bw_printed:.1f} Hz, not 100 Hz: ours is right",
                 f"t_a = 4/(zeta w_n) = 10 ms e f_b = 100 Hz dão zeta = {n(inner.zeta, '.5f')},"
                 f" w_n = {n(inner.wn, '.2f')} rad/s; o par impresso mantém o tempo de acomodação"
                 f" (4/(zeta w_n) = {n(t_printed, '.3f')} ms), mas a sua largura de banda é {n(bw_printed, '.1f')} Hz,"
                 " não 100 Hz: o nosso está certo")
    add(PaperEntry.check(("inner zeta", "zeta da malha interna"), "0,62781", inner.zeta, "", "section 3.2.1", note_pair))
    add(PaperEntry.check(("inner w_n", "w_n da malha interna"), "637,14", inner.wn, "rad/s", "section 3.2.1", note_pair))
    add(PaperEntry.check(("anti-aliasing tau_f = 1/w_b", "anti-aliasing tau_f = 1/w_b"), "1,5915e-3", inner.tau_f, "s",
                         "section 3.2.1"))
    note_g = ("follows from the wrong (zeta, w_n) pair above; eqs. 77-78 with the printed pair give the printed"
              " value (see the entry 'from the printed zeta, w_n'), so the gain algebra is right",
              "decorre do par (zeta, w_n) errado acima; as eqs. 77-78 com o par impresso dão o valor impresso"
              " (veja a linha 'com zeta, w_n impressos'): a álgebra dos ganhos está certa")
    add(PaperEntry.check(("inner K_p", "K_p da malha interna"), "196,43", inner.kp, "V/A", "section 3.2.1", note_g))
    add(PaperEntry.check(("inner T_i", "T_i da malha interna"), "2,4644e-3", inner.ti, "s", "section 3.2.1", note_g))
    add(PaperEntry.check(("inner T_d", "T_d da malha interna"), "1,0813e-3", inner.td, "s", "section 3.2.1", note_g))
    # the thesis's algebra, fed with its own printed inputs (zeta, w_n and the rounded tau_f)
    kp2, ti2, td2 = dc.inner_gains(p, zp, wp, 1.5915e-3, x_e)
    for sym, printed, v, unit in (("K_p", "196,43", kp2, "V/A"), ("T_i", "2,4644e-3", ti2, "s"),
                                  ("T_d", "1,0813e-3", td2, "s")):
        add(PaperEntry.check((f"inner {sym} from the printed zeta, w_n", f"{sym} da malha interna com zeta, w_n impressos"),
                             printed, v, unit, "eqs. 77-78"))
    add(PaperEntry.check(("Nyquist limit of the inner loop 2 f_b", "limite de Nyquist da malha interna 2 f_b"), "200,0",
                         2 * 100.0, "Hz", "section 3.2.1"))

    # --- eq. 94 ------------------------------------------------------------------------------
    add(PaperEntry.check(("Stokes pole 3 pi eta D / m", "polo de Stokes 3 pi eta D / m"), "9,8368e-4", p.stokes_pole,
                         "rad/s", "eq. 94"))
    f_s = p.stokes_pole / TWO_PI
    add(PaperEntry.check(("Stokes corner frequency", "frequência de canto de Stokes"), "1,5660e-4", f_s, "Hz", "eq. 94",
                         (f"9.8368e-4 rad/s / (2 pi) = {f_s:.4e} Hz: ours is right",
                          f"9,8368e-4 rad/s / (2 pi) = {n(f_s, '.4e')} Hz: o nosso está certo")))

    # --- section 3.2.2: PD -------------------------------------------------------------------
    pd = dc.design_outer_pd(0.05, 0.03)
    add(PaperEntry.check(("PD zeta (3 % overshoot)", "zeta do PD (sobressinal de 3 %)"), "0,74880", pd.zeta, "",
                         "section 3.2.2",
                         (f"3 % overshoot gives zeta = {pd.zeta:.5f}; the printed w_n = 107.41 and T_d = 1.3868e-2 s"
                          " follow from 0.74480, so 0.74880 is a misprint",
                          f"3 % de sobressinal dão zeta = {n(pd.zeta, '.5f')}; os w_n = 107,41 e T_d = 1,3868e-2 s"
                          " impressos decorrem de 0,74480, então 0,74880 é um erro de impressão")))
    add(PaperEntry.check(("PD w_n", "w_n do PD"), "107,41", pd.wn, "rad/s", "section 3.2.2"))
    add(PaperEntry.check(("PD K_p = w_n^2", "K_p do PD = w_n^2"), "11536,9", pd.kp, "1/s^2", "eq. 98",
                         (f"107.41^2 = 11536.9 squares the rounded w_n; w_n = {pd.wn:.5f} gives {pd.kp:.1f}: ours is right",
                          f"107,41^2 = 11536,9 eleva ao quadrado o w_n arredondado; w_n = {n(pd.wn, '.5f')} dá"
                          f" {n(pd.kp, '.1f')}: o nosso está certo")))
    add(PaperEntry.check(("PD T_d = 2 zeta / w_n", "T_d do PD = 2 zeta / w_n"), "1,3868e-2", pd.td, "s", "eq. 97"))
    bw_pd = pd.bandwidth / TWO_PI
    bw_pd_poles = dc.bandwidth_second_order(pd.zeta, pd.wn) / TWO_PI
    add(PaperEntry.check(("PD loop bandwidth f_b", "largura de banda f_b da malha com PD"), "16,160", bw_pd, "Hz",
                         "section 3.2.2",
                         (f"the closed loop (K_d s + K_p)/(s^2 + K_d s + K_p) is 3.0 dB down at {bw_pd:.2f} Hz because"
                          " of the controller zero; the printed value is the bandwidth of the poles alone"
                          f" (w_n^2/(s^2 + 2 zeta w_n s + w_n^2): {bw_pd_poles:.3f} Hz, next entry). The loop's is right",
                          f"a malha fechada (K_d s + K_p)/(s^2 + K_d s + K_p) cai 3,0 dB em {n(bw_pd, '.2f')} Hz por"
                          " causa do zero do controlador; o valor impresso é a largura de banda só dos polos"
                          f" (w_n^2/(s^2 + 2 zeta w_n s + w_n^2): {n(bw_pd_poles, '.3f')} Hz, próxima linha)."
                          " A da malha é a certa")))
    add(PaperEntry.check(("PD bandwidth of the poles alone", "largura de banda só dos polos do PD"), "16,160",
                         bw_pd_poles, "Hz", "section 3.2.2",
                         ("near the printed value, 0.03 % off: rounding in the thesis's (zeta, w_n)",
                          "perto do valor impresso, 0,03 % de diferença: arredondamento do (zeta, w_n) da tese")))

    # --- section 3.2.2: PID ------------------------------------------------------------------
    pid = dc.design_outer_pid(0.1)
    add(PaperEntry.check(("PID K (t_a 10x the inner 10 ms, sigma = 4/t_a)",
                          "K do PID (t_a 10x os 10 ms da malha interna, sigma = 4/t_a)"), "120", pid.K, "1/s",
                         "eqs. 99-101"))
    add(PaperEntry.check(("PID a", "a do PID"), "63.095", pid.a, "rad/s", "eqs. 99-101",
                         (f"3 a^2 - 6 sigma a + 2 sigma^2 = 0 gives a = sigma (1 + 1/sqrt 3) = {pid.a:.4f}; with a = 63.095"
                          " eq. 99 is off by 1e-5: ours is right, the difference is rounding",
                          f"3 a^2 - 6 sigma a + 2 sigma^2 = 0 dá a = sigma (1 + 1/sqrt 3) = {n(pid.a, '.4f')}; com"
                          " a = 63,095 a eq. 99 erra por 1e-5: o nosso está certo, a diferença é arredondamento")))
    a2k = pid.a ** 2 * pid.K
    add(PaperEntry.check(("PID K_p = 2 a K", "K_p do PID = 2 a K"), "4,7772e8", pid.kp, "1/s^2", "section 3.2.2",
                         (f"K (s+a)^2/s = 2aK + K s + a^2 K / s, so K_p = 2aK = {pid.kp:.5g}; the printed number is"
                          f" 1000 x a^2 K = {a2k:.5g} (the integral gain K_p/T_i): a misprint",
                          f"K (s+a)^2/s = 2aK + K s + a^2 K / s, então K_p = 2aK = {n(pid.kp, '.5g')}; o número impresso"
                          f" é 1000 x a^2 K = {n(a2k, '.5g')} (o ganho integral K_p/T_i): um erro de impressão")))
    note_a = ("the printed value is computed from the rounded a = 63.095: last-digit rounding",
              "o valor impresso é calculado com o a = 63,095 arredondado: arredondamento do último dígito")
    add(PaperEntry.check(("PID T_i = 2/a", "T_i do PID = 2/a"), "3,1698e-2", pid.ti, "s", "section 3.2.2", note_a))
    add(PaperEntry.check(("PID T_d = 1/(2a)", "T_d do PID = 1/(2a)"), "7,9246e-3", pid.td, "s", "section 3.2.2", note_a))
    hz = dc.hz_prefilter(pid.ti, pid.td)  # (num, den)
    bw_hz = cutoff_frequency(hz, "lowpass") / TWO_PI
    tau_hz = 1 / (TWO_PI * bw_hz)
    note_hz = (f"H_z = 1/(T_i T_d s^2 + T_i s + 1) = a^2/(s+a)^2 is 3.0 dB down at {bw_hz:.4f} Hz"
               " (3.01 dB at a sqrt(sqrt 2 - 1)); the printed value is 0.04 % off, as from a frequency grid: ours is right",
               f"H_z = 1/(T_i T_d s^2 + T_i s + 1) = a^2/(s+a)^2 cai 3,0 dB em {n(bw_hz, '.4f')} Hz"
               " (3,01 dB em a sqrt(sqrt 2 - 1)); o valor impresso difere 0,04 %, como lido numa grade de frequências:"
               " o nosso está certo")
    add(PaperEntry.check(("H_z bandwidth", "largura de banda de H_z"), "6,4520", bw_hz, "Hz", "eq. 102", note_hz))
    add(PaperEntry.check(("first-order reference prefilter tau", "tau do pré-filtro de referência de 1ª ordem"),
                         "2,4668e-2", tau_hz, "s", "section 3.2.2",
                         (note_hz[0] + "; the printed tau is 1/(2 pi 6.4520 Hz)",
                          note_hz[1] + "; o tau impresso é 1/(2 pi 6,4520 Hz)")))
    tau_x = 1.0 / pid.bandwidth
    add(PaperEntry.check(("x filter tau = 1/w_b of the PID loop", "tau do filtro de x = 1/w_b da malha com PID"),
                         "4,6052e-3", tau_x, "s", "section 3.2.2",
                         ("the closed PID loop K(s+a)^2/(s^3 + K s^2 + 2aK s + a^2 K) is 3.0 dB down at"
                          f" {pid.bandwidth:.2f} rad/s; the printed value is 0.01 % off, as from a frequency grid: ours is right",
                          "a malha fechada com PID K(s+a)^2/(s^3 + K s^2 + 2aK s + a^2 K) cai 3,0 dB em"
                          f" {n(pid.bandwidth, '.2f')} rad/s; o valor impresso difere 0,01 %, como lido numa grade de"
                          " frequências: o nosso está certo")))
    add(_x_filter_finding(p))
    return tuple(out)


def _x_filter_finding(p: PabstParams) -> PaperEntry:
    """Section 3.2.2 adds the x filter (tau = 1/w_b) to the PID designed on 1/s^2 without designing again, and
    says it corrected the tracking (Figs. 31-32). The loop the engine runs with it (maglev/design/as_built.py)
    keeps far less phase margin; the thesis prints no margin, so the "printed" side is the design's own."""
    cfg = load_config("pabst-pid")
    d = dc.cascade_design(cfg, p)
    built = as_built(cfg, p, d)

    s = ct.tf("s")

    designed = margins(d.outer.controller() / s ** 2)["phase_margin_deg"]
    simplified = margins(d.outer.controller() / s ** 2 / (d.tau_x * s + 1))["phase_margin_deg"]
    pm = built.outer_sampled.phase_margin_deg
    n = pt_number
    dom = built.outer_pair
    return PaperEntry.make(
        ("outer phase margin with the x filter (as simulated)", "margem de fase da malha externa com o filtro de x"
         " (como simulado)"), f"{n(designed, '.1f')} (projeto, sem o filtro)", pm, False, "°",
        ("section 3.2.2, Figures 31-32", "seção 3.2.2, Figuras 31-32"),
        (f"The x filter (tau = {d.tau_x * 1e3:.1f} ms) added in section 3.2.2 without redesign lowers the outer loop's"
         f" phase margin from {designed:.1f} to {pm:.0f} deg (as simulated: sampled at 2 kHz, the filtered x also"
         f" enters eq. 36's linearization; {simplified:.0f} deg if it did not, C H_x / s^2). The dominant pair goes to"
         f" {dom.real:.1f} ± {dom.imag:.1f}j (zeta = {built.dominant_zeta:.2f}) and the engine rings there after a"
         " 0.1 mm step (tests/test_as_built.py). The thesis says the filter corrected the problem of Figures"
         f" 31-32; the loop it leaves has zeta = {built.dominant_zeta:.2f}.",
         f"O filtro de x (τ = {n(d.tau_x * 1e3, '.1f')} ms) acrescentado na seção 3.2.2 sem reprojeto reduz a margem de"
         f" fase da malha externa de {n(designed, '.1f')}° para {n(pm, '.0f')}° (como simulado: amostrado a 2 kHz, e o x"
         f" filtrado também entra na linearização da eq. 36; {n(simplified, '.0f')}° se não entrasse, C H_x / s²). O par"
         f" dominante vai a {n(dom.real, '.1f')} ± {n(dom.imag, '.1f')}j (ζ = {n(built.dominant_zeta, '.2f')}) e o"
         " motor oscila nessa frequência depois de um degrau de 0,1 mm (tests/test_as_built.py). A tese diz que o"
         f" filtro corrigiu o problema das Figuras 31-32; a malha que ele deixa tem ζ = {n(built.dominant_zeta, '.2f')}."))


# --------------------------------------------------------------------------------------------
# The printed tables and the thesis's start
# --------------------------------------------------------------------------------------------
#: Table 2, P_ei [A^2] of the current loop alone by (discretization, f0 [Hz]), as printed
TABLE_2 = {(1, 1000): "1,1936e-1", (1, 2000): "1,4926e-2", (1, 4000): "1,2249e-2",
           (2, 1000): "8,8591e-2", (2, 2000): "2,5237e-2", (2, 4000): "2,1117e-2",
           (3, 1000): "1,2580e-2", (3, 2000): "1,0466", (3, 4000): "9,8147e-1"}

#: Table 3, (P_ex [m^2], P_ei [A^2], P_fd [N^2], P_ea [V^2]) of the final design by (reference, f0 [Hz])
TABLE_3 = {("square", 1000): ("1,9618e-4", "7,3323", "3,8731e-11", "2,0900e-2"),
           ("square", 2000): ("3,4438e-5", "1,5332e1", "6,1581e-11", "2,4702e-2"),
           ("square", 4000): ("3,3308e-5", "1,4174e1", "3,6308e-11", "2,4702e-2"),
           ("triangle", 1000): ("1,9605e-6", "3,7717e-1", "5,1825e-14", "1,1954e-6"),
           ("triangle", 2000): ("1,8605e-6", "1,8750e-2", "5,1332e-14", "1,1890e-6"),
           ("triangle", 4000): ("1,8593e-6", "7,1387e-3", "5,1411e-14", "1,1873e-6"),
           ("sine", 1000): ("6,2353e-6", "3,7083e-1", "1,1416e-13", "1,1337e-6"),
           ("sine", 2000): ("5,9110e-6", "9,3722e-4", "1,1751e-13", "1,1497e-6"),
           ("sine", 4000): ("5,0905e-6", "5,6125e-4", "1,1769e-13", "1,1493e-6")}
TABLE_3_COLUMNS = (("P_ex", "e_x", "m^2"), ("P_ei", "e_i", "A^2"), ("P_fd", "f_d", "N^2"), ("P_ea", "e_a", "V^2"))
TABLE_3_DURATION = 1.0  #: [s] the runs of Figures 35-38 that Table 3 measures
START_WINDOW = 0.25  #: [s] "the start" in the notes: from D/2, ours tracks within 0.3 mm (sine, triangle) from ~0.15 s on


def thesis_start(cfg, position: bool = True) -> dict:
    """Overrides that start a run as Pabst (2018) starts his: "Todas as simulações serão realizadas
    com condições iniciais nulas, com exceção da posição da esfera" (section 3).

    Every filter and controller state is zero (``initial.filters = "zero"``: the prefiltered
    reference rises from 0, the x filter from 0). The position the sentence excepts is not given;
    we take the sphere at rest on the coil face, ``x(0) = D/2``: it is the only position the
    thesis's Figure 23 fits ("durante os primeiros instantes ... u é saturado, já que não é possível
    acelerar a esfera para longe do eletroímã": the sphere starts above the reference and falls onto
    it), and a start at the reference's 20 mm with the filters at zero pulls the sphere onto the coil
    (measured: 1 contact at 2-4 kHz, P_ex 2-6x and P_ea 10-11x the printed triangle and sine cells).
    ``position = False`` leaves ``initial.x`` alone (the current loop alone, whose x is driven).
    """
    ov = {"initial.filters": "zero"}
    if position:
        ov["initial.x"] = cfg.plant.D / 2
    return ov


def table_3_config(cfg, kind: str, f0: float):
    """``cfg`` with Table 3's reference ``kind`` and sampling rate ``f0`` [Hz], started as the thesis starts."""
    return with_overrides(cfg, {"reference.kind": kind, "sampling.f0": float(f0), **thesis_start(cfg)})


def _plant_config(p: PabstParams):
    return load_config("pabst-pid", overrides={
        "plant.R": p.R, "plant.L1": p.L1, "plant.k": p.k, "plant.mass": p.m, "plant.D": p.D, "plant.g": p.g,
        "plant.rho": p.rho, "plant.eta": p.eta, "plant.buoyancy": p.buoyancy, "plant.x_max": p.x_max})


#: the reference profiles of Table 3 in pt-BR
KIND_PT = {"square": "quadrada", "triangle": "triangular", "sine": "senoidal"}


def table_3_note(kind: str, f0: float, column: str, res) -> tuple[str, str]:
    """One line (English, pt-BR) on why our cell of Table 3 differs from the printed one, from what our run ``res`` shows."""
    sig = {c: s for c, s, _ in TABLE_3_COLUMNS}[column]
    t, y2 = res.signals["t"], res.signals[sig] ** 2
    share = float(np.sum(y2[t < START_WINDOW]) / np.sum(y2)) if np.sum(y2) > 0 else 0.0
    w = pt_number(START_WINDOW, "g")
    start = (f"{share:.0%} of ours accrues in the first {START_WINDOW:g} s",
             f"{share:.0%} do nosso valor se acumula nos primeiros {w} s".replace("%", " %"))
    n = res.metrics["contacts"]
    if kind == "square":
        tail = ((": its 1-kHz current loop limit-cycles against v_max", ": a sua malha de corrente de 1 kHz entra em ciclo"
                 " limite contra v_max") if f0 < 1500 else (" and regains the reference each time",
                                                             " e volta à referência a cada vez"))
        return (f"the thesis's sphere loses equilibrium at the square's switches (section 3.2.2); ours touches the coil"
                f" {n} time(s) in 1 s{tail[0]} ({start[0]})",
                f"a esfera da tese perde o equilíbrio nas trocas da onda quadrada (seção 3.2.2); a nossa toca a bobina"
                f" {n} vez(es) em 1 s{tail[1]} ({start[1]})")
    if column == "P_ei" and f0 < 1500:
        return (f"at 1 kHz our sampled current loop is unstable and limit-cycles against v_max all run long ({start[0]})",
                f"a 1 kHz a nossa malha de corrente amostrada é instável e fica em ciclo limite contra v_max durante"
                f" toda a simulação ({start[1]})")
    if share > 0.5:
        return (f"{start[0]}, as the sphere falls from D/2 onto the reference rising from 0: the cell weighs the start,"
                " which the thesis gives only as 'zero but the position'",
                f"{start[1]}, enquanto a esfera cai de D/2 sobre a referência que sobe de 0: a célula pesa o início,"
                " que a tese só descreve como 'nulas, com exceção da posição'")
    return (f"{start[0]}; the rest is the tracking after the start, which the thesis does not break down",
            f"{start[1]}; o resto é o seguimento depois do início, que a tese não detalha")


#: the start under which our square comes within a factor of 5 of Table 3's P_ea at 2 and 4 kHz (the hypotheses
#: tried are in CHANGELOG.md; this one is recomputed by _table_3_square_finding): the square unfiltered, the
#: sphere at r(0), every filter at rest there
SQUARE_START = {"reference.prefilter": "none", "initial.x": "reference", "initial.filters": "steady"}


@lru_cache(maxsize=8)
def _table_3_square_finding(p: PabstParams) -> PaperEntry:
    """Ours under the thesis's start (the square prefiltered) is 3e-4 to 5e-4 of Table 3's square P_ea; which run
    gives it? Only an unfiltered square with the sphere levitating at the first switch: at the switch that takes
    the reference away from the coil (x_ref 15 -> 25 mm) the linearization clips u at 0 (i_ref = 0: a magnet
    cannot push), the velocity-form outer PID keeps that sample, the next one asks for ~19 A and the sphere is
    thrown onto the coil at ~7 m/s with e_a ~ -21 V, "comparável à tensão de controle" (section 3.2.2). The
    numbers in the note come from the run (:func:`square_throw`). The same start takes the triangle's and the
    sine's P_ex far below the printed: no one start gives the table."""
    base = _plant_config(p)
    got = {}
    for f0 in (1000, 2000, 4000):
        res = simulate(with_overrides(table_3_config(base, "square", f0), SQUARE_START), TABLE_3_DURATION)
        got[f0] = res.metrics["P_ea"] / _printed(TABLE_3[("square", f0)][3])
        if f0 == 2000:
            th = square_throw(res.signals)
    other = {kind: simulate(with_overrides(table_3_config(base, kind, 2000), SQUARE_START), TABLE_3_DURATION)
             .metrics["P_ex"] / _printed(TABLE_3[(kind, 2000)][0]) for kind in ("triangle", "sine")}
    within = [f0 for f0, r in got.items() if 0.2 <= r <= 5.0]
    n = pt_number
    rs_en = ", ".join(f"{r:.2g}x at {f0 / 1000:g} kHz" for f0, r in got.items())
    rs_pt = ", ".join(f"{n(r, '.2g')}x a {n(f0 / 1000, 'g')} kHz" for f0, r in got.items())
    oe = " and ".join(f"{v:.2g}x ({k})" for k, v in other.items())
    op = " e ".join(f"{n(v, '.2g')}x ({KIND_PT[k]})" for k, v in other.items())
    return PaperEntry.make(
        ("Table 3's square P_ea: the start that reproduces it", "P_ea da quadrada na Tabela 3: o início que o reproduz"),
        TABLE_3[("square", 2000)][3], got[2000] * _printed(TABLE_3[("square", 2000)][3]), False, "V^2",
        ("Table 3, section 3.2.2", "Tabela 3, seção 3.2.2"),
        (f"Under the thesis's start our square's P_ea is far below the printed (the cells above). An unfiltered"
         f" square with the sphere at r(0) and the filters at rest gives {rs_en} of the printed P_ea. At 2 kHz, at"
         f" the switch that takes the reference away from the coil (t = {th['t']:.3f} s) u is clipped at 0 (i_ref ="
         f" 0), the velocity-form outer PID keeps that sample, the next one asks for i_ref = {th['i_ref']:.1f} A and"
         f" the sphere is thrown onto the coil at {th['speed']:.1f} m/s {th['after'] * 1e3:.1f} ms later, with e_a"
         f" peaking at {th['e_a']:.1f} V, as section 3.2.2 describes. The same start takes P_ex to"
         f" {oe} of the printed at 2 kHz: no single start reproduces Table 3, and the thesis gives only 'zero"
         " initial conditions but the position'.",
         f"Com o início da tese o P_ea da nossa quadrada fica muito abaixo do impresso (as células acima). Uma quadrada sem"
         f" pré-filtro, com a esfera em r(0) e os filtros em repouso, dá {rs_pt} do P_ea impresso. A 2 kHz, na troca"
         f" que afasta a referência da bobina (t = {n(th['t'], '.3f')} s), u é cortado em 0 (i_ref = 0), o PID externo"
         f" na forma de velocidade guarda essa amostra, a seguinte pede i_ref = {n(th['i_ref'], '.1f')} A e a esfera"
         f" é lançada contra a bobina a {n(th['speed'], '.1f')} m/s, {n(th['after'] * 1e3, '.1f')} ms depois, com"
         f" e_a chegando a {n(th['e_a'], '.1f')} V, como a seção 3.2.2 descreve. O mesmo início leva o P_ex a"
         f" {op} do impresso a 2 kHz: nenhum início único reproduz a Tabela 3, e a tese só diz"
         " 'condições iniciais nulas, com exceção da posição'."),
        ratio=got[2000]) if within else PaperEntry.make(
        ("Table 3's square P_ea: the start that reproduces it", "P_ea da quadrada na Tabela 3: o início que o reproduz"),
        TABLE_3[("square", 2000)][3], got[2000] * _printed(TABLE_3[("square", 2000)][3]), False, "V^2",
        ("Table 3, section 3.2.2", "Tabela 3, seção 3.2.2"),
        (f"No start found reproduces the square's P_ea: {rs_en}.", f"Nenhum início encontrado reproduz o P_ea da quadrada:"
         f" {rs_pt}."), ratio=got[2000])


def square_throw(signals: dict) -> dict:
    """What a square run does at its first switch away from the coil (x_ref grows: x is measured downward
    from the coil face): ``t`` of the switch, ``clipped`` (u = 0 and i_ref = 0 at it), ``i_ref`` the next
    sample asks [A], ``after`` the time to the next contact [s], ``speed`` toward the coil just before it
    [m/s], ``e_a`` the extreme of e_a between the switch and the contact [V]."""
    t, r, u, i_ref = (np.asarray(signals[k]) for k in ("t", "x_ref", "u", "i_ref"))
    k = int(np.flatnonzero(np.diff(r) > 0)[0]) + 1
    nxt = k + int(np.flatnonzero(i_ref[k:] != i_ref[k])[0])  # the next controller sample
    c = k + int(np.flatnonzero(np.asarray(signals["contact"])[k:] > 0)[0])
    x = np.asarray(signals["x"])
    ea = np.asarray(signals["e_a"])[k:c + 1]
    return {"t": float(t[k]), "clipped": bool(u[k] == 0 and abs(i_ref[k]) < 1e-9), "i_ref": float(i_ref[nxt]),
            "after": float(t[c] - t[k]), "speed": float(-(x[c - 1] - x[c - 2]) / (t[c - 1] - t[c - 2])),
            "e_a": float(ea[np.argmax(np.abs(ea))])}


def _printed(text: str) -> float:
    return float(text.replace(",", "."))


@lru_cache(maxsize=8)
def _table_3_check(p: PabstParams) -> tuple[PaperEntry, ...]:
    base = _plant_config(p)
    out = []
    for (kind, f0), printed in TABLE_3.items():
        res = simulate(table_3_config(base, kind, f0), TABLE_3_DURATION)
        for (column, _, unit), paper in zip(TABLE_3_COLUMNS, printed):
            ours = res.metrics[column]
            out.append(PaperEntry.check((f"Table 3 {column}, {kind}, f0 = {f0 / 1000:g} kHz",
                                         f"Tabela 3 {column}, {KIND_PT[kind]}, f0 = {f0 / 1000:g} kHz"), paper, ours, unit,
                                        ("Table 3 (start: filters 0, x(0) = D/2)",
                                         "Tabela 3 (início: filtros em 0, x(0) = D/2)"),
                                        table_3_note(kind, f0, column, res), ratio=True))
    return tuple(out)
