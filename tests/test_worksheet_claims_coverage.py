"""The numbers of the questions that cover what the worksheets skipped: P_fd and P_ea of Tables 2-3,
the back-EMF e_a and Shannon's condition, the spectra of Figures 16-17 and 21, and Figures 34 and 37-39.

As in tests/test_worksheet_claims.py, each test finds the claim in the worksheet's text (a reworded
claim fails here too) and computes its number with the design or the simulation.
"""

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import maglev
from maglev.labs.compute import COMPUTATIONS, cached_simulate
from maglev.plant import PabstParams

LABS = Path(__file__).resolve().parent.parent / "labs"
P5 = "pabst-5-malha-interna"
P6B = "pabst-6b-faixa-e-perfis"


def text(name: str) -> str:
    return (LABS / f"{name}.md").read_text(encoding="utf-8")


def header(name: str) -> dict:
    return tomllib.loads(text(name).split("+++")[1])


def question(name: str, step: str, qid: str) -> dict:
    st = next(s for s in header(name)["steps"] if s["id"] == step)
    return next(q for q in st["questions"] if q["id"] == qid)


def explain(name: str, step: str, qid: str) -> str:
    q = question(name, step, qid)
    return q["explain"]["pt"] + "\n" + q["explain"]["en"]


def cfg(preset: str, **ov):
    return maglev.load_config(preset, overrides={k.replace("__", "."): v for k, v in ov.items()})


def window(r, a, b=None):
    t = r.signals["t"]
    return (t >= a) & (t <= (t[-1] if b is None else b))


# ---------------------------------------------------------------- the split of pabst-6
def test_pabst6_is_split_and_keeps_its_step_ids():
    six, six_b = header("pabst-6-malha-externa"), header(P6B)
    assert [s["id"] for s in six["steps"]] == ["pd", "pid", "margem", "amostragem"]
    assert [s["id"] for s in six_b["steps"]] == ["faixa", "tensao", "perfis", "degraus"]
    for h in (six, six_b):
        assert re.search(r"Duração estimada: cerca de \d+ min\.$", h["summary"]["pt"])
        assert re.search(r"Estimated time: about \d+ min\.$", h["summary"]["en"])
    assert sorted(p.name for p in LABS.glob("pabst-6*.md")) == ["pabst-6-malha-externa.md", f"{P6B}.md"]


# ---------------------------------------------------------------- pabst-5: e_a, Shannon, Figure 21
def _p5():
    return cfg("pabst-inner", sampling__f0=2000.0, inner__discretization=2)


def test_pabst5_the_emf_is_larger_than_the_voltage_that_holds_the_current():
    """sqrt(P_ea) ~ 0.74 V against R * 1 A = 0.5 V."""
    e = explain(P5, "perturbacao", "pea-compara")
    assert "0{,}74" in e and "0.74" in e and "0{,}5$ V" in e and "0.5$ V" in e
    c = _p5()
    p = PabstParams.from_config(c.plant)
    res = cached_simulate(c)
    assert math.sqrt(res.metrics["P_ea"]) == pytest.approx(0.74, abs=0.01)
    assert p.R * 1.0 == pytest.approx(0.5)
    assert np.mean(res.signals["i"][window(res, 0.05)]) == pytest.approx(1.0, abs=0.01)  # the 1 A it holds


def test_pabst5_about_half_of_the_emf_power_is_above_the_nyquist_frequency():
    q = question(P5, "perturbacao", "ea-shannon")
    assert q["answer"]["args"]["f"] == COMPUTATIONS["nyquist_frequency"](_p5())  # the prompt's f0/2 = 1 kHz
    assert "cerca de metade" in q["explain"]["pt"] and "about half" in q["explain"]["en"]
    frac = COMPUTATIONS["band_power_fraction"](_p5(), signal="e_a", f=1000.0)
    assert 0.4 < frac < 0.6 and frac > q["answer"]["greater_than"]


def test_pabst5_the_closed_loop_amplifies_100_to_500_hz_and_attenuates_below_100():
    """+7 dB from 100 to 500 Hz (the sampled pair near 425 Hz), ~+2 dB above 1 kHz, about -20 dB
    below 100 Hz; the open-loop twin carries the closed loop's mean current (e_a ~ i)."""
    amp = explain(P5, "perturbacao", "banda-amplificada")
    att = explain(P5, "perturbacao", "banda-atenuada")
    assert "+7 dB" in amp and "+2 dB" in amp and "425 Hz" in amp
    assert "cerca de 21 dB" in att and "some 21 dB" in att  # -21 dB
    c = _p5()

    def g(lo, hi):
        return COMPUTATIONS["disturbance_gain_db"](c, f_lo=lo, f_hi=hi, duration=0.5)

    g_low, g_mid, g_high = g(1.0, 100.0), g(100.0, 500.0), g(1000.0, 5000.0)
    assert g_mid == pytest.approx(7.0, abs=1.0)
    assert g_high == pytest.approx(2.0, abs=1.0)
    assert g_low == pytest.approx(-20.0, abs=3.0)
    assert g_mid > max(g_low, g_high)
    # the twin: the same random position, the coil at the voltage of the same mean current
    from maglev.labs.compute.computations import _open_loop_twin

    closed = cached_simulate(c, 0.5)
    opened = cached_simulate(_open_loop_twin(c, closed, 0.03), 0.5)
    assert np.array_equal(closed.signals["x"], opened.signals["x"])
    i_c, i_o = (np.mean(r.signals["i"][window(r, 0.03)]) for r in (closed, opened))
    assert i_o == pytest.approx(i_c, rel=0.02)
    assert np.ptp(opened.signals["v"]) == pytest.approx(0.0, abs=1e-12)  # open loop: a fixed voltage
    # the pair the amplified band is named for
    z = np.asarray(maglev.design_report(c).poles["inner_discrete_z"])
    f_pair = np.max(np.abs(np.angle(z))) * 2000.0 / (2 * math.pi)
    assert 100.0 < f_pair < 500.0 and f_pair == pytest.approx(425.0, abs=5.0)


# ---------------------------------------------------------------- pabst-6b: Figure 34
def test_pabst6b_twice_the_voltage_makes_the_limit_cycle_move_the_sphere_more_at_1_khz():
    e = explain(P6B, "tensao", "por-que-vmax")  # after the prediction and the two measurements
    assert "0,24 mm, contra 0,02 mm" in e and "0.24 mm, against 0.02 mm" in e

    def run(v_max):
        return maglev.simulate("pabst-pid", duration=1.0, overrides={
            "reference.kind": "constant", "reference.mean": 0.02, "initial.x": 0.02, "sampling.f0": 1000.0,
            "limits.v_max": v_max})

    peaks = {}
    for v_max in (50.0, 100.0):
        r = run(v_max)
        m = window(r, 0.5, 1.0)
        peaks[v_max] = float(np.max(np.abs(r.signals["e_x"][m])))
        assert np.mean(np.abs(r.signals["v"][m]) >= 0.999 * v_max) > 0.2  # a limit cycle on the voltage limit
        assert r.metrics["contacts"] == 0
    assert peaks[50.0] * 1e3 == pytest.approx(0.02, abs=0.005)
    assert peaks[100.0] * 1e3 == pytest.approx(0.24, abs=0.01)
    assert peaks[100.0] / peaks[50.0] > 5
    assert maglev.design_report(cfg("pabst-pid", sampling__f0=1000.0)).figures["inner_max_abs_z"] > 1.0


# ---------------------------------------------------------------- pabst-6b: Figure 37 (drag)
def test_pabst6b_the_drag_predicted_from_the_reference_speed_and_measured():
    """c = 2 pi f A of the preset's sine; Morrison's f_d there; the run's peak is ~6 % below (the
    reference filter lowers the amplitude); about 1e-5 of the weight (~10 mN)."""
    q = question(P6B, "perfis", "fd-previsto")
    c = cfg("pabst-pid")
    assert c.reference.kind == "sine" and c.sampling.f0 == 2000.0
    c_peak = 2 * math.pi * c.reference.frequency * c.reference.amplitude
    assert q["answer"]["args"]["c"] == pytest.approx(c_peak, rel=1e-12)
    assert "0{,}0628" in q["hints"]["pt"][0] and round(c_peak, 4) == 0.0628
    predicted = COMPUTATIONS["drag_force"](c, c=c_peak)
    r = cached_simulate(c)
    measured = float(np.max(np.abs(r.signals["f_d"][window(r, 0.5, 1.0)])))
    e = explain(P6B, "perfis", "fd-medido")
    assert "Cerca de 6 % abaixo" in e and "About 6 % below" in e and "10^{-5}" in e
    assert 1 - measured / predicted == pytest.approx(0.06, abs=0.015)
    assert np.ptp(r.signals["x"][window(r, 0.5)]) / 2 < c.reference.amplitude  # the filtered amplitude
    weight = COMPUTATIONS["weight"](c)
    assert weight * 1e3 == pytest.approx(10.0, rel=0.05)
    assert 0.5e-5 < measured / weight < 2e-5


def test_pabst6b_the_drag_power_is_ten_orders_below_the_weight_squared():
    e = explain(P6B, "perfis", "pfd")
    assert "10^{-14}" in e and "dez ordens de grandeza" in e and "10^{-4}" in e
    c = cfg("pabst-pid")
    p_fd = cached_simulate(c).metrics["P_fd"]
    assert 10 ** -14.5 < p_fd < 10 ** -13.5
    w2 = COMPUTATIONS["weight"](c) ** 2
    assert 10 ** -4.5 < w2 < 10 ** -3.5
    assert math.log10(w2 / p_fd) == pytest.approx(10.0, abs=0.5)


# ---------------------------------------------------------------- pabst-6b: Figure 38 (EMF)
def test_pabst6b_the_square_wave_makes_the_emf_comparable_to_v():
    """P_ea: the square five orders of magnitude above the triangle and the sine; at the first jump
    |e_a| reaches ~21 V while v is on its 50 V limit; continuous profiles stay near 1 mV."""
    e = explain(P6B, "perfis", "pea-perfil")
    assert "cinco ordens de grandeza" in e and "cerca de 21 V" in e and "perto de 1 mV" in e and "about 21 V" in e
    runs = {k: cached_simulate(cfg("pabst-pid", reference__kind=k)) for k in ("square", "triangle", "sine")}
    p = {k: r.metrics["P_ea"] for k, r in runs.items()}
    assert math.log10(p["square"] / max(p["triangle"], p["sine"])) == pytest.approx(5.0, abs=0.5)
    sq = runs["square"]
    k = int(np.argmax(np.abs(sq.signals["e_a"])))
    assert abs(sq.signals["e_a"][k]) == pytest.approx(21.0, abs=1.0)
    assert abs(sq.signals["v"][k]) == pytest.approx(50.0)
    for kind in ("triangle", "sine"):
        assert 0.5e-3 < np.max(np.abs(runs[kind].signals["e_a"])) < 1.5e-3  # "near 1 mV"


def test_pabst6b_the_emf_of_the_sine_stays_below_the_nyquist_frequency():
    q = question(P6B, "perfis", "ea-shannon")
    c = cfg("pabst-pid", reference__kind="sine")
    assert q["answer"]["args"]["f"] == COMPUTATIONS["nyquist_frequency"](c)
    assert q["answer"]["set"] == {"reference.kind": "sine"}
    frac = COMPUTATIONS["band_power_fraction"](c, signal="e_a", f=1000.0)
    assert frac < 1e-6 < q["answer"]["greater_than"]
    assert COMPUTATIONS["band_power_fraction"](c, signal="e_a", f=10.0) < 1e-3  # "follows the 2 Hz speed"
    assert "cerca de metade" in q["explain"]["pt"]  # pabst-5's share, checked above


# ---------------------------------------------------------------- pabst-6b: Figure 39
def test_pabst6b_the_square_at_1_khz_leaves_the_sphere_on_the_coil_and_i_about_zero():
    e = explain(P6B, "perfis", "quadrada-1k")
    assert "valor eficaz de cerca de 0,4 A" in e and "RMS value of about 0.4 A" in e  # RMS, peaks ±0,9 A
    c = cfg("pabst-pid", sampling__f0=1000.0, reference__kind="square")
    r = cached_simulate(c)
    m = window(r, 0.5, 1.0)
    p = PabstParams.from_config(c.plant)
    assert np.mean(r.signals["x"][m]) == pytest.approx(p.D / 2, abs=5e-6)  # on the coil face (a few um)
    assert np.max(r.signals["x"][m]) < p.D / 2 + 1e-5
    i = r.signals["i"][m]
    assert abs(np.mean(i)) < 0.05 and np.std(i) == pytest.approx(0.4, abs=0.05)
    assert np.max(np.abs(r.signals["v"][m])) == pytest.approx(50.0)  # the current loop's limit cycle


def test_pabst4_the_z_plane_sweep_crosses_the_circle_near_1_36_khz():
    """pabst-4a's plano-z step: max |z| ~ 1.2 at 1 kHz; all poles inside from ~1.36 kHz (13.6 times
    the 100 Hz bandwidth); at 4 kHz |z| ~ 0.91 > 0.83 at 2 kHz, yet the slowest pole's time constant
    is nearly the same (~2.6 ms): the mapping z = e^{sT0}, not a loop closer to instability."""
    from maglev.config import load_config
    from maglev.labs.compute import cached_design

    p4 = "pabst-4a-amostragem-plano-z"  # the z-plane step moved with pabst-4's split
    zmax = {f: cached_design(load_config("pabst-inner", overrides={"sampling.f0": f})).figures["inner_max_abs_z"]
            for f in (1000.0, 2000.0, 4000.0)}
    assert "Maior que 1: o par mais rápido" in explain(p4, "plano-z", "z-1k") and zmax[1000.0] > 1.0  # no "1,2": atraso-z (1,19) comes later
    f_lim = COMPUTATIONS["stability_limit_f0"](load_config("pabst-inner"), f_lo=1000.0, f_hi=4000.0)
    assert "1,36 kHz: 13,6 vezes" in explain(p4, "plano-z", "f0-limite") and f_lim == pytest.approx(1360, abs=10)
    assert zmax[1000.0] > 1 > cached_design(load_config("pabst-inner", overrides={"sampling.f0": f_lim})).figures["inner_max_abs_z"]
    prompt = question(p4, "plano-z", "tau-4k")["prompt"]["pt"]
    assert "(≈ 0,91)" in prompt and "(≈ 0,83)" in prompt
    assert round(zmax[4000.0], 2) == 0.91 and round(zmax[2000.0], 2) == 0.83
    tau = {f: COMPUTATIONS["discrete_time_constant"](load_config("pabst-inner", overrides={"sampling.f0": f}))
           for f in (2000.0, 4000.0)}
    assert "Cerca de 2,6 ms, quase o mesmo" in explain(p4, "plano-z", "tau-4k")
    assert round(tau[4000.0] * 1e3, 1) == 2.6 and abs(tau[4000.0] / tau[2000.0] - 1) < 0.05
