"""The Pabst plant: Table 1, eqs. 57-60, drag and the limits of travel."""

import math

import numpy as np
import pytest

from simhelp import run
from maglev.plant import DRAG_MORRISON, DRAG_STOKES, PabstParams, derivatives, drag_force, drag_force_direct, drag_table

P = PabstParams()
TAB = drag_table()
KS = 3 * math.pi * P.eta * P.D
KRE = P.rho * P.D / P.eta


def f(x, c, i, v, f_ext=0.0, p=P, drag=DRAG_MORRISON):
    return derivatives(x, c, i, v, f_ext, p.R, p.L1, p.k, 1 / p.m, p.g, p.f_e, KS, KRE, drag, TAB, 0)


def test_derived_values_of_table_1():
    assert P.area == pytest.approx(math.pi * 6.34e-3 ** 2 / 4)
    assert P.f_e == pytest.approx(1.2928 * 9.81 * math.pi * 6.34e-3 ** 3 / 6)
    assert P.L(P.D / 2) == pytest.approx(6.0725e-2 + 4 * 1.5236e-6 / 6.34e-3)
    # eq. 60 with buoyancy: the magnetic force balances weight minus buoyancy
    x_e = 0.02
    assert P.k * (P.i_e(x_e) / x_e) ** 2 == pytest.approx(P.m * P.g - P.f_e, rel=1e-12)


@pytest.mark.parametrize("x_e", [P.D / 2 + 1e-4, 0.01, 0.02, 0.06])
def test_equilibrium_holds_still(x_e):
    dx, dc, di, f_d, e_a = f(x_e, 0.0, P.i_e(x_e), P.v_e(x_e))
    assert dx == 0 and f_d == 0 and e_a == 0
    assert abs(dc) < 1e-12 and abs(di) < 1e-12


@pytest.mark.parametrize("c", [1e-9, 1e-6, 1e-3, 0.05, 0.5, 5.0, 50.0, 500.0, 3000.0])
def test_drag_matches_morrison_direct(c):
    for sgn in (1, -1):
        ours = drag_force(sgn * c, KS, KRE, DRAG_MORRISON, TAB, 0)
        assert ours == pytest.approx(drag_force_direct(sgn * c, P), rel=1e-6)


def test_drag_stokes_limit_and_sign():
    assert drag_force(0.0, KS, KRE, DRAG_MORRISON, TAB, 0) == 0.0
    c = 1e-7
    assert drag_force(c, KS, KRE, DRAG_MORRISON, TAB, 0) / c == pytest.approx(3 * math.pi * P.eta * P.D, rel=1e-6)
    assert drag_force(c, KS, KRE, DRAG_STOKES, TAB, 0) / c == pytest.approx(3 * math.pi * P.eta * P.D, rel=1e-12)
    # it acts against the motion: a falling sphere (c > 0) decelerates more than gravity alone
    _, dc_down, *_ = f(0.02, 1.0, 0.0, 0.0)
    _, dc_up, *_ = f(0.02, -1.0, 0.0, 0.0)
    assert dc_down < P.g - P.f_e / P.m < dc_up


def test_back_emf_term_of_eq_59():
    x, c, i = 0.02, 0.1, 1.5
    _, _, di, _, e_a = f(x, c, i, 0.0)
    assert e_a == pytest.approx(2 * P.k * i * c / x ** 2)
    assert di == pytest.approx((0.0 - P.R * i + e_a) / P.L(x))


def test_open_loop_is_unstable_figure_11():
    """Held at the equilibrium voltage of 20 mm, a 0.1 mm offset grows: up to the coil or down to the floor."""
    up = run("pabst-open-loop", initial__x=0.0199)
    down = run("pabst-open-loop", initial__x=0.0201)
    assert [e["kind"] for e in up.events][:1] == ["contact"]
    assert up.signals["x"].min() == pytest.approx(P.D / 2)
    assert [e["kind"] for e in down.events][:1] == ["fell"]
    # the offset grows at least tenfold within the run
    assert abs(up.signals["x"][0] - 0.02) * 10 < 0.02 - P.D / 2


def test_contact_never_lets_the_sphere_into_the_coil():
    r = run("pabst-open-loop", duration=0.3, initial__x=0.008, inner__open_loop_x_e=0.05)
    assert r.signals["x"].min() >= P.D / 2
    assert r.metrics["contacts"] >= 1
    on = r.signals["contact"] == 1
    assert np.all(r.signals["c"][on] >= 0)


def test_floor_is_a_reported_event():
    r = run("pabst-open-loop", duration=0.5, initial__x=0.03, inner__open_loop_x_e=0.02)
    assert r.metrics["fell"] == 1
    assert r.signals["x"].max() == pytest.approx(0.08)
    assert r.status == "fell"
