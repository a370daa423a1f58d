"""Specht (2025): linear model, nonlinear plant, design from specification, paper check, closed loop."""

import math

import control as ct
import numpy as np
import pytest

import maglev
from maglev.design import loop
from maglev.design.specht import PRINTED_K, design_specht, reference_gain
from maglev.engine.base import Simulation
from maglev.engine.kernels import state_feedback  # noqa: F401  (registers the architecture)
from maglev.specht import STATE_ORDER, SpechtParams, derivatives, jacobian, linear_model


def test_state_order_and_derived_parameters():
    p = SpechtParams()
    A, B, C = linear_model(p)
    assert STATE_ORDER == ("p", "i", "p_dot")
    assert A[0, 2] == 1.0 and A[1, 1] == -7.5 and A[2, 0] == 244.75 and A[2, 1] == -13.9929 and B[1, 0] == 2.5
    assert p.L == pytest.approx(0.4) and p.R == pytest.approx(3.0)
    # the operating point is an equilibrium of the nonlinear plant
    dx, dc, di = derivatives(p.p0, 0.0, p.i0, p.v0, 0.0, p.R, p.L, p.k, p.mass, p.g)
    assert abs(dx) < 1e-12 and abs(dc) < 1e-9 and abs(di) < 1e-12
    assert p.p0 == pytest.approx(0.0801634, rel=1e-5) and p.i0 == pytest.approx(1.40214, rel=1e-5)


def test_nonlinear_plant_linearizes_to_printed_model():
    p = SpechtParams()
    A, B, _ = linear_model(p)
    Aj, Bj = jacobian(p)
    np.testing.assert_allclose(Aj, A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(Bj, B, rtol=1e-8, atol=1e-10)


def _cfg(**over):
    return maglev.load_config("specht-state-feedback", overrides=over)


def test_design_from_specification():
    rep = design_specht(_cfg())
    p = SpechtParams()
    A, B, C = linear_model(p)
    K = np.array([rep.gains["K"]])
    np.testing.assert_allclose(np.poly(A - B @ K)[1:], [48, 768, 4096], rtol=1e-9)
    # zero steady error: DC gain of the closed loop is one
    assert float((C @ np.linalg.solve(B @ K - A, B))[0, 0]) * rep.gains["alpha"] == pytest.approx(1.0)
    assert rep.gains["alpha"] == pytest.approx(-117.088, abs=1e-3)
    assert rep.gains["K"][0] == pytest.approx(-15844.0 / 34.98225, rel=1e-9)
    Lc = np.array(rep.gains["L"]).reshape(3, 1)
    np.testing.assert_allclose(np.poly(A - Lc @ C)[1:], [96, 3072, 32768], rtol=1e-9)
    # the digital observer has the exact images of -32 at f0
    z = np.exp(-32.0 / 2000.0)
    np.testing.assert_allclose(np.abs(rep.poles["observer_digital_z"]), z, rtol=1e-3)
    assert rep.figures["step"]["settling_time"] < 0.5
    assert rep.realizable and not rep.problems


def test_paper_check_finds_the_wrong_k1_and_alpha():
    rep = design_specht(_cfg())
    by = {e.quantity: e for e in rep.paper_check}
    k1 = by["K[0] = k1 (p)"]
    assert not k1.agrees and k1.paper == "-412.57" and k1.computed == pytest.approx(-452.915, abs=1e-3)
    assert by["K[1] = k2 (i)"].agrees
    assert by["det(λI-A+BK): coefficient of k2 in λ^0"].computed == pytest.approx(-611.875)
    assert not by["det(λI-A+BK): coefficient of k2 in λ^0"].agrees
    alpha = by["α = [C (BK-A)^-1 B]^-1"]
    assert not alpha.agrees and "-117.09" in alpha.note
    # the printed alpha is what the printed K gives (the source's arithmetic after K is right)
    A, B, C = linear_model(SpechtParams())
    assert reference_gain(A, B, C, PRINTED_K) == pytest.approx(-76.74, abs=0.01)
    # the note gives the poles the printed K really has
    slow = max(np.linalg.eigvals(A - B @ PRINTED_K).real)
    assert f"{slow:.3f}" in k1.note
    for q in ("L[0] = l1", "L[1] = l2", "L[2] = l3", "λ_d = -(2n+2)/t_a", "λ_obs"):
        assert by[q].agrees, q


def test_closed_loop_on_nonlinear_plant_meets_settling_time():
    cfg = _cfg()
    sim = Simulation(cfg)
    s = sim.advance(2.0).signals
    assert all(np.all(np.isfinite(v)) for v in s.values())
    p0 = SpechtParams().p0
    # initial offset of 5 mm decays
    assert abs(s["x"][np.searchsorted(s["t"], 0.95)] - p0) < 1e-4
    k = s["t"] >= 1.0
    fig = loop.response_figures(s["t"][k], s["x"][k], y_final=p0 + 0.01)
    assert fig["settling_time"] < 0.5
    assert abs(s["x"][-1] - (p0 + 0.01)) < 0.01 * 0.02  # within the 2 % band at the end
    assert sim.metrics()["saturated_fraction"] == 0.0


def test_printed_k_settles_too_slowly_on_the_plant():
    cfg = _cfg(**{"state_feedback.k": PRINTED_K.ravel().tolist(), "state_feedback.alpha": -76.74})
    s = Simulation(cfg).advance(2.0).signals
    k = s["t"] >= 1.0
    fig = loop.response_figures(s["t"][k], s["x"][k], y_final=SpechtParams().p0 + 0.01)
    assert fig["settling_time"] > 0.7


@pytest.mark.parametrize("initial", ["plant", "zero"])
def test_observer_scenarios(initial):
    cfg = maglev.load_config("specht-observer", overrides={"observer.initial": initial})
    s = Simulation(cfg).advance(2.0).signals
    e = np.abs(s["e_x"])
    if initial == "zero":
        assert e[0] == pytest.approx(0.005 + SpechtParams().p0 - SpechtParams().p0, abs=1e-9)
        # error poles at -32: after 0.25 s (t_obs) the error is below 2 % of its start ... plus model mismatch
        assert e[s["t"] >= 0.3].max() < 1e-4
    else:
        assert e.max() < 1e-4  # only the nonlinearity separates the estimate from the plant
    k = s["t"] >= 1.0
    fig = loop.response_figures(s["t"][k], s["x"][k], y_final=SpechtParams().p0 + 0.01)
    assert fig["settling_time"] < 0.5


def test_chunked_run_equals_whole_run():
    cfg = maglev.load_config("specht-observer")
    a = Simulation(cfg).advance(1.5).signals
    sim = Simulation(cfg)
    parts = [sim.advance(0.3) for _ in range(5)]
    for name in ("x", "x_hat", "v"):
        np.testing.assert_array_equal(a[name], np.concatenate([p.signals[name] for p in parts]))


def test_poles_that_saturate_at_once_are_reported():
    rep = design_specht(_cfg(**{"state_feedback.settling_time": 0.004}))
    assert not rep.realizable
    assert any("saturates at once" in p for p in rep.problems)


def test_destabilizing_gain_stops_without_nan():
    cfg = _cfg(**{"state_feedback.k": [100.0, 0.0, 0.0], "state_feedback.alpha": 0.0})
    sim = Simulation(cfg)
    ch = sim.advance(2.0)
    assert all(np.all(np.isfinite(v)) for v in ch.signals.values())
    assert ch.status in ("fell", "on_coil", "diverged")


def test_live_mass_change_acts():
    sim = Simulation(_cfg())
    sim.advance(0.9)
    sim.update({"plant.mass": 0.06})
    s = sim.advance(1.1).signals
    # heavier ball: alpha no longer exact, the ball settles below the reference
    assert s["x"][-1] - s["x_ref"][-1] > 1e-4
