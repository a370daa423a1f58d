"""Shared loop analysis (poles, step figures, Bode data) and the LQR designs."""

import math

import control as ct
import numpy as np
import pytest

import maglev
from maglev.design import loop
from maglev.design.lqr import double_integrator, elias_model, lqr_design, specht_model
from maglev.design.specht import design_specht


@pytest.mark.parametrize("zeta", [0.3, 0.5, 0.7])
def test_step_figures_of_second_order_match_theory(zeta):
    wn = 10.0
    G = ct.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2])
    f = loop.step_figures(G)
    assert f["stable"] and f["dc_gain"] == pytest.approx(1.0)
    assert f["overshoot"] == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=1e-3)
    assert f["peak_time"] == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta ** 2)), rel=1e-2)  # sample grid
    # the 2 % settling time lies between the envelope bound and 4/(zeta wn) rule's neighbourhood
    env = -math.log(0.02 * math.sqrt(1 - zeta ** 2)) / (zeta * wn)
    assert 0.6 * env < f["settling_time"] <= env * 1.001


@pytest.mark.parametrize("sys", [
    ct.tf([1.0], [1.0, 2.0, 1.0]),  # a double pole (defective: no eigenvector basis)
    ct.tf([3.0, 1.0], [1.0, 0.5, 4.0, 1.0]),  # a zero, lightly damped poles
    ct.ss(ct.tf([1.0, 2.0], [1.0, 3.0, 3.0, 1.0])),  # a triple pole, as state space
    ct.c2d(ct.tf([1.0], [1.0, 2.0, 1.0]), 0.01),  # discrete: its own matrices
    ct.tf([2.0, 0.0, 1.0], [1.0, 1.0, 1.0]),  # a direct feedthrough D
])
def test_step_samples_equal_python_control(sys):
    dt = sys.dt if sys.isdtime(strict=True) else 0.01
    T = np.arange(0.0, 15.0, dt)
    ours = loop.step_samples(sys, T)
    ref = np.asarray(ct.step_response(sys, T=T).outputs, dtype=float).ravel()
    assert ours.shape == ref.shape
    assert np.max(np.abs(ours - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_settling_of_triple_pole_and_rule_of_the_source():
    # -(2n+2)/t_a with n = 3: the 2 % settling of (s+16)^-3 is below t_a = 0.5 s
    f = loop.step_figures(ct.tf([4096], np.poly([-16, -16, -16])))
    assert 0.45 < f["settling_time"] < 0.5 and f["overshoot"] == 0.0


def test_poles_sorted_and_stability():
    sys = ct.tf([1], np.poly([-1, -5, -2 + 3j, -2 - 3j]).real)
    p = loop.closed_loop_poles(sys)
    assert p[0].real == pytest.approx(-1) and p[-1].real == pytest.approx(-5)
    assert loop.is_stable(sys) and not loop.is_stable(ct.tf([1], [1, -1]))
    bad = loop.step_figures(ct.tf([1], [1, -1]))
    assert not bad["stable"] and bad["settling_time"] == math.inf
    d = ct.c2d(sys, 0.01)
    assert loop.is_stable(d) and np.all(np.diff(np.abs(loop.closed_loop_poles(d))) <= 1e-12)


def test_bode_data_margins():
    # L = wn^2 / (s (s + 2 zeta wn)): phase margin atan(2 zeta / sqrt(sqrt(1 + 4 zeta^4) - 2 zeta^2))
    zeta, wn = 0.4, 5.0
    Lp = ct.tf([wn ** 2], [1, 2 * zeta * wn, 0])
    b = loop.bode_data(Lp)
    pm = math.degrees(math.atan(2 * zeta / math.sqrt(math.sqrt(1 + 4 * zeta ** 4) - 2 * zeta ** 2)))
    assert b["phase_margin_deg"] == pytest.approx(pm, rel=1e-3)
    assert b["gain_margin"] == math.inf
    wc = wn * math.sqrt(math.sqrt(1 + 4 * zeta ** 4) - 2 * zeta ** 2)
    assert b["w_gain_crossover"] == pytest.approx(wc, rel=1e-3)
    assert b["magnitude"].shape == b["omega"].shape == b["phase_deg"].shape
    # closed-loop bandwidth of T = wn^2/(s^2 + 2 zeta wn s + wn^2)
    bw = wn * math.sqrt(1 - 2 * zeta ** 2 + math.sqrt(4 * zeta ** 4 - 4 * zeta ** 2 + 2))
    assert b["bandwidth"] == pytest.approx(bw, rel=1e-2)


def test_response_figures_of_samples():
    t = np.linspace(0, 1, 1001)
    y = 2.0 + 3.0 * (1 - np.exp(-t / 0.05))
    f = loop.response_figures(t, y, y_final=5.0)
    assert f["settling_time"] == pytest.approx(0.05 * math.log(50), rel=1e-3)
    assert f["rise_time"] == pytest.approx(0.05 * math.log(9), rel=1e-2)


def test_input_loop_closes_to_state_feedback_poles():
    A, B, C = specht_model()
    rep = design_specht(maglev.load_config("specht-state-feedback"))
    K = np.array([rep.gains["K"]])
    cl = ct.feedback(loop.input_loop(A, B, K), 1)
    np.testing.assert_allclose(np.sort(ct.poles(cl).real), [-16, -16, -16], atol=0.05)


def test_lqr_double_integrator_closed_form():
    A, B, _ = double_integrator()
    q1, q2, r = 400.0, 10.0, 0.5
    res = lqr_design(A, B, [q1, q2], r)
    k1 = math.sqrt(q1 / r)
    k2 = math.sqrt((q2 + 2 * math.sqrt(q1 * r)) / r)
    np.testing.assert_allclose(res["K"].ravel(), [k1, k2], rtol=1e-8)
    assert res["margins"]["phase_margin_deg"] >= 60.0 - 1e-6


@pytest.mark.parametrize("which", ["specht", "elias"])
def test_lqr_on_source_models(which):
    A, B, _ = specht_model() if which == "specht" else elias_model(mass=0.035)
    n = A.shape[0]
    Q = np.eye(n) * (1e4 if which == "specht" else 1e2)
    res = lqr_design(A, B, Q, 1.0)
    S, K = res["S"], res["K"]
    resid = A.T @ S + S @ A - S @ B @ B.T @ S + Q
    assert np.abs(resid).max() < 1e-6 * np.abs(Q).max()
    assert np.all(np.linalg.eigvals(A - B @ K).real < 0)
    assert np.any(np.linalg.eigvals(A).real > 0)  # the open loop is unstable: the design matters


def test_specht_lqr_design_runs_on_nonlinear_plant():
    cfg = maglev.load_config("specht-state-feedback", overrides={"state_feedback.design": "lqr",
                                                                  "state_feedback.lqr_q": [1e5, 1.0, 1.0]})
    rep = design_specht(cfg)
    assert rep.gains["design"] == "LQR" and all(p.real < 0 for p in rep.poles["closed_loop"])
    from maglev.engine.base import Simulation
    from maglev.engine.kernels import state_feedback  # noqa: F401
    s = Simulation(cfg).advance(2.0).signals
    assert abs(s["x"][-1] - s["x_ref"][-1]) < 2e-4
