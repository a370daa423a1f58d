"""The numbers the worksheets state, recomputed with the engine (issue 17).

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
    ~0.19 s; the nonlinear run touches at ~0.17 s; the prediction passes the question's 15 %."""
    s = text("pabst-1-malha-aberta")
    assert "0,19 s" in s and "0,17 s" in s and "0.19 s" in s and "0.17 s" in s
    c = cfg("pabst-open-loop", initial__x=0.0199, inner__open_loop_x_e=0.02)
    p = PabstParams.from_config(c.plant)
    x_e = 0.02
    lam2 = 2 * p.k * p.i_e(x_e) ** 2 / (p.m * x_e ** 3)  # d/dx of -k i^2/(m x^2) at fixed i_e
    assert lam2 == pytest.approx(-100.0 * COMPUTATIONS["hover_acceleration"](c), rel=1e-6)  # the answer's recipe
    lam = math.sqrt(lam2)
    assert lam == pytest.approx(31.3, abs=0.1)
    t_pred = math.acosh((0.0199 - p.x_min) / 1e-4) / lam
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
