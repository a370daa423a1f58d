"""Design of the cascade from its specification (section 3.2) and the paper check."""

import math

import control as ct
import numpy as np
import pytest

from maglev import design_report, load_config
from maglev.design import cascade as dc
from maglev.design.pabst_paper import paper_check
from maglev.design.report import agrees_to_print, printed_value
from maglev.linear import G_vi, G_xi, cutoff_frequency, sensitivity, sensitivity_numeric
from maglev.plant import PabstParams

P = PabstParams()


def test_printed_number_parsing():
    assert printed_value("1,5915e-3") == (1.5915e-3, 5)
    assert printed_value("4,7772 × 10^8") == (4.7772e8, 5)
    assert agrees_to_print("637,14", 637.144) and not agrees_to_print("637,14", 637.16)


def test_eq_74_small_signal_model_at_D_over_2():
    num, den = G_vi(P, P.D / 2).num[0][0], G_vi(P, P.D / 2).den[0][0]
    assert num[0] / den[0] == pytest.approx(16.211, abs=5e-4)
    assert den[1] / den[0] == pytest.approx(8.1055, abs=5e-5)
    gx = G_xi(P, P.D / 2)
    assert gx.num[0][0][0] / gx.den[0][0][0] == pytest.approx(1.2781, abs=5e-5)


def test_cutoffs_are_the_3db_attenuation_points():
    w = cutoff_frequency(G_vi(P, P.D / 2), "lowpass")
    assert 20 * math.log10(abs(ct.evalfr(G_vi(P, P.D / 2), 1j * w)) / 2.0) == pytest.approx(-3.0, abs=1e-9)
    assert w / (2 * math.pi) == pytest.approx(1.287, abs=5e-4)  # Figure 14
    assert cutoff_frequency(G_xi(P, P.D / 2), "highpass") / (2 * math.pi) == pytest.approx(1.293, abs=5e-4)  # Figure 15


def test_sensitivity_eq_73_matches_the_derivative_and_falls_with_x_e():
    s, dV, X = 2j * math.pi * 50, 1.0, 1e-3
    for x_e in (P.D / 2, 0.01, 0.03):
        assert sensitivity(P, x_e, s, dV, X) == pytest.approx(sensitivity_numeric(P, x_e, s, dV, X), rel=1e-5)
    mags = [abs(sensitivity(P, x, s, dV, 0.0)) for x in (P.D / 2, 0.01, 0.02, 0.05)]
    assert mags == sorted(mags, reverse=True)  # critical at x_e = D/2 (section 3.2.1)


def test_inner_design_meets_its_specification():
    d = dc.design_inner(P, 10e-3, 100.0)
    assert 4 / (d.zeta * d.wn) == pytest.approx(10e-3)
    assert dc.bandwidth_second_order(d.zeta, d.wn) == pytest.approx(2 * math.pi * 100)
    assert d.tau_f == pytest.approx(1 / (2 * math.pi * 100))
    # eq. 78 with the designed gains has exactly the poles of eq. 77
    got = np.sort_complex(dc.inner_closed_loop_poles(P, d.kp, d.ti, d.td, d.tau_f, d.x_e))
    assert np.allclose(got, np.sort_complex(d.target_poles), rtol=1e-9)


def test_outer_designs_meet_their_specifications():
    pd = dc.design_outer_pd(0.05, 0.03)
    z, wn = pd.zeta, pd.wn
    assert math.exp(-z * math.pi / math.sqrt(1 - z * z)) == pytest.approx(0.03)
    assert 4 / (z * wn) == pytest.approx(0.05)
    pid = dc.design_outer_pid(0.1)
    assert np.allclose([p.real for p in pid.poles], -40.0)  # all three equally dominant
    # K (s+a)^2/s on 1/s^2: characteristic polynomial of eq. 101 equals eq. 99
    assert np.allclose(np.poly(pid.poles), [1, pid.K, 2 * pid.a * pid.K, pid.a ** 2 * pid.K])


def test_discretizations_1_and_2_are_the_same_controller_and_literal_eq_41_has_no_integrator():
    d1 = dc.pid_discrete(191.6, 2.7e-3, 1.1e-3, 5e-4, 1)
    d2 = dc.pid_discrete(191.6, 2.7e-3, 1.1e-3, 5e-4, 2)
    assert d1.num == d2.num and d1.integral
    lit = dc.pid_discrete(191.6, 2.7e-3, 1.1e-3, 5e-4, 1, literal_eq41=True)
    assert not lit.integral and lit.den == (1.0, 0.0, 0.0)


@pytest.mark.parametrize("T0", [1e-3, 5e-4, 2.5e-4])
def test_discretization_3_is_the_zoh_transform_of_the_lagged_pid(T0):
    """Eqs. 47-52 with gamma = -exp(-T0/T1) equal python-control's ZOH c2d of eq. 46; eq. 53 as printed does not."""
    kp, ti, td = 191.6, 2.7e-3, 1.1e-3
    t1 = 0.1 * td
    analog = ct.tf([kp * ti * (t1 + td), kp * (ti + t1), kp], [ti * t1, ti, 0])  # Kp (1 + 1/(Ti s) + Td s/(1 + T1 s))
    ref = ct.c2d(analog, T0, "zoh")
    ours = dc.pid_discrete(kp, ti, td, T0, 3).tf()
    printed = dc.pid_discrete(kp, ti, td, T0, 3, literal_eq53=True).tf()
    for w in (10.0, 300.0, 3000.0):
        z = np.exp(1j * w * T0)
        assert ct.evalfr(ours, z) == pytest.approx(ct.evalfr(ref, z), rel=1e-9)
        assert abs(ct.evalfr(printed, z) / ct.evalfr(ref, z) - 1) > 1e-3


EXPECTED_DISAGREEMENTS = {
    "high-frequency gain of G_xi with buoyancy in eq. 60",
    "inner zeta", "inner w_n", "inner K_p", "inner T_i", "inner T_d",
    "Stokes corner frequency",
    "PD zeta (3 % overshoot)", "PD K_p = w_n^2", "PD loop bandwidth f_b", "PD bandwidth of the poles alone",
    "PID a", "PID K_p = 2 a K", "PID T_i = 2/a", "PID T_d = 1/(2a)",
    "H_z bandwidth", "first-order reference prefilter tau", "x filter tau = 1/w_b of the PID loop",
    "outer phase margin with the x filter (as simulated)",  # a finding of the model, not a misprint
}


def test_paper_check_names_exactly_the_thesis_mistakes():
    entries = [e for e in paper_check() if e.ratio is None]  # the design numbers (Table 3's cells carry a ratio)
    wrong = {e.quantity for e in entries if not e.agrees}
    assert wrong == EXPECTED_DISAGREEMENTS
    for e in entries:
        assert (e.note != "") == (not e.agrees), e.quantity
    by = {e.quantity: e for e in entries}
    assert by["PID K_p = 2 a K"].computed == pytest.approx(2 * 63.094 * 120, rel=1e-4)
    assert by["anti-aliasing tau_f = 1/w_b"].agrees and by["PD T_d = 2 zeta / w_n"].agrees


def test_design_report_of_the_preset_is_json_ready():
    rep = design_report(load_config("pabst-pid")).to_json()
    assert rep["realizable"]
    assert rep["gains"]["outer"]["K"] == pytest.approx(120)
    assert rep["figures"]["inner_discrete_stable"]
    assert {"quantity", "paper", "computed", "agrees"} <= set(rep["paper_check"][0])
    assert rep["figures"]["outer_step"]["stable"]


def test_unrealizable_specification_is_reported():
    with pytest.raises(dc.DesignError, match="relax"):
        dc.second_order_from_settling_and_bandwidth(10e-3, 5.0)
    rep = design_report(load_config("pabst-pid", overrides={"inner.bandwidth_hz": 5.0}))
    assert not rep.realizable and any("inner" in p for p in rep.problems)
    rep = design_report(load_config("pabst-pid", overrides={"sampling.f0": 1000}))
    assert not rep.figures["inner_discrete_stable"] and not rep.realizable
