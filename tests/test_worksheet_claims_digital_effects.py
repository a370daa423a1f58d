"""The claims of labs/pabst-4b-efeitos-digitais.md (aliasing observed, quantization, jitter, the computation
delay, noise amplification), recomputed.

Each test finds the sentence in the worksheet (a quoted fragment: a reworded claim fails here) and recomputes
its number or its direction with the engine, in the configuration of the worksheet's own step; a quote of the
thesis is looked up in its seed text when the seed is on this machine.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import maglev
from maglev.config import with_overrides
from maglev.labs.compute import COMPUTATIONS, cached_design, cached_simulate
from maglev.labs.core import load_worksheet
from maglev.measurements import measure
from maglev.plant import PabstParams

from tests.test_worksheet_claims_issue27 import body, explain, flat, seed
from tests.test_worksheet_claims_coverage import question

WS = "pabst-4b-efeitos-digitais"
LABS = Path(__file__).resolve().parent.parent / "labs"
WIN = (0.05, 0.3)


@pytest.fixture(scope="module")
def ws():
    return load_worksheet(LABS / f"{WS}.md", compute=False)


def run(ws, step, **ov):
    c = ws.config(step)
    if ov:
        c = with_overrides(c, {k.replace("__", "."): v for k, v in ov.items()})
    return cached_simulate(c)  # the step's run length (0.35 s: the walk reads its window up to 0.3 s)


def m(res, what, f_min=0.0):
    return measure(res.signals, what, WIN, f_min=f_min)


def line(res, f, signal="i"):
    """Least-squares amplitude of the line at f [Hz] in a signal over the window (mean removed)."""
    t = res.signals["t"]
    sel = (t >= WIN[0]) & (t <= WIN[1])
    t, y = t[sel], res.signals[signal][sel] - np.mean(res.signals[signal][sel])
    A = np.column_stack([np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(np.hypot(*c))


def has(fragment: str, where: str):
    assert fragment in flat(where), f"the worksheet no longer says: {fragment!r}"


# ---- the thesis's sentences, quoted ------------------------------------------------------------------
def test_the_quotes_are_the_thesiss():
    src = seed("000")
    for q in ("se esse intervalo for pequeno, comparado com as constantes de tempo dos atuadores, processos e sensores,"
              " este pode ser desprezado",
              "computadores com palavras binárias de 16 bits operando em conjunto com conversores analógico-digitais de"
              " 10 bits são o suficiente para obter um sinal de tempo discreto com erro de quantificação de amplitude"
              " quase nulo",
              "técnicas anti-aliasing reais permitem que o fenômeno ocorra em menor grau, sujeito a atenuação",
              "tende a tornar os efeitos do aliasing em ruído regular",
              "não é mais válida, devido ao termo derivativo"):
        assert q in src, q
        assert q.replace("esse intervalo", "esse intervalo [$T_R$]") in body(WS) or q in body(WS) \
            or q in flat(explain(WS, "alias", "medir-hf")) or q in flat(explain(WS, "jitter", "medir-jitter")), q


# ---- step 1: aliasing seen -----------------------------------------------------------------------------
def test_the_retuned_gains_hold_the_loop_with_and_without_hf_and_the_designed_ones_do_not(ws):
    has("um $K_p$ de cerca da metade do de projeto e um $T_d$ de um quinto", body(WS))
    has("Sem ele os ganhos de projeto (calculados com $H_f$ na planta) instabilizam a malha", body(WS))
    c = ws.config("alias")
    designed = cached_design(maglev.load_config("pabst-inner")).gains["inner"]
    assert 0.45 < c.inner.kp / designed["kp"] < 0.55 and c.inner.td / designed["td"] == pytest.approx(0.2, abs=0.03)
    assert c.inner.ti is None  # T_i is the designed one
    for aa in (False, True):
        assert cached_design(with_overrides(c, {"inner.anti_aliasing": aa})).figures["inner_max_abs_z"] < 1
    bare = maglev.load_config("pabst-inner", overrides={"inner.anti_aliasing": False})
    assert cached_design(bare).figures["inner_max_abs_z"] > 1


def test_the_alias_moves_with_f0_and_the_tone_and_is_not_there_without_the_tone(ws):
    e = explain(WS, "alias", "por-que-alias")
    has("com $f_0$ = 2,5 kHz o pico vai para 600 Hz", e)
    has("with the tone at 1700 Hz it moves to 300 Hz", e)
    has("sem o tom a maior componente de $i$ não está em 100 Hz", e)
    f = lambda **ov: m(run(ws, "alias", **ov), "dominant_frequency(i)", 20.0)  # noqa: E731
    assert f() == pytest.approx(100.0, abs=2.0)
    assert f(sampling__f0=2500.0) == pytest.approx(600.0, abs=5.0)
    assert f(disturbance__tone_frequency=1700.0) == pytest.approx(300.0, abs=3.0)
    assert abs(f(disturbance__tone_i=0.0) - 100.0) > 10.0
    # the distractor "a beat with the random position renewed at 2000 Hz": another drive rate, the same alias
    assert f(drive__rate=1500.0) == pytest.approx(100.0, abs=2.0)


def test_the_filter_divides_the_sampled_tone_by_19_and_the_real_current_line_about_8_times(ws):
    e = explain(WS, "alias", "medir-hf")
    has("O filtro divide o tom que chega ao amostrador por 19 (−25,6 dB)", e)
    has("Na corrente real a componente de 100 Hz cai cerca de 8 vezes, menos que 19", e)
    has("maior $|z|$ 0,954 contra 0,716 sem ele", e)
    c = ws.config("alias")
    db = COMPUTATIONS["anti_aliasing_gain_db"](c, f=1900.0)
    assert db == pytest.approx(-25.6, abs=0.05) and 10 ** (-db / 20) == pytest.approx(19.0, abs=0.1)
    off, on = run(ws, "alias"), run(ws, "alias", inner__anti_aliasing=True)
    assert m(on, "dominant_frequency(i)", 20.0) == pytest.approx(100.0, abs=2.0)  # "Ainda 100 Hz"
    assert 1 / 9.5 < line(on, 100.0) / line(off, 100.0) < 1 / 6.5
    z = {aa: cached_design(with_overrides(c, {"inner.anti_aliasing": aa})).figures["inner_max_abs_z"] for aa in (True, False)}
    assert z[True] == pytest.approx(0.954, abs=5e-4) and z[False] == pytest.approx(0.716, abs=5e-4)


# ---- step 2: quantization ------------------------------------------------------------------------------
def test_the_rounding_error_is_028_percent_of_the_step(ws):
    has("Cerca de 2,8 mA, 0,28 % do degrau de 1 A da referência", explain(WS, "quantizacao", "erro-rms"))
    c = ws.config("quantizacao")
    rms = COMPUTATIONS["converter_error_rms"](c, quantity="i", bits=10)
    assert rms == pytest.approx(2.82e-3, abs=1e-5)
    assert c.reference.kind == "step" and c.reference.amplitude == 1.0
    assert rms / c.reference.amplitude == pytest.approx(0.0028, abs=5e-5)


def test_ten_bits_make_the_voltage_four_times_noisier_and_twice_the_q0_estimate(ws):
    e = explain(WS, "quantizacao", "veredito-bits")
    has("O desvio padrão de $v$ vai de cerca de 0,86 V a 3,7 V, o dobro da estimativa por $q_0$", e)
    has("Com 12 bits cai a cerca de 1,2 V", e)
    has("numa malha com $q_0$ de centenas de V/A", e)
    c = ws.config("quantizacao")
    ideal, ten, twelve = (m(run(ws, "quantizacao", digital__adc_bits=b), "std(v)") for b in (0, 10, 12))
    est = COMPUTATIONS["quantization_voltage_estimate"](c, bits=10)
    assert ideal == pytest.approx(0.86, abs=0.01) and ten == pytest.approx(3.7, abs=0.05)
    assert twelve == pytest.approx(1.2, abs=0.02)
    assert 1.9 < ten / est < 2.2 and ten / ideal > 4
    q0 = cached_design(c).gains["inner"]["q"][0]
    assert 100 < q0 < 1000
    # the prediction's tolerance leaves out the measured value (and the other way round)
    assert abs(est - ten) / ten > 0.1


# ---- step 3: the computation delay ---------------------------------------------------------------------
def test_one_sample_of_delay_at_2khz_and_not_at_4khz(ws):
    e = explain(WS, "atraso", "medir-atraso")
    has("Milhares de vezes a potência sem atraso", e)
    has("que seguram a tensão em quase metade das amostras", e)
    has("O painel de projeto mostra um par de polos fora do círculo unitário", e)
    delayed, plain = run(ws, "atraso", digital__delay=True), run(ws, "atraso")
    ratio = m(delayed, "P_ei") / m(plain, "P_ei")
    assert 1000 < ratio < 10000
    assert 0.4 < delayed.metrics["saturated_fraction"] < 0.5
    zp = np.asarray(cached_design(ws.config("atraso", {"digital.delay": True})).poles["inner_discrete_z"])
    out = zp[np.abs(zp) > 1]
    assert len(out) == 2 and abs(out[0].imag) > 0 and out[0] == pytest.approx(np.conj(out[1]))


def test_the_fastest_designed_pole_has_the_delays_time_constant_and_4khz_holds(ws):
    e = explain(WS, "atraso", "por-que-atraso")
    has("O projeto põe os polos em $-\\zeta\\omega_n = -400$ 1/s e $s_3 = -2000$ 1/s", e)
    has("$K_p$, $T_i$, $T_d$ não dependem de $f_0$", e)
    has("A 4 kHz o mesmo atraso de uma amostra dura metade e a malha fica estável (maior $|z|$ ≈ 0,91)", e)
    has("O modelo desmente a afirmação para a malha de corrente da tese a 2 kHz", e)
    has("três vezes menor que $\\tau_f$ = 1,6 ms e mais de cem vezes menor que $L/R$ da bobina",
        question(WS, "atraso", "prever-atraso")["prompt"]["pt"])
    c = ws.config("atraso")
    rep = cached_design(c)
    s = np.asarray(rep.poles["inner_analog"])
    assert min(s.real) == pytest.approx(-2000.0, rel=1e-3)
    assert np.all(np.isclose(s[np.abs(s.imag) > 0].real, -400.0, rtol=1e-3))
    assert 1 / 2000.0 == pytest.approx(1 / c.sampling.f0)  # T_R = T0 = 0.5 ms, the fastest pole's time constant
    g2, g4 = rep.gains["inner"], cached_design(with_overrides(c, {"sampling.f0": 4000.0})).gains["inner"]
    assert all(g2[k] == g4[k] for k in ("kp", "ti", "td", "tau_f"))
    z4 = cached_design(with_overrides(c, {"sampling.f0": 4000.0, "digital.delay": True})).figures["inner_max_abs_z"]
    assert z4 == pytest.approx(0.91, abs=0.005)
    tau_f = g2["tau_f"]
    assert tau_f == pytest.approx(1.6e-3, abs=0.02e-3) and 2.9 < tau_f / 5e-4 < 3.3
    p = PabstParams.from_config(c.plant)
    assert p.L(p.D / 2) / p.R / 5e-4 > 100


# ---- step 4: jitter ------------------------------------------------------------------------------------
def test_jitter_spreads_the_alias_into_noise(ws):
    has("Mais de quatro vezes o desvio sem jitter, e a linha de 100 Hz de $i$ cai a menos da metade", explain(WS, "jitter", "medir-jitter"))
    steady, shaky = run(ws, "jitter"), run(ws, "jitter", digital__jitter=0.2)
    assert m(shaky, "std(v)") > 4 * m(steady, "std(v)")
    assert line(shaky, 100.0) < 0.5 * line(steady, 100.0)


def test_the_jitters_phase_error_and_what_it_does_not_change(ws):
    e = explain(WS, "jitter", "por-que-jitter")
    has("$2\\pi \\cdot 1900 \\cdot 0{,}1$ ms ≈ 1,2 rad", e)
    has("O número de amostras é o mesmo", e)
    has("o erro tem média zero", e)
    has("o jitter pesa na proporção da frequência do que é amostrado", e)
    assert 2 * math.pi * 1900 * 0.2 * 5e-4 == pytest.approx(1.2, abs=0.01)
    steady, shaky = run(ws, "jitter"), run(ws, "jitter", digital__jitter=0.2)
    assert abs(shaky.metrics["samples"] - steady.metrics["samples"]) <= 1
    # the same jitter on the thesis's own loop (designed PID, filter on, no tone): P_ei moves by less than 10 %
    base = maglev.load_config("pabst-inner")
    a = cached_simulate(base, 0.3)
    b = cached_simulate(with_overrides(base, {"digital.jitter": 0.2}), 0.3)
    assert abs(m(b, "P_ei") / m(a, "P_ei") - 1) < 0.1
    # ... while with the tone the same jitter raises v's deviation more than 4 times (the test above)


# ---- step 5: noise amplification -----------------------------------------------------------------------
def test_the_voltage_noise_grows_less_than_q0(ws):
    e = explain(WS, "ruido", "por-que-ruido")
    has("cerca de 1,24 contra 1,66 de $q_0$ (e 2 de $T_d/T_0$)", e)
    has("O ruído é somado na amostra, depois do filtro, e $\\tau_f$ e $K_p$ não mudam com $f_0$", e)
    c = ws.config("ruido")
    q = COMPUTATIONS["design_ratio"](c, path="gains.inner.q.0", key="sampling.f0", a=2000.0, b=4000.0)
    r = COMPUTATIONS["measure_ratio"](c, what="std(v)", key="sampling.f0", a=2000.0, b=4000.0, t0=0.05, t1=0.3)
    assert q == pytest.approx(1.66, abs=0.005) and r == pytest.approx(1.24, abs=0.01)
    assert 1.0 < r < q < 2.0
    assert abs(q - r) / r > 0.05  # the measured ratio's tolerance leaves out the prediction
    g2, g4 = cached_design(c).gains["inner"], cached_design(with_overrides(c, {"sampling.f0": 4000.0})).gains["inner"]
    assert g2["kp"] == g4["kp"] and g2["tau_f"] == g4["tau_f"]
    # the noise itself raises v's deviation several times at both rates (it is what is measured)
    for f0 in (2000.0, 4000.0):
        noisy = run(ws, "ruido", sampling__f0=f0)
        clean = run(ws, "ruido", sampling__f0=f0, disturbance__noise_i=0.0)
        assert m(noisy, "std(v)") > 5 * m(clean, "std(v)")


def test_every_prediction_is_paired_and_its_tolerance_leaves_the_prediction_out(ws):
    ws_full = load_worksheet(LABS / f"{WS}.md")
    hdr = ws_full.header
    pairs = 0
    for s in hdr.steps:
        for q in s.questions:
            if q.predicts is None:
                continue
            pairs += 1
            step, qid = (q.predicts.split("/") + [None])[:2] if "/" in q.predicts else (s.id, q.predicts)
            target = next(t for st in hdr.steps if st.id == step for t in st.questions if t.id == qid)
            assert target.kind in ("measure", "number")
            pred = ws_full.expected(s.id, q.id)
            if isinstance(pred, (int, float)) and not isinstance(pred, bool):
                meas = ws_full.expected(step, qid)
                tol = target.tolerance if target.tolerance is not None else 0.1
                assert abs(pred - meas) > tol * abs(meas), (q.id, pred, meas)
    assert pairs == 6
