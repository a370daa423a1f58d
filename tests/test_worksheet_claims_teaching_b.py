"""Teaching, and no answer obtained without the work, for pabst-4 (now split: pabst-4 the
discretizations and windup, pabst-4a sampling, aliasing and the z-plane) and pabst-5.

Each test finds the sentence in the worksheet (a quoted fragment: a reworded claim fails here) and
recomputes what it says from the engine, as tests/test_worksheet_claims_issue27.py does. The first tests
are structural and read every question of the three worksheets: a graded prediction comes before what
measures it and is not accepted by it; no text shown before a question prints its number; the time
estimate is what the worksheet asks of a student.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest

import maglev
from maglev.labs.compute import COMPUTATIONS
from maglev.labs.core import load_worksheet
from maglev.plant import PabstParams

from tests.test_worksheet_claims_coverage import LABS, header, question, text
from tests.test_worksheet_claims_issue27 import body, cfg, explain, flat, seed, window

P4, P4A, P5 = "pabst-4-controle-discreto", "pabst-4a-amostragem-plano-z", "pabst-5-malha-interna"
MINE = (P4, P4A, P5)


def _ws(name):
    return load_worksheet(LABS / f"{name}.md")


def _tol(q) -> float:
    return q.tolerance if q.tolerance is not None else (0.10 if q.kind == "measure" else 0.02)


def _numbers(t: str) -> list[float]:
    out = []
    t = (t or "").replace("{,}", ",")  # LaTeX's decimal comma: $0{,}74$
    for m in re.finditer(r"(?<![\w])[-−]?\d+(?:[.,]\d+)?", t):
        out.append(float(m.group(0).replace("−", "-").replace(",", ".")))
    return out


# ---------------------------------------------------------------- the split keeps every question
def test_pabst4_is_split_and_keeps_every_question_id():
    four, four_a = header(P4), header(P4A)
    assert [s["id"] for s in four["steps"]] == ["pid-digital", "windup", "sua-discretizacao", "transformada-z"]
    assert [s["id"] for s in four_a["steps"]] == ["shannon", "plano-z", "atraso"]
    assert four["order"] < four_a["order"] < 8  # right after pabst-4, before the inner loop (pabst-5, order 8)
    ids = {q["id"] for h in (four, four_a) for s in h["steps"] for q in s.get("questions", [])}
    before = {"t0", "q0", "q2", "pico-com", "prever-d1", "pico-sem", "prever-d2", "minha-d2", "gamma-certo",
              "gamma-impresso", "taxa-min", "estavel-1k", "alias", "filtro", "zoh", "zoh-fase", "espectro-previsto",
              "espectro", "sem-filtro", "z-1k", "f0-limite", "tau-4k", "atraso-estavel", "atraso-z"}
    assert before <= ids and ids - before == {"pico-sem-d2"}


# ---------------------------------------------------------------- predictions before what measures them
def test_each_worksheet_has_a_graded_prediction_that_its_measurement_does_not_accept():
    for name in MINE:
        ws = _ws(name)
        order = [(s.id, q.id) for s in ws.header.steps for q in s.questions]
        qs = {(s.id, q.id): q for s in ws.header.steps for q in s.questions}
        preds = [(sid, q) for sid, q in ((s.id, q) for s in ws.header.steps for q in s.questions) if q.predicts]
        assert preds, f"{name}: no graded prediction"
        for sid, q in preds:
            tgt = tuple(q.predicts.split("/")) if "/" in q.predicts else (sid, q.predicts)
            assert order.index(tgt) > order.index((sid, q.id)), (name, q.id)
            m, expected = qs[tgt], ws.questions[tgt].expected
            assert m.kind in ("measure", "number") and isinstance(expected, float)
            lo, hi = expected * (1 - _tol(m)), expected * (1 + _tol(m))
            if q.kind == "number":
                assert not lo <= ws.questions[(sid, q.id)].expected <= hi, (name, q.id)
            # no number the prediction prints (its prompt, hints, options, explanation) passes as the measurement
            shown = [q.prompt.pt, q.prompt.en, *(c.label.pt for c in q.choices), *(c.label.en for c in q.choices),
                     *(q.hints.pt if q.hints else []), q.explain.pt if q.explain else ""]
            for t in shown:
                for v in _numbers(t):
                    assert not lo <= v <= hi, (name, q.id, v, t)


def test_the_prediction_pairs_are_the_ones_named():
    assert question(P4, "windup", "prever-d2")["predicts"] == "pico-sem-d2"
    assert question(P4A, "shannon", "espectro-previsto")["predicts"] == "espectro"
    assert question(P5, "discretizacoes", "prever-pei-d1")["predicts"] == "pei-d1"


# ---------------------------------------------------------------- no text gives a later answer
def test_no_text_shown_before_a_question_prints_its_number():
    """The intro, every step's text and "do" list, and the prompts, options, hints and explanations of the
    questions before (and the question's own prompt and options): no number within the question's
    tolerance of its expected answer, in the answer's own unit."""
    bad = []
    for name in MINE:
        ws = _ws(name)
        shown = [ws.text("intro", "pt"), ws.text("intro", "en")]
        for st in ws.header.steps:
            shown += [ws.text(st.id, "pt"), ws.text(st.id, "en")]
            shown += (st.do.pt + st.do.en) if st.do else []
            for q in st.questions:
                own = [q.prompt.pt, q.prompt.en] + [c.label.pt for c in q.choices] + [c.label.en for c in q.choices]
                exp = ws.questions[(st.id, q.id)].expected
                if isinstance(exp, float):
                    tol = _tol(q) * abs(exp) + q.abs_tolerance
                    for t in shown + own:
                        for v in _numbers(t):
                            if abs(v - exp) <= tol:
                                bad.append((name, st.id, q.id, exp, v, t[:160]))
                shown += own + ((q.hints.pt + q.hints.en) if q.hints else [])
                shown += [q.explain.pt, q.explain.en] if q.explain else []
    assert not bad, "\n".join(map(str, bad))


def test_the_named_leaks_are_gone():
    # pabst-4a estavel-1k: nothing on the poles before z-1k asks for the largest |z|
    e = explain(P4A, "shannon", "estavel-1k")
    assert "sai do círculo" not in e and "leaves the unit circle" not in e and "roteiro da malha interna" not in e
    assert "Onde ficam os polos, o plano z mostra mais adiante" in e
    # prever-d2 gives neither the next measurement nor the next step's law
    assert "explain" not in question(P4, "windup", "prever-d2")
    assert "clip" not in explain(P4, "windup", "pico-sem-d2")
    # pico-sem: the mechanism only; "Cerca de 10 A" and "9,9 A" come after the D2 measurement, which gives the same
    pico_sem = explain(P4, "windup", "pico-sem")
    assert "10 A" not in pico_sem and "9,9" not in pico_sem and "9.9" not in pico_sem
    assert "Cerca de 10 A, mais de três vezes o pico com anti-windup" in explain(P4, "windup", "pico-sem-d2")
    # pabst-4a's z-1k (1,2026) and pabst-5's z-1k are different questions now (D2 against D3 at 1 kHz)
    ws4a, ws5 = _ws(P4A), _ws(P5)
    z4, z5 = ws4a.questions[("plano-z", "z-1k")].expected, ws5.questions[("discretizacoes", "z-1k")].expected
    assert abs(z5 - z4) > 0.5 * z4
    # pabst-5: the stability verdict of D3 at 2 kHz is asked in the step whose Table 2 shows it, before it shows
    steps5 = {s["id"]: [q["id"] for q in s.get("questions", [])] for s in header(P5)["steps"]}
    assert {"d3-2k-certo", "q0-d3", "d3-por-que"} <= set(steps5["discretizacoes"])
    assert header(P5)["steps"][2].get("reproduce") == "pabst-table-2"
    assert "a única instável" not in question(P5, "discretizacoes", "instavel-2k")["prompt"]["pt"]
    # pea's explanation (shown before pea-compara) said "mais que os 0,5 V": it is pea-compara's now
    assert "explain" not in question(P5, "perturbacao", "pea")
    # q0-d3's explanation (before d3-por-que) no longer gives the reason
    assert "ganho por amostra" not in explain(P5, "discretizacoes", "q0-d3")
    assert "Isermann" not in explain(P5, "discretizacoes", "q0-d3")


# ---------------------------------------------------------------- order: pabst-4 stands on its own
def test_pabst4_uses_no_result_of_a_later_worksheet():
    for name in (P4, P4A):
        s = text(name)
        for later in ("(roteiro 5)", "(worksheet 5)", "do roteiro da malha externa", "of the outer-loop worksheet",
                      "(roteiro da malha interna)", "(inner-loop worksheet)", "(see the inner-loop worksheet)"):
            assert later not in s, (name, later)
    b = body(P4)
    assert "Aqui basta lê-los no painel de projeto e convertê-los." in b
    assert "um PD de posição que o laboratório já projetou" in b
    # the gains it reads are on the design panel of pabst-4's own preset
    g = maglev.design_report(_ws(P4).config("pid-digital", {}, {})).gains["inner"]
    assert g["kp"] > 0 and g["ti"] > 0 and g["td"] > 0


# ---------------------------------------------------------------- time estimates
def _estimate(name) -> float:
    """Reading at 100 words a minute (technical Portuguese with formulas), ~4 min a question that needs a
    lab run, 2 a computed number, 1.5 a choice read off the text or the panel, 15 a control law."""
    ws = _ws(name)
    words = sum(len(re.findall(r"\w+", v)) for (sec, lg), v in ws.parsed.sections.items() if lg == "pt")
    minutes = 0.0
    for st in ws.header.steps:
        words += sum(len(re.findall(r"\w+", d)) for d in (st.do.pt if st.do else []))
        for q in st.questions:
            words += len(re.findall(r"\w+", q.prompt.pt + " " + (q.explain.pt if q.explain else "")
                                    + " " + " ".join(c.label.pt for c in q.choices)))
            runs = q.kind == "measure" or (
                q.kind == "choice" and q.pick and any(c.value is not None and c.value.simulate for c in q.choices)) or (
                q.answer is not None and not isinstance(q.answer, str) and q.answer.simulate)
            minutes += 15 if q.kind == "controller" else 4 if runs else 2 if q.kind == "number" else 1.5
    return words / 100 + minutes


def test_the_time_estimates_are_what_the_worksheets_ask():
    for name in MINE:
        h = header(name)
        pt = re.search(r"Duração estimada: cerca de (\d+) min\.$", h["summary"]["pt"])
        en = re.search(r"Estimated time: about (\d+) min\.$", h["summary"]["en"])
        assert pt and en and pt.group(1) == en.group(1)
        stated = int(pt.group(1))
        assert stated == pytest.approx(_estimate(name), rel=0.15), (name, stated, _estimate(name))


# ---------------------------------------------------------------- pabst-4: D2 without anti-windup
def test_pabst4_d2_without_anti_windup_peaks_as_d1_over_three_times_the_protected_peak():
    ws = _ws(P4)
    e = explain(P4, "windup", "pico-sem-d2", "pt")
    assert "Cerca de 10 A, mais de três vezes o pico com anti-windup, o mesmo da Discretização 1" in e
    peaks = {}
    for d, aw in ((2, True), (1, False), (2, False)):
        r = maglev.simulate(ws.config("windup", {"inner.discretization": d, "inner.anti_windup": aw}, {}), duration=0.6)
        m = window(r, 0.1, 0.4)
        peaks[(d, aw)] = float(np.max(np.abs(r.signals["e_i"][m])))
    assert peaks[(2, False)] == pytest.approx(peaks[(1, False)], rel=1e-6)
    assert round(peaks[(2, False)]) == 10 and peaks[(2, False)] / peaks[(2, True)] > 3
    assert ws.questions[("windup", "pico-sem-d2")].expected == pytest.approx(peaks[(2, False)], rel=1e-9)
    assert ws.questions[("windup", "prever-d2")].expected == "no"


# ---------------------------------------------------------------- pabst-5: G_xi (Figure 15) and eq. 73
def test_pabst5_gxi_is_a_high_pass_whose_gain_falls_as_one_over_x_e():
    e = explain(P5, "planta", "gxi-tipo", "pt")
    assert "$R/L(D/2) \\approx 8{,}1$ rad/s" in e and "cerca de 1,29 Hz" in e and "1,2781 A/m, 2,13 dB" in e
    assert "$|G_{xi}|$ só cresce com a frequência" in e
    assert question(P5, "planta", "gxi-tipo")["answer"] == "passa-altas"
    c = cfg("pabst-inner")
    p = PabstParams.from_config(c.plant)
    from maglev.linear import G_xi

    g = G_xi(p, p.x_min)
    w = np.logspace(-2, 5, 400)
    mag = np.abs(np.squeeze(g(1j * w)))
    assert np.all(np.diff(mag) > 0)  # a high-pass: no band where it falls (not a band-pass)
    k = COMPUTATIONS["gxi_gain"](c)
    assert mag[-1] == pytest.approx(k, rel=1e-3) and round(k, 4) == 1.2781
    assert 20 * math.log10(k) == pytest.approx(2.13, abs=0.005)
    assert COMPUTATIONS["gvi_pole"](c) == pytest.approx(8.1, abs=0.05)
    from maglev.linear import cutoff_frequency

    assert cutoff_frequency(g, "highpass") / (2 * math.pi) == pytest.approx(1.29, abs=0.005)
    # eq. 73: the gain at D/2, D and 2D
    x = question(P5, "planta", "gxi-xe")
    ex = explain(P5, "planta", "gxi-xe", "pt")
    assert "1,28 A/m, contra 0,64 A/m em $D$ e 0,32 A/m em $2D$" in ex
    assert "a indutância quase não muda nessa faixa, e o ganho cai como $1/x_e$" in ex
    xs = {ch["id"]: ch["value"].get("args", {}).get("x_e", p.x_min) for ch in x["choices"]}
    assert xs["d-meio"] == pytest.approx(p.D / 2) and xs["d"] == pytest.approx(p.D) and xs["d2"] == pytest.approx(2 * p.D)
    gains = {cid: COMPUTATIONS["gxi_gain"](c, x_e=v) for cid, v in xs.items()}
    assert [round(gains[i], 2) for i in ("d-meio", "d", "d2")] == [1.28, 0.64, 0.32]
    assert max(gains, key=gains.get) == _ws(P5).questions[("planta", "gxi-xe")].expected == "d-meio"
    assert abs(p.L(2 * p.D) / p.L(p.D / 2) - 1) < 0.02
    assert "quanto maior x_e menor a sensibilidade" in seed("000")
    assert "um filtro passa-altas com frequência de corte de 1,293 Hz" in seed("000")


# ---------------------------------------------------------------- pabst-5: D1 against D2 (Table 2)
def _d12(f0=2000.0):
    ws = _ws(P5)
    out = {}
    for d in (1, 2):
        c = ws.config("discretizacoes", {"inner.discretization": d, "sampling.f0": f0}, {})
        out[d] = (maglev.simulate(c, duration=0.1), maglev.design_report(c))
    return out


def test_pabst5_d2_loses_to_d1_at_the_start_not_by_overshoot():
    e = flat(explain(P5, "discretizacoes", "d2-por-que", "pt"))
    for needle in ("a 1 ms a corrente da Discretização 2 está em zero, com $v$ em −50 V na amostra anterior",
                   "enquanto a da 1 já passou de 0,8 A", "só chega a 90 % da referência em 4,3 ms (a 1 em 1,2 ms)",
                   "pico de 1,53 A na Discretização 1 e de 1,10 A na 2", "O maior $|z|$ é o mesmo (0,83",
                   "a mesma potência do erro, $4{,}1\\times10^{-5}$ A²", "no modelo as duas empatam",
                   "O modelo reproduz a ordem da Tabela 2 a 2 kHz, mas não a razão que a tese dá"):
        assert needle in e, needle
    src = seed("000")
    assert "as Figuras 18 e 19 da tese mostram $i$ e $i_f$ de cada uma, nas três frequências" in question(
        P5, "discretizacoes", "d2-por-que")["prompt"]["pt"]
    assert "apresentam a corrente na bobina i e a corrente filtrada i_f para cada uma das frequências" in src
    assert "Figura 18: Sistema de controle auxiliar - Discretização 1" in src
    assert "Figura 19: Sistema de controle auxiliar - Discretização 2" in src
    assert "Para a Discretização 2 a corrente *i* apresenta um pico de sobressinal" in src
    assert "Para intervalos de tempo maiores o algoritmo de controle obtido através da Discretização 2 tende a" in src
    runs = _d12()
    sig = {d: r.signals for d, (r, _) in runs.items()}
    t = sig[1]["t"]
    T0 = 1 / 2000.0
    # the start: v at +50 V in the first sample, -50 V in the second, the current back at zero at 1 ms
    k0, k1 = np.searchsorted(t, 0.0), np.searchsorted(t, T0 + 1e-9)
    assert sig[2]["v"][k0] == pytest.approx(50.0) and sig[2]["v"][k1] == pytest.approx(-50.0)
    i1 = {d: float(np.interp(1e-3, t, sig[d]["i"])) for d in (1, 2)}
    assert abs(i1[2]) < 0.01 and i1[1] > 0.8
    t90 = {d: float(t[np.argmax(sig[d]["i"] >= 0.9)]) for d in (1, 2)}
    assert round(t90[2] * 1e3, 1) == 4.3 and round(t90[1] * 1e3, 1) == 1.2
    peak = {d: float(np.max(sig[d]["i"])) for d in (1, 2)}
    assert round(peak[1], 2) == 1.53 and round(peak[2], 2) == 1.10 and peak[1] > peak[2]  # not the thesis's reason
    zmax = {d: rep.figures["inner_max_abs_z"] for d, (_, rep) in runs.items()}
    assert zmax[1] == pytest.approx(zmax[2], rel=1e-9) and round(zmax[1], 2) == 0.83
    late = {d: float(np.mean(sig[d]["e_i"][window(r, 0.02, 0.1)] ** 2)) for d, (r, _) in runs.items()}
    assert late[1] == pytest.approx(late[2], rel=0.01) and round(late[1] * 1e5, 1) == 4.1
    # the order of Table 2 at 2 and 4 kHz, as the prompt and the prediction say
    for f0 in (2000.0, 4000.0):
        r = _d12(f0)
        assert r[2][0].metrics["P_ei"] > 2 * r[1][0].metrics["P_ei"]
    ws = _ws(P5)
    assert ws.questions[("discretizacoes", "prever-pei-d1")].expected == "d1"
    assert ws.questions[("discretizacoes", "pei-d1")].expected == pytest.approx(runs[1][0].metrics["P_ei"])
    assert question(P5, "discretizacoes", "d2-por-que")["answer"] == "partida"


def test_pabst5_d3_largest_p_ei_at_2_khz_and_its_1_khz_pole_near_7():
    ws = _ws(P5)
    assert ws.questions[("discretizacoes", "instavel-2k")].expected == "d3"
    assert "Cerca de 7: muito fora do círculo" in explain(P5, "discretizacoes", "z-1k", "pt")
    z = maglev.design_report(cfg("pabst-inner", sampling__f0=1000.0, inner__discretization=3)).figures["inner_max_abs_z"]
    assert round(z) == 7 and ws.questions[("discretizacoes", "z-1k")].expected == pytest.approx(z)


def test_pabst5_d3_fails_by_its_gain_per_sample_and_the_distractors_are_false():
    q = question(P5, "discretizacoes", "d3-por-que")
    assert q["answer"] == "ganho"
    e = explain(P5, "discretizacoes", "d3-por-que", "pt")
    assert "Os polos são os da malha linear, sem saturação, e a pergunta usa o $\\gamma$ correto" in e
    rep = {f0: maglev.design_report(cfg("pabst-inner", sampling__f0=f0, inner__discretization=3)) for f0 in (2000.0, 4000.0)}
    # unstable at 2 kHz by the linear poles (no saturation in them) and with the correct gamma; stable at 4 kHz
    assert rep[2000.0].figures["inner_max_abs_z"] > 1 > rep[4000.0].figures["inner_max_abs_z"]
    g = rep[2000.0].gains["inner"]
    assert 0.1 * g["td"] < 1 / 2000.0 and g["q"][0] == pytest.approx(11 * g["kp"])
    # the sampling zeros stay inside (tests/test_worksheet_claims_issue27.py::
    # test_the_thesiss_sampling_zero_hypothesis_and_what_the_model_shows); the lab's gamma is T_1's
    assert cfg("pabst-inner").inner.literal_eq53 is False
    assert COMPUTATIONS["pid_coefficient"](cfg("pabst-inner", sampling__f0=2000.0), form=3, coefficient="p2") < 0.05


def test_pabst5_pea_compare_is_graded_from_the_run():
    q = question(P5, "perturbacao", "pea-compara")
    ws = _ws(P5)
    assert ws.questions[("perturbacao", "pea-compara")].expected == "maior"
    c = ws.config("perturbacao", {}, {})
    p_ea = maglev.simulate(c, duration=0.1).metrics["P_ea"]
    p = PabstParams.from_config(c.plant)
    assert math.sqrt(p_ea) > p.R * 1.0 == pytest.approx(0.5)  # the thresholds: (0.5 V)^2 = 0.25, (0.1 V)^2 = 0.01
    bounds = {ch["id"]: (ch["value"].get("greater_than", -math.inf), ch["value"].get("less_than", math.inf))
              for ch in q["choices"]}
    assert bounds == {"desprezivel": (-math.inf, 0.01), "menor": (0.01, 0.25), "maior": (0.25, math.inf)}
    assert "explain" not in question(P5, "perturbacao", "pea")
