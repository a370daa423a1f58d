"""The findings of Pabst (2018), sections 3.2.1-3.2.2, checked in our simulation.

Each test says what the thesis found and what our model shows. Where a finding does not reproduce,
the docstring says so and why, as far as the thesis lets us tell; the model is never tuned away
from the thesis's equations to force a match.
"""

import math

import numpy as np
import pytest

from simhelp import run, tail
from maglev import design_report
from maglev.analysis import dominant_frequency, spectrum
from maglev.plant import PabstParams

P = PabstParams()


def inner(f0, disc, **kw):
    r = run("pabst-inner", inner__discretization=disc, sampling__f0=f0, **kw)
    return r, design_report(r.config)


# ---------------------------------------------------------------- inner loop, Table 2
@pytest.mark.parametrize("f0", [2000, 4000])
def test_discretization_2_tracks_the_current_at_2_and_4_khz(f0):
    r, rep = inner(f0, 2)
    m = tail(r)
    assert rep.figures["inner_discrete_stable"]
    assert abs(np.mean(r.signals["e_i"][m])) < 1e-3
    assert np.std(r.signals["i"][m]) < 0.02  # only the ripple of the random position's EMF


@pytest.mark.parametrize("disc", [1, 2, 3])
def test_at_1_khz_every_discretization_oscillates(disc):
    """Thesis: at 1 kHz all three oscillate about the reference. Ours: the sampled loop is unstable
    (a pole outside the unit circle) and limit-cycles against the voltage limit. The thesis also
    finds Discretization 3 the best at 1 kHz; ours is the worst (it is the most aggressive there)."""
    r, rep = inner(1000, disc)
    assert rep.figures["inner_max_abs_z"] > 1.0
    assert np.std(r.signals["i"][tail(r)]) > 0.1
    assert r.metrics["saturated_fraction"] > 0.3


@pytest.mark.parametrize("f0", [2000, 4000])
def test_printed_eq_41_explains_the_steady_state_error_of_discretization_1(f0):
    """Thesis: only Discretization 1 leaves a steady-state error at 2 and 4 kHz, for no reason it
    could find. Eq. 41 as printed has no running sum in its integral term; run literally, it has no
    integral action and leaves exactly such an error. With the sum (the form eqs. 43-45 derive from)
    the error is gone."""
    lit, _ = inner(f0, 1, inner__literal_eq41=True)
    fixed, _ = inner(f0, 1)
    assert np.mean(lit.signals["e_i"][tail(lit)]) > 1.5e-3
    assert abs(np.mean(fixed.signals["e_i"][tail(fixed)])) < 3e-4


@pytest.mark.parametrize("f0", [2000, 4000])
def test_printed_eq_53_explains_the_instability_of_discretization_3(f0):
    """Thesis: Discretization 3 is unstable at 2 and 4 kHz (P_ei = 1.0466 and 0.98147: the current
    never follows). Eq. 53 prints gamma = -exp(-T0/T_i); the Z transform gives T_1. With the printed
    gamma our loop is unstable at both rates, as in the thesis, and P_ei at 2 kHz matches. With the
    correct gamma it is still unstable at 2 kHz but stable at 4 kHz."""
    lit, rep_lit = inner(f0, 3, inner__literal_eq53=True)
    assert rep_lit.figures["inner_max_abs_z"] > 1.0
    assert np.mean(lit.signals["e_i"][tail(lit)]) > 0.3
    if f0 == 2000:
        assert lit.metrics["P_ei"] == pytest.approx(1.0466, rel=0.1)
    fixed, rep_fixed = inner(f0, 3)
    assert rep_fixed.figures["inner_discrete_stable"] == (f0 == 4000)


@pytest.mark.parametrize("disc,f0,printed", [(1, 2000, 1.4926e-2), (1, 4000, 1.2249e-2),
                                             (2, 2000, 2.5237e-2), (2, 4000, 2.1117e-2)])
def test_table_2_powers_of_the_stable_loops_are_of_the_printed_order(disc, f0, printed):
    """The power depends on the random position (the thesis gives no seed, rate or duration), so only
    the order of magnitude can be compared: within a factor of three."""
    r, _ = inner(f0, disc)
    assert printed / 3 < r.metrics["P_ei"] < printed * 3


# ---------------------------------------------------------------- outer PD, Figure 27
@pytest.mark.parametrize("f0", [2000, 4000])
def test_pd_settles_with_the_steady_state_error_of_gravity(f0):
    """Thesis: with the PD the sphere settles at 2 and 4 kHz with a considerable steady-state error.
    Gravity is an acceleration the PD cannot reject: e_x = -(g - f_e/m) / K_p."""
    r = run("pabst-pd", sampling__f0=f0)
    rep = design_report(r.config)
    expected = -(P.g - P.f_e / P.m) / rep.gains["outer"]["kp"]
    assert np.mean(r.signals["e_x"][tail(r, 0.2)]) == pytest.approx(expected, rel=0.02)
    assert r.metrics["contacts"] == 0


def test_pd_at_1_khz_is_not_stable():
    """Thesis: at 1 kHz the PD system did not behave stably. Ours: the current loop limit-cycles
    (the voltage is saturated most of the time) and the sphere trembles."""
    r = run("pabst-pd", sampling__f0=1000)
    assert r.metrics["saturated_fraction"] > 0.5
    assert r.status == "saturated"


# ---------------------------------------------------------------- outer PID
@pytest.mark.parametrize("f0", [2000, 4000])
def test_pid_removes_the_steady_state_error(f0):
    r = run("pabst-pid", 0.8, sampling__f0=f0, reference__kind="step", reference__step_time=0.1)
    assert abs(np.mean(r.signals["e_x"][tail(r, 0.2)])) < 1e-6


def test_at_1_khz_imperfect_compensation_rings_at_a_quarter_of_f0():
    """Thesis (Figures 24-26): at 1 kHz the velocity carries a component of fundamental 250 Hz."""
    r = run("pabst-pid", 0.6, sampling__f0=1000, outer__x_filter=False, reference__kind="constant")
    t, c = r.signals["t"], r.signals["c"]
    assert dominant_frequency(t, c, 0.3, f_min=20) == pytest.approx(250.0, abs=2.0)
    assert np.std(c[t > 0.3]) > 1e-3


def test_x_filter_finding_at_2_khz_does_not_reproduce():
    """Thesis (Figure 30): at 2 kHz the velocity carries a 500 Hz line that the x filter removes.
    Ours: at 2 kHz the sampled current loop is stable (|z| = 0.83; 0.82 with the thesis's own printed
    gains too), so imperfect compensation leaves no limit cycle, with or without the filter; the
    filter's lag then only adds tracking error. The thesis does not say enough (initial state, where
    i_ref is sampled) to find the cause of its line."""
    runs = {f: run("pabst-pid", 0.6, outer__x_filter=f, reference__kind="constant") for f in (False, True)}
    for r in runs.values():
        t, c = r.signals["t"], r.signals["c"]
        sp = spectrum(t, c, 0.3)
        line = sp["amplitude"][np.argmin(np.abs(sp["f"] - 500.0))]
        assert line < 1e-6  # m/s: nothing at 500 Hz
    sine = {f: run("pabst-pid", 1.0, outer__x_filter=f).metrics["P_ex"] for f in (False, True)}
    assert sine[True] > sine[False]


# ---------------------------------------------------------------- operating range, Figures 33-34
def test_at_1_khz_a_6_mm_reference_leaves_the_sphere_on_the_coil():
    r = run("pabst-pid", 1.0, sampling__f0=1000, reference__kind="constant", reference__mean=0.006, initial__x=0.006)
    assert r.metrics["contacts"] > 10
    assert np.mean(r.signals["x"][tail(r)]) == pytest.approx(P.D / 2, abs=1e-5)


@pytest.mark.parametrize("ref", [0.006, 0.02, 0.04, 0.06])
def test_at_2_khz_the_suspension_is_stable_over_the_whole_range(ref):
    r = run("pabst-pid", 1.0, reference__kind="constant", reference__mean=ref, initial__x=ref)
    assert r.metrics["contacts"] == 0 and r.metrics["fell"] == 0
    assert np.std(r.signals["x"][tail(r)]) < 1e-5


def test_voltage_limit_at_1_khz_does_not_reproduce():
    """Thesis: at 1 kHz the oscillation grows with the distance and doubling the voltage range makes
    it smaller. Ours: the oscillation is the saturated limit cycle of the unstable sampled current
    loop, whose amplitude is set by the voltage limit: it shrinks with distance (L(x) and the
    operating current change little, the force gain i/x^2 falls) and grows with v_max."""
    amp = {}
    refs = (0.03, 0.04, 0.05, 0.06)
    for vmax in (50.0, 100.0):
        for ref in refs:
            r = run("pabst-pid", 1.0, sampling__f0=1000, limits__v_max=vmax, reference__kind="constant",
                    reference__mean=ref, initial__x=ref)
            amp[vmax, ref] = np.std(r.signals["x"][tail(r)])
    # the limit cycle is chaotic in its details: compare with margins of about two
    assert amp[50.0, 0.06] < amp[50.0, 0.03]
    assert np.mean([amp[100.0, r] for r in refs]) > 1.5 * np.mean([amp[50.0, r] for r in refs])


# ---------------------------------------------------------------- reference profiles, Table 3
def _profile(kind, f0=2000):
    return run("pabst-pid", 1.0, reference__kind=kind, sampling__f0=f0)


def test_sine_is_tracked_square_loses_equilibrium_triangle_has_transients():
    sine, square, tri = _profile("sine"), _profile("square"), _profile("triangle")
    assert sine.metrics["contacts"] == 0 and sine.metrics["peak_e_x"] < 5e-4
    assert square.metrics["contacts"] >= 1  # the sphere is pulled to the coil at a switch
    assert tri.metrics["contacts"] == 0
    assert tri.metrics["peak_e_i"] > 3 * sine.metrics["peak_e_i"]  # the current rings at slope changes


def test_table_3_only_the_current_error_power_depends_on_f0():
    runs = {f0: _profile("sine", f0) for f0 in (1000, 2000, 4000)}
    assert runs[1000].metrics["P_ei"] > 50 * runs[2000].metrics["P_ei"]
    for key in ("P_ex", "P_fd", "P_ea"):
        assert runs[4000].metrics[key] == pytest.approx(runs[2000].metrics[key], rel=0.2), key


def test_drag_is_negligible_in_closed_loop():
    r = _profile("sine")
    assert math.sqrt(r.metrics["P_fd"]) < 1e-4 * P.m * P.g


# ---------------------------------------------------------------- Table 3 with the thesis's start
def test_table_3_cell_by_cell_with_the_thesis_start():
    """Thesis, section 3: "Todas as simulações serão realizadas com condições iniciais nulas, com
    exceção da posição da esfera". Started so (filters at 0, x(0) = D/2), our triangle and sine
    cells of P_ex are 0.27-0.82x the printed ones and P_ea 1.29-1.42x (with the steady start P_ex
    was ~1 % of the printed sine cells): the power of these cells is the start (85-98 % of ours
    accrues in the first 0.25 s). The square loses its equilibrium in the thesis and not in ours:
    its P_ei and P_ea are 100-3000x smaller. Measured, not tuned: the bands pin today's numbers."""
    from maglev.design.pabst_paper import TABLE_3, paper_check
    from maglev.design.report import printed_value

    cells = {e.quantity: e for e in paper_check() if e.quantity.startswith("Table 3 ")}
    assert len(cells) == 4 * len(TABLE_3) == 36
    for e in cells.values():
        assert e.ratio == pytest.approx(e.computed / printed_value(e.paper)[0], rel=1e-12)
        assert (e.note != "") == (not e.agrees)
    for kind in ("triangle", "sine"):
        for f0 in (1, 2, 4):
            assert 0.25 < cells[f"Table 3 P_ex, {kind}, f0 = {f0} kHz"].ratio < 0.9
            assert 1.2 < cells[f"Table 3 P_ea, {kind}, f0 = {f0} kHz"].ratio < 1.5
            assert "first 0.25 s" in cells[f"Table 3 P_ex, {kind}, f0 = {f0} kHz"].note
    for f0 in (1, 2, 4):
        assert cells[f"Table 3 P_ei, square, f0 = {f0} kHz"].ratio < 0.05
        assert "loses equilibrium" in cells[f"Table 3 P_ea, square, f0 = {f0} kHz"].note


def test_table_3_reproduction_runs_the_thesis_start_and_table_2_is_unchanged_by_it():
    from maglev.config import load_config
    from maglev.design.pabst_paper import paper_check
    from maglev.labs.compute import reproduce

    tab = reproduce("pabst-table-3", load_config("pabst-pid"))
    cells = {e.quantity: e.computed for e in paper_check()}
    for row in tab["rows"]:
        kind, f0 = row[0]["en"], row[1]
        assert row[6] == cells[f"Table 3 P_ex, {kind}, f0 = {f0:g} kHz"]
    # the current loop alone has no prefilter and no x filter, and i(0) = 0: the zero start changes no P_ei
    for f0 in (1000, 2000):
        steady = run("pabst-inner", sampling__f0=f0)
        zero = run("pabst-inner", sampling__f0=f0, initial__filters="zero")
        assert zero.metrics["P_ei"] == steady.metrics["P_ei"]
        assert np.array_equal(zero.signals["e_i"], steady.signals["e_i"])


def test_table_3_square_p_ea_is_reproduced_only_by_an_unfiltered_square_from_a_levitating_start():
    """Under the thesis's start our square's P_ea is 3e-4 to 5e-4 of the printed. An unfiltered
    square with the sphere at r(0) and the filters at rest (pabst_paper.SQUARE_START) comes within 5x of it at
    2 and 4 kHz (2,1x and 2,2x: the velocity-form PID remembers u clipped to 0 at the upward switch, and the
    next sample throws the sphere at the coil), not at 1 kHz; the same start takes the triangle's and sine's
    P_ex to a few percent of the printed: no single start gives Table 3. The paper check says so, with these
    numbers (recomputed here from the engine)."""
    from maglev.config import with_overrides
    from maglev.design.pabst_paper import SQUARE_START, TABLE_3, _plant_config, paper_check, table_3_config
    from maglev.engine.base import simulate

    base = _plant_config(P)
    ratio = {}
    for kind, f0, col, k in (("square", 1000, "P_ea", 3), ("square", 2000, "P_ea", 3), ("square", 4000, "P_ea", 3),
                             ("triangle", 2000, "P_ex", 0), ("sine", 2000, "P_ex", 0)):
        m = simulate(with_overrides(table_3_config(base, kind, f0), SQUARE_START), 1.0).metrics
        ratio[kind, f0] = m[col] / float(TABLE_3[(kind, f0)][k].replace(",", "."))
    assert 0.2 < ratio["square", 2000] < 5 and 0.2 < ratio["square", 4000] < 5, ratio
    assert ratio["square", 1000] < 0.2 and ratio["triangle", 2000] < 0.2 and ratio["sine", 2000] < 0.2, ratio
    e = next(e for e in paper_check() if e.quantity.startswith("Table 3's square P_ea"))
    assert not e.agrees and e.ratio == pytest.approx(ratio["square", 2000])
    for (kind, f0), r in ratio.items():
        assert f"{r:.2g}x" in e.note, (kind, f0, r, e.note)
    assert "nenhum início único reproduz a Tabela 3" in e.note_pt


def test_the_square_finding_says_how_the_sphere_is_thrown_as_the_run_does_it():
    """The mechanism the paper check's note states, recomputed from the 2 kHz run it names: at the first switch
    away from the coil (x_ref 15 -> 25 mm; x grows downward) u and i_ref are 0 (the clip: a magnet cannot push),
    within the next millisecond the outer loop asks for over 15 A, and the sphere reaches the coil within 20 ms
    at several m/s, with e_a of the order of the control voltage (|e_a| > 10 V)."""
    from maglev.config import with_overrides
    from maglev.design.pabst_paper import SQUARE_START, _plant_config, paper_check, square_throw, table_3_config
    from maglev.design.report import pt_number
    from maglev.engine.base import simulate

    s = simulate(with_overrides(table_3_config(_plant_config(P), "square", 2000), SQUARE_START), 1.0).signals
    t, r = s["t"], s["x_ref"]
    k = int(np.flatnonzero(np.diff(r) > 0)[0]) + 1
    assert r[k - 1] == pytest.approx(0.015) and r[k] == pytest.approx(0.025)
    assert s["u"][k] == 0 and s["i_ref"][k] == 0
    soon = (t >= t[k]) & (t < t[k] + 1e-3)
    assert s["i_ref"][soon].max() > 15
    c = k + int(np.flatnonzero(s["contact"][k:] > 0)[0])
    assert t[c] - t[k] < 0.02 and s["x"][c] <= s["x"][k] - 0.009  # thrown up the whole 10 mm, to the coil
    assert np.max(np.abs(s["e_a"][k:c + 1])) > 10
    th = square_throw(s)
    assert th["clipped"] and th["t"] == t[k] and th["speed"] > 3
    e = next(e for e in paper_check() if e.quantity.startswith("Table 3's square P_ea"))
    assert "away from the coil" in e.note and "afasta a referência da bobina" in e.note_pt
    for v, fmt in ((th["i_ref"], ".1f"), (th["speed"], ".1f"), (th["e_a"], ".1f")):
        assert f"{v:{fmt}}" in e.note and pt_number(v, fmt) in e.note_pt, (v, e.note)
