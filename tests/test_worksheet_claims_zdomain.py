"""The claims of labs/pabst-5b-margens-e-projeto-em-z.md (what it covers: margins with and without the x
filter, Tustin's pole and the lagged derivative, the sampling zeros, a PI placed in z, the computation delay).

As in tests/test_worksheet_claims_issue27.py, each test finds its sentence in the worksheet (a reworded claim
fails here) and recomputes the number or the trend from the design, the as-built analysis or the engine.
"""

import math

import control as ct
import numpy as np
import pytest

import maglev
from maglev.config import with_overrides
from maglev.design import zdomain as zd
from maglev.labs import LabLibrary
from maglev.labs.compute import COMPUTATIONS, AnswerError, cached_design, cached_simulate
from maglev.plant import PabstParams

from tests.test_worksheet_claims_coverage import LABS, header, question
from tests.test_worksheet_claims_issue27 import explain, flat, seed

WS = "pabst-5b-margens-e-projeto-em-z"
C = COMPUTATIONS


def step_set(step: str) -> dict:
    return next(s for s in header(WS)["steps"] if s["id"] == step).get("set", {})


def cfg(step: str | None = None, **ov):
    o = dict(step_set(step)) if step else {}
    o.update({k.replace("__", "."): v for k, v in ov.items()})
    return maglev.load_config(header(WS)["preset"], overrides=o)


def prompt(step: str, qid: str) -> str:
    p = question(WS, step, qid)["prompt"]
    return flat(p["pt"] + "\n" + p["en"])


def rubric(step: str, qid: str) -> str:
    r = question(WS, step, qid)["rubric"]
    return flat(r["pt"] + "\n" + r["en"])


def as_built(**ov) -> dict:
    return cached_design(cfg(**ov)).figures["outer_as_built"]


@pytest.fixture(scope="module")
def ws():
    return LabLibrary(LABS).get(WS)


# ---------------------------------------------------------------- the worksheet's frame
def test_summary_time_and_every_prediction_comes_before_what_it_predicts():
    h = header(WS)
    assert h["order"] == 9 and "Duração estimada: cerca de 85 min." in h["summary"]["pt"]
    assert "Estimated time: about 85 min." in h["summary"]["en"]
    for st in h["steps"]:
        ids = [q["id"] for q in st["questions"]]
        for q in st["questions"]:
            if "predicts" in q:
                assert ids.index(q["predicts"]) > ids.index(q["id"])


def test_the_measurements_exclude_what_the_numeric_prediction_gives():
    """prev-sobressinal (the rule zeta ~ PM/100) against the measured overshoot and its tolerance."""
    predicted = C["overshoot_from_phase_margin"](cfg("degrau", outer__x_filter=True)) * 100
    r = cached_simulate(cfg("degrau", outer__x_filter=True))
    from maglev.labs.compute.sources import run_value

    measured = run_value(r, "overshoot(x)", [0.3, 0.75], 0.0) * 100
    tol = question(WS, "degrau", "sobressinal")["tolerance"]
    assert abs(predicted - measured) > tol * abs(measured)
    assert measured > predicted  # the rule underestimates here (the text question asks why)


def test_the_deadbeat_prediction_is_a_real_one_the_two_samples_are_not_what_the_limit_allows():
    two = C["zdomain_law_step"](cfg("projeto-z", limits__v_max=1000.0), "deadbeat", False, "settling_samples")
    lim = C["zdomain_law_step"](cfg("projeto-z"), "deadbeat", False, "settling_samples")
    q = question(WS, "projeto-z", "amostras")
    assert "em duas amostras (uma por polo em $z = 0$)" in prompt("projeto-z", "prev-amostras")
    # the design's own plant (x at D/2, where L(D/2) holds) settles in two; the lab's (x = D, L 0.8 % smaller) in about two
    nominal = cfg("projeto-z", limits__v_max=1000.0, drive__mean=0.00317, initial__x=0.00317)
    assert C["zdomain_law_step"](nominal, "deadbeat", False, "settling_samples") == pytest.approx(2.0, abs=0.05)
    assert two == pytest.approx(2.0, abs=0.2)
    assert abs(lim - two) > q["abs_tolerance"] and 2.3 < lim < 4.0


# ---------------------------------------------------------------- margins
def test_the_designed_gain_margin_is_negative_and_the_loop_conditionally_stable():
    assert "uma margem de ganho **negativa** em dB" in prompt("margens", "gm-negativa")
    bode = cached_design(cfg()).figures["outer_bode"]
    assert bode["gain_margin_db"] < 0
    # "lowering the gain destabilizes": the designed outer loop (PID on 1/s^2) with the gain cut past the margin
    d = cached_design(cfg())
    o = d.gains["outer"]
    s = ct.tf("s")
    L = o["kp"] * (1 + 1 / (o["ti"] * s) + o["td"] * s) / s ** 2
    k = 10 ** (bode["gain_margin_db"] / 20)
    assert np.all(np.real(ct.poles(ct.feedback(L, 1))) < 0)
    assert np.any(np.real(ct.poles(ct.feedback(0.9 * k * L, 1))) > 0)  # past the margin: unstable
    assert np.all(np.real(ct.poles(ct.feedback(1.1 * k * L, 1))) < 0)


def test_the_design_announced_42_5_degrees_and_the_x_filter_takes_the_margin():
    assert "os 42,5° que o projeto anunciava" in explain(WS, "margens", "pm-com-filtro")
    assert round(cached_design(cfg()).figures["outer_bode"]["phase_margin_deg"], 1) == 42.5
    with_f, without = as_built(outer__x_filter=True), as_built(outer__x_filter=False)
    assert with_f["outer_sampled"]["phase_margin_deg"] < 30.0  # the prediction's right band
    assert without["outer_sampled"]["phase_margin_deg"] > 42.5  # "more margin than the designed one"
    assert "tem mais margem que a projetada" in explain(WS, "margens", "pm-sem-filtro")


def test_the_filter_lag_at_the_crossover():
    """'No cruzamento da malha externa, w_c tau_x passa de 0,5: só o filtro tira ali mais de 25°.'"""
    assert "$\\omega_c\\tau_x$ passa de 0,5: só o filtro tira ali mais de 25°" in explain(WS, "margens", "prev-filtro")
    tau = cached_design(cfg()).gains["outer"]["tau_x"]
    wc = 2 * math.pi * as_built(outer__x_filter=True)["outer_sampled"]["crossover_hz"]
    assert wc * tau > 0.5 and math.degrees(math.atan(wc * tau)) > 25.0


def test_the_filter_costs_about_40_degrees_and_sampling_less_than_one():
    e = explain(WS, "margens", "quem-custa")
    assert "O filtro de $x$ tira cerca de 40°; a amostragem a 2 kHz, menos de 1°" in e
    assert "perto de 21 Hz, está cerca de 100 vezes abaixo de $f_0$" in e
    c = cfg()
    assert C["x_filter_margin_change"](c) == pytest.approx(40.0, abs=2.0)
    assert 0.0 < C["sampling_margin_cost"](c, x_filter=True) < 1.0
    fc = as_built(outer__x_filter=True)["outer_sampled"]["crossover_hz"]
    assert fc == pytest.approx(21.0, abs=0.5) and 80 < c.sampling.f0 / fc < 120
    # "the current follows i_ref well around the outer crossover": the current loop crosses far above it
    assert as_built()["inner_sampled"]["crossover_hz"] > 10 * fc
    assert "o PID amostrado a 2 kHz quase não perde fase" in explain(WS, "margens", "pm-sem-filtro")
    assert C["sampling_margin_cost"](c, x_filter=False) < 1.0


# ---------------------------------------------------------------- the step: what a small margin does
def test_without_the_filter_the_overshoot_halves_and_the_settling_too():
    e = explain(WS, "degrau", "sobressinal-sem")
    assert "o sobressinal cai a cerca de metade, e a acomodação também (de cerca de 0,20 s para 0,10 s)" in e
    from maglev.labs.compute.sources import run_value

    on, off = cached_simulate(cfg("degrau", outer__x_filter=True)), cached_simulate(cfg("degrau", outer__x_filter=False))
    os_on, os_off = (run_value(r, "overshoot(x)", [0.3, 0.75], 0.0) for r in (on, off))
    ts_on, ts_off = (run_value(r, "settling_time(x)", [0.3, 0.75], 0.0) for r in (on, off))
    assert 0.4 < os_off / os_on < 0.65
    assert ts_on == pytest.approx(0.20, abs=0.02) and ts_off == pytest.approx(0.10, abs=0.01)


def test_the_rubric_the_step_saturates_for_a_few_samples_and_the_ringing_is_near_the_crossover():
    r = rubric("degrau", "por-que-regra")
    assert "satura a tensão por algumas amostras" in r and "perto da frequência de cruzamento (cerca de 20 Hz)" in r
    c = cfg("degrau", outer__x_filter=True)
    res = cached_simulate(c)
    n_sat = res.metrics["saturated_fraction"] * c.duration * c.sampling.f0
    assert 1 <= n_sat <= 10
    ab = as_built(outer__x_filter=True)
    assert ab["dominant_hz"] == pytest.approx(20.0, abs=1.5) and ab["outer_sampled"]["crossover_hz"] == pytest.approx(20.0, abs=1.5)
    assert ab["dominant_zeta"] < 0.25  # a lightly damped pair


# ---------------------------------------------------------------- Tustin and the lagged derivative
def test_tustin_pure_derivative_pole_is_minus_one_for_any_td_and_t0():
    assert "$T_d s$ tem o polo em $z = -1$, qualquer que seja $T_d$ ou $T_0$" in explain(WS, "tustin", "polo-d-tustin")
    for Td, T0 in ((1e-3, 5e-4), (0.02, 1e-4), (3e-4, 1e-3)):
        assert zd.derivative_pole(Td, 0.0, T0, "tustin") == pytest.approx(-1.0, abs=1e-9)
    assert "um dos polos em z = -1.0" in seed("000")  # the thesis's words (it prints "z = -1.0 rad/s")


def test_the_constant_amplitude_oscillation_is_the_thesis_s_words():
    assert '\\"faz com que a variável manipulada oscile com amplitude constante\\"' in \
        open(LABS / f"{WS}.md", encoding="utf-8").read()
    assert "faz com que a variável manipulada oscile com amplitude constante" in seed("000")
    # the mode of z = -1 is (-1)^n: the pure derivative's Tustin form answers a unit step with alternating v
    Td, T0 = 1e-3, 5e-4
    D = ct.tf([2 * Td / T0, -2 * Td / T0], [1.0, 1.0], T0)  # T_d s with s = (2/T0)(z-1)/(z+1)
    y = ct.impulse_response(D, T=np.arange(8) * T0).outputs
    assert np.allclose(np.abs(y[1:]), abs(y[1])) and np.all(np.sign(y[1:-1]) == -np.sign(y[2:]))


def test_tustin_lagged_pole_is_negative_and_the_hold_puts_it_near_the_origin():
    c = cfg()
    g = cached_design(c).gains["inner"]
    T0, T1 = 1 / c.sampling.f0, c.inner.t1_ratio * g["td"]
    assert "como $T_1$ é menor que $T_0/2$, o polo passa para o lado esquerdo" in explain(WS, "tustin", "polo-lag-tustin")
    assert T1 < T0 / 2
    zt = C["derivative_pole"](c, "tustin", True)
    assert -0.99 < zt < 0 and zt == pytest.approx((1 - T0 / (2 * T1)) / (1 + T0 / (2 * T1)))
    e = explain(WS, "tustin", "polo-lag-zoh")
    assert "Quase na origem" in e and "$q_0 = K_p(1 + T_d/T_1) = 11\\\\,K_p$" in open(LABS / f"{WS}.md", encoding="utf-8").read()
    zz = C["derivative_pole"](c, "zoh", True)
    assert 0 < zz < 0.05 and zz == pytest.approx(math.exp(-T0 / T1))
    assert C["pid_coefficient"](c, form=3, coefficient="q0") == pytest.approx(11 * g["kp"])
    assert "Nenhuma das duas discretizações deixa um polo em −1" in e


# ---------------------------------------------------------------- sampling zeros
def test_the_sampling_zero_approaches_minus_one_from_inside():
    e = explain(WS, "zeros", "zero-4k")
    assert "Mais perto de −1 que a 1 kHz, mas dentro do círculo" in e
    c = cfg()
    zs = [C["sampling_zero"](c, f0) for f0 in (1000.0, 2000.0, 4000.0, 8000.0, 16000.0)]
    assert all(-1.0 < z < -0.8 for z in zs) and all(a > b for a, b in zip(zs, zs[1:]))  # monotonic toward -1
    assert "(ele tende a −3,73)" in e  # relative degree 3: a zero outside the circle
    z3 = zd.sampling_zeros(ct.tf([1.0], [1.0, 3.0, 3.0, 1.0]), 1e-3)
    assert np.real(z3[0]) == pytest.approx(-2 - math.sqrt(3), abs=0.01)


def test_the_rubric_numbers_of_the_hypothesis():
    r = rubric("zeros", "hipotese")
    assert "cerca de −0,81 a 1 kHz, −0,95 a 4 kHz" in r and "mais de três vezes o q0 da Discretização 2 a 2 kHz" in r
    c = cfg()
    assert C["sampling_zero"](c, 1000.0) == pytest.approx(-0.81, abs=0.005)
    assert C["sampling_zero"](c, 4000.0) == pytest.approx(-0.95, abs=0.005)
    assert C["pid_coefficient"](c, form=3, coefficient="q0") > 3 * C["pid_coefficient"](c, form=2, coefficient="q0")
    assert "avaliar esta hipótese é bastante trabalhoso" in seed("000")


# ---------------------------------------------------------------- the PI placed in z
def test_the_z_plant_is_the_c2d_of_gvi_and_the_deadbeat_places_both_poles_at_zero():
    c = cfg("projeto-z")
    p = PabstParams.from_config(c.plant)
    T0 = 1 / c.sampling.f0
    Gd = ct.c2d(ct.tf([1.0], [p.L(p.x_min), p.R]), T0, "zoh")
    a, b = C["zdomain_plant"](c, "a"), C["zdomain_plant"](c, "b")
    assert np.real(ct.poles(Gd)[0]) == pytest.approx(a) and ct.dcgain(Gd) * (1 - a) == pytest.approx(b)
    q0, q1 = C["zdomain_pi"](c, "deadbeat", "q0"), C["zdomain_pi"](c, "deadbeat", "q1")
    Cz = ct.tf([q0, q1], [1.0, -1.0], T0)
    assert np.max(np.abs(ct.poles(ct.feedback(Cz * Gd, 1)))) < 1e-6
    # the step at rest: x held at D/2 (no EMF), the plant G_vi alone
    do = " ".join(step_set_do("projeto-z"))
    assert "a esfera parada em x = D, a posição média da Figura 16 (sem f.e.m.)" in do
    assert "em x = D, L(x) difere dele menos de 1 %" in do
    r = cached_simulate(c)
    assert r.metrics["P_ea"] == pytest.approx(0.0, abs=1e-12) and not c.inner.anti_aliasing
    assert np.allclose(r.signals["x"], p.D) and c.drive.mean == pytest.approx(p.D, rel=1e-3)
    assert abs(p.L(p.D) - p.L(p.x_min)) / p.L(p.x_min) < 0.01


def step_set_do(step: str) -> list[str]:
    st = next(s for s in header(WS)["steps"] if s["id"] == step)
    return st["do"]["pt"] + st["do"]["en"]


def test_the_emulated_q0_is_larger_and_both_ask_far_more_than_50_volts():
    assert "Compare com o PID emulado (Discretização 2, eqs. 42-45), cujo $q_0$ é maior" in explain(WS, "projeto-z", "q1")
    c = cfg("projeto-z")
    q0 = C["zdomain_pi"](c, "deadbeat", "q0")
    assert C["pid_coefficient"](c, form=2, coefficient="q0") > q0 > 4 * c.limits.v_max
    assert C["zdomain_law_step"](cfg("projeto-z", limits__v_max=1000.0), "deadbeat", False, "max_v") == pytest.approx(q0)


def test_the_unlimited_deadbeat_overshoots_almost_100_percent():
    assert "na primeira amostra a corrente vai a $1 + a \\\\approx 2$ A" in open(LABS / f"{WS}.md", encoding="utf-8").read()
    c = cfg("projeto-z", limits__v_max=1000.0)
    assert C["zdomain_law_step"](c, "deadbeat", False, "overshoot") == pytest.approx(1.0, abs=0.05)  # "quase 100 %"
    nominal = cfg("projeto-z", limits__v_max=1000.0, drive__mean=0.00317, initial__x=0.00317)
    assert C["zdomain_law_step"](nominal, "deadbeat", False, "overshoot") == pytest.approx(C["zdomain_plant"](c, "a"), abs=0.01)


def test_under_the_limit_about_three_samples_no_overshoot_and_no_design_is_faster():
    e = explain(WS, "projeto-z", "amostras")
    assert "Perto de três, e sem sobressinal" in e and "nenhum projeto a leva a 1 A mais depressa que isso" in e
    c = cfg("projeto-z")
    n = C["zdomain_law_step"](c, "deadbeat", False, "settling_samples")
    assert n == pytest.approx(3.0, abs=0.3) and C["zdomain_law_step"](c, "deadbeat", False, "overshoot") < 0.01
    p = PabstParams.from_config(c.plant)
    L = p.L(p.x_min)
    t_min = L / p.R * math.log(1 / (1 - p.R * 1.0 * 0.98 / c.limits.v_max))  # 98 % of 1 A at +50 V, no faster
    assert t_min * c.sampling.f0 < n and t_min * c.sampling.f0 > 2.3


def test_the_emulated_pid_takes_about_21_samples_with_10_percent_overshoot():
    e = explain(WS, "projeto-z", "amostras-pid")
    assert "Cerca de 21 amostras, com cerca de 10 % de sobressinal" in e and "$t_a = 10$ ms (20 amostras)" in e
    c = cfg("projeto-z", inner__anti_aliasing=True)
    from maglev.labs.compute.sources import simulate_value

    ts = simulate_value(c, "settling_time(i)", None, None, 0.0)
    assert ts * c.sampling.f0 == pytest.approx(21.0, abs=1.0)
    assert simulate_value(c, "overshoot(i)", None, None, 0.0) == pytest.approx(0.10, abs=0.02)
    assert c.inner.settling_time * c.sampling.f0 == pytest.approx(20.0)


def test_the_cancelling_design_one_sample_unlimited_and_no_settling_under_the_limit():
    p_ = prompt("projeto-z", "cancelar")
    assert "sem limite a corrente chega ao degrau em uma amostra, sem sobressinal" in p_
    assert "ela não acomoda na corrida de 30 ms" in p_
    c_free = cfg("projeto-z", limits__v_max=1000.0)
    assert C["zdomain_law_step"](c_free, "cancel", False, "settling_samples") == pytest.approx(1.0, abs=0.1)
    assert C["zdomain_law_step"](c_free, "cancel", False, "overshoot") < 0.01
    with pytest.raises(AnswerError, match="does not settle"):
        C["zdomain_law_step"](cfg("projeto-z"), "cancel", False, "settling_samples")
    # the choice's L/R of about 0.12 s, and the slow mode is a's
    c = cfg("projeto-z")
    p = PabstParams.from_config(c.plant)
    assert "$L/R$, cerca de 0,12 s" in open(LABS / f"{WS}.md", encoding="utf-8").read()
    assert p.L(p.x_min) / p.R == pytest.approx(0.12, abs=0.005)
    # the explanation: no sampling zero for the first-order G_vi
    with pytest.raises(AnswerError, match="no zero"):
        C["sampling_zero"](c, anti_aliasing=False)
    assert "$G_{vi}$ de primeira ordem não tem zero de amostragem" in explain(WS, "projeto-z", "cancelar")


def test_the_z_law_solution_passes_and_the_emulated_pid_and_the_starter_do_not(ws):
    q = ws.step("projeto-z").questions
    lei = next(x for x in q if x.id == "lei-z")
    assert lei.solution.strip() == zd.pi_law("deadbeat").strip()
    ok = ws.check("projeto-z", "lei-z", lei.solution, lang="pt")
    assert ok.correct
    assert not ws.check("projeto-z", "lei-z", lei.starter, lang="pt").correct
    assert not ws.check("projeto-z", "lei-z", maglev.law.example("pabst-inner"), lang="pt").correct


# ---------------------------------------------------------------- the computation delay
def test_the_delay_destabilizes_the_deadbeat_into_a_limit_cycle():
    e = explain(WS, "atraso", "z-atraso")
    assert "Acima de 1" in e and "a tensão batendo de +50 a −50 V" in e and "ciclo-limite" in e
    c = cfg("atraso")
    assert C["zdomain_max_abs_z"](c, "deadbeat", 1) > 1.0 and C["zdomain_max_abs_z"](c, "deadbeat", 0) < 1e-6
    r = cached_simulate(with_overrides(c, {"law.source": zd.pi_law("deadbeat"), "law.output": "v"}))
    t, v = r.signals["t"], r.signals["v"]
    late = t > 0.02
    assert v[late].max() == pytest.approx(50.0) and v[late].min() == pytest.approx(-50.0)
    with pytest.raises(AnswerError, match="does not settle"):
        C["zdomain_law_step"](c, "deadbeat", False, "settling_samples")
    assert "que a tese despreza (seção 2.1, Isermann)" in e
    assert "este pode ser desprezado" in seed("000")


def test_the_predictor_costs_one_sample_and_passes_with_the_delay(ws):
    e = explain(WS, "atraso", "lei-atraso")
    assert "uma amostra a mais de acomodação, em troca da estabilidade" in e
    c = cfg("atraso")
    # nominal predictor loop: the deadbeat's poles and one more at 0
    with_pred = C["zdomain_law_step"](c, "deadbeat", True, "settling_samples")
    without = C["zdomain_law_step"](cfg("projeto-z"), "deadbeat", False, "settling_samples")
    assert with_pred - without == pytest.approx(1.0, abs=0.1)
    lei = next(x for x in ws.step("atraso").questions if x.id == "lei-atraso")
    assert lei.solution.strip() == zd.pi_law("deadbeat", predictor=True).strip()
    assert ws.check("atraso", "lei-atraso", lei.solution, lang="pt").correct
    assert not ws.check("atraso", "lei-atraso", zd.pi_law("deadbeat"), lang="pt").correct
    assert not ws.check("atraso", "lei-atraso", maglev.law.example("pabst-inner"), lang="pt").correct


def test_pi_pole_placement_places_arbitrary_poles():
    a, b = zd.first_order_zoh(0.5, 0.0617, 5e-4)
    for z1, z2 in ((0.0, 0.0), (0.5, 0.2), (a, 0.0)):
        q0, q1 = zd.pi_pole_placement(a, b, z1, z2)
        assert sorted(np.real(zd.pi_closed_loop_poles(a, b, q0, q1))) == pytest.approx(sorted([z1, z2]), abs=1e-7)
