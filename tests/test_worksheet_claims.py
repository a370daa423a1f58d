"""The numbers the worksheets state, recomputed with the engine.

Each test finds the claim in the worksheet's text (so a reworded claim fails here too) and computes
the number with the design or the simulation; none restates a constant as its own evidence.
"""

import math
from pathlib import Path

import numpy as np
import pytest

import maglev
from maglev.analysis import dominant_frequency
from maglev.labs.compute import COMPUTATIONS
from maglev.plant import PabstParams

LABS = Path(__file__).resolve().parent.parent / "labs"


def text(name: str) -> str:
    return (LABS / f"{name}.md").read_text(encoding="utf-8")


def cfg(preset: str, **ov):
    return maglev.load_config(preset, overrides={k.replace("__", "."): v for k, v in ov.items()})


def window(r, a, b=None):
    t = r.signals["t"]
    return (t >= a) & (t <= (t[-1] if b is None else b))


# ---------------------------------------------------------------- pabst-1
def test_pabst1_buoyancy_is_1_69e_6_newton():
    s = text("pabst-1-malha-aberta")
    assert r"f_e \approx 1{,}69\times10^{-6}" in s and r"f_e \approx 1.69\times10^{-6}" in s
    c = cfg("pabst-open-loop")
    assert COMPUTATIONS["buoyancy_force"](c) == pytest.approx(1.69e-6, rel=0.005)


def test_pabst1_contact_time_predicted_from_the_unstable_pole():
    """lambda^2 = 2(g - f_e/m)/x_e from the linearization; delta0 cosh(lambda t) reaching D/2 gives
    ~0.19 s; the nonlinear run touches at ~0.17 s; the prediction passes the question's 15 % (the measurement's
    own 4 %, which refuses it, is in tests/test_worksheet_claims_teaching_a.py)."""
    s = text("pabst-1-malha-aberta")
    assert "0,19 s" in s and "0.19 s" in s
    c = cfg("pabst-open-loop", initial__x=0.0199, inner__open_loop_x_e=0.02)
    p = PabstParams.from_config(c.plant)
    x_e = 0.02
    lam2 = 2 * p.k * p.i_e(x_e) ** 2 / (p.m * x_e ** 3)  # d/dx of -k i^2/(m x^2) at fixed i_e
    assert lam2 == pytest.approx(-100.0 * COMPUTATIONS["hover_acceleration"](c), rel=1e-6)  # the answer's recipe
    lam = math.sqrt(lam2)
    assert lam == pytest.approx(31.3, abs=0.1)
    t_pred = math.acosh((x_e - p.x_min) / 1e-4) / lam  # delta x from -0.1 mm to D/2 - x_e
    assert "16{,}83" in s and "16.83" in s and (x_e - p.x_min) * 1e3 == pytest.approx(16.83)
    t_sim = COMPUTATIONS["contact_time"](c)
    assert round(t_pred, 2) == 0.19 and round(t_sim, 2) == 0.17
    assert abs(t_pred - t_sim) / t_sim < 0.15  # the prediction question's tolerance


# ---------------------------------------------------------------- Elias et al. (2016)
def test_elias_the_feedforward_of_w_not_gamma_attenuates_the_vibration():
    """Eqs. 9-10 put w(t) inside i0^2: with it x1 moves ~14.5 um peak to peak, without it the same
    feedback leaves ~1.56 mm, about a hundred times more (the worksheet says 'cerca de cem vezes')."""
    s = text("elias-2016-fuzzy")
    assert '"fuzzy.offset_w"' in s.split("+++")[1] and "cerca de cem vezes" in s and "a hundred times" in s

    def p2p(offset_w):
        r = maglev.simulate("elias-ts-fuzzy", duration=3.0, overrides={"fuzzy.offset_w": offset_w})
        x1 = r.signals["x1"][window(r, 2.0, 3.0)]
        return float(x1.max() - x1.min())

    on, off = p2p(True), p2p(False)
    assert on == pytest.approx(14.5e-6, rel=0.1)
    assert off == pytest.approx(1.56e-3, rel=0.1)
    assert 50 < off / on < 200
    assert off > 1e-4  # the worksheet's yes/no threshold: the feedback alone does not hold 0.1 mm


# ---------------------------------------------------------------- pabst-3
def _p3(f0, x_filter):
    return maglev.simulate("pabst-pid", duration=1.0, overrides={
        "reference.kind": "constant", "reference.mean": 0.02, "initial.x": 0.02,
        "sampling.f0": f0, "outer.x_filter": x_filter})


def test_pabst3_the_250_hz_line_is_the_current_loops_limit_cycle_in_v():
    """At 1 kHz the line of c(t) is at f0/4 = 250 Hz and v(t) switches between the +-50 V limits at
    that frequency; with the x filter on the line stays (~267 Hz, still saturating); at 2 kHz,
    where the sampled current loop is stable, v does not saturate and c is quiet."""
    s = text("pabst-3-linearizacao")
    assert "ciclo-limite" in s and "267 Hz" in s and "segurando um $x$ antigo" not in s
    for x_filter, f_expect in ((False, 250.0), (True, 267.0)):
        r = _p3(1000.0, x_filter)
        m = window(r, 0.3)
        t, v, c = r.signals["t"][m], r.signals["v"][m], r.signals["c"][m]
        f_c = dominant_frequency(t, c, f_min=20.0)
        assert f_c == pytest.approx(f_expect, rel=0.03)
        assert dominant_frequency(t, v, f_min=20.0) == pytest.approx(f_c, rel=0.01)
        assert np.mean(np.abs(v) >= 0.999 * 50.0) > 0.3
    design = maglev.design_report(cfg("pabst-pid", sampling__f0=1000.0))
    assert design.figures["inner_max_abs_z"] > 1.0
    r = _p3(2000.0, False)
    m = window(r, 0.3)
    assert np.max(np.abs(r.signals["v"][m])) < 49.0
    assert np.std(r.signals["c"][m]) < 1e-3 * np.std(_p3(1000.0, False).signals["c"][m])


def test_pabst3_static_law_does_not_decouple_gravity_the_pd_keeps_an_error():
    """rho = r = 2: eq. 36 linearizes u -> x but gravity still acts on x''; the PD leaves
    -(g - f_e/m)/K_p (about -0.85 mm with t_a = 50 ms, 3 %), which the run shows."""
    assert r"\rho > r" in text("pabst-3-linearizacao")
    over = {"outer.kind": "pd", "outer.settling_time": 0.05, "outer.overshoot": 0.03, "outer.x_filter": False,
            "reference.kind": "step", "reference.step_time": 0.1}
    c = maglev.load_config("pabst-pid", overrides=over)
    e_pred = COMPUTATIONS["pd_steady_error"](c)
    assert e_pred == pytest.approx(-0.85e-3, rel=0.03)
    r = maglev.simulate(c, duration=0.5)
    assert np.mean(r.signals["e_x"][window(r, 0.4, 0.5)]) == pytest.approx(e_pred, rel=0.05)


# ---------------------------------------------------------------- pabst-4
def test_pabst4_lagged_derivative_pole_and_p2_with_the_panels_and_the_printed_gains():
    """Eqs. 51-52 factor as (1 - z^-1)(1 + gamma z^-1): the pole is at -gamma = e^{-T0/T1}. With the
    panel's T_d, p2 = 0.0110 (0.0098 with the printed T_d); eq. 53 as printed gives 0.833 with the
    panel's T_i (0.816 with the printed one)."""
    from maglev.design.cascade import pid_discrete

    s = text("pabst-4-controle-discreto")
    for needle in ("(1 - z^{-1})(1 + \\gamma z^{-1})", "o $T_d$ do painel", "o $T_i$ do painel", "0,0098", "0,816"):
        assert needle in s, needle
    c = cfg("pabst-inner", sampling__f0=2000.0, inner__discretization=2)
    g = maglev.design_report(c).gains["inner"]
    T0 = 1 / 2000.0
    pid = pid_discrete(g["kp"], g["ti"], g["td"], T0, 3)
    roots = np.roots(pid.den)
    assert sorted(roots.real) == pytest.approx(sorted([1.0, math.exp(-T0 / (0.1 * g["td"]))]), abs=1e-9)
    assert COMPUTATIONS["pid_coefficient"](c, form=3, coefficient="p2") == pytest.approx(0.0110, abs=5e-5)
    assert COMPUTATIONS["pid_coefficient"](c, form=3, coefficient="p2", literal=True) == pytest.approx(0.833, abs=5e-4)
    printed = {e.quantity if hasattr(e, "quantity") else e["quantity"]: e for e in maglev.design_report(c).paper_check}

    def printed_value(q):
        e = printed[q]
        v = e.paper if hasattr(e, "paper") else e["paper"]
        return float(str(v).replace(",", "."))

    td_p, ti_p = printed_value("inner T_d"), printed_value("inner T_i")
    assert math.exp(-T0 / (0.1 * td_p)) == pytest.approx(0.0098, abs=5e-5)
    assert math.exp(-T0 / ti_p) == pytest.approx(0.816, abs=5e-4)


def test_pabst4_the_hold_costs_45_degrees_and_under_1_db_at_a_quarter_of_f0():
    s = text("pabst-4a-amostragem-plano-z")
    assert "−45°" in s and "10 a 30 vezes" in s
    for f0 in (1000.0, 2000.0, 4000.0):
        c = cfg("pabst-inner", sampling__f0=f0)
        f = f0 / 4
        phase_deg = -math.degrees(2 * math.pi * f * COMPUTATIONS["zoh_delay"](c))
        assert phase_deg == pytest.approx(-45.0, abs=1e-9)
        assert COMPUTATIONS["zoh_gain_db"](c, f=f) == pytest.approx(-0.912, abs=0.005)
    c = cfg("pabst-inner", sampling__f0=2000.0)
    assert COMPUTATIONS["zoh_delay"](c) * -180000.0 == pytest.approx(-45.0)  # the worksheet's answer recipe
    # Shannon's 200 Hz is far from a working rate: 1 kHz (5x) is unstable, 2 kHz (10x ... 20x f_b) stable
    assert COMPUTATIONS["shannon_rate"](c) == pytest.approx(200.0)
    assert not maglev.design_report(cfg("pabst-inner", sampling__f0=1000.0)).figures["inner_discrete_stable"]
    assert maglev.design_report(c).figures["inner_discrete_stable"]


def test_pabst4_the_spectrum_peak_is_the_sampled_loops_425_hz_pair():
    """pabst-4a: the pole printed in the prediction gives 425 Hz, the lab measures 416.7 Hz.
    The prediction is a band that holds both; the measurement's tolerance excludes the pole's 425 Hz, so
    a student who types the prediction into the measurement is told to read the lab."""
    from tests.test_worksheet_claims_coverage import question as q_of

    s = text("pabst-4a-amostragem-plano-z")
    assert "0{,}187 \\pm 0{,}778j" in s and "\\approx 425$ Hz" in s
    assert "Cerca de 417 Hz, uns 8 Hz abaixo dos 425 Hz previstos" in s and "resolução do espectro de uma janela de 70 ms (14 Hz)" in s
    c = cfg("pabst-inner", sampling__f0=2000.0, inner__discretization=2)
    z = np.asarray(maglev.design_report(c).poles["inner_discrete_z"])
    fast = z[np.argmax(np.abs(np.angle(z)))]
    assert fast.real == pytest.approx(0.187, abs=0.001) and abs(fast.imag) == pytest.approx(0.778, abs=0.001)
    assert abs(np.angle(fast)) == pytest.approx(1.335, abs=0.001)  # the explanation's theta
    f_pole = abs(np.angle(fast)) * 2000.0 / (2 * math.pi)
    assert round(f_pole) == 425
    r = maglev.simulate(c, duration=0.1)
    m = window(r, 0.03, 0.1)
    f_meas = dominant_frequency(r.signals["t"][m], r.signals["i"][m], f_min=20.0)
    assert round(f_meas) == 417 and round(f_pole - f_meas) == 8 and f_pole - f_meas < 1 / 0.07
    pred = q_of("pabst-4a-amostragem-plano-z", "shannon", "espectro-previsto")
    assert pred["predicts"] == "espectro"
    band = next(ch["value"] for ch in pred["choices"] if ch["id"] == "polo")
    assert band["greater_than"] < f_meas < band["less_than"] and band["greater_than"] < f_pole < band["less_than"]
    for ch in pred["choices"]:  # the other bands hold neither
        if ch["id"] != "polo":
            v = ch["value"]
            assert not (v["greater_than"] < f_pole < v["less_than"]) and not (v["greater_than"] < f_meas < v["less_than"])
    meas = q_of("pabst-4a-amostragem-plano-z", "shannon", "espectro")
    assert abs(f_pole - f_meas) > meas["tolerance"] * f_meas  # the prediction is not accepted as the measurement
    assert "1,5 %" in meas["prompt"]["pt"] and meas["tolerance"] == 0.015


# ---------------------------------------------------------------- pabst-5
def test_pabst5_discretization_3_at_2_khz_is_unstable_with_the_correct_gamma():
    """The printed gamma explains only 4 kHz: with gamma from T_1, Discretization 3 is stable at
    4 kHz (|z| ~ 0.96) but unstable at 2 kHz (|z| ~ 1.47). The cause: T_1 = 0.1 T_d ~ 0.11 ms is shorter
    than T_0, so q0 = K_p (1 + T_d/T_1) = 11 K_p ~ 2100 V/A against 634 V/A for Discretization 2."""
    s = text("pabst-5-malha-interna")
    assert "a 2 e 4 kHz" not in s
    for needle in ("|z| \\\\approx 1{,}47", "2100 V/A", "634 V/A", "0{,}11$ ms", "|z| \\\\approx 0{,}96"):
        assert needle in s, needle

    def d(f0, disc, **kw):
        c = cfg("pabst-inner", sampling__f0=f0, inner__discretization=disc, **kw)
        return c, maglev.design_report(c)

    c3, r3 = d(2000.0, 3)
    assert r3.figures["inner_max_abs_z"] == pytest.approx(1.47, abs=0.01)
    assert d(4000.0, 3)[1].figures["inner_max_abs_z"] == pytest.approx(0.96, abs=0.01)
    assert not d(4000.0, 3, inner__literal_eq53=True)[1].figures["inner_discrete_stable"]
    _, r2 = d(2000.0, 2)
    g = r2.gains["inner"]
    assert 0.1 * g["td"] == pytest.approx(0.11e-3, abs=0.005e-3) and 0.1 * g["td"] < 1 / 2000.0
    q0_3 = COMPUTATIONS["pid_coefficient"](c3, form=3, coefficient="q0")
    assert q0_3 == pytest.approx(11 * g["kp"]) and q0_3 == pytest.approx(2100, rel=0.01)
    assert r3.gains["inner"]["q"][0] == pytest.approx(q0_3)
    assert r2.gains["inner"]["q"][0] == pytest.approx(634, abs=1)
    assert math.exp(-0.5e-3 / (0.1 * g["td"])) == pytest.approx(0.011, abs=0.0005)


# ---------------------------------------------------------------- pabst-2
def test_pabst2_a_40_mm_reference_from_20_mm_pulls_the_sphere_to_the_coil():
    """From 20 mm with the reference at 40 mm: the PID's first sample is clipped at u = 0 and stored
    clipped; the next adds (q0 + q1) e, the derivative's fall, about -4800 m/s^2. The current reaches
    ~12 A, the sphere touches at 18 ms, stays until ~0.27 s (a bounce), then settles at 40 mm."""
    s = text("pabst-2-modelagem")
    assert "em 18 ms" in s and "até cerca de 0,27 s" in s and "cerca de 12 A" in s
    assert "1,64" not in s.split('id = "fmag"')[1].split("answer")[0]
    over = {"reference.kind": "constant", "reference.mean": 0.04}
    r = maglev.simulate("pabst-pid", duration=1.0, overrides={**over, "initial.x": 0.02})
    q = maglev.design_report(cfg("pabst-pid", **{k.replace(".", "__"): v for k, v in over.items()})).gains["outer"]["q"]
    assert np.min(r.signals["u"]) == pytest.approx((q[0] + q[1]) * 0.02, rel=1e-3)
    assert q[0] * 0.02 > 0 > (q[0] + q[1]) * 0.02  # the kick's rise is cut by u <= 0, its fall is not
    assert np.max(r.signals["i"]) == pytest.approx(12.0, abs=0.5)
    t, x = r.signals["t"], r.signals["x"]
    on = (x <= PabstParams().x_min + 1e-6).astype(int)
    starts, ends = t[1:][np.diff(on) == 1], t[1:][np.diff(on) == -1]
    assert starts[0] == pytest.approx(0.018, abs=0.001)
    assert ends[-1] == pytest.approx(0.27, abs=0.005) and ends[-1] - starts[0] > 0.24
    assert abs(np.mean(x[window(r, 0.6)]) - 0.04) < 1e-4
    r = maglev.simulate("pabst-pid", duration=1.0, overrides={**over, "initial.x": 0.04})
    assert r.metrics["contacts"] == 0
    c = cfg("pabst-pid")
    assert np.mean(r.signals["i"][window(r, 0.6)]) == pytest.approx(COMPUTATIONS["equilibrium_current"](c, x_e=0.04), rel=0.01)


def test_pabst4_without_the_anti_aliasing_filter_the_designed_loop_flips_every_sample():
    """The gains count on H_f (eqs. 77-78): without it a pole sits at z ~ -4.8 (q0 T0 / L ~ 5) and
    the current oscillates at f0/2."""
    s = text("pabst-4a-amostragem-plano-z")
    assert "z \\\\approx -4{,}8" in s and "q_0 T_0/L \\\\approx 5" in s
    c = cfg("pabst-inner", sampling__f0=2000.0, inner__anti_aliasing=False)
    rep = maglev.design_report(c)
    z = np.asarray(rep.poles["inner_discrete_z"])
    worst = z[np.argmax(np.abs(z))]
    assert worst.real == pytest.approx(-4.8, abs=0.05) and abs(worst.imag) < 1e-9
    assert rep.gains["inner"]["kp"] == pytest.approx(maglev.design_report(cfg("pabst-inner", sampling__f0=2000.0)).gains["inner"]["kp"])
    assert rep.gains["inner"]["q"][0] / 2000.0 * COMPUTATIONS["gvi_gain"](c) == pytest.approx(5.0, abs=0.2)
    r = maglev.simulate(c, duration=0.1)
    m = window(r, 0.03)
    assert dominant_frequency(r.signals["t"][m], r.signals["i"][m], f_min=20.0) == pytest.approx(1000.0, rel=0.01)


def test_pabst3_the_local_gain_halves_and_the_cascade_needs_separate_time_scales():
    """df/di = 2k i_e/x_e^2 = 2 sqrt(k(mg - f_e))/x_e halves from 20 to 40 mm; with the outer
    settling time at 20 ms (twice the inner 10 ms) the current loop limit-cycles (P_ei ~ 0.08 A^2,
    v saturating) while at 25 ms and 100 ms P_ei stays near 1e-3 A^2 or below."""
    s = text("pabst-3-linearizacao")
    assert "cai à metade entre 20 e 40 mm" in s and "cerca de 0,08 A²" in s
    p = PabstParams()

    def gain(x_e):
        return 2 * p.k * p.i_e(x_e) / x_e ** 2

    assert gain(0.02) == pytest.approx(2 * math.sqrt(p.k * (p.m * p.g - p.f_e)) / 0.02)
    assert gain(0.04) / gain(0.02) == pytest.approx(0.5)
    c = cfg("pabst-pid")
    assert c.inner.settling_time == pytest.approx(0.01) and c.outer.settling_time == pytest.approx(0.1)

    def run(ts):
        return maglev.simulate("pabst-pid", duration=1.0, overrides={
            "outer.settling_time": ts, "reference.kind": "constant", "reference.mean": 0.02, "initial.x": 0.02})

    bad = run(0.02)
    assert bad.metrics["P_ei"] == pytest.approx(0.08, rel=0.25) and bad.metrics["P_ei"] > 0.01
    m = window(bad, 0.5)
    assert np.mean(np.abs(bad.signals["v"][m]) >= 0.999 * 50.0) > 0.2
    assert np.ptp(bad.signals["x"][m]) < 10e-6
    assert "perto de 300 Hz" in s
    assert dominant_frequency(bad.signals["t"][m], bad.signals["i"][m], f_min=20.0) == pytest.approx(300.0, rel=0.05)
    for ts in (0.025, 0.1):
        assert run(ts).metrics["P_ei"] < 0.002


def test_elias_theorem_2_2_settles_slower_and_the_mass_range_is_stability_not_regulation():
    """Over a settled window (0-3 s, the vibration off in this step) Theorem 2.2's smaller gains settle later
    (~0,95 s against ~0,59 s for 2.1 at 35 g); at 50 g with i0^2 of the true mass, ~1,16 s. With i0^2 of the
    nominal 35 g (the preset's) a 50 g ball settles ~52 mm below y0 and a 22,6 g one is pulled onto
    the magnet: the LMIs' robustness is stability, the regulation needs the mass."""
    from maglev.labs.compute import simulate_value

    s = text("elias-2016-fuzzy")
    assert "cerca de 1,16 s, contra 0,95 s com 35 g" in s and "about 1.16 s, against 0.95 s at 35 g" in s
    assert "Cerca de 52 mm abaixo de $y_0 = 40$ mm" in s and "About 52 mm below $y_0 = 40$ mm" in s
    assert "Com uma esfera de 22,6 g a mesma conta puxa a esfera até o ímã" in s

    def run(**ov):
        return cfg("elias-ts-fuzzy", disturbance__vibration_amplitude=0.0, **ov)

    def ts(c):
        return simulate_value(c, "settling_time(x)", None, [0.0, 3.0], 0.0)

    assert run().fuzzy.offset_mass == pytest.approx(0.035)  # the nominal mass, the default
    t21, t22 = ts(run(fuzzy__theorem="2.1")), ts(run(fuzzy__theorem="2.2"))
    assert t21 < t22 and t21 == pytest.approx(0.59, abs=0.03) and round(t22, 2) == 0.95
    assert round(ts(run(plant__mass=0.05, fuzzy__offset_mass=0.05)), 2) == 1.16
    heavy = maglev.simulate(run(plant__mass=0.05))
    t = heavy.signals["t"]
    y_end = float(np.mean(heavy.signals["x"][t >= 2.5]))
    assert (y_end - 0.04) * 1e3 == pytest.approx(52, abs=1)
    light = maglev.simulate(run(plant__mass=0.0226))
    assert np.any(light.signals["contact"] != 0) and float(light.signals["x"][-1]) == pytest.approx(0.0, abs=1e-6)


def test_specht_200_hz_is_plenty_for_poles_at_minus_16():
    from maglev.labs.compute import simulate_value

    s = text("specht-2025-estados")
    assert "80 vezes" in s and "(2,5 Hz)" in s
    base = cfg("specht-state-feedback")
    assert base.sampling.f0 == pytest.approx(2000.0)  # the "from 2 kHz" of the prompt
    slow = cfg("specht-state-feedback", sampling__f0=200.0)
    t_fast = simulate_value(base, "settling_time(x)", 2.0, [1.0, 2.0], 0.0)
    t_slow = simulate_value(slow, "settling_time(x)", 2.0, [1.0, 2.0], 0.0)
    assert abs(t_slow - t_fast) / t_fast < 0.02
    lam = maglev.design_report(base).gains["lambda_d"]
    assert abs(lam) / (2 * math.pi) == pytest.approx(2.5, abs=0.1)
    assert 200.0 / (abs(lam) / (2 * math.pi)) == pytest.approx(80, rel=0.05)


def test_pabst2_the_stokes_pole_is_some_30000_times_slower_than_the_unstable_one():
    s = text("pabst-2-modelagem")
    assert "9{,}84\\\\times10^{-4}" in s and "30 000 vezes" in s and "1{,}72\\times10^{-5}" in s
    c = cfg("pabst-pid")
    p = PabstParams.from_config(c.plant)
    assert p.eta == pytest.approx(1.72e-5)
    pole = COMPUTATIONS["stokes_pole"](c)
    assert pole == pytest.approx(3 * math.pi * p.eta * p.D / p.m) and pole == pytest.approx(9.84e-4, rel=0.002)
    assert pole / (2 * math.pi) == pytest.approx(1.57e-4, rel=0.005)
    unstable = math.sqrt(2 * (p.g - p.f_e / p.m) / 0.02)
    assert unstable / pole == pytest.approx(30000, rel=0.1)


def test_pabst4_the_incremental_form_keeps_the_saturated_output():
    """The text says the lab's incremental form stores the saturated v as u[n-1] (no windup) and
    Discretization 1 integrates conditionally: on a 20 -> 40 mm reference with the voltage limit
    hit, both forms leave no lasting saturation and settle at 40 mm."""
    s = text("pabst-4-controle-discreto")
    assert "integração condicional" in s and "saída já saturada" in s
    for disc in (1, 2):
        r = maglev.simulate("pabst-pid", duration=1.0, overrides={
            "inner.discretization": disc, "reference.kind": "constant", "reference.mean": 0.04, "initial.x": 0.02})
        v = r.signals["v"]
        assert np.max(np.abs(v)) == pytest.approx(50.0)  # the limit is hit
        m = window(r, 0.6)
        assert np.max(np.abs(v[m])) < 49.0 and abs(np.mean(r.signals["x"][m]) - 0.04) < 1e-4


# ---------------------------------------------------------------- pabst-6, the margin the x filter takes
def test_pabst6_the_x_filter_rings_near_19_hz_and_a_faster_filter_gives_the_margin_back():
    from maglev.design.as_built import as_built
    from maglev.design.cascade import cascade_design

    s = text("pabst-6-malha-externa")
    assert "oscilação perto de 19 Hz" in s and "ringing near 19 Hz" in s
    assert "Um filtro mais rápido devolve a margem" in s and "A faster filter gives the margin back" in s

    def built(**ov):
        c = cfg("pabst-pid", **ov)
        p = PabstParams.from_config(c.plant)
        d = cascade_design(c, p)
        return d, as_built(c, p, d)
    d, a = built()
    dom = a.outer_pair
    assert round(dom.imag / (2 * math.pi)) == 19
    import control as ct

    designed = ct.margin(d.outer.controller() / ct.tf("s") ** 2)[1]
    _, fast = built(outer__tau_x=0.001)
    assert a.outer_sampled.phase_margin_deg < designed - 20 and fast.outer_sampled.phase_margin_deg > designed - 3
