"""The claims of the Specht worksheet's steps on what the paper leaves out (scenario 1,
the separation principle, the observer against sensor noise, zero error only for the nominal model, the
digital poles, LQR and the (2n+2)/t_a rule).

As in tests/test_worksheet_claims_coverage.py, each test finds the sentence in the worksheet (a quoted
fragment: a reworded claim fails here) and recomputes its number or its direction from the design or the
engine, on the configuration of the worksheet's own step (``Worksheet.config``), so a changed setting in
the worksheet changes what is checked. A choice's fixed right answer (``answer = "id"``) is checked here.
"""

import math
import re
import tomllib
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

import maglev
from maglev.config import with_overrides
from maglev.labs import load_worksheet
from maglev.labs.compute import COMPUTATIONS, cached_design, cached_simulate
from maglev.measurements import measure

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "specht-2025-estados"
SOURCE = Path(__file__).resolve().parent.parent.parent / "shared" / "seeds" / "002_edf1fdc44fbb7d6a.txt"


def text() -> str:
    return (LABS / f"{WS}.md").read_text(encoding="utf-8")


def header() -> dict:
    return tomllib.loads(text().split("+++")[1])


def question(step: str, qid: str) -> dict:
    st = next(s for s in header()["steps"] if s["id"] == step)
    return next(q for q in st["questions"] if q["id"] == qid)


def explain(step: str, qid: str) -> str:
    q = question(step, qid)
    return q["explain"]["pt"] + "\n" + q["explain"]["en"]


def body(step: str) -> str:
    """The step's text, both languages."""
    parts = re.split(r"^::: ", text().split("+++", 2)[2], flags=re.M)
    return "\n".join(p for p in parts if p.startswith(f"{step} pt") or p.startswith(f"{step} en"))


@lru_cache(maxsize=1)
def ws():
    return load_worksheet(LABS / f"{WS}.md")


def step_cfg(step: str, **ov):
    c = ws().config(step)
    return with_overrides(c, {k.replace("__", "."): v for k, v in ov.items()}) if ov else c


def run(step: str, duration: float = 4.0, **ov):
    return cached_simulate(step_cfg(step, **ov), duration).signals


def expected(step: str, qid: str):
    return ws().expected(step, qid)


#: the panel's measure (maglev.measurements) and the worksheet's expected answer (labs.compute.sources) cut a
#: window's edge samples apart by 1e-12 s: 0,02 % on P_ei over [2, 4] s, 0,16 % on the LQR settling time
SAME = 3e-3
#: a decaying error's peak sits on the window's first sample, which the two include or not: one 1 ms sample,
#: 2 % of the scenario-2 error at 0,25 s (e^{-32 * 0,001} = 0,97)
EDGE = 0.05


# ---------------------------------------------------------------- the pairs: prediction, then its measurement
PAIRS = {("observador", "prever-lento"): "ex-lento", ("cenario-1", "prever-c1"): "c1-pico",
         ("cenario-1", "prever-sep"): "sep-polos", ("ruido", "prever-ruido"): "pei-rapido",
         ("massa", "prever-massa"): "x-massa", ("digital", "prever-z"): "z-lento", ("lqr", "prever-lqr"): "ts-lqr"}


def test_every_new_step_has_a_graded_prediction_before_its_measurement():
    h = header()
    order = [(s["id"], q["id"]) for s in h["steps"] for q in s.get("questions", [])]
    for (sid, qid), target in PAIRS.items():
        q = question(sid, qid)
        assert q["predicts"] == target and q["kind"] == "choice"
        assert order.index((sid, qid)) < order.index((sid, target))
        assert len(q["choices"]) == 3  # graded: points fall after a wrong try (1, 0.5, 0)
    assert question("ruido", "escolha")["kind"] == "text" and question("ruido", "escolha")["rubric"]["pt"]
    assert question("ruido", "por-que-ruido")["kind"] == "choice" and len(question("ruido", "por-que-ruido")["choices"]) == 4


def test_summary_time_counts_the_new_questions():
    h = header()
    n = sum(len(s.get("questions", [])) for s in h["steps"])
    assert n == 31
    m = int(re.search(r"Duração estimada: cerca de (\d+) min\.", h["summary"]["pt"]).group(1))
    assert m == int(re.search(r"Estimated time: about (\d+) min\.", h["summary"]["en"]).group(1))
    # ~3-5 min a measured question, ~1-2 a computed one, plus the reading and the text answer
    kinds = [q["kind"] for s in h["steps"] for q in s.get("questions", [])]
    measured, texts = kinds.count("measure"), kinds.count("text")
    others = n - measured - texts
    # plus 5-10 min a written answer and 10-20 min of reading (the intro and eight step texts)
    assert 3 * measured + 1 * others + 5 * texts + 10 <= m <= 5 * measured + 2 * others + 10 * texts + 20


# ---------------------------------------------------------------- the (2n+2)/t_a rule
def test_the_rule_is_the_sources_and_conservative_for_a_triple_pole():
    src = SOURCE.read_text(encoding="utf-8") if SOURCE.exists() else ""
    if src:
        assert r"\lambda_d = -\frac{2n+2}{t_a}" in src and "t_a = 0,5" in src
    e = explain("simulacao", "regra")
    assert "Cerca de 7,52" in e and "About 7.52" in e and "0,470 s" in e and "0.470 s" in e and "6 %" in e
    assert r"\ln 50 = 3{,}91" in e and r"\ln 50 = 3.91" in e
    rep = cached_design(step_cfg("simulacao"))
    prod = COMPUTATIONS["specht_rule"](step_cfg("simulacao"), what="product")
    assert prod == pytest.approx(7.52, abs=0.005)
    y = prod  # the exact 2 % criterion of 1 - e^-y (1 + y + y^2/2)
    assert math.exp(-y) * (1 + y + y * y / 2) == pytest.approx(0.02, rel=1e-3)
    ts = rep.figures["step"]["settling_time"]
    assert ts == pytest.approx(0.470, abs=0.0005) and round(100 * (1 - ts / 0.5)) == 6
    assert math.log(50) == pytest.approx(3.91, abs=0.005) and math.log(50) < 4
    assert prod < 8  # the rule rounds up: conservative


# ---------------------------------------------------------------- the observer's lag
def test_a_slower_observer_leaves_about_three_times_the_estimation_error():
    assert question("observador", "prever-lento")["answer"] == "maior"
    fast = measure(run("observador", 2.0), "peak(e_x)", (0.25, 0.5))
    slow = measure(run("observador", 2.0, observer__time_factor=1.0), "peak(e_x)", (0.25, 0.5))
    assert fast == pytest.approx(expected("observador", "ex-pico") / 1000, rel=EDGE)
    assert slow == pytest.approx(expected("observador", "ex-lento") / 1000, rel=EDGE)
    e = explain("observador", "ex-lento")
    assert "Cerca de três vezes" in e and "About three times" in e and "observador em $-16$ 1/s, não mais rápidos" in e
    assert 2.5 < slow / fast < 3.5
    # the measurement's tolerance (15 %) excludes the faster observer's value
    assert abs(fast - slow) > 0.15 * slow
    rep = cached_design(step_cfg("observador", observer__time_factor=1.0))
    assert rep.gains["lambda_obs"] == pytest.approx(-16.0) and rep.gains["lambda_d"] == pytest.approx(-16.0)
    assert "(polos em $-16$ 1/s, os mesmos do controle)" in question("observador", "prever-lento")["prompt"]["pt"]


# ---------------------------------------------------------------- scenario 1 and the separation principle
def test_scenario_1_leaves_a_small_nonzero_error_from_the_nonlinearity():
    assert question("cenario-1", "prever-c1")["answer"] == "pequeno"
    c = step_cfg("cenario-1")
    assert c.observer.enabled and c.observer.initial == "plant"
    peak = measure(run("cenario-1"), "peak(e_x)", (0.0, 4.0))
    assert peak == pytest.approx(expected("cenario-1", "c1-pico") / 1000, rel=SAME)
    e = explain("cenario-1", "c1-pico")
    assert "Menos de 0,01 mm, mas não zero" in e and "Under 0.01 mm, but not zero" in e
    assert 1e-7 < peak < 1e-5
    # "com desvios dez vezes menores o erro cai cerca de cem vezes": a second-order (nonlinear) term
    assert "dez vezes menores o erro cai cerca de cem vezes" in e and "ten times smaller deviations the error falls about a hundred" in e
    small = measure(run("cenario-1", initial__x=c.initial.x / 10, reference__amplitude=c.reference.amplitude / 10),
                    "peak(e_x)", (0.0, 4.0))
    assert 70 < peak / small < 130
    # "Na simulação linear ... o erro seria nulo": the linear loop keeps e = x - x̂ = 0 from e(0) = 0
    from maglev.design.specht import digital_loop
    from maglev.specht import SpechtParams, linear_model

    rep = cached_design(c)
    A, B, C = linear_model(SpechtParams.from_config(c.plant))
    M = digital_loop(A, B, C, rep.gains["K"], rep.gains["L_d"], 1.0 / c.sampling.f0)
    assert M.shape == (6, 6)  # "tem seis estados: x e x̂"
    assert "seis estados" in body("cenario-1") and "six states" in body("cenario-1")
    z = np.array([0.005, 0.0, 0.0, 0.005, 0.0, 0.0])
    for _ in range(2000):
        z = M @ z
    assert np.max(np.abs(z[:3] - z[3:])) < 1e-15


def test_the_six_poles_of_the_whole_loop_are_the_controllers_and_the_observers():
    assert question("cenario-1", "prever-sep")["answer"] == "uniao"
    c = step_cfg("cenario-1")
    rep = cached_design(c)
    gap = COMPUTATIONS["specht_loop_poles"](c, what="separation_gap")
    assert gap < 1e-5  # a triple pole's eigenvalues are computed to ~eps^(1/3)
    zmax = expected("cenario-1", "sep-polos")
    ctrl = np.abs(np.asarray(rep.poles["closed_loop_digital_z"]))
    obs = np.abs(np.asarray(rep.poles["observer_digital_z"]))
    assert zmax == pytest.approx(ctrl.max(), abs=1e-6) and obs.max() < ctrl.max()  # "É o polo mais lento do controle"
    e = explain("cenario-1", "sep-polos")
    assert "É o polo mais lento do controle" in e and "It is the controller's slowest pole" in e
    # the block-triangular form the explanation writes, in (x, e): e+ = (Φ - L_d C) e
    from maglev.design import loop
    from maglev.design.specht import digital_loop
    from maglev.specht import SpechtParams, linear_model

    A, B, C = linear_model(SpechtParams.from_config(c.plant))
    T = 1.0 / c.sampling.f0
    M = digital_loop(A, B, C, rep.gains["K"], rep.gains["L_d"], T)
    P = np.block([[np.eye(3), np.zeros((3, 3))], [np.eye(3), -np.eye(3)]])  # (x, x̂) -> (x, e)
    Mxe = P @ M @ np.linalg.inv(P)
    Phi, Gam = loop.zoh(A, B, T)
    K = np.asarray(rep.gains["K"]).reshape(1, 3)
    Ld = np.asarray(rep.gains["L_d"]).reshape(3, 1)
    np.testing.assert_allclose(Mxe[3:, :3], 0.0, atol=1e-12)
    np.testing.assert_allclose(Mxe[:3, :3], Phi - Gam.reshape(3, 1) @ K, atol=1e-12)
    np.testing.assert_allclose(Mxe[:3, 3:], Gam.reshape(3, 1) @ K, atol=1e-12)
    np.testing.assert_allclose(Mxe[3:, 3:], Phi - Ld @ C, atol=1e-12)
    # "o cenário 1 quase não o excita": its error is under 1 % of scenario 2's start (5 mm)
    assert "o cenário 1 quase não o excita" in e
    assert measure(run("cenario-1"), "peak(e_x)", (0.0, 4.0)) < 0.01 * 0.005


# ---------------------------------------------------------------- the observer against sensor noise
def test_a_faster_observer_amplifies_the_sensor_noise_about_sixty_times():
    assert question("ruido", "prever-ruido")["answer"] == "aumenta"
    c = step_cfg("ruido")
    assert c.disturbance.noise_x == pytest.approx(1e-4) and c.observer.initial == "plant"
    assert "0,1 mm" in " ".join(header()["steps"][[s["id"] for s in header()["steps"]].index("ruido")]["do"]["pt"])
    base = measure(run("ruido"), "P_ei", (2.0, 4.0))
    fast = measure(run("ruido", observer__time_factor=0.25), "P_ei", (2.0, 4.0))  # the panel's line
    assert base == pytest.approx(expected("ruido", "pei-base"), rel=SAME)
    assert fast == pytest.approx(expected("ruido", "pei-rapido"), rel=SAME)
    assert "Cerca de 60 vezes maior" in explain("ruido", "pei-rapido") and "About 60 times larger" in explain("ruido", "pei-rapido")
    assert 50 < fast / base < 75
    # same seed, same noise: without noise the error is orders of magnitude below
    quiet = measure(run("ruido", disturbance__noise_x=0.0), "P_ei", (2.0, 4.0))
    assert quiet < 0.01 * base
    # the slower observer, the other side of the trade (the rubric's items)
    slow = measure(run("ruido", observer__time_factor=1.0), "P_ei", (2.0, 4.0))
    assert slow < base


def test_why_the_faster_observer_is_noisier_the_gain_grows_not_the_rate_nor_k():
    q = question("ruido", "por-que-ruido")
    assert q["answer"] == "ganho"
    e = explain("ruido", "por-que-ruido")
    assert "$l_2$ vai de $-1051$ a $-12890$ A/(m s) (12 vezes)" in e and "from $-1051$ to $-12890$ A/(m s) (12 times)" in e
    r5, r25 = cached_design(step_cfg("ruido")), cached_design(step_cfg("ruido", observer__time_factor=0.25))
    assert r5.gains["L"][1] == pytest.approx(-1051, abs=0.5) and r25.gains["L"][1] == pytest.approx(-12890, abs=1)
    assert round(r25.gains["L"][1] / r5.gains["L"][1]) == 12
    assert round(r25.gains["L_d"][1] / r5.gains["L_d"][1]) == 12  # the discrete gain the lab runs, too
    np.testing.assert_allclose(r5.gains["K"], r25.gains["K"])  # "o K não muda"
    assert step_cfg("ruido").sampling.f0 == step_cfg("ruido", observer__time_factor=0.25).sampling.f0 == 2000.0
    assert "$z = e^{-64/2000} = 0{,}969$" in e and "$z = e^{-64/2000} = 0.969$" in e
    assert math.exp(-64 / 2000) == pytest.approx(0.969, abs=0.0005)
    assert np.max(np.abs(r25.poles["observer_digital_z"])) == pytest.approx(math.exp(-64 / 2000), abs=1e-4)
    rub = question("ruido", "escolha")["rubric"]
    for frag in ("P_ei cerca de 60 vezes", "l_2 12 vezes", "cerca de 3 vezes", "(−16 1/s) deixam de ser mais rápidos"):
        assert frag in rub["pt"]
    for frag in ("P_ei about 60 times", "l_2 12 times", "about 3 times", "(−16 1/s) are no longer faster"):
        assert frag in rub["en"]


# ---------------------------------------------------------------- zero error only for the nominal model
def test_a_heavier_ball_settles_below_the_reference_and_the_nominal_one_on_it():
    assert question("massa", "prever-massa")["answer"] == "abaixo"
    c = step_cfg("massa")
    assert c.disturbance.mass_factor == pytest.approx(1.05) and not c.observer.enabled
    s = run("massa")
    x = measure(s, "mean(x)", (3.0, 4.0))
    x_ref = float(s["x_ref"][-1])
    assert x * 1000 == pytest.approx(expected("massa", "x-massa"), rel=SAME)
    e = explain("massa", "x-massa")
    assert "Cerca de 7 mm abaixo da referência (que fica em 90,16 mm)" in e and "About 7 mm below the reference (which sits at 90.16 mm)" in e
    assert x > x_ref and round((x - x_ref) * 1000) == 7 and x_ref * 1000 == pytest.approx(90.16, abs=0.005)
    assert abs(x - x_ref) > 0.01 * x  # the measurement's 1 % tolerance excludes "on the reference"
    nominal = run("massa", disturbance__mass_factor=1.0)
    assert measure(nominal, "mean(x)", (3.0, 4.0)) == pytest.approx(x_ref, abs=1e-6)  # α: zero error, nominal
    # "O modelo linear prevê cerca de 5,5 mm; a planta não-linear afunda mais."
    assert "O modelo linear prevê cerca de 5,5 mm" in e and "The linear model predicts about 5.5 mm" in e
    from maglev.specht import SpechtParams, linear_model

    A, B, C = linear_model(SpechtParams.from_config(c.plant))
    K = np.asarray(cached_design(c).gains["K"]).reshape(1, 3)
    d = c.plant.g * (1 - 1 / c.disturbance.mass_factor)  # the extra weight as a downward acceleration at p0, i0
    lin = float((-C @ np.linalg.solve(A - B @ K, np.array([[0.0], [0.0], [d]])))[0, 0])
    assert lin * 1000 == pytest.approx(5.5, abs=0.05) and x - x_ref > lin
    src = SOURCE.read_text(encoding="utf-8") if SOURCE.exists() else ""
    if src:
        assert "rastreamento exato da saída em regime permanente" in src
    assert "rastreamento exato da saída em regime permanente" in body("massa")


# ---------------------------------------------------------------- the digital poles
def test_the_emulated_triple_pole_splits_near_its_image():
    assert question("digital", "prever-z")["answer"] == "separados"
    c = step_cfg("digital")
    rep = cached_design(c)
    img = expected("digital", "z-imagem")
    assert img == pytest.approx(math.exp(-16 / 2000), rel=1e-12)
    z = np.abs(np.asarray(rep.poles["closed_loop_digital_z"]))
    assert np.all(z < 1) and z.max() - z.min() > 5e-4  # apart, inside the circle
    assert abs(z.max() - img) > 5e-5 * img  # the image's tolerance excludes the lab's largest |z|
    slow = expected("digital", "z-lento")
    assert abs(slow - (-16)) > 0.01 * abs(slow)  # the measurement's 1 % excludes the designed -16
    e = explain("digital", "z-200")
    assert "de cerca de $-15{,}4$ a $-17{,}3$ 1/s; a 200 Hz, de $-13{,}7$ a $-21{,}2$" in e
    assert "from about $-15.4$ to $-17.3$ 1/s; at 200 Hz, from $-13.7$ to $-21.2$" in e
    f = COMPUTATIONS["specht_digital_pole"]
    assert f(c, what="slowest_s") == pytest.approx(-15.4, abs=0.05) and f(c, what="fastest_s") == pytest.approx(-17.3, abs=0.05)
    c200 = with_overrides(c, {"sampling.f0": 200.0})
    assert f(c200, what="slowest_s") == pytest.approx(-13.7, abs=0.05) and f(c200, what="fastest_s") == pytest.approx(-21.2, abs=0.05)
    assert expected("digital", "z-200") == pytest.approx(f(c200, what="slowest_s"))
    # "Um projeto direto em z (Ackermann sobre (Φ, Γ) com os polos em e^{λ_d T}) os poria no lugar exato"
    from maglev.design import loop
    from maglev.design.specht import place
    from maglev.specht import SpechtParams, linear_model

    A, B, _ = linear_model(SpechtParams.from_config(c.plant))
    T = 1.0 / c.sampling.f0
    Phi, Gam = loop.zoh(A, B, T)
    Kz = place(Phi, Gam.reshape(3, 1), [img] * 3)
    np.testing.assert_allclose(np.poly(Phi - Gam.reshape(3, 1) @ Kz)[1:], np.poly([img] * 3)[1:], atol=1e-9)


# ---------------------------------------------------------------- LQR against pole placement
def test_lqr_with_unit_weights_is_slower_and_mirrors_the_unstable_pole():
    assert question("lqr", "prever-lqr")["answer"] == "mais-lento"
    c = step_cfg("lqr")
    assert c.state_feedback.lqr_q == [1.0, 1.0, 1.0] and c.state_feedback.lqr_r == 1.0  # "Q = I e R = 1"
    assert "$Q = I$ e $R = 1$" in " ".join(header()["steps"][-1]["do"]["pt"])
    lq = measure(run("lqr", state_feedback__design="lqr"), "settling_time(x)", (1.0, 4.0))
    pl = measure(run("lqr"), "settling_time(x)", (1.0, 4.0))
    assert lq == pytest.approx(expected("lqr", "ts-lqr"), rel=SAME)
    assert lq > pl and abs(lq - pl) > 0.1 * lq  # slower; the 10 % tolerance excludes pole placement's
    e = explain("lqr", "ts-lqr")
    assert r"$+\sqrt{244{,}75} = +15{,}64$ 1/s" in e and r"$+\sqrt{244.75} = +15.64$ 1/s" in e
    assert r"$-7{,}77$ e $-15{,}73 \pm 1{,}28j$ 1/s" in e and r"$-7.77$ and $-15.73 \pm 1.28j$ 1/s" in e
    rep = cached_design(with_overrides(c, {"state_feedback.design": "lqr"}))
    p = sorted(rep.poles["closed_loop"], key=lambda z: (z.real, z.imag))
    assert math.sqrt(244.75) == pytest.approx(15.64, abs=0.005)
    assert p[-1].real == pytest.approx(-7.77, abs=0.005) and abs(p[-1].imag) < 1e-9
    assert p[0].real == pytest.approx(-15.73, abs=0.005) and abs(p[0].imag) == pytest.approx(1.28, abs=0.005)
    # near the expensive-control limit: the mirror of +15.64 and the coil's -7.5
    assert abs(abs(p[0]) - 15.64) < 0.2 and abs(p[-1].real + 7.5) < 0.3
    # "Com pesos escalados ($Q_{11} = 10^6$) ... o modelo linear se acomoda em 0,21 s"
    assert "o modelo linear se acomoda em 0,21 s" in e and "the linear model settles in 0.21 s" in e
    scaled = cached_design(with_overrides(c, {"state_feedback.design": "lqr", "state_feedback.lqr_q": [1e6, 1.0, 1.0]}))
    assert scaled.figures["step"]["settling_time"] == pytest.approx(0.21, abs=0.005)
    assert scaled.figures["step"]["settling_time"] < cached_design(c).figures["step"]["settling_time"]
    from maglev.controls import control_for

    assert control_for(c, "state_feedback.lqr_q") is None  # "esse peso não é um controle do laboratório"


# ---------------------------------------------------------------- the Design tab does not answer a measurement
def test_the_design_tabs_linear_settling_time_is_outside_the_measured_tolerance():
    """The Design tab shows the linear loop's t_s (0,470 s; with LQR 0,675 s); the settling times the student
    measures on the nonlinear plant (0,428 s; 0,616 s) are 9-10 % away: their 5 % tolerance excludes it."""
    for step, qid, ov in (("simulacao", "ts", {}), ("simulacao", "ts-200hz", {"sampling.f0": 200.0}),
                          ("lqr", "ts-lqr", {"state_feedback.design": "lqr"})):
        q = question(step, qid)
        got = expected(step, qid)
        lin = cached_design(with_overrides(step_cfg(step), ov)).figures["step"]["settling_time"]
        assert abs(lin - got) > q["tolerance"] * abs(got), (qid, got, lin)
    for step, qid in (("digital", "prever-z"), ("lqr", "prever-lqr"), ("cenario-1", "prever-sep")):
        assert question(step, qid)["lab"] == "conceal"


def test_a_measure_question_names_every_setting_an_earlier_question_of_its_step_changed():
    """The student's session is checked on the keys a question sets (its step's and its own): a setting an
    earlier question changed and this one leaves to its default is not seen (the walk read 0,8633 s, the printed
    K's, as ts-200hz's answer). So within a step the questions that change a setting come in an order where
    each later measure question names it again, or changes only what no later question leaves out."""
    h = header()
    for st in h["steps"]:
        step_set = set(st.get("set", {}))
        changed: set[str] = set()
        for q in st.get("questions", []):
            ans = q.get("answer")
            if not isinstance(ans, dict):
                continue
            own = set(ans.get("set", {}))
            if q["kind"] == "measure":
                leftover = changed - own - step_set
                assert not leftover, (st["id"], q["id"], leftover)
            changed |= own
