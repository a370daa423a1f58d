"""Elias et al. (2016): TS model by sector nonlinearity, LMI designs, PDC closed loop on eq. 7."""

import math

import numpy as np
import pytest

import maglev
from maglev.design.elias import (certified_gamma, design_elias, local_stability, model_from_config, output_matrix,
                                 solve_lmi)
from maglev.elias import PRINTED_GAINS, EliasParams, eq11, ts_model
from maglev.engine.base import Simulation
from maglev.engine.kernels import ts_fuzzy  # noqa: F401  (registers the architecture)

CFG = maglev.load_config("elias-ts-fuzzy")
MODEL = model_from_config(CFG)


@pytest.fixture(scope="module")
def lmis():
    return {th: solve_lmi(MODEL, th, 0.7071, 200.0, 0.2) for th in ("2.1", "2.2")}


def test_local_models_are_the_printed_ones():
    m = MODEL
    # rule order of section 4: A_1..4 with 40.7680, B_{3,4,7,8} = -0.46/m, E_{1,3,5,7} = 0.3098/m
    for k, mass in enumerate((0.0226, 0.05)):
        for r in range(8):
            A, B, E = m.A[k, r], m.B[k, r], m.E[k, r]
            assert A[1, 0] == pytest.approx(40.768 if r < 4 else 27.6024, abs=5e-4)
            assert A[1, 1] == pytest.approx(-0.001 / mass)
            assert B[1, 0] * mass == pytest.approx(-0.46 if r in (2, 3, 6, 7) else -0.2722, abs=5e-5)
            assert E[1, 0] * mass == pytest.approx(0.3098 if r % 2 == 0 else -0.1664, abs=5e-5)
    assert all(e.agrees for e in design_elias(CFG).paper_check)


@pytest.mark.parametrize("x1", [-0.04, -0.013, 0.0, 0.02, 0.0777, 0.11])
def test_memberships_reproduce_eq11_exactly(x1):
    h = MODEL.memberships(x1)
    assert np.all(h >= 0) and h.sum() == pytest.approx(1.0)
    for mass in (0.0226, 0.035, 0.05):
        A, B, E = eq11(x1, mass, MODEL.params)
        loc = [MODEL.local(r, mass) for r in range(8)]
        np.testing.assert_allclose(sum(h[r] * loc[r][0] for r in range(8)), A, atol=1e-10)
        np.testing.assert_allclose(sum(h[r] * loc[r][1] for r in range(8)), B, atol=1e-12)
        np.testing.assert_allclose(sum(h[r] * loc[r][2] for r in range(8)), E, atol=1e-12)


def test_eq11_is_eq7_with_the_offset():
    p = EliasParams(m=0.035)
    for x1, x2, u, w in [(0.01, 0.1, 0.2, 0.01), (-0.02, -0.3, -0.4, -0.03)]:
        A, B, E = eq11(x1, p.m, p)
        lhs = (A @ [x1, x2] + B[:, 0] * u + E[:, 0] * w)[1]
        y = x1 + p.y0
        isq = u + p.i0_sq(w=w)
        rhs = p.g - p.friction / p.m * x2 - p.lam * p.mu * isq / (2 * p.m * (1 + p.mu * y) ** 2) + w / p.m
        assert lhs == pytest.approx(rhs, rel=1e-10, abs=1e-10)


def _lmi_blocks_psd(model, K, X, gamma, C):
    worst = math.inf
    for k in range(2):
        for i in range(8):
            for j in range(i, 8):
                Ai, Aj, Bi, Bj = model.A[k, i], model.A[k, j], model.B[k, i], model.B[k, j]
                Mi, Mj = K[i:i + 1] @ X, K[j:j + 1] @ X
                Z = Ai @ X - Bi @ Mj + Aj @ X - Bj @ Mi
                e = -0.5 * (model.E[k, i] + model.E[k, j])
                g, z, one = np.array([[gamma]]), np.zeros((1, 1)), np.ones((1, 1))
                blk = np.block([[-0.5 * (Z + Z.T), e, X @ C.T], [e.T, g, z], [C @ X, z, one]])
                worst = min(worst, np.linalg.eigvalsh(0.5 * (blk + blk.T)).min())
    return worst


def test_theorems_feasible_and_certified(lmis):
    C = output_matrix("position")
    for th, r in lmis.items():
        assert r["feasible"], r["message"]
        assert _lmi_blocks_psd(MODEL, r["K"], r["X"], 0.7071, C) > -1e-7
        assert np.linalg.eigvalsh(r["X"]).min() > (0.2 if th == "2.2" else 0.0)
        st = local_stability(MODEL, r["K"], 0.0226, 0.05)
        assert st["stable"]
    K22 = lmis["2.2"]["K"]
    assert np.max(np.sum(K22 ** 2, axis=1)) < 200 / 0.2 ** 2
    # the paper's claim: Theorem 2.2 gives smaller gains
    assert np.abs(K22).max() < np.abs(lmis["2.1"]["K"]).max() / 3


def test_printed_gains_satisfy_theorem_conditions():
    for th in ("2.1", "2.2"):
        g = certified_gamma(MODEL, PRINTED_GAINS[th])
        assert g < 0.7071
        assert local_stability(MODEL, PRINTED_GAINS[th], 0.0226, 0.05)["stable"]


def test_infeasible_lmi_is_a_message():
    cfg = maglev.load_config("elias-ts-fuzzy", overrides={"fuzzy.beta": 0.01, "fuzzy.sigma": 5.0, "fuzzy.gamma": 1e-4})
    rep = design_elias(cfg)
    assert not rep.realizable
    assert any("infeasible" in p and "Relax" in p and "fuzzy.beta" in p for p in rep.problems)


def _run(**over):
    cfg = maglev.load_config("elias-ts-fuzzy", overrides=over)
    sim = Simulation(cfg)
    ch = sim.advance(cfg.duration)
    s = ch.signals
    assert all(np.all(np.isfinite(v)) for v in s.values())
    return sim, ch, s


@pytest.mark.parametrize("gains", ["designed", "printed"])
@pytest.mark.parametrize("theorem", ["2.1", "2.2"])
def test_figures_2_and_3(theorem, gains):
    sim, ch, s = _run(**{"fuzzy.theorem": theorem, "fuzzy.gains": gains})
    assert ch.status == "tracking" and sim.S[5] == 0 and sim.S[6] == 0  # no contact, no fall
    assert s["x1"][0] == pytest.approx(0.02)
    assert np.abs(s["x1"][s["t"] > 2.5]).max() < 2e-3
    assert np.all(s["i_sq"] >= 0)


def test_theorem_22_settles_slower_as_the_paper_says():
    def t_settle(th):
        _, _, s = _run(**{"fuzzy.theorem": th, "fuzzy.gains": "printed", "disturbance.vibration_amplitude": 0.0})
        out = np.nonzero(np.abs(s["x1"]) > 0.02 * 0.02)[0]
        return s["t"][out[-1]]
    assert t_settle("2.2") > t_settle("2.1")


@pytest.mark.parametrize("mass", [0.0226, 0.05])
def test_stable_across_the_mass_range_when_i0_knows_the_mass(mass):
    sim, ch, s = _run(**{"plant.mass": mass, "fuzzy.offset_mass": mass})
    assert ch.status == "tracking" and sim.S[6] == 0
    assert np.abs(s["x1"][s["t"] > 2.5]).max() < 2e-3


def test_with_i0_of_the_nominal_mass_the_range_ends_are_off_y0():
    """The preset's i0^2 uses the nominal 35 g: without integral action a 50 g ball hangs ~52 mm
    below y0 and a 22,6 g one is pulled onto the magnet; at 35 g nothing changes."""
    assert maglev.load_config("elias-ts-fuzzy").fuzzy.offset_mass == pytest.approx(0.035)
    _, ch, s = _run(**{"plant.mass": 0.05})
    assert ch.status == "off_reference" and np.mean(s["x1"][s["t"] > 2.5]) == pytest.approx(0.052, abs=0.001)
    _, ch, s = _run(**{"plant.mass": 0.0226})
    assert np.any(s["contact"] != 0)
    _, ch, s = _run()
    assert ch.status == "tracking" and np.abs(s["x1"][s["t"] > 2.5]).max() < 2e-3


def test_attenuation_of_the_base_vibration():
    # controller unaware of w: the 5 Hz response matches the local closed loop at x1 = 0
    _, _, s = _run(**{"fuzzy.offset_w": False, "duration": 4.0})
    k = s["t"] > 3.0
    amp = 0.5 * np.ptp(s["x1"][k])
    p = EliasParams(m=0.035)
    A, B, _ = eq11(0.0, p.m, p)
    K = ts_fuzzy.controller_gains(CFG)
    h = MODEL.memberships(0.0)
    Kc = h @ K
    G = np.linalg.solve(1j * 10 * np.pi * np.eye(2) - (A - B @ Kc[None, :]), np.array([0.0, 1 / p.m]))[0]
    assert amp == pytest.approx(0.03 * abs(G), rel=0.15)
    assert amp / 0.03 < math.sqrt(0.7071)  # within the certified L2 gain
    # the paper's eq. 10 puts w into i0^2: the vibration is then almost cancelled
    _, _, s2 = _run(**{"duration": 4.0})
    assert 0.5 * np.ptp(s2["x1"][s2["t"] > 3.0]) < 0.1 * amp


def test_current_constraint_clamps_and_counts():
    sim, ch, s = _run(**{"fuzzy.relative": False, "initial.x": 0.005, "fuzzy.gains": "printed", "fuzzy.theorem": "2.1", "duration": 1.0})
    assert np.all(s["i_sq"] >= 0.0) and np.all(s["i_sq"] <= 25.0 + 1e-12)
    assert sim.S[8] > 0  # clamped samples counted


def test_live_mass_update_keeps_running():
    sim = Simulation(CFG)
    sim.advance(0.5)
    sim.update({"plant.mass": 0.05, "fuzzy.offset_mass": 0.05, "disturbance.vibration_amplitude": 0.01})
    ch = sim.advance(1.0)
    assert ch.status == "tracking" and sim.time == pytest.approx(1.5)


def test_chunked_run_equals_whole_run():
    a = Simulation(CFG).advance(1.6).signals
    sim = Simulation(CFG)
    parts = [sim.advance(0.4) for _ in range(4)]
    for name in ("x", "u", "w"):
        np.testing.assert_array_equal(a[name], np.concatenate([p.signals[name] for p in parts]))
