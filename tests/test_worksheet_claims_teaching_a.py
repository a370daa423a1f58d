"""Teaching, and no answer obtained without the work, for worksheets 1, 2, 2b and 3.

Each worksheet has a graded prediction before the lab shows the result (``predicts``), a measurement whose
tolerance excludes the predicted value, and the "why" graded as a choice among explanations. Each test finds
the sentence or the question in the worksheet (a reworded claim fails here) and recomputes what it says with
the engine: the pair's numbers, the right explanation and that the distractors are wrong where the lab can
say so, the model's decisions and the six places where the lab does not reproduce the thesis.
"""

import math
import re

import numpy as np
import pytest

import maglev
from maglev.config import with_overrides
from maglev.labs.compute import COMPUTATIONS, cached_simulate
from maglev.labs.core import load_worksheet
from maglev.plant import PabstParams

from tests.test_worksheet_claims_coverage import LABS, header, question, text
from tests.test_worksheet_claims_issue27 import body, seed

P1, P2, P2B, P3 = "pabst-1-malha-aberta", "pabst-2-modelagem", "pabst-2b-sua-esfera", "pabst-3-linearizacao"


def ws(name: str):
    return load_worksheet(LABS / f"{name}.md")


def cfg(preset: str, **ov):
    return maglev.load_config(preset, overrides={k.replace("__", "."): v for k, v in ov.items()})


def window(r, a, b=None):
    t = r.signals["t"]
    return (t >= a) & (t <= (t[-1] if b is None else b))


def tol(q) -> float:
    return q.tolerance if q.tolerance is not None else (0.10 if q.kind == "measure" else 0.02)


def accepts(q, expected: float, typed: float) -> bool:
    """Would the question take ``typed`` for ``expected`` (its relative and absolute tolerances)?"""
    return abs(typed - expected) <= tol(q) * abs(expected) + (q.abs_tolerance or 0.0)


def q_of(w, step: str, qid: str):
    return w.questions[(step, qid)].q


def expected(w, step: str, qid: str):
    return w.questions[(step, qid)].expected


# ---------------------------------------------------------------- every summary's count and time
@pytest.mark.parametrize("name", [P1, P2, P2B, P3])
def test_the_summary_counts_the_questions_it_estimates_the_time_of(name):
    """'N perguntas (M medidas no laboratório, K ...)': N and M are the worksheet's; the minutes cover at least
    reading (5 min) + 2 min per computed or chosen question + 4 per measured one + 8 per text (the brief's rule)."""
    h = header(name)
    qs = [q for s in h["steps"] for q in s.get("questions", [])]
    kinds = [q["kind"] for q in qs]
    for lang, words in (("pt", ("perguntas", "medidas", "min")), ("en", ("questions", "measured", "min"))):
        s = h["summary"][lang]
        m = re.search(rf"(\d+) {words[0]} \((\d+) {words[1]}", s)
        assert m, s
        assert int(m.group(1)) == len(qs) and int(m.group(2)) == kinds.count("measure")
        minutes = int(re.search(r"(\d+) min\.$", s).group(1))
        floor = 5 + 4 * kinds.count("measure") + 8 * kinds.count("text") + 2 * sum(k in ("number", "choice") for k in kinds)
        assert floor <= minutes <= 1.5 * floor + 10, (minutes, floor)
    choices = re.search(r"(\d+) (escolhas|previsões e explicações a escolher)", h["summary"]["pt"])
    if choices:
        assert int(choices.group(1)) == kinds.count("choice")


@pytest.mark.parametrize("name", [P1, P2, P2B, P3])
def test_each_worksheet_has_a_graded_prediction_before_its_measurement(name):
    w = ws(name)
    order = [(s.id, q) for s in w.header.steps for q in s.questions]
    place = {f"{sid}/{q.id}": n for n, (sid, q) in enumerate(order)}
    pairs = [(n, sid, q) for n, (sid, q) in enumerate(order) if q.predicts]
    assert pairs
    for n, sid, q in pairs:
        target = q.predicts if "/" in q.predicts else f"{sid}/{q.predicts}"
        assert place[target] > n
        tq = order[place[target]][1]
        assert tq.kind in ("measure", "number", "choice")
        if q.kind == "number":  # the measurement refuses the predicted value
            assert not accepts(tq, expected(w, *target.split("/")), expected(w, sid, q.id)), target


# ---------------------------------------------------------------- pabst-1: the linear prediction and the run
def _p1(**ov):
    return cfg("pabst-open-loop", **{"initial__x": 0.0199, "inner__open_loop_x_e": 0.02, **ov})


def _lam(p, x_e=0.02):
    return math.sqrt(2 * (p.g - p.f_e / p.m) / x_e)


def test_p1_the_linear_prediction_passes_its_question_and_fails_the_measurement():
    w = ws(P1)
    pred, meas = q_of(w, "instavel", "tempo-previsto"), q_of(w, "instavel", "tempo")
    assert pred.predicts == "tempo" and meas.kind == "measure" and meas.readout == "contact_time"
    c = _p1()
    p = PabstParams.from_config(c.plant)
    t_lin = math.acosh((0.02 - p.x_min) / 1e-4) / _lam(p)
    t_run = expected(w, "instavel", "tempo")
    assert t_run == pytest.approx(COMPUTATIONS["contact_time"](c))
    assert round(t_lin, 3) == 0.186 and round(t_run, 3) == 0.170
    assert expected(w, "instavel", "tempo-previsto") == pytest.approx(t_lin)  # graded against the linear model
    assert not accepts(pred, t_lin, t_run)  # the run's value, read before predicting, is not the prediction
    assert not accepts(meas, t_run, t_lin) and not accepts(meas, t_run, round(t_lin, 2))  # and refused as a reading
    assert accepts(meas, t_run, round(t_run, 3))
    e = question(P1, "instavel", "tempo-previsto")["explain"]
    assert f"cerca de {round(t_lin, 2):.2f}".replace(".", ",") + " s" in e["pt"] and f"about {round(t_lin, 2):.2f} s" in e["en"]
    assert "15 %" not in e["pt"]  # the grading of the prediction is not told: it said the run lies within 15 %


def test_p1_earlier_because_the_force_is_convex_not_drag_nor_buoyancy_nor_the_current():
    q = question(P1, "instavel", "por-que-antes")
    assert q["answer"] == "curvatura" and "cresce mais depressa que a reta tangente em $x_e$" in next(c for c in q["choices"] if c["id"] == "curvatura")["label"]["pt"]
    c = _p1()
    p = PabstParams.from_config(c.plant)
    ie = p.i_e(0.02)
    xs = np.linspace(p.x_min, 0.0199, 50)
    force = p.k * (ie / xs) ** 2
    tangent = p.k * (ie / 0.02) ** 2 - 2 * p.k * ie ** 2 / 0.02 ** 3 * (xs - 0.02)
    assert np.all(force > tangent)  # above its tangent: more upward pull than the linear model's
    t_run = COMPUTATIONS["contact_time"](c)
    assert COMPUTATIONS["contact_time"](_p1(plant__drag="none")) <= t_run  # drag delays the contact, never hastens it
    assert COMPUTATIONS["hover_acceleration"](c) == pytest.approx(-(p.g - p.f_e / p.m))  # buoyancy is in lambda^2
    r = cached_simulate(c, 0.5)
    m = window(r, 0.0, 0.165)
    assert np.max(r.signals["i"][m]) <= ie * (1 + 1e-9)  # the current does not grow on the way up


def test_p1_the_current_ends_slightly_below_ie_by_the_emf_and_the_reading_refuses_ie():
    w = ws(P1)
    assert q_of(w, "corrente", "i-prevista").predicts == "i-final"
    assert question(P1, "corrente", "i-prevista")["answer"] == "pouco-abaixo"
    assert question(P1, "corrente", "i-por-que")["answer"] == "fem"
    c = _p1()
    p = PabstParams.from_config(c.plant)
    ie = p.i_e(0.02)
    i_end = expected(w, "corrente", "i-final")
    assert 0.99 * ie < i_end < ie  # within 1 %, below
    meas = q_of(w, "corrente", "i-final")
    assert not accepts(meas, i_end, ie) and not accepts(meas, i_end, round(ie, 2))  # i_e is refused
    assert accepts(meas, i_end, float(f"{i_end:.4g}"))  # the panel's four digits are taken
    r = cached_simulate(c, 0.5)
    m = window(r, 0.12, 0.165)
    assert np.all(r.signals["v"][m] == pytest.approx(COMPUTATIONS["equilibrium_voltage"](c, x_e=0.02)))  # v stays at v_e
    assert np.all(r.signals["c"][m] < 0) and np.all(r.signals["e_a"][m] < 0)  # rising: the EMF opposes v
    assert "um pouco abaixo" not in body(P1).split("::: modelo-e-fonte pt")[0]  # the texts do not answer it
    assert "quase não muda" not in text(P1).split('id = "i-final"')[0]


def test_p1_ten_times_the_deviation_comes_earlier_by_ln10_over_lambda():
    w = ws(P1)
    assert q_of(w, "modelo-e-fonte", "x0-prevista").predicts == "t-19"
    assert question(P1, "modelo-e-fonte", "x0-prevista")["answer"] == "parcela"
    c = _p1()
    p = PabstParams.from_config(c.plant)
    t199 = COMPUTATIONS["contact_time"](c)
    t190 = expected(w, "modelo-e-fonte", "t-19")
    assert t190 == pytest.approx(COMPUTATIONS["contact_time"](_p1(initial__x=0.019)))
    assert t199 - t190 == pytest.approx(math.log(10) / _lam(p), rel=0.02)  # the nearly fixed amount
    lin = [math.acosh((0.02 - p.x_min) / d) / _lam(p) for d in (1e-4, 1e-3)]
    assert lin[0] - lin[1] == pytest.approx(math.log(10) / _lam(p), rel=0.01)
    meas = q_of(w, "modelo-e-fonte", "t-19")
    for wrong in (t199, t199 / 10, t199 + (t199 - t190)):  # the same, ten times earlier, later
        assert not accepts(meas, t190, wrong)


def test_p1_the_model_decides_what_figure_11_does_not_say():
    b = body(P1)
    assert "a tese mostra a Figura 11 sem dizer de onde a esfera parte nem qual tensão a bobina recebe" in b
    assert "o laboratório escolheu $x(0) = 19{,}9$ mm e a $v_e$ de 20 mm" in b and "the lab chose $x(0) = 19.9$ mm" in b
    thesis = seed("000")
    fig11 = thesis[thesis.index("O comportamento da planta pode ser observado"):thesis.index("3.2 Sistema de controle")]
    assert "19,9" not in fig11 and "x(0)" not in fig11 and "tensão" not in fig11  # the thesis gives neither
    c = _p1()
    assert c.initial.x == pytest.approx(0.0199) and c.inner.open_loop_x_e == pytest.approx(0.02)
    # "a mesma semente dá os mesmos números; outra semente, outros" (with sensor noise on)
    assert "a mesma semente dá os mesmos números; outra semente, outros" in b
    noisy = {"reference.kind": "constant", "reference.mean": 0.02, "initial.x": 0.02, "disturbance.noise_x": 1e-5}

    def p_ex(s):
        return maglev.simulate("pabst-pid", duration=0.3, overrides={**noisy, "disturbance.seed": s}).metrics["P_ex"]

    assert p_ex(0) == p_ex(0) and p_ex(0) != p_ex(1)
    assert cfg("pabst-open-loop").disturbance.noise_x == 0.0 and cfg("pabst-open-loop").disturbance.noise_i == 0.0
    # "no trabalho de Specht, a planta não-linear inteira, que o laboratório construiu": its operating point
    assert "a planta não-linear inteira, que o laboratório construiu" in b
    sp = cfg("specht-state-feedback")
    assert COMPUTATIONS["specht_operating_point"](sp, what="p0") * 1e3 == pytest.approx(80.2, abs=0.05)
    assert COMPUTATIONS["specht_operating_point"](sp, what="i0") == pytest.approx(1.40, abs=0.005)


def _line(f0, x_filter):
    c = cfg("pabst-pid", reference__kind="constant", reference__mean=0.02, initial__x=0.02, sampling__f0=f0,
            outer__x_filter=x_filter)
    return cached_simulate(c, 1.0)


def test_p1_six_places_where_the_lab_does_not_reproduce_the_thesis():
    """Figs. 21, 30, 33, 34, Table 2's D3 at 1 kHz and the x filter: the thesis's words, then the lab's run."""
    from maglev.analysis import dominant_frequency
    from maglev.labs.compute.reproductions import REPRODUCTIONS

    b = body(P1)
    assert ("as Figuras 21, 30, 33 e 34, a Discretização 3 a 1 kHz da Tabela 2 e o efeito do filtro de $x$" in b
            and "Figures 21, 30, 33 and 34, Discretization 3 at 1 kHz in Table 2, and the effect of the $x$ filter" in b)
    thesis = seed("000")
    # Figure 21: no attenuated band, says the thesis; the lab's closed loop attenuates below 100 Hz
    assert "Não há uma banda em que a perturbação seja atenuada" in thesis
    inner = cfg("pabst-inner", sampling__f0=2000.0, inner__discretization=2)
    assert COMPUTATIONS["disturbance_gain_db"](inner, f_lo=1.0, f_hi=100.0, duration=0.5) < -10.0
    # Figure 30: at 2 kHz a 500 Hz fundamental in c(t); the lab's c is quiet at 2 kHz without the x filter
    assert "o espectro é composto por uma componente fundamental em 500 Hz" in thesis
    quiet, loud = _line(2000.0, False), _line(1000.0, False)
    m = window(quiet, 0.3)
    assert np.std(quiet.signals["c"][m]) < 1e-3 * np.std(loud.signals["c"][m])
    # the x filter: with it the oscillation "não se sustenta"; in the lab at 1 kHz the line stays
    assert "a perturbação causada pelas atrasos de amostragem não se sustenta" in thesis
    filt = _line(1000.0, True)
    m = window(filt, 0.3)
    assert dominant_frequency(filt.signals["t"][m], filt.signals["c"][m], f_min=20.0) > 200.0
    assert np.std(filt.signals["c"][m]) > 0.1 * np.std(loud.signals["c"][window(loud, 0.3)])
    # Figure 33: the oscillation grows with the position until it destabilizes; the lab's is not monotonic, no loss
    assert "A oscilação do sinal x(t) cresce de acordo com a posição da esfera até que esta é novamente desestabilizada" in thesis
    p2p = []
    for ref in (0.02, 0.03, 0.04, 0.05, 0.06):
        r = cached_simulate(cfg("pabst-pid", sampling__f0=1000.0, reference__kind="constant", reference__mean=ref,
                                initial__x=ref), 1.0)
        p2p.append(float(np.ptp(r.signals["x"][window(r, 0.5)])))
        assert r.metrics["contacts"] == 0
    assert not all(a <= b_ for a, b_ in zip(p2p, p2p[1:]))
    # Figure 34: twice the voltage, less oscillation in every case; the lab at 20 mm, 1 kHz: more
    assert "Em todos os casos o sinal x(t) se tornou menos oscilatório" in thesis

    def peak(v_max):
        r = cached_simulate(cfg("pabst-pid", sampling__f0=1000.0, reference__kind="constant", reference__mean=0.02,
                                initial__x=0.02, limits__v_max=v_max), 1.0)
        return float(np.max(np.abs(r.signals["e_x"][window(r, 0.5)])))

    assert peak(100.0) > 2 * peak(50.0)
    # Table 2: Discretization 3 is the thesis's best at 1 kHz and the lab's worst
    p5 = load_worksheet(LABS / "pabst-5-malha-interna.md")
    rows = {(r[0], r[1]): r for r in REPRODUCTIONS["pabst-table-2"](p5.config("discretizacoes", {}, {}))["rows"]}
    printed = {k: float(str(r[2]).replace(",", ".")) for k, r in rows.items()}
    assert printed[(3, 1.0)] == min(printed[(d, 1.0)] for d in (1, 2, 3))
    assert rows[(3, 1.0)][3] == max(rows[(d, 1.0)][3] for d in (1, 2, 3))


def test_p1_reading_the_model_against_the_source_is_graded():
    q = question(P1, "modelo-e-fonte", "leitura")
    assert q["answer"] == "condicoes" and len(q["choices"]) == 4
    e = q["explain"]["pt"]
    assert "confira primeiro se as condições são as mesmas" in e and "sem ajustar o modelo" in e
    # the texts before it do not give the rule away
    assert "confira primeiro" not in body(P1).split("::: modelo-e-fonte en")[0]


# ---------------------------------------------------------------- pabst-2: the PID said before its kick, the drag
def test_p2_the_kick_paragraph_says_what_a_pid_is_first_and_the_text_gives_no_verdict():
    b = body(P2)
    first_pid = b.index("PID")
    assert b[first_pid - 40:first_pid + 120].count("proporcional, integral e derivativo") == 1
    assert b.index("parte derivativa do PID responde à variação do erro") < b.index("A parte derivativa vê esse salto")
    assert "é a corrente de equilíbrio da eq. 60" not in b and "is the equilibrium current of eq. 60" not in b
    assert "Leia a corrente média e compare-a com a eq. 60" in b
    h = text(P2).split("+++")[1]
    assert h.index("PID") > h.index('id = "forca"') if "PID" in h else True  # no PID in a question before the step


def test_p2_stokes_prediction_is_refused_as_the_reading_and_the_transition_explains_it():
    w = ws(P2)
    assert q_of(w, "arrasto", "fd-stokes").predicts == "senoide/fd-pico"
    c = w.config("senoide", {}, {})
    assert c.reference.kind == "sine"
    c_peak = 2 * math.pi * c.reference.frequency * c.reference.amplitude
    assert question(P2, "arrasto", "fd-stokes")["answer"]["args"]["c"] == pytest.approx(c_peak, rel=1e-12)
    assert round(c_peak, 4) == 0.0628
    stokes = COMPUTATIONS["drag_force"](c, c=c_peak, model="stokes") * 1e3
    assert expected(w, "arrasto", "fd-stokes") == pytest.approx(stokes)
    measured = expected(w, "senoide", "fd-pico")
    assert not accepts(q_of(w, "senoide", "fd-pico"), measured, stokes)
    assert "passa de duas vezes a previsão de Stokes" in question(P2, "senoide", "fd-por-que")["prompt"]["pt"]
    assert measured / stokes > 2
    re_peak = COMPUTATIONS["reynolds"](c, c=c_peak)
    assert round(re_peak, -1) == 30 and COMPUTATIONS["drag_regime"](c, c=c_peak) == "transition"
    e = question(P2, "senoide", "fd-por-que")["explain"]["pt"]
    assert "$R_e \\approx 30$" in e and "anda um pouco mais devagar que a referência" in e
    r = cached_simulate(c, 1.0)
    assert 0.9 * c_peak < np.max(np.abs(r.signals["c"][window(r, 0.25)])) < c_peak  # close to it, no overshoot
    assert "a velocidade da esfera chega\nperto da velocidade de pico da referência" in text(P2)
    assert question(P2, "senoide", "fd-por-que")["answer"] == "transicao"
    # the ratio to the weight, "cerca de 10 mN": order 1e-5
    weight = COMPUTATIONS["weight"](c) * 1e3
    assert round(weight) == 10 and "(cerca de 10 mN)" in question(P2, "senoide", "fd-peso")["prompt"]["pt"]
    assert round(math.log10(measured / weight)) == -5 and question(P2, "senoide", "fd-peso")["answer"] == "e-5"
    assert "Quantas vezes" not in text(P2)  # the compare is a graded choice now


# ---------------------------------------------------------------- pabst-2b: the start the lab chose
def test_p2b_the_start_at_20_mm_pulls_some_spheres_to_the_coil_by_the_jump_not_the_mass():
    w = ws(P2B)
    h = header(P2B)
    assert q_of(w, "equilibrio", "partida").predicts == "contatos"
    assert question(P2B, "equilibrio", "partida-por-que")["answer"] == "salto"
    lo, hi = h["vary"]["plant.mass"]["scale"]
    m0 = cfg("pabst-pid").plant.mass
    assert cfg("pabst-pid").initial.x == pytest.approx(0.02)  # the preset's start, whatever the draw
    assert "(a tese não diz de onde parte)" in question(P2B, "equilibrio", "partida")["prompt"]["pt"]
    # the thesis: zero initial conditions "com exceção da posição da esfera", which it does not give
    assert "Todas as simulações serão realizadas com condições iniciais nulas, com exceção da posição da esfera" in seed("000")
    assert cfg("pabst-pid").initial.filters == "steady"  # and the lab's filters do not start at zero either
    contacts = {}
    for x_e in h["vary"]["reference.mean"]["among"]:
        seen = set()
        for s in (lo, hi):
            values = {"plant.mass": float(f"{m0 * s:.3g}"), "reference.mean": x_e}
            n = w.expected("equilibrio", "contatos", None, values)
            assert w.expected("equilibrio", "partida", None, values) == ("yes" if n > 0.5 else "no")
            seen.add(n)
        assert len(seen) == 1, (x_e, seen)  # the mass does not decide
        contacts[x_e] = seen.pop()
    assert contacts[0.02] == 0 and contacts[0.0175] == 0 and contacts[0.0225] > 0  # 2,5 mm: up no, down yes
    assert contacts[0.015] > 0 and contacts[0.025] > 0
    pid = cfg("pabst-pid")  # the distractor "acima de 2 A a bobina sempre puxa": spheres below 2 A touch too
    assert "acima de 2 A" in text(P2B)
    assert COMPUTATIONS["equilibrium_current"](pid, x_e=0.0225) < 2.0 and COMPUTATIONS["equilibrium_current"](pid, x_e=0.015) < 2.0
    c = w.config("equilibrio", {}, {})
    assert c.disturbance.noise_x == 0.0 and c.disturbance.noise_i == 0.0  # "Não há ruído nesta corrida"
    for x_e in (0.015, 0.025):  # "Uma partida em x(0) = x_e não teria salto"
        r = cached_simulate(with_overrides(c, {"reference.mean": x_e, "initial.x": "reference"}), 1.0)
        assert r.metrics["contacts"] == 0
    e = question(P2B, "equilibrio", "partida-por-que")["explain"]["pt"]
    assert "a massa (de 0,85 a 1,15 vez a da tese) não muda se há contato" in e and (lo, hi) == (0.85, 1.15)
    assert "Para baixo ele é pior que para cima" in e and "Não há ruído nesta corrida" in e
    assert "Deve concordar" not in text(P2B)  # the prompt no longer gives the verdict


# ---------------------------------------------------------------- pabst-3: the wrong mass, the x filter, Isermann
def test_p3_the_wrong_mass_moves_u_not_the_position_and_the_prediction_is_graded():
    w = ws(P3)
    pred, meas = q_of(w, "modelo-errado", "u-previsto"), q_of(w, "modelo-errado", "u-medido")
    assert pred.predicts == "u-medido" and question(P3, "modelo-errado", "u-previsto")["answer"] == "mais-negativo"
    c = w.config("modelo-errado", {}, {})
    p = PabstParams.from_config(c.plant)
    m_c = c.compensator.mass
    naive = -(p.g - p.f_e / p.m)
    u = expected(w, "modelo-errado", "u-medido")
    assert u == pytest.approx(naive * p.m / m_c, rel=0.01) and u < naive  # more negative
    assert not accepts(meas, u, naive)  # "igual" is refused as the reading
    r = cached_simulate(c, 2.0)
    assert np.mean(r.signals["i"][window(r, 0.6, 1.0)]) == pytest.approx(p.i_e(0.02), rel=1e-3)  # the same current
    assert np.mean(r.signals["u"][window(r, 1.5, 2.0)]) == pytest.approx(u, rel=0.005)  # not a transient
    assert expected(w, "modelo-errado", "erro-pid") == "no"  # no position error: the 'erro' distractor is wrong
    assert question(P3, "modelo-errado", "u-por-que")["answer"] == "mesma-corrente"
    assert "u = -(g - f_e/m)\\, m/m_c" not in text(P3).split('id = "u-por-que"')[0]  # no hint gives it before


def test_p3_the_x_filter_attenuates_250_hz_the_line_is_the_current_loops():
    w = ws(P3)
    assert question(P3, "amostragem", "filtro-por-que")["answer"] == "malha-corrente"
    e = question(P3, "amostragem", "filtro-por-que")["explain"]["pt"]
    assert "$\\tau \\approx 4{,}6$ ms" in e and "de 250 para 267 Hz" in e
    c = cfg("pabst-pid", sampling__f0=1000.0)
    tau = maglev.design_report(c).gains["outer"]["tau_x"]
    assert round(tau * 1e3, 1) == 4.6
    assert 20 * math.log10(1 / abs(1 + 2j * math.pi * 250.0 * tau)) < -10.0  # it does attenuate 250 Hz
    assert maglev.design_report(c).figures["inner_max_abs_z"] > 1.0
    # the explanations before it do not give the cause
    for qid in ("f-dominante", "com-filtro"):
        ex = question(P3, "amostragem", qid)["explain"]
        assert "instável" not in ex["pt"] and "unstable" not in ex["en"]
    assert w.questions[("amostragem", "com-filtro")].expected == "yes"


def test_p3_isermanns_three_advantages_quoted_and_the_emf_is_the_first():
    thesis = seed("000")
    for quote in ("Perturbações que atuam sobre o subprocesso G_{Pu2} são controlados pelo controle auxiliar antes que afetem o sinal de saída y_1",
                  "incertezas estruturadas no subprocesso G_{Pu2} são atenuadas",
                  "O sinal de saída y_1 tem o regime transiente reduzido se o laço de controle auxiliar conduz a modos de frequência mais altos do que os presentes no subprocesso G_{Pu2}"):
        assert quote in thesis
    b = body(P3)
    assert "A tese (seção 1.2, Figura 6) justifica a cascata com Isermann (1997)" in b
    assert "Sistema de controle interconectado em cascata (adaptado de ISERMANN, 2013)" in thesis
    q = question(P3, "separacao", "isermann")
    assert q["answer"] == "perturbacao"
    c = cfg("pabst-pid")
    # the EMF enters the coil's equation (eq. 59): di/dt = (v - R i + 2k i c / x^2) / L
    p = PabstParams.from_config(c.plant)
    assert c.inner.settling_time == pytest.approx(0.01) and c.outer.settling_time == pytest.approx(0.1)
    coil = COMPUTATIONS["gvi_pole"](c)  # R / L(D/2): the coil alone
    assert coil < 0.2 * 4.0 / c.inner.settling_time  # the closed current loop's modes are much faster (rubric 3)
    t = text(P3)
    assert "rubric.pt" in t and "rubric.en" in t and 'kind = "text"' in t
    r = question(P3, "separacao", "isermann-levitacao")["rubric"]["pt"]
    assert "$e_a = 2k\\,ic/x^2$" in r and "$L(x)$" in r and "polo $R/L$" in r
    assert p.R > 0
