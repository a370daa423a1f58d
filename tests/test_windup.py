"""The inner PID's anti-windup switch (``inner.anti_windup``) and pabst-4's windup step.

The scenario is the worksheet's: the pabst-pd cascade, a 20 -> 40 mm reference step at t = 0.1 s, the
thesis's +-50 V. With the switch on (the default, the engine as it always was) v sits at the limit
10.5-11.5 ms; off, the sum of Discretization 1 and the recursion of 2 wind up and v stays at a
limit for 253 ms, the coil carries 9.9 A with its reference at zero and the sphere hits the coil
(benchmarks/windup.py prints these figures).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import maglev
from maglev.engine.kernels import cascade as K
from maglev.labs import load_worksheet
from maglev.measurements import measure

ROOT = Path(__file__).resolve().parent.parent
SHEET = ROOT / "labs" / "pabst-4-controle-discreto.md"

STEP = {"reference.kind": "step", "reference.mean": 0.02, "reference.amplitude": 0.02, "reference.step_time": 0.1,
        "reference.prefilter": "first_order", "initial.x": 0.02}
T0 = 1.0 / 2000.0


def ov(disc: int, aw: bool, **more) -> dict:
    return {**STEP, "inner.discretization": disc, "inner.anti_windup": aw, **more}


_RUNS: dict = {}


def run(preset: str, disc: int, aw: bool, v_max: float = 50.0):
    key = (preset, disc, aw, v_max)
    if key not in _RUNS:
        _RUNS[key] = maglev.simulate(preset, duration=0.6, overrides=ov(disc, aw, **{"limits.v_max": v_max}))
    return _RUNS[key]


def saturated_ms(r, v_max: float = 50.0) -> float:
    t = r.signals["t"]
    after = t >= 0.1
    return float(np.count_nonzero(np.abs(r.signals["v"][after]) >= v_max) * (t[1] - t[0]) * 1e3)


# ---------------------------------------------------------------- the switch
def test_the_default_is_the_anti_windup_and_it_travels_in_P():
    cfg = maglev.load_config("pabst-pd")
    assert cfg.inner.anti_windup is True
    on = maglev.Simulation(cfg).P
    off = maglev.Simulation(maglev.load_config("pabst-pd", overrides={"inner.anti_windup": False})).P
    assert on[K.P_IN_AW] == 1.0 and off[K.P_IN_AW] == 0.0
    assert np.array_equal(np.delete(on, K.P_IN_AW), np.delete(off, K.P_IN_AW))  # nothing else moves


def test_an_explicit_true_is_the_default_run_bitwise():
    a = maglev.simulate("pabst-pd", duration=0.3, overrides=STEP)
    b = maglev.simulate("pabst-pd", duration=0.3, overrides={**STEP, "inner.anti_windup": True})
    assert all(np.array_equal(a.signals[k], b.signals[k]) for k in a.signals)


def test_a_bad_value_is_one_line_naming_the_field():
    with pytest.raises(maglev.ConfigError) as e:
        maglev.load_config("pabst-pd", overrides={"inner.anti_windup": "sometimes"})
    assert "inner.anti_windup" in str(e.value) and "\n" not in str(e.value)


def samples(disc: int, aw: bool, t_end: float = 0.2):
    """Per sample after the step: (sum of form 1, stored u[n-1] of forms 2-3, v applied, e_i)."""
    sim = maglev.Simulation(maglev.load_config("pabst-pd", overrides=ov(disc, aw)))
    sim.advance(0.1)
    rows = []
    while sim.time < t_end:
        sim.advance(T0)
        rows.append((sim.S[K.S_ISUM], sim.S[K.S_IU1], sim.S[K.S_V], sim.S[K.S_IE1]))
    return np.array(rows)


def test_without_anti_windup_the_position_forms_sum_grows_while_v_is_saturated():
    """Form 1: on, the sum stands still in every sample where v is clipped and the error pushes it
    further out (conditional integration; |sum| <= 0.30 over 0.1-0.2 s); off, it moves in the error's
    direction in each of those samples and reaches ~18 (x K_p: thousands of volts)."""
    for aw in (True, False):
        r = samples(1, aw)
        isum, v, ei = r[:, 0], r[:, 2], r[:, 3]
        # a sample n whose v is at the limit with e_i pushing it further: what did the sum do there?
        pushing = (np.abs(v[1:]) >= 50.0) & (ei[1:] * v[1:] > 0.0)
        step = np.diff(isum)[pushing]
        assert np.count_nonzero(pushing) >= 15  # measured 23 (on) and 76 (off) of 200 samples
        if aw:
            assert np.all(step == 0.0)
            assert np.max(np.abs(isum)) < 0.5  # measured 0.30
        else:
            assert np.all(step * ei[1:][pushing] > 0.0)  # the sum winds in the error's direction
            assert np.max(np.abs(isum)) > 10.0  # measured 18.3


def test_without_anti_windup_the_incremental_form_remembers_thousands_of_volts():
    on, off = samples(2, True), samples(2, False)
    assert np.max(np.abs(on[:, 1])) <= 50.0  # the saturated output: what the coil got
    assert np.max(np.abs(off[:, 1])) > 1000.0  # measured 3537 V against the coil's 50


def test_without_anti_windup_the_response_is_measurably_worse():
    """Measured: v at a limit 11.5 / 10.5 ms (forms 1 / 2) on, 253 / 253.5 ms off; peak |e_i| over
    0.1-0.4 s 2.15 / 2.77 A on, 9.877 A off; no contact on, 7 off; P_ei 0.048 / 0.092 A^2 on, 9.10 off."""
    win = (0.1, 0.6)
    for disc, sat_on, peak_on in ((1, 11.5, 2.152), (2, 10.5, 2.770)):
        on, off = run("pabst-pd", disc, True), run("pabst-pd", disc, False)
        assert saturated_ms(on) == pytest.approx(sat_on, abs=1.0)
        assert saturated_ms(off) == pytest.approx(253.0, abs=5.0)
        assert measure(on.signals, "peak(e_i)", (0.1, 0.4)) == pytest.approx(peak_on, rel=0.02)
        assert measure(off.signals, "peak(e_i)", (0.1, 0.4)) == pytest.approx(9.877, rel=0.02)
        assert measure(on.signals, "contacts", win) == 0
        assert measure(off.signals, "contacts", win) >= 3  # measured 7
        assert measure(off.signals, "P_ei", win) > 50 * measure(on.signals, "P_ei", win)  # measured ~100-190x


def test_without_anti_windup_the_two_forms_are_one_algorithm():
    """Form 2 with an unsaturated u[n-1] is form 1's sum written by differences: before the first
    contact the runs differ by rounding only (x by 3e-10 m, i by 1e-6 A; the contacts then part them)."""
    a, b = run("pabst-pd", 1, False), run("pabst-pd", 2, False)
    t = a.signals["t"]
    w = (t >= 0.1) & (t <= 0.4)
    assert np.max(np.abs(a.signals["x"][w] - b.signals["x"][w])) < 1e-8
    assert np.max(np.abs(a.signals["i"][w] - b.signals["i"][w])) < 1e-4


def test_switching_the_anti_windup_back_on_live_clips_a_wound_recursion():
    sim = maglev.Simulation(maglev.load_config("pabst-pd", overrides=ov(2, False)))
    sim.advance(0.165)  # inside the wound stretch: |u[n-1]| > 1000 V
    assert abs(sim.S[K.S_IU1]) > 1000.0
    sim.update({"inner.anti_windup": True})
    assert abs(sim.S[K.S_IU1]) <= 50.0 and abs(sim.S[K.S_IU2]) <= 50.0
    sim.advance(0.1)
    assert np.isfinite(sim.S[K.S_X])


CHILD = r"""
import json, sys
import maglev
ov = json.loads(sys.argv[1])
out = {}
for disc in (1, 2):
    r = maglev.simulate("pabst-pd", duration=0.2, overrides={**ov, "inner.discretization": disc})
    out[disc] = {k: r.signals[k].tolist() for k in ("x", "i", "v")}
print(json.dumps(out))
"""


def test_plain_python_agrees_with_the_compiled_kernel_without_anti_windup():
    """The kernel run as plain Python (NUMBA_DISABLE_JIT=1, the engine's reference) through the wound
    stretch: bitwise the compiled run (measured: equal), ~4 s."""
    o = {**STEP, "inner.anti_windup": False, "output.sample_rate": 2000.0}
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-c", CHILD, json.dumps(o)], capture_output=True, text=True, env=env,
                       timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    plain = json.loads(p.stdout)
    for disc in (1, 2):
        r = maglev.simulate("pabst-pd", duration=0.2, overrides={**o, "inner.discretization": disc})
        for k in ("x", "i", "v"):
            assert np.array_equal(np.array(plain[str(disc)][k]), r.signals[k]), (disc, k)


# ---------------------------------------------------------------- pabst-4's claims
def text() -> str:
    return SHEET.read_text(encoding="utf-8")


def test_pabst4_windup_step_is_the_pd_cascade_of_this_file():
    """The step's settings over pabst-inner are pabst-pd with the 20 -> 40 mm step: the same run."""
    ws = load_worksheet(SHEET)
    a = maglev.simulate(ws.config("windup", {"inner.discretization": 1, "inner.anti_windup": False}), duration=0.6)
    b = run("pabst-pd", 1, False)
    assert all(np.array_equal(a.signals[k], b.signals[k]) for k in b.signals)
    assert "inner.anti_windup" in ws.open_controls("windup")


def test_pabst4_windup_answers_are_what_the_engine_computes():
    ws = load_worksheet(SHEET)
    on2, off1, off2 = run("pabst-pd", 2, True), run("pabst-pd", 1, False), run("pabst-pd", 2, False)
    assert ws.expected("windup", "pico-com") == pytest.approx(measure(on2.signals, "peak(e_i)", (0.1, 0.4)), rel=1e-9)
    assert ws.expected("windup", "pico-sem") == pytest.approx(measure(off1.signals, "peak(e_i)", (0.1, 0.4)), rel=1e-9)
    assert ws.expected("windup", "prever-d1") == "yes" and measure(off1.signals, "contacts", (0.1, 0.6)) > 0
    # the d2 question's 5 A threshold sits between the two answers, far from both
    assert ws.expected("windup", "prever-d2") == "no"
    assert measure(on2.signals, "peak(e_i)", (0.1, 0.4)) < 0.7 * 5.0 < 0.5 * measure(off2.signals, "peak(e_i)", (0.1, 0.4))


def test_pabst4_windup_stated_numbers():
    s = text()
    # "Cerca de 10 A, mais de três vezes o de antes, e a esfera bate na bobina pouco depois de 0,4 s"
    assert "Cerca de 10 A, mais de três vezes" in s and "About 10 A, more than three times" in s
    assert "pouco depois de 0,4 s" in s and "just after 0.4 s" in s
    on2, off1 = run("pabst-pd", 2, True), run("pabst-pd", 1, False)
    p_on, p_off = measure(on2.signals, "peak(e_i)", (0.1, 0.4)), measure(off1.signals, "peak(e_i)", (0.1, 0.4))
    assert round(p_off) == 10 and 3.0 < p_off / p_on < 4.0
    t_hit = measure(off1.signals, "contact_time", (0.1, 0.6))
    assert 0.4 < t_hit < 0.42  # measured 0.406
    # "Em 0,36 s a bobina conduz 9,9 A com a referência em zero", through negative values
    assert "Em 0,36 s a bobina conduz 9,9 A" in s and "At 0.36 s the coil carries 9.9 A" in s
    t, i, iref = off1.signals["t"], off1.signals["i"], off1.signals["i_ref"]
    w = (t >= 0.1) & (t <= 0.4)
    k = np.nonzero(w)[0][np.argmax(np.abs(off1.signals["e_i"][w]))]
    assert round(t[k], 2) == 0.36 and round(i[k], 1) == 9.9 and iref[k] == pytest.approx(0.0, abs=1e-9)
    assert i[w].min() < -5.0  # measured -9.06 A
    # "são 250 ms sem anti-windup contra 11 ms com ele"; the final PID "só por 2 a 6 ms"
    assert "são 250 ms sem anti-windup contra 11 ms" in s and "it is 250 ms without anti-windup against 11 ms" in s
    for disc in (1, 2):
        assert saturated_ms(run("pabst-pd", disc, False)) == pytest.approx(250.0, rel=0.03)
        assert saturated_ms(run("pabst-pd", disc, True)) == pytest.approx(11.0, abs=1.0)
    assert "só por 2 a 6 ms" in s and "for only 2 to 6 ms" in s
    for disc in (1, 2):
        for aw in (True, False):
            assert 2.0 <= saturated_ms(run("pabst-pid", disc, aw)) <= 6.0  # measured 2.5-5.5
    # "chega a milhares de volts"
    assert "chega a milhares de volts" in s and "reaches thousands of volts" in s
    assert np.max(np.abs(samples(2, False)[:, 1])) > 1000.0


def test_pabst4_no_longer_says_the_engine_cannot_show_windup():
    s = text()
    assert "como no laboratório; na Discretização 1 o laboratório para o somatório" not in s
    assert '"inner.anti_windup"' in s.split("+++")[1]
