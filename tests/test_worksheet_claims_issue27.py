"""The worksheets' own defects listed in issue 27 (the table of 26 rows), each corrected claim recomputed.

As in tests/test_worksheet_claims.py, each test finds the corrected sentence in the worksheet (a reworded
claim fails here too) and recomputes it with the design or the simulation; a quote of a source is looked
up in the seed text when the seed is on this machine.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest

import maglev
from maglev.config import with_overrides
from maglev.labs.compute import COMPUTATIONS, cached_design, cached_simulate
from maglev.labs.core import load_worksheet
from maglev.plant import PabstParams

from tests.test_worksheet_claims_coverage import LABS, header, question, text

ROOT = Path(__file__).resolve().parent.parent
#: the sources beside the checkout (../shared/seeds, as the project's guide places them), else this machine's
SEEDS = next((p for p in (ROOT.parent / "shared" / "seeds", Path("/work/shared/seeds")) if p.is_dir()),
             ROOT.parent / "shared" / "seeds")
P1, P2, P2B, P3, P4, P5 = ("pabst-1-malha-aberta", "pabst-2-modelagem", "pabst-2b-sua-esfera", "pabst-3-linearizacao",
                           "pabst-4-controle-discreto", "pabst-5-malha-interna")
P4A = "pabst-4a-amostragem-plano-z"  #: pabst-4's sampling, aliasing and z-plane steps (pabst-4 split in two)
P6, P6B, P7, EL, SP = ("pabst-6-malha-externa", "pabst-6b-faixa-e-perfis", "pabst-7-conclusoes", "elias-2016-fuzzy",
                       "specht-2025-estados")


def explain(name: str, step: str, qid: str, lang: str | None = None) -> str:
    e = question(name, step, qid)["explain"]
    return e[lang] if lang else e["pt"] + "\n" + e["en"]


def flat(s: str) -> str:
    return re.sub(r"\s+", " ", s)


def body(name: str) -> str:
    """The worksheet's Markdown texts with line breaks folded (a sentence may wrap)."""
    return flat(text(name).split("+++", 2)[2])


def seed(prefix: str) -> str:
    files = sorted(SEEDS.glob(f"{prefix}_*.txt"))
    if not files:
        pytest.skip("the source's seed text is not on this machine")
    return flat(files[0].read_text(encoding="utf-8"))


def cfg(preset: str, **ov):
    return maglev.load_config(preset, overrides={k.replace("__", "."): v for k, v in ov.items()})


def window(r, a, b=None):
    t = r.signals["t"]
    return (t >= a) & (t <= (t[-1] if b is None else b))


def contact_starts(r, p):
    t, x = r.signals["t"], r.signals["x"]
    on = (x <= p.x_min + 1e-6).astype(int)
    return t[1:][np.diff(on) == 1]


# ---------------------------------------------------------------- the sign convention of x
def test_x_is_measured_downward_and_eq24_keeps_its_sign():
    b = body(P1)
    assert "medida para baixo: $x$ cresce quando a esfera desce" in b and "measured downward: $x$ grows" in b
    assert "$f_{mag} = -k\\,(i/x)^2$ (eq. 24)" in b
    assert "$\\partial f_{mag}/\\partial x = 2k\\,i^2/x^3 > 0$" in b
    h = header(P1)
    assert "0,1 mm mais perto da bobina que o equilíbrio: acima dele" in " ".join(h["steps"][1]["do"]["pt"])
    assert "-k\\left(\\frac{i}{x}\\right)^2 \\tag{24}" in seed("000")  # the thesis keeps the minus sign
    c = cfg("pabst-open-loop")
    p = PabstParams.from_config(c.plant)

    def accel(x, i):  # d c / d t of eq. 58 (drag off at c = 0)
        from maglev.plant import derivatives, drag_table
        tab = drag_table()
        return derivatives(x, 0.0, i, 0.0, 0.0, p.R, p.L1, p.k, 1 / p.m, p.g, p.f_e, 0.0, 0.0, 0, tab, 0)[1]

    assert accel(0.02, 0.0) == pytest.approx(p.g - p.f_e / p.m)  # no current: it falls, x grows: x points down
    ie, h_ = p.i_e(0.02), 1e-6
    dfdx = p.m * (accel(0.02 + h_, ie) - accel(0.02 - h_, ie)) / (2 * h_)  # d f_mag / dx: m dc/dt = mg + f_mag - f_e
    assert dfdx == pytest.approx(2 * p.k * ie ** 2 / 0.02 ** 3, rel=1e-4) and dfdx > 0
    r = maglev.simulate(cfg("pabst-open-loop", initial__x=0.0199, inner__open_loop_x_e=0.02), duration=0.5)
    assert r.signals["x"][-1] == pytest.approx(p.x_min, abs=1e-6) and p.x_min == pytest.approx(p.D / 2)  # up = smaller x


# ---------------------------------------------------------------- fmag asks before eq. 60's form is shown
def test_the_force_question_comes_before_eq60s_form():
    s = text(P2)
    before = s.split('id = "fmag"')[0].split("+++", 1)[1] + s.split('id = "fmag"')[1].split("answer")[0]
    forca = s.split("::: forca pt")[1].split("::: arrasto pt")[0]
    for t in (before, forca):
        assert "= mg - f_e" not in t
    e = explain(P2, "forca", "fmag")
    assert "$k(i_e/x_e)^2 = mg - f_e$ (eq. 60)" in e and "6 mil vezes" in e
    c = cfg("pabst-pid")
    f = COMPUTATIONS["magnetic_force"](c, i=COMPUTATIONS["equilibrium_current"](c, x_e=0.02), x=0.02)
    assert f == pytest.approx(COMPUTATIONS["weight"](c) - COMPUTATIONS["buoyancy_force"](c), rel=1e-9)
    assert round(COMPUTATIONS["weight"](c) / COMPUTATIONS["buoyancy_force"](c), -3) == 6000


# ---------------------------------------------------------------- buoyancy some 6 thousand times below the weight
def test_the_buoyancy_is_6_thousand_times_below_the_weight_over_the_draws():
    q = question(P2B, "equilibrio", "ie")
    assert "cerca de 6 mil vezes menor" in q["hints"]["pt"][0] and "de 5 a 7 mil" in q["hints"]["pt"][0]
    assert "about 6 thousand times" in q["hints"]["en"][0]
    lo, hi = header(P2B)["vary"]["plant.mass"]["scale"]
    c = cfg("pabst-pid")
    ratio = COMPUTATIONS["weight"](c) / COMPUTATIONS["buoyancy_force"](c)
    assert round(ratio, -3) == 6000
    assert 5000 <= lo * ratio < hi * ratio <= 7000  # the draws scale the mass, not the sphere's volume


# ---------------------------------------------------------------- the PD's error is eq. 36's choice
def test_the_pd_error_is_the_uncancelled_gravity_and_the_thesis_writes_rho_ge_r():
    b = body(P3)
    assert "A tese escreve que $\\rho \\ge r$ é necessária" in b and "$\\rho > r$" in b
    assert "$i_{ref} = x\\sqrt{m(g - f_e/m - u_c)/k}$" in b and "O erro de regime vem de uma escolha de projeto" in b
    assert "A condição $\\rho \\ge r$ é necessária à solução do problema de desacoplamento da perturbação" in seed("000")
    over = {"outer.kind": "pd", "outer.settling_time": 0.05, "outer.overshoot": 0.03, "outer.x_filter": False,
            "reference.kind": "step", "reference.step_time": 0.1}
    c = maglev.load_config("pabst-pid", overrides=over)
    p = PabstParams.from_config(c.plant)
    kp = maglev.design_report(c).gains["outer"]["kp"]
    e_pred = -(p.g - p.f_e / p.m) / kp  # K_p e_x balances exactly the known g - f_e/m that eq. 36 leaves in
    assert COMPUTATIONS["pd_steady_error"](c) == pytest.approx(e_pred, rel=1e-6)
    r = maglev.simulate(c, duration=0.5)
    assert np.mean(r.signals["e_x"][window(r, 0.4, 0.5)]) == pytest.approx(e_pred, rel=0.05)
    # the alternative law cancels g and f_e: the same acceleration u_c then needs u = u_c - (g - f_e/m) <= 0
    u_c = -0.3
    i_alt = 0.02 * math.sqrt(p.m * (p.g - p.f_e / p.m - u_c) / p.k)
    assert p.g - p.magnetic_force(i_alt, 0.02) / p.m - p.f_e / p.m == pytest.approx(u_c)


# ---------------------------------------------------------------- unstable, not slow
def test_the_current_loop_at_1_khz_is_unstable_not_slow():
    e = explain(P3, "amostragem", "filtro-por-que")  # the why is graded now: a choice after com-filtro
    assert "instável a 1 kHz na forma amostrada" in e and "não é lentidão, é instabilidade" in e
    assert "lenta demais" not in e and "too slow" not in e and "unstable at 1 kHz in its sampled form" in e
    assert "baixo desempenho do sistema de controle auxiliar" in seed("000")
    z1 = maglev.design_report(cfg("pabst-pid", sampling__f0=1000.0)).figures
    assert z1["inner_max_abs_z"] > 1.0 and not z1["inner_discrete_stable"]
    r = maglev.simulate("pabst-pid", duration=1.0, overrides={
        "reference.kind": "constant", "reference.mean": 0.02, "initial.x": 0.02, "sampling.f0": 1000.0,
        "outer.x_filter": True})
    m = window(r, 0.3)
    assert np.mean(np.abs(r.signals["v"][m]) >= 0.999 * 50.0) > 0.3  # the ±50 V bound the oscillation


# ---------------------------------------------------------------- the cascade without separate time scales
def test_with_20_ms_the_sampled_cascade_is_unstable_and_with_25_ms_stable():
    from maglev.design.as_built import as_built
    from maglev.design.cascade import cascade_design

    e = explain(P3, "separacao", "cascata-20ms")
    assert "a cascata amostrada fica instável" in e and "Com 25 ms a cascata ainda é estável" in e
    assert "rápidas demais" not in e and "the sampled cascade becomes unstable" in e

    def built(ts):
        c = cfg("pabst-pid", outer__settling_time=ts, outer__x_filter=True)
        p = PabstParams.from_config(c.plant)
        return as_built(c, p, cascade_design(c, p))

    bad, ok = built(0.02), built(0.025)
    assert not bad.stable and abs(bad.poles_z[0]) > 1.0
    assert ok.stable and abs(ok.poles_z[0]) < 1.0
    assert maglev.design_report(cfg("pabst-pid", outer__settling_time=0.02)).figures["inner_discrete_stable"]  # the inner loop alone is fine


# ---------------------------------------------------------------- a rate, not a current
def test_under_saturation_the_current_rises_at_about_800_a_per_s():
    e = explain(P4, "windup", "pico-com")
    assert "à taxa de $(v_{max} - Ri)/L$, cerca de 800 A/s" in e and "about 800 A/s" in e
    ws = load_worksheet(LABS / f"{P4}.md")
    c = ws.config("windup", {}, {})
    r = cached_simulate(c, 0.6)
    s, t = r.signals, r.signals["t"]
    m = window(r, 0.1, 0.4) & (s["v"] >= 0.999 * c.limits.v_max)
    assert m.sum() > 20
    p = PabstParams.from_config(c.plant)
    rate = (c.limits.v_max - p.R * s["i"][m]) / np.array([p.L(x) for x in s["x"][m]])
    assert np.median(rate) == pytest.approx(800.0, rel=0.05)
    assert np.median(np.gradient(s["i"], t)[m]) == pytest.approx(np.median(rate), rel=0.05)  # e_a is small here


# ---------------------------------------------------------------- H_f is inside the continuous design
def test_the_continuous_design_with_hf_is_stable_sampling_moves_the_poles_out():
    e = explain(P4A, "plano-z", "z-1k")
    assert "eq. 78 usa $G = G_{vi}H_f$" in e and "a emulação do PID pelas eqs. 43-45" in e
    assert "o retentor e o filtro" not in e
    rep = maglev.design_report(cfg("pabst-inner", sampling__f0=1000.0))
    s = np.asarray(rep.poles["inner_analog"])
    assert len(s) == 3 and np.all(s.real < 0)  # Q(s) of eq. 78 is cubic: the plant G_vi H_f and the PID
    assert rep.figures["inner_max_abs_z"] > 1.0


# ---------------------------------------------------------------- the loop's bandwidth is not the signal's band
def test_2fb_is_the_nyquist_rate_and_the_current_is_not_band_limited():
    q = question(P4A, "shannon", "taxa-min")
    assert "Se a corrente tivesse banda limitada" in q["prompt"]["pt"]
    e = q["explain"]["pt"]
    assert "a taxa de Nyquist $2f_b$" in e and "a frequência de Nyquist é outra coisa, $f_0/2$" in e
    assert "componentes em todas as faixas" in e
    assert "A perturbação possui componentes em todas as faixas de frequência" in seed("000")
    c = cfg("pabst-inner", sampling__f0=2000.0)
    assert COMPUTATIONS["shannon_rate"](c) == pytest.approx(200.0)
    assert COMPUTATIONS["nyquist_frequency"](c) == pytest.approx(1000.0)
    assert COMPUTATIONS["band_power_fraction"](c, signal="i", f=100.0) > 0.01  # i has power above the loop's 100 Hz


# ---------------------------------------------------------------- the hint at 1 kHz and the thesis's trade
def test_q2_halves_the_gain_per_sample_grows_and_the_panel_shows_the_designed_pid():
    q = question(P5, "projete-1k", "lei-1k")
    h = q["hints"]["pt"][0]
    assert "cai à metade (de cerca de 425 para 212 V/A)" in h and "cerca de 5,1 a 2 kHz e 7,1 a 1 kHz" in h
    assert "O painel de projeto mostra os polos do PID do projeto, não os da sua lei" in h
    assert "pesa o dobro" not in h and "halves" in q["hints"]["en"][0]
    got = {}
    for f0 in (1000.0, 2000.0):
        c = cfg("pabst-inner", sampling__f0=f0)
        g = maglev.design_report(c).gains["inner"]
        p = PabstParams.from_config(c.plant)
        got[f0] = (g["q"][2], g["q"][0] / f0 / p.L(p.x_min))
        assert g["q"][2] == pytest.approx(g["kp"] * g["td"] * f0)
    assert got[1000.0][0] / got[2000.0][0] == pytest.approx(0.5)
    assert round(got[2000.0][0]) == 425 and round(got[1000.0][0]) == 212
    assert round(got[2000.0][1], 1) == 5.1 and round(got[1000.0][1], 1) == 7.1
    # the panel: the student's law (the solution, stable at 1 kHz) does not change the panel's |z|
    ws = load_worksheet(LABS / f"{P5}.md")
    law_cfg = ws.config("projete-1k", {"law.source": q["solution"], "law.output": "v"}, {})
    assert maglev.design_report(law_cfg).figures["inner_max_abs_z"] > 1.0
    r = maglev.simulate(law_cfg, duration=0.1)
    assert np.mean(np.abs(r.signals["v"]) >= 0.999 * 50.0) < 0.05  # the hint's check: v leaves the limits


def test_the_thesis_keeps_its_gains_and_raises_f0():
    e = explain(P5, "projete-1k", "lei-1k")
    assert "A tese faz a troca oposta: mantém os ganhos do projeto e sobe $f_0$ para 2 kHz" in e
    assert "opposite trade" in e
    g1 = maglev.design_report(cfg("pabst-inner", sampling__f0=1000.0)).gains["inner"]
    g2 = maglev.design_report(cfg("pabst-inner", sampling__f0=2000.0)).gains["inner"]
    for k in ("kp", "ti", "td"):
        assert g1[k] == pytest.approx(g2[k])  # the continuous design does not depend on f0
    assert not maglev.design_report(cfg("pabst-inner", sampling__f0=1000.0)).figures["inner_discrete_stable"]
    assert maglev.design_report(cfg("pabst-inner", sampling__f0=2000.0)).figures["inner_discrete_stable"]


# ---------------------------------------------------------------- the EMF's figures depend on the lab's drive
def test_the_emf_figures_depend_on_the_drive_and_the_coil_filters_the_current():
    pea, sh = explain(P5, "perturbacao", "pea-compara", "pt"), explain(P5, "perturbacao", "ea-shannon", "pt")
    assert "0{,}74" in pea and "cerca de 0,20 V" in pea and "cerca de 3,7 V" in pea and "A tese não dá a banda" in pea
    assert "cerca de metade" in sh and "cerca de 28 %" in sh and "93 %" in sh and "0,26 %" in sh
    assert "sendo as componentes de maior amplitude abaixo de 300 Hz" in sh
    assert "sendo as componentes de maior amplitude abaixo de 300 Hz" in seed("000")
    assert "depende do sinal de posição" in explain(P6B, "perfis", "ea-shannon", "pt")
    base = cfg("pabst-inner", sampling__f0=2000.0, inner__discretization=2)
    assert base.drive.rate == pytest.approx(2000.0)  # "a cada 0,5 ms"
    frac, rms = {}, {}
    for rate in (500.0, 2000.0, 10000.0):
        c = with_overrides(base, {"drive.rate": rate})
        frac[rate] = COMPUTATIONS["band_power_fraction"](c, signal="e_a", f=1000.0)
        rms[rate] = math.sqrt(cached_simulate(c).metrics["P_ea"])
    assert frac[500.0] == pytest.approx(0.28, abs=0.02) and 0.4 < frac[2000.0] < 0.6
    assert frac[10000.0] == pytest.approx(0.93, abs=0.02)
    assert round(rms[500.0], 2) == 0.20 and round(rms[2000.0], 2) == 0.74 and round(rms[10000.0], 1) == 3.7
    f_i = COMPUTATIONS["band_power_fraction"](base, signal="i", f=1000.0)
    assert round(100 * f_i, 2) == 0.26


# ---------------------------------------------------------------- Table 2 and the printed equations
def test_what_the_table_2_runs_reproduce_of_the_thesis():
    from maglev.labs.compute.reproductions import REPRODUCTIONS

    b = body(P5)
    assert "o laboratório dá cerca de 2,5 A² com o $\\gamma$ correto e 27 A² com o $\\gamma$ impresso" in b
    assert "explica dois achados" not in b and "explains two findings" not in b
    d3 = explain(P5, "discretizacoes", "d3-2k-certo", "pt")  # moved before Table 2 shows its stability
    assert "o erro de impressão não é a causa" not in d3
    assert "a tese imprime 1,0466 A², o laboratório dá cerca de 1,06 A² com o $\\\\gamma$ impresso (1 % acima) e 0,18 A²".replace("\\\\", "\\") in d3
    e53 = explain(P5, "impressas", "eq53-4k", "pt")
    assert "cerca de 0,71 A² com o $\\gamma$ impresso" in e53 and "(cerca de 0,027 A²)" in e53
    ws = load_worksheet(LABS / f"{P5}.md")
    rows = {(r[0], r[1]): r for r in REPRODUCTIONS["pabst-table-2"](ws.config("discretizacoes", {}, {}))["rows"]}
    printed = {k: float(str(r[2]).replace(",", ".")) for k, r in rows.items()}
    one, two, four = rows[(3, 1.0)], rows[(3, 2.0)], rows[(3, 4.0)]
    assert printed[(3, 1.0)] == min(printed[(d, 1.0)] for d in (1, 2, 3))  # the thesis: D3 best at 1 kHz
    assert one[3] == max(rows[(d, 1.0)][3] for d in (1, 2, 3))  # the lab: the worst
    assert round(one[3], 1) == 2.5 and round(one[4]) == 27
    assert round(two[4], 2) == 1.06 and abs(two[4] / printed[(3, 2.0)] - 1) < 0.015 and round(two[3], 2) == 0.18
    assert round(four[4], 2) == 0.71 and round(four[3], 3) == 0.027 and four[5] and not two[5]


def test_the_thesiss_sampling_zero_hypothesis_and_what_the_model_shows():
    import control as ct
    from maglev.design.cascade import cascade_design

    e = explain(P5, "discretizacoes", "d3-por-que", "pt")
    assert "Isermann, 1997" in e and "$z \\approx -0{,}81$, $-0{,}90$ e $-0{,}95$" in e
    assert "resultam em plantas de transferência discretas com zeros instáveis" in seed("000")
    c = cfg("pabst-inner")
    p = PabstParams.from_config(c.plant)
    d = cascade_design(c, p).inner
    G = ct.tf([1], [d.L_e, p.R]) * ct.tf([1], [d.tau_f, 1])
    zs = {}
    for f0 in (1000.0, 2000.0, 4000.0):
        z = ct.c2d(G, 1 / f0, "zoh").zeros()
        assert len(z) == 1 and abs(z[0]) < 1
        zs[f0] = round(float(z[0].real), 2)
    assert zs == {1000.0: -0.81, 2000.0: -0.90, 4000.0: -0.95}


def test_eq41_as_printed_leaves_2_ma_a_hypothesis():
    e = explain(P5, "impressas", "erro-eq41", "pt")
    assert "cerca de 2,0 mA em 1 A (0,2 %)" in e and "É uma hipótese" in e
    assert "Não foi possível relacionar o desempenho inferior do algoritmo 1" in seed("000")
    r = maglev.simulate(cfg("pabst-inner", sampling__f0=2000.0, inner__discretization=1, inner__literal_eq41=True))
    err = float(np.mean(r.signals["e_i"][window(r, 0.06, 0.1)]))
    assert round(err * 1e3, 1) == 2.0
    r = maglev.simulate(cfg("pabst-inner", sampling__f0=2000.0, inner__discretization=1))
    assert abs(np.mean(r.signals["e_i"][window(r, 0.06, 0.1)])) < 0.2 * err  # with the running sum: about none


# ---------------------------------------------------------------- Figure 21 quoted, Bode's integral
def test_the_thesis_quote_and_bodes_integral():
    e = explain(P5, "perturbacao", "banda-atenuada")
    assert '"Não há uma banda em que a perturbação seja atenuada"' in e
    assert "cerca de −21 dB abaixo de 100 Hz são pagos com cerca de +6,9 dB de 100 a 500 Hz" in e
    assert "não mostra essa faixa" not in e
    assert "Não há uma banda em que a perturbação seja atenuada" in seed("000")
    c = cfg("pabst-inner", sampling__f0=2000.0, inner__discretization=2)

    def g(lo, hi):
        return COMPUTATIONS["disturbance_gain_db"](c, f_lo=lo, f_hi=hi, duration=0.5)

    assert round(g(1.0, 100.0)) == -21 and round(g(100.0, 500.0), 1) == pytest.approx(6.9, abs=0.15)


# ---------------------------------------------------------------- the plant's integrators do not reject gravity
def test_a_controller_integrator_rejects_gravity_the_plants_do_not():
    b = explain(P6, "pd", "por-que-pd", "pt")  # the reason, after the student chose it
    assert "Os dois integradores da planta $1/s^2$ ficam depois da perturbação" in b
    assert "Quem o remove é um integrador no controlador" in b and "Dois polos na origem" not in body(P6)
    assert question(P6, "pd", "por-que-pd")["answer"] == "depois"  # the old wrong claim is now a distractor, "tipo"
    over = {"outer.settling_time": 0.05, "outer.overshoot": 0.03, "outer.x_filter": False,
            "reference.kind": "step", "reference.step_time": 0.1}
    err = {}
    for kind in ("pd", "pid"):
        r = maglev.simulate(cfg("pabst-pid", **{k.replace(".", "__"): v for k, v in {**over, "outer.kind": kind}.items()}),
                            duration=1.0)
        err[kind] = abs(float(np.mean(r.signals["e_x"][window(r, 0.8, 1.0)])))
    assert err["pd"] > 0.5e-3 and err["pid"] < 0.02 * err["pd"]


# ---------------------------------------------------------------- Figure 33 and the upper limit
def _fig33_runs():
    ws = load_worksheet(LABS / f"{P6B}.md")
    c = ws.config("faixa", {}, {})
    out = {}
    for ref in (0.02, 0.03, 0.04, 0.05, 0.06):
        cc = with_overrides(c, {"sampling.f0": 1000.0, "reference.kind": "constant", "reference.mean": ref,
                                "initial.x": ref})
        out[ref] = cached_simulate(cc, 1.0)
    return c, out


def test_the_oscillation_is_not_monotonic_in_distance_and_no_offset_below_the_reference():
    e = explain(P6B, "tensao", "por-que-vmax", "pt")
    assert "não varia de forma monótona com a distância" in e
    assert "cerca de 0,035, 0,19, 0,14, 0,11 e 0,065 mm pico a pico em 20, 30, 40, 50 e 60 mm" in e
    assert "diminui com a distância" not in e
    _, runs = _fig33_runs()
    p2p = {ref: float(np.ptp(r.signals["x"][window(r, 0.5)])) * 1e3 for ref, r in runs.items()}
    assert [round(p2p[k], 3 if k in (0.02, 0.06) else 2) for k in sorted(p2p)] == [0.035, 0.19, 0.14, 0.11, 0.065]
    v = [p2p[k] for k in sorted(p2p)]
    assert not (all(a <= b for a, b in zip(v, v[1:])) or all(a >= b for a, b in zip(v, v[1:])))
    for ref, r in runs.items():
        assert abs(np.mean(r.signals["x"][window(r, 0.5)]) - ref) < 0.01e-3  # no offset below the reference
        assert r.metrics["contacts"] == 0  # and no loss of stability


def test_the_lab_shows_no_upper_limit_and_1_2_m_is_outside_the_force_model():
    e = explain(P6B, "faixa", "xe-max", "pt")
    assert "Cerca de 1,2 m" in e and "a esfera se mantém até 60 mm" in e
    assert "apenas ao longo de alguns milimetros na vizinhança do atuador" in e
    assert "apenas ao longo de alguns milimetros na vizinhança do atuador" in seed("000")
    assert "O limite superior para a faixa de operação é causado pela saturação da tensão" in seed("000")
    c, runs = _fig33_runs()
    assert round(COMPUTATIONS["equilibrium_range"](c, v=50.0), 1) == 1.2
    r60 = runs[0.06]
    assert r60.metrics["contacts"] == 0 and np.max(np.abs(r60.signals["v"])) <= 50.0 + 1e-9
    assert abs(np.mean(r60.signals["x"][window(r60, 0.5)]) - 0.06) < 0.1e-3


# ---------------------------------------------------------------- the square wave
def _square(**extra):
    ws = load_worksheet(LABS / f"{P6B}.md")
    return ws.config("perfis", {"reference.kind": "square", **extra}, {})


def test_only_the_velocity_jumps_and_contacts_follow_upward_switches():
    e = explain(P6B, "perfis", "perde", "pt")
    assert "só a velocidade salta, cerca de 0,4 m/s" in e and "comutações para cima" not in e  # pabst-6b degraus asks it
    assert "um contato na partida" in e and "tende ao infinito e $u$ satura" not in e
    assert "(perder o equilíbrio)" not in question(P6B, "perfis", "perde")["prompt"]["pt"]
    c = _square()
    assert c.reference.prefilter == "first_order"
    r = cached_simulate(c)
    s, t = r.signals, r.signals["t"]
    xr = s["x_ref"]
    assert np.max(np.abs(np.diff(xr))) < 1e-4  # the filtered reference's position is continuous
    vr = np.gradient(xr, t)
    assert round(float(np.max(np.abs(vr))), 1) == 0.4
    p = PabstParams.from_config(c.plant)
    starts = contact_starts(r, p)
    assert starts[0] < 0.05  # the start: the sphere at 20 mm, the square at 25 mm
    assert xr[0] == pytest.approx(0.025) and c.initial.x == pytest.approx(0.02)
    # which switch brings the contacts is pabst-6b's step "degraus" (tests/test_worksheet_claims_teaching_c.py)
    assert "Nestes pontos apenas a aceleração do perfil diverge" in seed("000")


def test_the_21_v_is_the_start_and_the_1_khz_current_is_0_4_a_rms():
    e = explain(P6B, "perfis", "pea-perfil", "pt")
    assert "quase tudo vem da partida" in e and "cerca de 21 V em 17,6 ms" in e and "cerca de 15 mV" in e
    assert "só cerca de 30 vezes acima" in e and "No primeiro salto" not in e
    r = cached_simulate(_square())
    s, t = r.signals, r.signals["t"]
    k = int(np.argmax(np.abs(s["e_a"])))
    assert round(abs(s["e_a"][k])) == 21 and t[k] == pytest.approx(0.0176, abs=0.0005)
    later = window(r, 0.05)
    assert round(float(np.max(np.abs(s["e_a"][later]))) * 1e3) == 15
    p_ea = {}
    for kind in ("square", "triangle", "sine"):
        c = with_overrides(_square(**{"reference.kind": kind}), {"metrics.t_start": 0.05})
        p_ea[kind] = cached_simulate(c).metrics["P_ea"]
    assert p_ea["square"] / max(p_ea["triangle"], p_ea["sine"]) == pytest.approx(30, rel=0.25)
    # Figure 39: RMS about 0.4 A, peaks near ±0.9 A, the sphere held on the coil, hundreds of contacts
    q = explain(P6B, "perfis", "quadrada-1k", "pt")
    assert "valor eficaz de cerca de 0,4 A, picos perto de ±0,9 A" in q and "cerca de duas vezes o peso" in q
    assert "não sustenta a esfera" not in q and "centenas de contatos" in q
    c1 = _square(**{"sampling.f0": 1000.0})
    r1 = cached_simulate(c1)
    m = window(r1, 0.5, 1.0)
    i = r1.signals["i"][m]
    p = PabstParams.from_config(c1.plant)
    assert round(float(np.sqrt(np.mean(i ** 2))), 1) == 0.4
    assert 0.8 < -i.min() < 1.05 and 0.8 < i.max() < 1.05
    assert p.k * np.mean(i ** 2) / p.x_min ** 2 / (p.m * p.g) == pytest.approx(2.0, abs=0.3)
    assert 100 <= r1.metrics["contacts"] < 1000
    assert contact_starts(r1, p)[0] < 0.05  # pulled to the coil right at the start
    assert "calcule o número de Reynolds como no roteiro 2" in question(P6B, "perfis", "fd-previsto")["prompt"]["pt"]
    # worksheet 2 stops at R_e and Stokes' law (eq. 25): it computes no f_d by Morrison's eqs. 26-29
    p2 = text(P2).split("+++")[1]
    assert "reynolds" in text(P2) and all('model = "stokes"' in line for line in p2.splitlines() if "drag_force" in line)


# ---------------------------------------------------------------- pabst-7
def test_with_hz_the_pid_is_already_an_i_pd():
    e = explain(P7, "desafio", "contatos-hz")  # after the measurement; "melhor" is now the prediction
    assert "Com o $H_z$ o controlador já é um I-PD" in e and "$C\\,H_z = K a^2/s$" in e
    assert "derivada sobre a medida" not in e
    g = maglev.design_report(cfg("pabst-pid")).gains["outer"]
    K, a, ti, td, kp = g["K"], g["a"], g["ti"], g["td"], g["kp"]
    import control as ct

    s = ct.tf("s")
    C = K * (s + a) ** 2 / s
    Hz = 1 / (ti * td * s ** 2 + ti * s + 1)
    assert (ti * td, ti) == pytest.approx((1 / a ** 2, 2 / a), rel=1e-9)
    w = np.logspace(0, 4, 20)
    assert np.allclose(ct.frequency_response(C * Hz, w).magnitude.ravel(),
                       ct.frequency_response(K * a ** 2 / s, w).magnitude.ravel(), rtol=1e-6)
    assert kp == pytest.approx(2 * a * K)


def test_neither_pid_depends_on_the_mass_only_eq36_does():
    b = question(P7, "incerteza", "por-que")["rubric"]["pt"]  # the teacher's rubric: the student writes the reason
    assert "nenhum dos dois PIDs depende de $m$" in b and "o ganho da malha de posição fica multiplicado por $m_c/m" in b
    assert "e os ganhos foram calculados com a massa de projeto" not in body(P7) + b
    g0 = maglev.design_report(cfg("pabst-pid")).gains
    g2 = maglev.design_report(cfg("pabst-pid", plant__mass=2 * PabstParams().m)).gains
    for loop in ("inner", "outer"):
        for k in ("kp", "ti", "td"):
            assert g2[loop][k] == pytest.approx(g0[loop][k])
    p = PabstParams()
    m_c, m = p.m, 1.5 * p.m
    u = -3.0
    i_ref = 0.02 * math.sqrt(-m_c * u / p.k)  # eq. 36 with the design mass
    assert -p.magnetic_force(i_ref, 0.02) / m == pytest.approx(u * m_c / m)


def test_the_thesis_cites_ann_and_fuzzy_identification():
    b = body(P7)
    assert "(Yadav et al., 2012; Qin et al., 2014)" in b and "não-linearidade de setor" in b
    assert "uma reescrita exata de um modelo físico (eq. 11)" in b
    src = seed("000")
    assert "redes neurais artificiais e de sistemas de lógica fuzzy (YADAV et al., 2012; QIN et al., 2014)" in src
    # Elias's eq. 11 is the model itself: its A[2,1] at the range's ends is the printed rules' value
    y0, mu, g = 0.04, 2.0, 9.8
    a21 = [mu * g * (mu * x1 + 2 * mu * y0 + 2) / (1 + mu * (x1 + y0)) ** 2 for x1 in (-y0, 0.15 - y0)]
    assert a21 == pytest.approx([40.7680, 27.6024], abs=1e-4)


# ---------------------------------------------------------------- Elias
def test_local_stability_is_not_the_pdc_test_the_lmi_certificate_is():
    e = explain(EL, "ganhos", "estavel-impresso", "pt")
    assert "isso não prova que a malha PDC é estável" in e and "certificado da LMI (3)" in e
    c = cfg("elias-ts-fuzzy", fuzzy__gains="printed", fuzzy__theorem="2.2")
    f = maglev.design_report(c).figures
    assert f["local_stability"]["stable"]
    assert math.isfinite(f["gamma_attained"]) and f["gamma_attained"] > 0  # LMI (3), every pair i <= j, feasible
    assert f["l2_gain_bound"] == pytest.approx(math.sqrt(f["gamma_attained"]))


def test_the_range_of_y_c_and_gamma_squared_are_said_up_front():
    b = body(EL)
    intro = b.split("::: intro en")[0]
    assert "o ganho certificado é $\\sqrt{\\gamma}$" in intro and "$\\gamma^2 I$" in intro
    assert "são inferências do laboratório" in b and "$C = [1\\;\\ 0]$" in b
    src = seed("001")
    assert "\\star & \\gamma I & 0" in src and "\\sup \\frac{\\|y(t)\\|}{\\|w(t)\\|} \\le \\gamma" in src
    assert "0,15" not in src and "0.15" not in src  # the paper prints no range of y
    assert "C = [1" not in src.split("Referências")[0]
    f = maglev.design_report(cfg("elias-ts-fuzzy")).figures
    assert f["l2_gain_bound"] == pytest.approx(math.sqrt(f["gamma_attained"]))


# ---------------------------------------------------------------- Specht's plant is the lab's construction
def test_the_nonlinear_plant_the_state_order_and_the_sign_are_disclosed():
    from maglev.specht import STATE_ORDER, SpechtParams

    b = body(SP)
    assert "é uma construção dele" in b and "$L = 0{,}4$ H" in b and "$R = 3\\ \\Omega$" in b and "$m = 50$ g" in b
    assert "$p_0 = 80{,}2$ mm e $i_0 = 1{,}40$ A, sem f.e.m. de movimento" in b
    assert "$(\\Delta p,\\ \\Delta\\dot p,\\ \\Delta i)$" in b and "$-A_{32} = +13{,}9929$" in b
    src = seed("002")
    assert "-244.75 & -\\mathbf{13.9929} & \\lambda" in src
    assert "($\\Delta p(t)$, $\\Delta \\dot{p}(t)$, $\\Delta i(t)$)" in src
    assert STATE_ORDER == ("p", "i", "p_dot")
    from maglev.specht import derivatives, jacobian, linear_model

    sp = SpechtParams.from_config(cfg("specht-state-feedback").plant)
    assert round(sp.L, 1) == 0.4 and round(sp.R, 1) == 3.0 and sp.mass == pytest.approx(0.05)
    assert round(sp.p0 * 1e3, 1) == 80.2 and round(sp.i0, 2) == 1.40
    A, B, _ = linear_model(sp)
    A_nl, B_nl = jacobian(sp)
    assert np.allclose(A_nl, A, rtol=1e-5, atol=1e-5) and np.allclose(B_nl, B, rtol=1e-6)  # its linearization is the model
    d0 = derivatives(sp.p0, 0.0, sp.i0, sp.R * sp.i0, 0.0, sp.R, sp.L, sp.k, sp.mass, sp.g)[2]
    d1 = derivatives(sp.p0, 0.5, sp.i0, sp.R * sp.i0, 0.0, sp.R, sp.L, sp.k, sp.mass, sp.g)[2]
    assert d0 == d1  # the velocity does not enter di/dt: no motional EMF
    K = np.asarray(maglev.design_report(cfg("specht-state-feedback")).gains["K"], dtype=float).reshape(1, 3)
    M = np.eye(3) - A + B @ K  # lambda I - A + BK at lambda = 1
    assert M[2, 1] == pytest.approx(+13.9929)
