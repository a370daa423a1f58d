"""The z-plane designer (maglev/design/zdesigner.py, issue #31 item 5): the discrete plants, the root locus and its
gain at a point, pole placement against python-control, the prediction, and the law it writes run in the engine.

The engine runs compile one law each with numba (~20-50 s on the 2-core machine under load): the module is slow.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import maglev
from maglev.config import load_config, with_overrides
from maglev.design import as_built, loop
from maglev.design import zdesigner as zd
from maglev.design.cascade import cascade_design, compensator_model
from maglev.plant import PabstParams
from maglev.sysid import on_controller_grid

pytestmark = pytest.mark.slow

X_E = 0.02  #: [m] the design point (pabst-pid's reference mean)


@pytest.fixture(scope="module")
def cfg():
    return load_config("pabst-pid")


@pytest.fixture(scope="module")
def cur(cfg):
    return zd.current_plant(zd.spec_model(cfg), X_E, cfg.sampling.T0)


@pytest.fixture(scope="module")
def outer(cfg):
    return zd.outer_plant(cfg, x_e=X_E)


def matched_relative_error(a, b) -> float:
    """The largest |a_j - b_k| / |b_k| over the pairing of the two pole sets that minimizes the total distance."""
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    assert a.size == b.size, (a, b)
    cost = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(cost)
    return float(np.max(cost[r, c] / np.abs(b[c])))


# ---- the plants ------------------------------------------------------------------------------
def test_current_plant_is_the_zoh_first_order(cfg, cur):
    p = PabstParams.from_config(cfg.plant)
    T0 = cfg.sampling.T0
    ref = ct.c2d(ct.tf([1.0], [p.L(X_E), p.R]), T0, method="zoh")
    assert np.allclose(ct.poles(cur.G), ct.poles(ref), rtol=0, atol=1e-12)
    assert math.isclose(ct.dcgain(cur.G), 1.0 / p.R, rel_tol=1e-12)
    assert math.isclose(cur.v_e, p.R * p.i_e(X_E), rel_tol=1e-12)


def test_identified_model_feeds_the_plant(cfg):
    """k, delta from a static fit, R and L(x_h) from an electrical fit: the plant is built from them."""
    class Static:
        k, delta = 3.0e-5, 1.0e-3

    class Electrical:
        R, L, L1 = 0.6, 0.07, None

    m = zd.identified_model(cfg, static=Static, electrical=Electrical, x_held=0.02)
    assert m.source == "identified" and m.delta == 1e-3 and m.params.k == 3.0e-5 and m.params.R == 0.6
    assert math.isclose(m.params.L(0.021), 0.07, rel_tol=1e-12)  # L at the held gap x_h + delta
    pl = zd.current_plant(m, 0.02, cfg.sampling.T0)
    assert math.isclose(-float(pl.G.den[0][0][1]), math.exp(-0.6 * cfg.sampling.T0 / 0.07), rel_tol=1e-12)
    assert math.isclose(pl.i_e, 0.021 * math.sqrt((m.params.m * m.params.g - m.params.f_e) / 3.0e-5), rel_tol=1e-12)


def test_linearized_plant_is_as_builts(cfg):
    """zdesigner may not import maglev.design.as_built (a layer above the engine): its copy of the equations must
    stay the same matrices."""
    p = PabstParams.from_config(cfg.plant)
    for tau_f, tau_x in ((None, None), (1.6e-3, None), (None, 4.6e-3), (1.6e-3, 4.6e-3)):
        a, b = zd.linearized_plant(p, X_E, tau_f, tau_x), as_built.plant_model(p, X_E, tau_f, tau_x)
        for m in ("A", "B", "C", "D"):
            assert np.array_equal(getattr(a, m), getattr(b, m)), (m, tau_f, tau_x)


def test_outer_plant_has_the_unstable_pole_of_the_mechanics(cfg, outer):
    """The open loop i_ref -> x keeps the mechanics' unstable pole near e^{sqrt(2g/x_e) T0}."""
    p = PabstParams.from_config(cfg.plant)
    z_unstable = max(abs(complex(v)) for v in ct.poles(outer.G))
    lam = p.open_loop_pole(X_E)
    assert z_unstable > 1.0
    # the inner loop's current lag and drag move it by a few per cent of lambda
    assert abs(math.log(z_unstable) / cfg.sampling.T0 - lam) / lam < 0.05
    assert float(np.real(ct.dcgain(outer.G_x))) != 0.0


# ---- root locus --------------------------------------------------------------------------------
def test_root_locus_points_satisfy_the_characteristic_equation(cur, cfg):
    C = zd.controller(cfg.sampling.T0, zeros=[0.9], kind="PI")
    rl = zd.root_locus(cur.G, C)
    num, den = zd._polys(cur.G, C)
    for K, row in zip(rl["gains"][::37], rl["loci"][::37]):
        for z in row:
            assert abs(np.polyval(den, z) + K * np.polyval(num, z)) < 1e-9 * max(1.0, abs(K))
    assert rl["stable_range"] is not None and rl["sign"] == 1.0


@pytest.mark.parametrize("which", ["current", "outer"])
def test_gain_at_a_point_gives_those_closed_loop_poles(which, cur, outer, cfg):
    """A point on the real axis between the PI's zero and pole is on the locus: K from the magnitude condition,
    and python-control's closed loop at that K has a pole there."""
    T0 = cfg.sampling.T0
    if which == "current":
        plant, C, z0 = cur, zd.controller(T0, zeros=[0.9], kind="PI"), 0.5
    else:
        plant, C, z0 = outer, zd.controller(T0, zeros=[0.97], kind="PD"), None
        K_pick = -26969.0  # a stable gain of this PD (root_locus's stable range), its dominant pole read back
        z0 = zd.closed_loop_poles(plant.G, C, K_pick)[0]
    got = zd.gain_at(plant.G, C, z0)
    assert got["on_locus"], got
    cl = ct.feedback(got["K"] * C * plant.G, 1)
    poles = np.asarray(ct.poles(cl), complex)
    assert np.min(np.abs(poles - z0)) < 1e-6 * max(1.0, abs(z0))
    assert matched_relative_error(got["poles"], poles) < 1e-6
    if which == "outer":
        assert math.isclose(got["K"], K_pick, rel_tol=1e-6)
    off = zd.gain_at(plant.G, C, 0.5 + 0.5j)
    assert not off["on_locus"] and off["angle_error_deg"] > 1e-3


# ---- pole placement ------------------------------------------------------------------------------
def test_pole_placement_equals_python_control(outer, cur, cfg):
    G = ct.ss(outer.G)
    T0 = cfg.sampling.T0
    poles = np.exp(np.array([-60.0, -70, -80, -400, -500, -600, -700])[:G.nstates] * T0)
    K = zd.place_poles(G.A, G.B, poles, "place")
    assert np.max(np.abs(K - ct.place(G.A, G.B, poles))) <= 1e-9 * np.max(np.abs(K))
    assert matched_relative_error(np.linalg.eigvals(G.A - G.B @ K), poles) < 1e-9
    sf = zd.current_state_feedback(cur, (0.6, 0.7))
    for method, fn in (("place", ct.place), ("acker", ct.acker)):
        Km = zd.place_poles(sf["A"], sf["B"], (0.6, 0.7), method)
        assert np.max(np.abs(Km - np.asarray(fn(sf["A"], sf["B"], (0.6, 0.7))))) <= 1e-9 * np.max(np.abs(Km))
    # and the analytic gains: (z - a + b k1)(z - 1) + b kI = (z - z1)(z - z2)
    a, b = -float(cur.G.den[0][0][1]), float(cur.G.num[0][0][-1])
    assert math.isclose(sf["k1"], (1 + a - 1.3) / b, rel_tol=1e-9)
    assert math.isclose(sf["kI"], 0.4 * 0.3 / b, rel_tol=1e-9)


def test_deadbeat(cur, outer):
    sf = zd.current_state_feedback(cur, (0.0, 0.0))
    Acl = sf["A"] - sf["B"] @ sf["K"]
    assert np.max(np.abs(Acl @ Acl)) < 1e-9 * np.max(np.abs(sf["A"]))  # nilpotent: at rest after two samples
    T = np.arange(6)
    step = np.asarray(ct.step_response(sf["closed_loop"], T=T * cur.T0).outputs, float).ravel()
    assert np.allclose(step[2:], 1.0, atol=1e-9) and abs(step[1] - 1.0) > 1e-3
    G = ct.ss(outer.G)
    K = zd.deadbeat(G.A, G.B)
    assert np.allclose(K, ct.acker(G.A, G.B, np.zeros(G.nstates)), rtol=1e-9, atol=0)
    # a 7-fold root at 0 is sensitive (a coefficient eps moves it to eps^(1/7): |z| ~ 0.05 here), so the
    # characteristic polynomial of A - BK is checked instead: z^7 and coefficients of rounding size
    coeffs = np.poly(G.A - G.B @ K)
    print(f"\ndeadbeat on the outer plant: largest coefficient of det(zI - A + BK) after z^n: {np.max(np.abs(coeffs[1:])):.1e}")
    assert np.max(np.abs(coeffs[1:])) < 1e-6


def test_observer_controller_poles_are_the_union(outer, cfg):
    G = ct.ss(outer.G)
    T0 = cfg.sampling.T0
    n = G.nstates
    poles = np.exp(-np.linspace(60, 700, n) * T0)
    obs = np.exp(-np.linspace(900, 1500, n) * T0)
    K = zd.place_poles(G.A, G.B, poles)
    Lo = zd.place_poles(G.A.T, G.C.T, obs).T
    pr = zd.prediction(outer, zd.observer_controller(outer, K, Lo))
    union = np.concatenate([np.linalg.eigvals(G.A - G.B @ K), np.linalg.eigvals(G.A - Lo @ G.C)])
    assert matched_relative_error(pr["poles"], union) < 1e-5  # separation (14 clustered poles: eigenvalue conditioning)
    # the observer's own placement is as good as x_s observes the current (weakly): place's gains put eig(A - Lo C)
    # within 1e-3 of the asked poles here, the state feedback's within 1e-9
    assert matched_relative_error(union, np.concatenate([poles, obs])) < 1e-3


# ---- the prediction ----------------------------------------------------------------------------
def test_prediction_margins_and_largest_z(cur, cfg):
    C = zd.controller(cfg.sampling.T0, zeros=[0.9], kind="PI")
    K = zd.gain_at(cur.G, C, 0.5)["K"]
    pr = zd.prediction(cur, K * C)
    assert pr["stable"] and math.isclose(pr["max_abs_z"], max(abs(pr["poles"])), rel_tol=1e-12)
    assert pr["max_abs_z"] < 1.0
    # python-control's margins on the same discrete loop (a simple first-order loop, where its polynomials are sound)
    gm, pm, _, _ = ct.margin(K * C * cur.G)
    assert math.isclose(pr["margins"]["phase_margin_deg"], pm, rel_tol=1e-3)
    assert math.isinf(pr["margins"]["gain_margin"]) == (not math.isfinite(gm))
    assert pr["y"][0] == 0.0 and abs(pr["y"][-1] - 1.0) < 1e-6  # the integrator: no steady error


# ---- "Aplicar como meu controlador": the law runs in the engine ---------------------------------
def _sampled(res, cfg, t_from):
    s = on_controller_grid(res.signals, cfg.sampling.f0)
    keep = s["t"] >= t_from - 1e-12
    return {k: v[keep] for k, v in s.items()}


def _poles_from_step(y, u, order: int) -> np.ndarray:
    """The poles of the noise-free discrete LTI system with input u and output y: least squares on
    y[n] + a_1 y[n-1] + ... + a_N y[n-N] = b_1 u[n-1] + ... + b_{N+1} u[n-N-1] (an input sample more, for a
    record read a little after each sampling instant)."""
    N = order
    rows, rhs = [], []
    for n in range(N + 1, y.size):
        rows.append(np.concatenate([-y[n - N:n][::-1], u[n - N - 1:n][::-1]]))
        rhs.append(y[n])
    theta = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    return np.roots(np.concatenate([[1.0], theta[:N]]))


@pytest.mark.parametrize("kind", ["pi", "state_feedback"])
def test_current_law_runs_and_its_poles_match(kind, cur, cfg):
    """The current loop alone, the sphere held at x_e, no anti-aliasing filter: the loop the model is.
    The poles identified from the engine's step match the designed ones to 1 %, and the step's overshoot
    and settling time agree with the prediction (the loop is linear: only the integration differs)."""
    T0 = cfg.sampling.T0
    if kind == "pi":
        C = zd.controller(T0, zeros=[0.9], kind="PI")
        Cz = zd.gain_at(cur.G, C, 0.5)["K"] * C
        text = zd.current_law(cur, Cz)
        pr = zd.prediction(cur, Cz)
        designed = pr["poles"]
    else:
        sf = zd.current_state_feedback(cur, (0.6, 0.7))
        text = zd.current_law(cur, state_feedback=sf)
        designed = sf["poles"]
        T = np.arange(0.0, 0.05, T0)
        pr = {"t": T, "y": np.asarray(ct.step_response(sf["closed_loop"], T=T).outputs, float).ravel()}
    step, t_step = 0.2, 0.01
    ov = zd.run_overrides(cur, text, step, t_step)
    assert ov["law.output"] == "v"
    res = maglev.simulate(cfg, duration=t_step + 0.06, overrides=ov)
    assert res.status == "tracking" and not res.metrics["diverged"]
    s = _sampled(res, cfg, t_step)
    y = s["i"] - cur.i_e
    u = np.where(s["t"] >= t_step - 1e-12, step, 0.0)
    got = _poles_from_step(y, u, 2)
    err = matched_relative_error(got, designed)
    print(f"\n{kind}: designed {np.round(designed, 6)}, identified from the engine's step {np.round(got, 6)}, "
          f"largest relative error {err:.2e}")
    assert err < 0.01
    tp = pr["t"][: y.size]
    yp = step * pr["y"][: y.size]
    fe = loop.response_figures(s["t"] - t_step, y, y_start=0.0, y_final=step)
    fp = loop.response_figures(tp, yp, y_start=0.0, y_final=step)
    print(f"  overshoot predicted {fp['overshoot']:.4f}, engine {fe['overshoot']:.4f}; "
          f"settling predicted {fp['settling_time'] * 1e3:.3f} ms, engine {fe['settling_time'] * 1e3:.3f} ms")
    assert abs(fe["overshoot"] - fp["overshoot"]) < 0.01
    assert abs(fe["settling_time"] - fp["settling_time"]) <= 2 * T0


def test_outer_law_runs_and_its_poles_match(outer, cfg):
    """The outer PD designed on i_ref -> x, written with the configured inner PID as one law (law.output = "v"):
    linearized in the loop as the engine runs it (maglev.design.as_built), its closed-loop poles match the
    designed ones to 1 %; a small step in the engine agrees with the predicted step in overshoot and settling time.
    The step is 20 nm at 20 mm, and that small on purpose: this PD's first sample asks for K * step more current,
    the inner PID (q0 = 634 V/A) answers with a current swing about 5x that, and the force k (i/x)^2 is quadratic in
    it. Measured (the engine's x over the prediction at sample 20 after the step): 2 um gives 0.79 against 1.38
    (and +-40 V on the coil; 20 um saturates it), 0.2 um 1.32, 20 nm 1.377: the difference falls with the step,
    the nonlinearity's signature. At 20 nm what is left is the first period (0.066 against 0.070 at sample 1: the
    engine's Euler steps and per-step filters inside one period), hence 0.02 on the overshoot and 10 % + 2 T0 on the
    settling time."""
    T0 = cfg.sampling.T0
    C = zd.controller(T0, zeros=[0.97], kind="PD")
    K = -26969.0
    Cz = K * C
    pr = zd.prediction(outer, Cz)
    assert pr["stable"]
    text = zd.outer_law(outer, Cz, cfg=cfg)
    step, t_step = 20e-9, 0.05
    ov = zd.run_overrides(outer, text, step, t_step)
    assert ov["law.output"] == "v"
    run_cfg = with_overrides(cfg, ov)
    p = PabstParams.from_config(run_cfg.plant)
    d = cascade_design(run_cfg, p)
    comp = compensator_model(run_cfg.compensator, p)
    blk, linear, x_op = as_built.law_block(run_cfg, p, d, X_E, comp)
    assert linear and x_op is not None and abs(x_op - X_E) < 1e-9
    cl = as_built._system(p, X_E, d, run_cfg, comp, sampled=True, open_at=None, law=blk)
    lin = np.asarray(ct.poles(cl), complex)
    err = matched_relative_error(lin, pr["poles"])
    print(f"\nouter: designed |z| max {pr['max_abs_z']:.6f}, linearized law in the loop: largest relative error {err:.2e}")
    assert err < 0.01
    res = maglev.simulate(run_cfg, duration=t_step + 0.2)
    assert res.status == "tracking" and not res.metrics["diverged"]
    assert np.max(np.abs(res.signals["v"])) < cfg.limits.v_max  # never saturated: the linear range
    s = _sampled(res, cfg, t_step)
    y = s["x"] - X_E
    fe = loop.response_figures(s["t"] - t_step, y, y_start=0.0, y_final=step * float(np.real(ct.dcgain(pr["closed_loop"]))))
    n = y.size
    fp = loop.response_figures(pr["t"][:n], step * pr["y"][:n], y_start=0.0,
                               y_final=step * float(np.real(ct.dcgain(pr["closed_loop"]))))
    print(f"  overshoot predicted {fp['overshoot']:.4f}, engine {fe['overshoot']:.4f}; "
          f"settling predicted {fp['settling_time'] * 1e3:.2f} ms, engine {fe['settling_time'] * 1e3:.2f} ms")
    assert abs(fe["overshoot"] - fp["overshoot"]) < 0.02
    assert abs(fe["settling_time"] - fp["settling_time"]) < 0.1 * fp["settling_time"] + 2 * T0


def test_a_design_on_the_identified_plant_is_the_loop_that_runs(cfg):
    """The engine's plant has R and L1 20 % off the spec sheet (what a student's fits found: maglev.sysid's
    electrical fit gives R and L): the PI placed on the identified model has its designed poles in the engine's
    loop (1 %); the same PI placed on the spec sheet's model does not (its pole at 0.5 lands elsewhere)."""
    T0 = cfg.sampling.T0
    true = {"plant.R": cfg.plant.R * 1.2, "plant.L1": cfg.plant.L1 * 0.8}
    run_cfg = with_overrides(cfg, true)
    ident = zd.identified_model(cfg, R=true["plant.R"], L1=true["plant.L1"])
    assert ident.source == "identified"
    C = zd.controller(T0, zeros=[0.9], kind="PI")
    designs = {}
    for name, model in (("identified", ident), ("spec", zd.spec_model(cfg))):
        pl = zd.current_plant(model, X_E, T0)
        Cz = zd.gain_at(pl.G, C, 0.5)["K"] * C
        designs[name] = (pl, Cz, zd.prediction(pl, Cz)["poles"])
    pl, Cz, designed = designs["identified"]
    step, t_step = 0.2, 0.01
    res = maglev.simulate(run_cfg, duration=t_step + 0.06, overrides=zd.run_overrides(pl, zd.current_law(pl, Cz), step, t_step))
    s = _sampled(res, cfg, t_step)
    # the loop holds the true i_e (the law's v_e is the identified R i_e: the integrator makes up any difference)
    y = s["i"] - s["i"][0]
    got = _poles_from_step(y, np.where(s["t"] >= t_step - 1e-12, step, 0.0), 2)
    err = matched_relative_error(got, designed)
    # the spec-sheet design's gain in the true loop: where its poles really are
    spec_K = designs["spec"][1]
    spec_true = zd.prediction(pl, spec_K)["poles"]
    print(f"\nidentified design: {np.round(designed, 5)} engine {np.round(got, 5)} (error {err:.1e}); the spec sheet's "
          f"design predicted {np.round(designs['spec'][2], 5)}, in the true loop {np.round(spec_true, 5)}")
    assert err < 0.01
    assert matched_relative_error(spec_true, designs["spec"][2]) > 0.05
