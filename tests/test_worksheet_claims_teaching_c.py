"""Teaching, for pabst-6, pabst-6b and pabst-7: the predictions graded before the runs, the "why"
questions turned into choices among explanations (or hand-graded texts with a rubric), the reasoning moved
out of the texts a student reads before answering, and the claims those new explanations make.

As in tests/test_worksheet_claims_issue27.py, each test finds the sentence (a reworded claim fails here
too) and recomputes its number or trend from the engine, on the step's own configuration.
"""

import math
import re
import tomllib

import numpy as np
import pytest

import maglev
from maglev.config import with_overrides
from maglev.design.pabst_paper import TABLE_3, square_throw
from maglev.labs.compute import COMPUTATIONS, cached_design, cached_simulate
from maglev.labs.core import load_worksheet
from maglev.measurements import measure

from tests.test_worksheet_claims_coverage import LABS, question, text
from tests.test_worksheet_claims_issue27 import P6, P6B, P7, body, explain, flat, seed

MINE = (P6, P6B, P7)


def ws(name):
    return load_worksheet(LABS / f"{name}.md")


def head(name) -> dict:
    return tomllib.loads(text(name).split("+++")[1])


def step_text(name: str, step: str) -> str:
    """The Markdown a student reads at the top of a step (both languages), line breaks folded."""
    b = body(name)
    out = []
    for lang in ("pt", "en"):
        m = re.search(rf"::: {step} {lang} (.*?)(?=::: |\Z)", b)
        out.append(m.group(1) if m else "")
    return " ".join(out)


def printed(s: str) -> float:
    return float(s.replace(",", "."))


def events(r, code=1):
    """Times the recorded contact signal turns to ``code`` (1: the coil face), as the panel counts them."""
    t, c = r.signals["t"], (np.asarray(r.signals["contact"]) == code).astype(int)
    return t[1:][np.diff(c) == 1]


def engine_touches(r, x_min):
    """Times the sphere reaches the face, at the recorded samples: the engine's own count also sees touches
    shorter than a recording interval, which leave x at the face for a sample or two."""
    t, x = r.signals["t"], r.signals["x"]
    on = (x <= x_min + 1e-6).astype(int)
    return t[1:][np.diff(on) == 1]


# ---------------------------------------------------------------- every worksheet: the predictions
def _order(name):
    return [(s["id"], q["id"], q) for s in head(name)["steps"] for q in s["questions"]]


@pytest.mark.parametrize("name", MINE)
def test_each_worksheet_grades_a_prediction_before_its_measurement(name):
    order = _order(name)
    place = {f"{s}/{q}": n for n, (s, q, _) in enumerate(order)}
    pairs = [(n, s, q) for n, (s, _, q) in enumerate(order) if q.get("predicts")]
    assert pairs, f"{name}: no prediction"
    w = ws(name)
    for n, s, q in pairs:
        target = q["predicts"] if "/" in q["predicts"] else f"{s}/{q['predicts']}"
        assert place[target] > n  # the measurement comes after
        m = order[place[target]][2]
        assert m["kind"] in ("measure", "number", "choice")
        if q["kind"] == "number" and m["kind"] in ("measure", "number"):
            # the measurement's tolerance must exclude the predicted value
            pred = w.expected(s, q["id"])
            meas = w.expected(*target.split("/"))
            scale = m.get("answer", {}).get("scale", 1.0) / q.get("answer", {}).get("scale", 1.0)
            tol = m.get("tolerance", 0.10 if m["kind"] == "measure" else 0.02)
            assert abs(pred * scale - meas) > tol * abs(meas) + m.get("abs_tolerance", 0.0), (q["id"], pred, meas)
    # the estimate says what it counts (reading, runs, written or computed answers)
    assert re.search(r"leitura.*\d+ corridas.*Duração estimada: cerca de \d+ min\.$", head(name)["summary"]["pt"])
    assert re.search(r"reading.*\d+ .*runs.*Estimated time: about \d+ min\.$", head(name)["summary"]["en"])


@pytest.mark.parametrize("name", MINE)
def test_each_worksheet_grades_its_reasoning(name):
    """At least one "why" as a choice among explanations (a fixed answer) or a hand-graded text with a rubric."""
    qs = [q for _, _, q in _order(name)]
    why = [q for q in qs if q["kind"] == "choice" and isinstance(q.get("answer"), str) and len(q["choices"]) >= 3]
    texts = [q for q in qs if q["kind"] == "text"]
    assert why or texts
    for q in texts:
        assert q.get("rubric", {}).get("pt") and q["rubric"].get("en"), q["id"]


# ---------------------------------------------------------------- pabst-6, step pd
def test_pabst6_the_pd_prediction_and_its_why():
    w = ws(P6)
    q = question(P6, "pd", "pd-prever")
    assert q["predicts"] == "erro-pd-medido" and q["answer"]["less_than"] == -0.0001
    assert q["answer"]["window"] == question(P6, "pd", "erro-pd-medido")["answer"]["window"]
    assert "maior que 0,1 mm (em módulo)" in q["prompt"]["pt"] and "larger than 0.1 mm (in magnitude)" in q["prompt"]["en"]
    assert w.expected("pd", "pd-prever") == "yes"
    measured = w.expected("pd", "erro-pd-medido") / 1000.0
    assert measured < -1e-4  # negative: the sphere below the reference, so "less_than" reads "larger in magnitude"
    assert measured == pytest.approx(w.expected("pd", "erro-pd"), rel=1e-3)  # the formula confirms the run
    ids = [x["id"] for x in head(P6)["steps"][0]["questions"]]
    assert ids.index("erro-pd-medido") < ids.index("erro-pd") < ids.index("por-que-pd")  # measured, then computed
    # the reason is no longer in the step's text, which the student reads before answering
    assert "não a rejeitam" not in step_text(P6, "pd") and "do not reject it" not in step_text(P6, "pd")
    assert question(P6, "pd", "por-que-pd")["answer"] == "depois"
    e = explain(P6, "pd", "por-que-pd")
    assert "Em regime a derivada é nula e o filtro da referência tem ganho 1" in e
    # the derivative and the reference filter leave no steady error: a PD without the filter leaves the same
    c = w.config("pd", {}, {})
    r0 = cached_simulate(c)
    r1 = cached_simulate(with_overrides(c, {"reference.prefilter": "none"}))
    tail = lambda r: float(np.mean(r.signals["e_x"][r.signals["t"] >= 0.4]))  # noqa: E731
    assert tail(r1) == pytest.approx(tail(r0), rel=1e-3)


# ---------------------------------------------------------------- pabst-6, step margem
def test_pabst6_the_margin_prediction_and_its_why():
    w = ws(P6)
    q = question(P6, "margem", "pm-prever")
    assert q["predicts"] == "pm-simulada" and q["pick"] == "min"
    assert w.expected("margem", "pm-prever") == "com-filtro"
    d = cached_design(w.config("margem", {}, {})).figures
    designed = d["outer_bode"]["phase_margin_deg"]
    with_f = cached_design(w.config("margem", {"outer.x_filter": True}, {})).figures["outer_as_built"]["outer_sampled"]["phase_margin_deg"]
    without = cached_design(w.config("margem", {"outer.x_filter": False}, {})).figures["outer_as_built"]["outer_sampled"]["phase_margin_deg"]
    e = explain(P6, "margem", "por-que-margem")
    assert "Sem o filtro, a margem como simulada (cerca de 57°) não fica abaixo da projetada" in e
    assert "Without the filter the margin as simulated (about 57°) is not below the designed one" in e
    assert round(without) == 57 and without > designed > with_f
    assert question(P6, "margem", "por-que-margem")["answer"] == "fase"
    # the verdict left the step's text and its instructions
    st = step_text(P6, "margem") + " ".join(head(P6)["steps"][2]["do"]["pt"])
    assert "Um filtro mais rápido devolve a margem" not in st and "o filtro atrasa a fase" not in st
    assert "até a margem como simulada voltar" not in st


# ---------------------------------------------------------------- pabst-6, step amostragem: Table 3
def test_pabst6_table3_what_the_runs_show_about_f0():
    w = ws(P6)
    e = explain(P6, "amostragem", "por-que-f0", "pt")
    assert "de 1 para 4 kHz $P_{e_x}$ e $P_{f_d}$ mudam cerca de 2 % e $P_{e_a}$ cerca de 3 %" in e
    assert "enquanto $P_{e_i}$ cai cerca de 65 vezes" in e and "o laboratório reproduz a conclusão da tese" in e
    assert "de 1 para 2 kHz o nosso $P_{e_i}$ cai cerca de 56 vezes" in e and "cerca de 400 vezes" in e
    m = {f0: cached_simulate(w.config("amostragem", {"sampling.f0": f0}, {})).metrics for f0 in (1000.0, 2000.0, 4000.0)}
    c0 = w.config("amostragem", {}, {})
    assert c0.initial.filters == "zero" and c0.initial.x == pytest.approx(c0.plant.D / 2, abs=1e-5)  # the thesis's start
    change = {k: abs(m[1000.0][k] / m[4000.0][k] - 1) for k in ("P_ex", "P_fd", "P_ea")}
    assert round(change["P_ex"] * 100) == 2 and round(change["P_fd"] * 100) == 2 and round(change["P_ea"] * 100) == 3
    assert abs(m[1000.0]["P_ei"] / m[4000.0]["P_ei"] - 65) < 3
    assert abs(m[1000.0]["P_ei"] / m[2000.0]["P_ei"] - 56) < 2
    # the thesis's start dominates them: from 0.25 s on
    assert ("E a partida da tese domina esses números: a partir de 0,25 s, de 1 para 4 kHz $P_{e_x}$ muda cerca de"
            " 19 %, $P_{f_d}$ cerca de 12 % e $P_{e_a}$ cerca de 6 %, e $P_{e_i}$ cai cerca de 3400 vezes") in e
    assert "de 2 para 4 kHz nenhuma das outras três muda mais que 1 %" in e
    from maglev.analysis import signal_power

    def late(f0):
        r = cached_simulate(w.config("amostragem", {"sampling.f0": f0}, {}))
        t = r.signals["t"]
        k = t >= 0.25
        return {c: signal_power(t[k], r.signals[sig][k]) for c, sig in
                (("P_ex", "e_x"), ("P_ei", "e_i"), ("P_fd", "f_d"), ("P_ea", "e_a"))}
    p1, p2, p4 = late(1000.0), late(2000.0), late(4000.0)
    assert [round((p1[k] / p4[k] - 1) * 100) for k in ("P_ex", "P_fd", "P_ea")] == [19, 12, 6]
    assert round(p1["P_ei"] / p4["P_ei"], -2) == 3400
    assert all(abs(p2[k] / p4[k] - 1) < 0.01 for k in ("P_ex", "P_fd", "P_ea"))
    thesis = printed(TABLE_3[("sine", 1000)][1]) / printed(TABLE_3[("sine", 2000)][1])
    assert round(thesis, -2) == 400
    assert "A potência P_{e_i} é a única medida que varia significativamente" in seed("000")
    assert "também se mostraram insensíveis a frequência de amostragem" in seed("000")
    # the prediction and its measurement
    assert question(P6, "amostragem", "pei-max")["predicts"] == "pei-1k"
    assert w.expected("amostragem", "pei-max") == "f1k"
    assert w.expected("amostragem", "pei-1k") == pytest.approx(m[1000.0]["P_ei"])
    assert question(P6, "amostragem", "por-que-f0")["answer"] == "rapido"
    # the right option: unstable at 1 kHz (not slow), on the voltage limit
    c1 = w.config("amostragem", {"sampling.f0": 1000.0}, {})
    assert cached_design(c1).figures["inner_max_abs_z"] > 1.0
    r1 = cached_simulate(c1)
    assert np.mean(np.abs(r1.signals["v"][r1.signals["t"] > 0.2]) >= 0.999 * c1.limits.v_max) > 0.2
    assert "O ciclo-limite de 1 kHz oscila em centenas de hertz" in e
    f_cycle = measure(r1.signals, "dominant_frequency(i)", (0.2, 1.0))
    assert 100.0 < f_cycle < 500.0  # ~266 Hz, below the 500 Hz Nyquist frequency of 1 kHz


def test_pabst6_the_x_filter_at_2_khz_and_figure_30():
    w = ws(P6)
    q = question(P6, "amostragem", "pex-filtro")
    assert q["answer"]["simulate"] == "power(e_x)" and q["answer"]["window"] == [0.2, 1.0]  # the window it asks for
    e = explain(P6, "amostragem", "pex-filtro")
    assert "Cerca de $2\\times10^{-10}$ m² sem o filtro, contra cerca de $4{,}5\\times10^{-8}$ m² com ele" in e
    assert "mais de 200 vezes maior" in e and "menos de $10^{-8}$ da potência de $c$ fica acima de 100 Hz" in e
    off = w.expected("amostragem", "pex-filtro")
    on = w.expected("amostragem", "pex-filtro", extra={"outer.x_filter": True})
    assert round(off, 10) == pytest.approx(2e-10) and round(on * 1e8, 1) == 4.5 and on / off > 200
    c = w.config("amostragem", {"outer.x_filter": False}, {})
    assert COMPUTATIONS["band_power_fraction"](c, signal="c", f=100.0) < 1e-8
    assert "o espectro é composto por uma componente fundamental em 500 Hz" in seed("000")


# ---------------------------------------------------------------- pabst-6b, step tensao (Figure 34)
def test_pabst6b_the_voltage_prediction_measurement_and_why():
    w = ws(P6B)
    q = question(P6B, "tensao", "vmax-100")
    assert q["predicts"] == "pico-100" and "explain" not in q  # the numbers come after the measurements
    assert w.expected("tensao", "vmax-100") == "v100"
    p50, p100 = w.expected("tensao", "pico-50"), w.expected("tensao", "pico-100")
    assert round(p50, 2) == 0.02 and round(p100, 2) == 0.24
    e = explain(P6B, "tensao", "por-que-vmax", "pt")
    assert "Os ganhos e os polos não dependem de $v_{max}$" in e and "O modelo diz: mais tensão, mais oscilação" in e
    assert "A tese diz: menos oscilação e menor erro em todos os casos (Figura 34)" in e
    assert "o sinal x(t) se tornou menos oscilatório e o erro $e_x(t)$ foi diminuído" in seed("000")
    d50 = cached_design(w.config("tensao", {"limits.v_max": 50.0}, {}))
    d100 = cached_design(w.config("tensao", {"limits.v_max": 100.0}, {}))
    assert d50.gains["outer"]["kp"] == d100.gains["outer"]["kp"] and d50.gains["inner"]["kp"] == d100.gains["inner"]["kp"]
    assert d50.figures["inner_max_abs_z"] == d100.figures["inner_max_abs_z"] > 1.0  # unstable in both ("instavel" is wrong)
    assert question(P6B, "tensao", "por-que-vmax")["answer"] == "ciclo"
    assert "é instável (roteiro 5)" not in step_text(P6B, "tensao")  # the premise is recalled, not handed over


# ---------------------------------------------------------------- pabst-6b, step perfis: the drag prediction
def test_pabst6b_the_drag_prediction_is_outside_the_measurements_tolerance():
    w = ws(P6B)
    assert question(P6B, "perfis", "fd-previsto")["predicts"] == "fd-medido"
    assert question(P6B, "perfis", "fd-medido")["tolerance"] == 0.03
    pred, meas = w.expected("perfis", "fd-previsto") * 1e3, w.expected("perfis", "fd-medido")
    assert abs(pred - meas) / meas > 0.03  # "Cerca de 6 % abaixo": the prediction is not accepted as the measurement
    assert "comutações para cima" not in explain(P6B, "perfis", "perde")  # the next step's answer is not given here


# ---------------------------------------------------------------- pabst-6b, step degraus: the step decrement
def test_pabst6b_the_decrement_takes_the_sphere_to_the_coil_even_at_4_khz():
    w = ws(P6B)
    c = w.config("degraus", {}, {})
    assert c.sampling.f0 == 4000.0 and c.reference.prefilter == "none" and c.initial.x == pytest.approx(0.025)
    assert cached_design(c).figures["inner_max_abs_z"] < 1.0  # "a malha de corrente amostrada é estável"
    r = cached_simulate(c)
    s, t = r.signals, r.signals["t"]
    # the square: 25 mm, 15 mm at 0.25 s, 25 mm at 0.5 s, 15 mm at 0.75 s (the prompt of qual-troca)
    assert "troca em 0,25 s (para 15 mm), 0,5 s (para 25 mm) e 0,75 s (para 15 mm)" in question(P6B, "degraus", "qual-troca")["prompt"]["pt"]
    for t0, x0 in ((0.1, 0.025), (0.3, 0.015), (0.6, 0.025), (0.9, 0.015)):
        assert s["x_ref"][np.searchsorted(t, t0)] == pytest.approx(x0)
    assert w.expected("degraus", "prever-4k") == "yes"
    first = w.expected("degraus", "primeiro-contato")
    assert first == pytest.approx(measure(s, "contact_time", (0.0, 1.0)))  # what the panel reads
    assert w.expected("degraus", "qual-troca") == "sobe"
    e = explain(P6B, "degraus", "por-que-degrau", "pt")
    assert "o primeiro contato vem cerca de 31 ms depois do decremento de 0,25 s" in e
    assert round((first - 0.25) * 1e3) == 31
    assert "o PID pede $u \\approx -5000$ m/s² ($i_{ref}$ cerca de 46 A) e depois mais de 16 vezes $g$ para cima" in e
    k = int(np.searchsorted(t, 0.25)) + 1
    assert round(s["u"][k], -3) == -5000 and round(s["i_ref"][k]) == 46
    later = (t > 0.2503) & (t < 0.26)  # after the kick, which lasts one 0,25 ms sample
    assert 16 < -np.max(s["u"][later]) / c.plant.g < -np.min(s["u"][later]) / c.plant.g < 19
    # the contact after the increment at 0.5 s: square_throw's numbers
    assert "$u$ é cortado em 0 (a bobina não empurra), a amostra seguinte pede cerca de 27 A" in e
    assert "a esfera é lançada contra a bobina a cerca de 6,6 m/s, 12 ms depois" in e
    th = square_throw(s)
    assert th["t"] == pytest.approx(0.5, abs=1e-6) and th["clipped"]
    assert round(th["i_ref"]) == 27 and round(th["speed"], 1) == 6.6 and round(th["after"] * 1e3) == 12
    ev = events(r)
    assert 0.25 < ev[0] < 0.5 and 0.5 < ev[1] < 0.75
    # with the first-order filter: no contact on the panel, two brief touches the engine counts, after the decrements
    assert "o painel não mostra contato a 4 kHz, mas o motor ainda conta dois toques breves, um depois de cada decremento" in e
    rf = cached_simulate(with_overrides(c, {"reference.prefilter": "first_order"}))
    assert measure(rf.signals, "contacts", (0.0, 1.0)) == 0 and rf.metrics["contacts"] == 2
    touches = engine_touches(rf, c.plant.D / 2)
    assert len(touches) == 2 and 0.25 < touches[0] < 0.5 and 0.75 < touches[1]
    src = seed("000")
    assert ("O decremento em degrau do sinal de referência também desestabilizou a posição da esfera para"
            " frequências de amostragem mais altas") in src
    assert question(P6B, "degraus", "por-que-degrau")["answer"] == "freio"


# ---------------------------------------------------------------- pabst-7: conclusions from the runs
def test_pabst7_the_prefilter_prediction_and_the_conclusion_on_f0():
    w = ws(P7)
    q = question(P7, "desafio", "melhor")
    assert q["predicts"] == "contatos-hz" and "explain" not in q  # no count before the runs
    assert w.expected("desafio", "melhor") == "hz" and w.expected("desafio", "contatos-hz") == 0
    assert w.expected("desafio", "conclusao-f0") == "salto"
    e = explain(P7, "desafio", "conclusao-f0", "pt")
    assert "Sem filtro, a 4 kHz o painel ainda mostra dois contatos; o de primeira ordem deixa um a 2 kHz" in e

    def panel(**ov):
        r = maglev.simulate(w.config("desafio", ov, {}))
        return measure(r.signals, "contacts", (0.0, 1.0))
    assert panel(**{"reference.prefilter": "none", "sampling.f0": 4000.0}) == 2
    assert panel(**{"reference.prefilter": "first_order"}) == 1
    assert panel(**{"reference.prefilter": "none"}) == 3 and panel(**{"reference.prefilter": "hz"}) == 0


def test_pabst7_the_rubrics_numbers():
    w = ws(P7)
    r = question(P7, "desafio", "conclusao-ref")["rubric"]["pt"]
    assert "(no painel, 3, 1 e 0 a 2 kHz), e sem filtro continuam a 4 kHz (2)" in r
    assert "abaixo do impresso para a quadrada a 2 kHz ($3{,}4438\\times10^{-5}$)" in r
    assert w.expected("desafio", "pex-hz") < printed(TABLE_3[("square", 2000)][0])
    r2 = question(P7, "incerteza", "conclusoes")["rubric"]["pt"]
    assert "a senoide e a triangular seguidas sem contato a 2 e 4 kHz, com $P_{e_x}$ da ordem de $10^{-6}$ m²" in r2
    six = ws(P6)
    for kind in ("sine", "triangle"):
        for f0 in (2000.0, 4000.0):
            m = cached_simulate(six.config("amostragem", {"reference.kind": kind, "sampling.f0": f0}, {})).metrics
            assert m["contacts"] == 0 and 1e-6 <= m["P_ex"] < 1e-5
    assert "a quadrada sem filtro toca a bobina mesmo a 4 kHz" in r2
    assert "sem perder a levitação" in r2 and w.expected("incerteza", "continua") == "yes"
    r3 = question(P7, "incerteza", "por-que")["rubric"]["pt"]
    assert "o ganho da malha de posição fica multiplicado por $m_c/m = 2/3$" in r3
    assert "Nenhum dos dois PIDs" not in step_text(P7, "incerteza")  # the answer left the text


def test_pabst7_the_mass_prediction_is_outside_the_measurements_tolerance():
    w = ws(P7)
    assert question(P7, "incerteza", "pico-prever")["predicts"] == "pico-ex"
    assert w.expected("incerteza", "pico-prever") == "m15"
    m1 = w.expected("incerteza", "pico-ex", extra={"disturbance.mass_factor": 1.0})
    m15 = w.expected("incerteza", "pico-ex")
    tol = question(P7, "incerteza", "pico-ex")["tolerance"]
    assert m15 > m1 and abs(m1 - m15) > tol * m15  # the design mass's peak is not accepted for the heavier one


# ---------------------------------------------------------------- the texts read before answering
def test_the_step_texts_do_not_hand_over_the_later_answers():
    six_b = step_text(P6B, "degraus")
    assert "decremento" not in six_b and "decrement" not in six_b  # qual-troca asks which jump
    assert "não foi suficiente para o seguimento de referência de onda quadrada" in six_b
    assert "A frequência de amostragem $f_0 = 1,0$ kHz não foi suficiente para o seguimento de referência de onda quadrada" in seed("000")
    seven = step_text(P7, "desafio")
    assert "impulso" not in seven and "impulse" not in seven  # the cause is the conclusion the student writes
    assert "ponderação da referência" not in seven


def test_a_window_the_lab_can_read_ends_before_the_run():
    """The pd step's run stops at 0,5 s; a measurement window must end before it for the student (and the walk,
    which waits until the run passes the window) to read it."""
    w = ws(P6)
    dur = w.config("pd", {}, {}).duration
    for qid in ("pd-prever", "erro-pd-medido"):
        assert question(P6, "pd", qid)["answer"]["window"][1] < dur
