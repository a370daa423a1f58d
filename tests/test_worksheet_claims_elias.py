"""The Elias et al. (2016) worksheet's primer, trade-offs and coverage: each
claim found in the worksheet (a reworded one fails here) and recomputed with the
TS model, the LMI design or the engine.
"""

import math

import numpy as np
import pytest

import maglev
from maglev.config import with_overrides
from maglev.labs.compute import COMPUTATIONS, cached_design, cached_simulate
from maglev.labs.compute.sources import run_value
from maglev.labs.core import load_worksheet

from tests.test_worksheet_claims_coverage import LABS, header, question
from tests.test_worksheet_claims_issue27 import body, explain, seed

# the fast tier (`make check`) leaves this module out: ~9 s of servers, processes or long runs
pytestmark = pytest.mark.slow

EL = "elias-2016-fuzzy"


def cfg(**ov):
    return maglev.load_config("elias-ts-fuzzy", overrides={k.replace("__", "."): v for k, v in ov.items()})


def still(**ov):
    """The steps without vibration (acomodacao, sigma-beta)."""
    return cfg(disturbance__vibration_amplitude=0.0, **ov)


def ts(c) -> float:
    return run_value(cached_simulate(c), "settling_time(x)", [0.0, 3.0], 0.0)


def p2p(c) -> float:
    r = cached_simulate(c)
    t = r.signals["t"]
    x1 = r.signals["x1"][(t >= 2.0) & (t <= 3.0)]
    return float(np.ptp(x1))


def kmax(c) -> float:
    """Largest row norm |K_j| of the selected theorem's designed gains."""
    return cached_design(c).gains[f"theorem_{c.fuzzy.theorem}"]["max_gain_norm"]


def prompt(step, qid, lang="pt"):
    return question(EL, step, qid)["prompt"][lang]


# ---------------------------------------------------------------- the worksheet's shape
def test_the_primer_comes_first_and_every_prediction_precedes_its_measurement():
    h = header(EL)
    ids = [s["id"] for s in h["steps"]]
    assert ids[0] == "fundamentos" and ids.index("ganhos") < ids.index("dez") < ids.index("acomodacao") \
        < ids.index("sigma-beta") < ids.index("vibracao") < ids.index("gamma")
    assert "Duração estimada: cerca de 120 min" in h["summary"]["pt"] and "about 120 min" in h["summary"]["en"]
    ws = load_worksheet(LABS / f"{EL}.md")
    order = [(s.id, q.id) for s in ws.header.steps for q in s.questions]
    preds = [(s.id, q) for s in ws.header.steps for q in s.questions if q.predicts]
    assert {q.id for _, q in preds} == {"prever-sigma", "prever-beta", "prever-gamma"}
    for sid, q in preds:
        target = (sid, q.predicts)
        assert order.index(target) > order.index((sid, q.id))
    # the measurement excludes what the wrong predictions say: ts and p2p move by far more than the 10 % tolerance
    assert ts(still(fuzzy__sigma=0.4)) < 0.9 * ts(still())
    off = dict(fuzzy__offset_w=False)
    assert p2p(cfg(fuzzy__gamma=0.3, **off)) < 0.9 * p2p(cfg(**off))


def test_the_lab_re_solves_the_lmis_with_the_students_sigma_beta_gamma():
    """The step's 'o laboratório resolve as LMIs de novo a cada mudança': a live change of σ (as the control
    makes it) gives the running simulation the gains of the LMI solved at the new σ."""
    from maglev.engine.base import Simulation
    from maglev.engine.kernels.ts_fuzzy import P_KGAIN, controller_gains

    st = next(s for s in header(EL)["steps"] if s["id"] == "sigma-beta")
    assert "o laboratório resolve as LMIs de novo a cada mudança" in st["do"]["pt"][0]
    assert '"oferecem graus de liberdade para o projetista obter o desempenho desejado"' in body(EL)
    assert "oferecem graus de liberdade para o projetista obter o desempenho desejado" in seed("001")
    assert "the lab solves the LMIs again at every change" in st["do"]["en"][0]
    sim = Simulation(still())
    before = sim.P[P_KGAIN:].copy()
    for key, value in (("fuzzy.sigma", 0.4), ("fuzzy.beta", 800.0), ("fuzzy.gamma", 0.3)):
        new = sim.update({key: value})
        assert np.allclose(sim.P[P_KGAIN:], controller_gains(new).ravel())
        assert not np.allclose(sim.P[P_KGAIN:], before)
        before = sim.P[P_KGAIN:].copy()
    p0 = maglev.design_report(still()).poles["at_operating_point"]
    p1 = maglev.design_report(still(fuzzy__sigma=0.4)).poles["at_operating_point"]
    assert not np.allclose(p0, p1)  # the Design panel's poles move too


# ---------------------------------------------------------------- the primer
def test_primer_the_paper_has_no_decay_rate_and_beta_sigma_bound_the_gains():
    b = body(EL)
    assert "$X > \\sigma I$ e $\\begin{bmatrix}\\beta I & M_j\\\\ \\star & I\\end{bmatrix} > 0$, isto é, $M_jM_j' < \\beta$" in b
    assert "$(A - BK)X + X(A - BK)' + 2\\alpha X \\prec 0$" in b
    assert "Nenhuma tem o termo $2\\alpha X$" in explain(EL, "fundamentos", "decaimento", "pt")
    src = seed("001")
    assert "X > \\sigma I" in src and "\\beta I & M" in src
    for word in ("decaimento", "2\\alpha", "\\alpha X", "taxa de"):
        assert word not in src  # no decay-rate LMI anywhere in the paper
    # the bound the primer's question asks, and our Theorem 2.2 gains inside it
    c = cfg()
    assert cached_design(c).figures["gain_size"]["bound_2.2"] == pytest.approx(math.sqrt(200) / 0.2)
    K = np.asarray(cached_design(c).gains["theorem_2.2"]["K"])
    assert np.max(np.sum(K ** 2, axis=1)) < 200 / 0.2 ** 2


def test_primer_gamma_in_the_lmi_is_the_square_of_the_bound_of_eq_2():
    e = explain(EL, "fundamentos", "gamma-lmi", "pt")
    assert "$\\gamma_{\\mathrm{LMI}} = 0{,}7071^2 = 0{,}5$" in e and "$\\sqrt{0{,}7071} \\approx 0{,}84$" in e
    assert COMPUTATIONS["elias_lmi_gamma_for_l2_gain"](cfg(), bound=0.7071) == pytest.approx(0.5, rel=1e-4)
    from maglev.design.elias import hinf_local, model_from_config, solve_lmi

    c = cfg()
    model = model_from_config(c)
    for g in (0.7071, 0.5):
        res = solve_lmi(model, "2.2", g, 200.0, 0.2)
        assert res["l2_gain_bound"] == pytest.approx(math.sqrt(g))
        for m in (0.0226, 0.035, 0.05):  # every local loop's H∞ norm w -> y within sqrt(γ)
            assert hinf_local(model, res["K"], m) <= math.sqrt(g) * 1.001
    assert round(math.sqrt(0.7071), 2) == 0.84


def test_primer_the_ts_blend_is_eq_11_inside_the_range_and_not_outside():
    from maglev.elias import EliasParams, premises

    e = explain(EL, "fundamentos", "setor-fora", "pt")
    assert "$z_1 \\approx 25{,}86$ s$^{-2}$" in e and "$z_{1,\\min} \\approx 27{,}60$ s$^{-2}$" in e
    assert "As duas contas dão o mesmo número" in explain(EL, "modelo", "a21-zero", "pt")
    c, p = cfg(), EliasParams()
    blend = COMPUTATIONS["elias_ts_blend_a21"]
    for x1 in np.linspace(-0.04, 0.11, 31):  # y in [0, 0.15]: exact
        assert blend(c, x1=float(x1)) == pytest.approx(premises(float(x1), p)[0], rel=1e-9)
    assert round(premises(0.14, p)[0], 2) == 25.86 and round(blend(c, x1=0.14), 2) == 27.60
    assert blend(c, x1=0.14) != pytest.approx(premises(0.14, p)[0], rel=0.01)


# ---------------------------------------------------------------- "dez vezes menor"
def test_ten_times_smaller_holds_for_table_1_not_for_our_gains():
    src = seed("001")
    assert "Em alguns casos o valor da componente matricial chega a ser dez vezes menor" in src
    assert "chega a ser dez" in body(EL)
    e = explain(EL, "dez", "dez-nosso", "pt")
    assert "O laboratório não reproduz o \"dez vezes\"" in e
    assert "até cerca de 8,4 vezes menores (7,7 vezes no maior $|k|$)" in e
    c = cfg()
    printed = COMPUTATIONS["elias_component_ratio"](c, gains="printed")
    ours = COMPUTATIONS["elias_component_ratio"](c, gains="designed")
    assert printed > 10 and printed == pytest.approx(228.7529 / 21.1117)
    assert round(ours, 1) == 8.4 and ours < 9.5
    assert round(cached_design(c).figures["gain_size"]["ratio"], 1) == 7.7


# ---------------------------------------------------------------- σ and β
def test_sigma_smaller_gains_faster_settling_because_of_the_poles():
    assert "os ganhos projetados diminuem" in prompt("sigma-beta", "prever-sigma")
    assert kmax(still(fuzzy__sigma=0.4)) < kmax(still())
    e = explain(EL, "sigma-beta", "por-que-sigma", "pt")
    assert "são $-4{,}50$ e $-15{,}82$ s$^{-1}$" in e and "$4/4{,}5 \\approx 0{,}9$ s" in e
    assert "$-6{,}29 \\pm 3{,}76j$ s$^{-1}$" in e and "A corrente não satura em nenhum dos dois casos" in e
    p02 = np.asarray(maglev.design_report(still()).poles["at_operating_point"])
    p04 = np.asarray(maglev.design_report(still(fuzzy__sigma=0.4)).poles["at_operating_point"])
    assert np.all(np.abs(p02.imag) < 1e-9) and sorted(np.round(p02.real, 2)) == [-15.82, -4.50]
    assert np.all(np.abs(p04.imag) > 1) and round(float(p04.real[0]), 2) == -6.29
    assert round(float(np.abs(p04.imag).max()), 2) == 3.76
    assert p04.real.max() < p02.real.max()  # the complex pair lies left of the slow real pole
    assert round(ts(still()), 1) == 0.9 and ts(still(fuzzy__sigma=0.4)) < ts(still())
    for c in (still(), still(fuzzy__sigma=0.4)):
        assert cached_simulate(c).metrics["saturated_fraction"] == 0.0
    q = question(EL, "sigma-beta", "por-que-sigma")
    assert q["answer"] == "polos"
    assert "Com σ = 0,2 há dois polos reais, um deles lento" in q["choices"][0]["label"]["pt"]


def test_beta_is_inactive_at_the_papers_sigma_and_infeasible_when_the_bound_bites():
    from maglev.design.elias import model_from_config, solve_lmi

    e = explain(EL, "sigma-beta", "beta-factivel", "pt")
    assert "o projeto volta a ser factível com $\\beta = 20$ (limite 11,2)" in e
    assert "$|k_1| > 40{,}77 \\cdot 0{,}05/0{,}2722 \\approx 7{,}49$ A$^2$/m" in e
    assert "o limite (70,7) fica muito acima do maior ganho projetado (cerca de 16)" in e
    assert "o menor autovalor de $X$ fica perto de $\\sigma$" in e
    assert "cerca de 7,9" in prompt("sigma-beta", "prever-beta")
    assert round(math.sqrt(10) / 0.4, 1) == 7.9 and round(math.sqrt(20) / 0.4, 1) == 11.2
    assert not cached_design(still(fuzzy__sigma=0.4, fuzzy__beta=10.0)).gains["theorem_2.2"]["feasible"]
    assert cached_design(still(fuzzy__sigma=0.4, fuzzy__beta=20.0)).gains["theorem_2.2"]["feasible"]
    # the necessary gain of rules 1-2 (z1 max, z2 min) at 50 g, from the TS model
    model = model_from_config(cfg())
    A, B, _ = model.local(0, 0.05)
    k_min = A[1, 0] / -B[1, 0]
    assert round(A[1, 0], 2) == 40.77 and round(-B[1, 0] * 0.05, 4) == 0.2722 and round(k_min, 2) == 7.49
    for k1 in (-0.99 * k_min, -1.01 * k_min):  # below it, unstable for any k2
        ev = np.linalg.eigvals(A - B @ np.array([[k1, -2.0]]))
        assert (ev.real.max() < 0) == (abs(k1) > k_min)
    c = cfg()
    assert round(kmax(c)) == 16 and kmax(c) < 70.7 / 4
    res = solve_lmi(model_from_config(c), "2.2", 0.7071, 200.0, 0.2)
    lam = np.linalg.eigvalsh(res["X"]).min()
    assert 0.2 < lam < 0.3
    assert np.max(np.sum((res["K"] @ res["X"]) ** 2, axis=1)) < 0.7 * 200  # |M_j|^2 well inside β


# ---------------------------------------------------------------- γ
def test_gamma_certified_below_the_given_one_and_its_l2_bound():
    e = explain(EL, "vibracao", "gamma-cert", "pt")
    assert "Cerca de 0,026" in e and "$\\sqrt{0{,}026} \\approx 0{,}16$ m/N" in e and "(nulo em $x_1 = 0$)" in e
    g = cached_design(cfg()).figures["gamma_attained"]
    assert round(g, 3) == 0.026 and g < 0.7071 and round(math.sqrt(0.026), 2) == 0.16
    from maglev.elias import EliasParams, eq11

    assert eq11(0.0, 0.035, EliasParams())[2][1, 0] == 0.0  # eq. 11's E at the operating point


def test_a_smaller_gamma_attenuates_more_at_the_price_of_larger_gains():
    off = dict(fuzzy__offset_w=False)
    e = explain(EL, "gamma", "p2p-gamma", "pt")
    assert "Cerca de um terço menor que com 0,7071" in e and "passa de cerca de 16 para cerca de 38" in e
    assert "pico a pico de cerca de 1,1 mm" in e and "cerca de 0,018 m/N" in e and "$\\sqrt{0{,}3} \\approx 0{,}55$" in e
    a, b = p2p(cfg(**off)), p2p(cfg(fuzzy__gamma=0.3, **off))
    assert 0.25 < 1 - b / a < 0.4 and round(b * 1e3, 1) == 1.1
    assert round(b / 2 / 0.03, 3) == 0.018 and round(math.sqrt(0.3), 2) == 0.55
    assert round(kmax(cfg())) == 16 and round(kmax(cfg(fuzzy__gamma=0.3))) == 38
    e = explain(EL, "gamma", "gamma-01", "pt")
    assert "o Teorema 2.1 é factível com o mesmo $\\gamma = 0{,}1$ (com ganhos acima de 200)" in e
    d = cached_design(cfg(fuzzy__gamma=0.1)).gains
    assert not d["theorem_2.2"]["feasible"] and d["theorem_2.1"]["feasible"] and d["theorem_2.1"]["max_gain_norm"] > 200


# ---------------------------------------------------------------- effort and i^2 >= 0
def test_the_control_effort_of_figures_2_3_peaks_at_the_start():
    e = explain(EL, "esforco", "u-22", "pt")
    assert "Os dois picos estão em $t = 0$" in e and "(cerca de 7)" in e
    assert "cerca de 1,54 A com o Teorema 2.1 e 1,04 A com o 2.2" in e and "$i_{\\max} = 5$ A" in e
    assert "a vibração depois de $t = 1$ s pede bem menos" in e
    peaks = {}
    for th in ("2.1", "2.2"):
        r = cached_simulate(cfg(fuzzy__theorem=th))
        t, u, i = r.signals["t"], r.signals["u"], r.signals["i"]
        k = int(np.argmax(np.abs(u)))
        assert t[k] == 0.0
        assert np.abs(u[t > 1.0]).max() < 0.3 * np.abs(u).max()
        peaks[th] = (float(np.abs(u).max()), float(i.max()))
    assert round(peaks["2.1"][0] / peaks["2.2"][0]) == 7
    assert round(peaks["2.1"][1], 2) == 1.54 and round(peaks["2.2"][1], 2) == 1.04
    assert cfg().fuzzy.i_max == 5.0


def test_only_theorem_2_1_asks_for_a_negative_square_current_and_the_paper_says_nothing():
    e = explain(EL, "corte", "isq-neg", "pt")
    assert "$u \\approx -1{,}08$ A$^2$, abaixo de $-i_0^2 \\approx -0{,}87$ A$^2$" in e
    assert "por cerca de 3 ms" in e and "o 2.2 pede $u \\approx -0{,}17$ A$^2$" in e
    assert "O artigo não trata a restrição" in e
    st = next(s for s in header(EL)["steps"] if s["id"] == "corte")
    base = cfg(**{k.replace(".", "__"): v for k, v in st["set"].items()})
    assert base.initial.x == 0.02 and not base.fuzzy.relative  # y(0) = 20 mm: 20 mm above y0
    assert COMPUTATIONS["elias_commanded_negative_isq"](base) == "t21"
    c21, c22 = with_overrides(base, {"fuzzy.theorem": "2.1"}), with_overrides(base, {"fuzzy.theorem": "2.2"})
    s21, s22 = cached_simulate(c21).signals, cached_simulate(c22).signals
    from maglev.elias import EliasParams

    i0sq = EliasParams(m=0.035).i0_sq()
    assert round(float(s21["u_cmd"][0]), 2) == -1.08 and round(-i0sq, 2) == -0.87 and s21["u_cmd"][0] < -i0sq
    assert round(float(s22["u_cmd"][0]), 2) == -0.17
    assert round(COMPUTATIONS["elias_clamped_time"](c21) * 1e3) == 3
    src = seed("001")
    for word in ("i^2 \\ge", "i_{max}", "satura", "restrição de entrada"):
        assert word not in src


# ---------------------------------------------------------------- one linear gain
def test_one_linear_gain_is_the_pdc_blend_at_the_operating_point_and_is_certified_too():
    e = explain(EL, "linear", "k2-lin", "pt")
    assert "$K_{\\mathrm{lin}}$ é a própria mistura dos ganhos do PDC em $x_1 = 0$" in e
    c = cfg()
    K0 = np.asarray(cached_design(c).gains["K_at_x1_0"])
    K = [COMPUTATIONS["elias_baseline_gain"](c, component=j) for j in (0, 1)]
    assert K == pytest.approx(list(K0), rel=1e-6)
    e = explain(EL, "linear", "cert-lin", "pt")
    assert "a LMI (3) certifica $\\gamma \\approx 0{,}31$, abaixo de 0,7071 (o PDC certifica cerca de 0,026)" in e
    assert "é o mesmo do PDC até a quarta casa (cerca de 1,558 mm)" in e
    assert "a esfera fica a menos de 1 mm de $y_0$" in e
    g = COMPUTATIONS["elias_baseline_gamma"](c)
    assert round(g, 2) == 0.31 and g < 0.7071
    off = cfg(fuzzy__offset_w=False)
    lin, pdc = COMPUTATIONS["elias_baseline_p2p"](off), p2p(off)
    assert round(lin * 1e3, 3) == round(pdc * 1e3, 3) == 1.558
    r = cached_simulate(off)
    t = r.signals["t"]
    assert np.abs(r.signals["x1"][(t >= 2.0) & (t <= 3.0)]).max() < 1e-3
    # the engine run with one gain differs from the PDC's where the memberships move (the start at 20 mm)
    assert COMPUTATIONS["elias_baseline_p2p"](off, t0=0.0, t1=0.5) != pytest.approx(
        float(np.ptp(r.signals["x1"][t <= 0.5])), rel=1e-6)


def test_the_conclusion_is_graded_by_hand_with_a_rubric():
    q = question(EL, "conclusao", "por-que")
    assert q["kind"] == "text" and q["points"] == 3
    assert "√γ, não γ" in q["rubric"]["pt"] and "√γ, not γ" in q["rubric"]["en"]
    assert "cerca de cem vezes maior" in q["rubric"]["pt"]
