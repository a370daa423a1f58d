"""The cascade as the engine runs it: margins and poles of the loop as built, next to the
loop as designed, checked against the engine itself and against python-control computed independently.

The thesis's outer PID is designed on ``1/s^2`` (phase margin 42,5° at 22,8 Hz); ``pabst-pid`` runs it with the
x filter of section 3.2.2 (tau_x = 4,6 ms) before sampling, and eq. 36 takes the *filtered* x. The review that
filed the issue computed ``C(s) H_x(s) / s^2`` (7,0°); that loop lets the compensator see the unfiltered x, which
the kernel does not: the engine's ringing after a small step has the damping of the loop as built (17°), not of
the 7° loop. Both numbers are recomputed here from their definitions.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.signal import find_peaks

from maglev.config import load_config, with_overrides
from maglev.design.as_built import as_built
from maglev.design.cascade import cascade_design
from maglev.plant import PabstParams


def _built(overrides=None):
    cfg = load_config("pabst-pid")
    if overrides:
        cfg = with_overrides(cfg, overrides)
    p = PabstParams.from_config(cfg.plant)
    d = cascade_design(cfg, p)
    return cfg, p, d, as_built(cfg, p, d)


def _ringing(overrides) -> tuple[float, float]:
    """(frequency [Hz], decay rate [1/s]) of x's ringing after a 0,1 mm reference step (no prefilter), from
    the engine's samples: the peaks of |x - x_final| and a line through their logarithms."""
    from maglev.engine.base import simulate

    cfg = with_overrides(load_config("pabst-pid"), {"reference.kind": "step", "reference.amplitude": 1e-4,
                                                     "reference.mean": 0.02, "reference.step_time": 0.5,
                                                     "reference.prefilter": "none", "duration": 1.5, **overrides})
    s = simulate(cfg).signals
    t, x = np.asarray(s["t"]), np.asarray(s["x"])
    keep = t > 0.5
    tt, y = t[keep] - 0.5, x[keep] - x[keep][-1]
    pk, _ = find_peaks(np.abs(y))
    pk = pk[1:7]  # the first peak is the step's kick (the derivative saturates v): not the linear mode
    period = 2 * float(np.mean(np.diff(tt[pk])))
    decay = -float(np.polyfit(tt[pk], np.log(np.abs(y[pk])), 1)[0])
    return 1.0 / period, decay


def test_the_designed_margin_stays_the_papers_and_the_simplified_filtered_loop_is_7_degrees():
    cfg, p, d, _ = _built()
    s = ct.tf("s")
    L = d.outer.controller() / s ** 2
    gm, pm, wpc, wgc = ct.margin(L)
    assert pm == pytest.approx(42.5, abs=0.1) and wgc / (2 * math.pi) == pytest.approx(22.8, abs=0.1)
    gm, pm, wpc, wgc = ct.margin(L / (d.tau_x * s + 1))
    assert pm == pytest.approx(7.0, abs=0.1) and wgc / (2 * math.pi) == pytest.approx(20.4, abs=0.1)


def test_the_loop_as_built_has_the_engines_ringing():
    _, _, d, a = _built()
    assert a.stable and 15 < a.outer_sampled.phase_margin_deg < 20, a.outer_sampled
    dom = a.outer_pair
    assert dom == max((v for v in a.poles_s if v.imag > 1e-9), key=lambda v: v.real)  # also the slowest pair
    f_model, decay_model = abs(dom.imag) / (2 * math.pi), -dom.real
    f_engine, decay_engine = _ringing({})
    assert f_engine == pytest.approx(f_model, rel=0.05), (f_engine, f_model)
    assert decay_engine == pytest.approx(decay_model, rel=0.15), (decay_engine, decay_model)
    # the 7° loop (C H_x / s^2 closed) would ring with a decay of ~9 1/s: the engine's is 2,5x that
    cl = ct.feedback(d.outer.controller() / ct.tf("s") ** 2 / (d.tau_x * ct.tf("s") + 1), 1)
    seven = max((v for v in ct.poles(cl) if v.imag > 1e-9), key=lambda v: v.real)
    assert decay_engine > 2.0 * -seven.real, (decay_engine, seven)


def test_without_the_x_filter_the_margin_as_built_is_the_designs_or_better():
    _, _, _, with_f = _built()
    _, _, _, without = _built({"outer.x_filter": False})
    assert without.outer_sampled.phase_margin_deg > 42.5
    assert without.outer_sampled.phase_margin_deg - with_f.outer_sampled.phase_margin_deg > 35


def test_the_sampled_loop_tends_to_the_continuous_one_as_f0_grows():
    """The sampled loop (discrete PID forms, the held voltage) against the same loop in s: the phase it loses
    grows with the period, and vanishes as f0 grows."""
    lost = {}
    for f0 in (500.0, 2000.0, 20000.0):
        _, _, _, a = _built({"sampling.f0": f0})
        lost[f0] = a.outer_continuous.phase_margin_deg - a.outer_sampled.phase_margin_deg
    # at 20 kHz what is left (0,7°) is of the order of w T0 at the crossover: the discrete forms' own error
    assert lost[500.0] > lost[2000.0] > 0 and abs(lost[20000.0]) < 1.0, lost


def test_the_design_report_and_the_projeto_tab_show_both_columns_and_say_what_differs():
    """The report carries the loop as built; the Projeto tab's text puts it beside the design's in a table
    (pt-BR) and says the margin dropped and the pair moved; the paper check has the finding."""
    from types import SimpleNamespace

    from app.live.view import LabView
    from maglev.report import cascade_report
    from maglev.jsonable import jsonable

    cfg, p, d, a = _built()
    rep = jsonable(cascade_report(cfg, p, d).to_json())
    built = rep["figures"]["outer_as_built"]
    assert built["outer_sampled"]["phase_margin_deg"] == pytest.approx(a.outer_sampled.phase_margin_deg)
    stub = SimpleNamespace(lang="pt", _L=lambda key, **kw: LabView._L(SimpleNamespace(lang="pt"), key, **kw))
    lines = LabView._as_built_lines(stub, rep["figures"], rep["figures"]["outer_bode"], rep["poles"])
    text = "\n".join(lines)
    assert "projetado (1/s²)" in text and "como simulado" in text
    assert "42,5° @ 22,8 Hz" in text and "17,4° @ 21 Hz" in text, text
    assert "não os 42,5° do projeto" in text and "O par dominante saiu de" in text
    finding = next(e for e in rep["paper_check"] if e["quantity"].startswith("outer phase margin with the x filter"))
    assert not finding["agrees"] and "de 42,5° para 17°" in finding["note_pt"] and "7° se não entrasse" in finding["note_pt"]
    # without the filter the loop as built differs from 1/s^2 the other way (57°): said too
    cfg, p, d, _ = _built({"outer.x_filter": False})
    rep = jsonable(cascade_report(cfg, p, d).to_json())
    said = " ".join(v["pt"] for v in rep["figures"]["outer_as_built"]["verdict"])
    assert "como simulada é 57," in said, said


def test_a_pd_loop_as_built_has_no_pole_on_the_unit_circle_and_keeps_its_own_pair():
    """pabst-pd: the velocity form's cancelled z = 1 pair left the loop marginal (and its step 4e13 samples
    long); the outer pair is the one nearest the design's, not the current loop's 427 Hz ringing."""
    cfg, p, d, a = _built()  # warm
    cfg = load_config("pabst-pd")
    p = PabstParams.from_config(cfg.plant)
    d = cascade_design(cfg, p)
    a = as_built(cfg, p, d)
    assert a.stable and max(abs(z) for z in a.poles_z) < 1 - 1e-6 and a.step["stable"]
    designed = next(complex(v) for v in d.outer.poles if complex(v).imag > 0)
    assert abs(a.outer_pair - designed) < 0.3 * abs(designed) and a.dominant_zeta > 0.5


def _sampled_loops(overrides):
    """The loops as_built analyses for ``overrides`` (outer sampled, inner sampled, outer unsampled)."""
    from maglev.design import as_built as ab

    seen, real = [], ab._figures
    ab._figures = lambda L: (seen.append(L), real(L))[1]
    try:
        _built(overrides)
    finally:
        ab._figures = real
    return seen


def test_margins_come_from_the_loops_own_response_where_python_controls_polynomials_fail():
    """pabst-pid at 5 kHz without the x filter: python-control's polynomial method gives the outer loop a phase
    margin at a frequency where |L| is not 1 (benchmarks/bench_design.py: 33-39 deg); loop.margins's crossover
    is one (|L| = 1 there), its phase is the margin, and the unsampled loop agrees within the sampling's loss."""
    import warnings

    from maglev.design.loop import margins

    outer, inner, unsampled = _sampled_loops({"sampling.f0": 5000.0, "outer.x_filter": False})
    for L in (outer, inner):
        m = margins(L)
        h = complex(L(np.exp(1j * m["w_gain_crossover"] * L.dt)))
        assert abs(h) == pytest.approx(1.0, abs=1e-6)
        assert m["phase_margin_deg"] == pytest.approx(math.degrees(np.angle(h)) % 360 - 180, abs=1e-6)
        if m["w_phase_crossover"] == m["w_phase_crossover"]:  # a -180 deg crossing: L real and negative there
            g = complex(L(np.exp(1j * m["w_phase_crossover"] * L.dt)))
            assert g.real < 0 and abs(g.imag) < 1e-6 * abs(g.real)
            assert m["gain_margin"] == pytest.approx(1 / abs(g))
    m_out, m_cont = margins(outer), margins(unsampled)
    assert m_out["phase_margin_deg"] == pytest.approx(57.5, abs=0.1)
    assert 0 < m_cont["phase_margin_deg"] - m_out["phase_margin_deg"] < 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _gm, pm_ct, _sm, _wpc, wgc_ct, _ = ct.stability_margins(outer)
    # what python-control says is not a crossover of this loop (if a future version fixes it, this says so)
    assert abs(abs(complex(outer(np.exp(1j * wgc_ct * outer.dt)))) - 1) > 0.01 or pm_ct == pytest.approx(57.5, abs=0.1)


def test_margins_agree_with_python_control_where_its_polynomials_hold():
    """A continuous loop of low order (the design's PID on 1/s^2) and the same loop of an unstable plant whose
    phase is -180 deg at w = 0 (the state feedback's input loop): the same figures as python-control's."""
    from maglev.design.loop import margins

    _, _, d, _ = _built()
    s = ct.tf("s")
    for L in (d.outer.controller() / s ** 2, ct.tf([40.0], [1.0, 2.0, -10.0])):  # L(0) = -4: gm 0,25 at w = 0
        gm, pm, _sm, wpc, wgc, _ = ct.stability_margins(L)
        m = margins(L)
        assert m["phase_margin_deg"] == pytest.approx(pm, abs=1e-6)
        assert m["w_gain_crossover"] == pytest.approx(wgc, rel=1e-6)
        assert m["gain_margin"] == pytest.approx(gm, rel=1e-6)
        assert m["w_phase_crossover"] == pytest.approx(wpc, abs=1e-6)
    assert m["gain_margin"] == pytest.approx(0.25) and m["w_phase_crossover"] == 0.0


def test_the_hand_joined_loop_is_python_controls_interconnect():
    """as_built.connect joins the blocks by name with matrix algebra (0,9 ms against 3-6 ms): the same system
    as control.interconnect, poles and frequency response."""
    from maglev.design import as_built as ab

    joined, real = [], ab.connect

    def both(blocks, ins, outs):
        joined.append((blocks, ins, outs))
        return real(blocks, ins, outs)

    ab.connect = both
    try:
        _built({"digital.delay": True})
    finally:
        ab.connect = real
    assert len(joined) == 4
    w = np.geomspace(1.0, 1e4, 40)
    for blocks, ins, outs in joined:
        ours = real(blocks, ins, outs)
        produced = {n for b in blocks for n in b.output_labels}
        rest = [n for b in blocks for n in b.input_labels if n not in produced and n not in ins]
        theirs = ct.interconnect(blocks, inplist=ins + rest, outlist=outs, check_unused=False)[:, :len(ins)]
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(ours.A)),
                                   np.sort_complex(np.linalg.eigvals(theirs.A)), atol=1e-8)
        h1 = np.asarray(ct.frequency_response(ours, w).complex).ravel()
        h2 = np.asarray(ct.frequency_response(theirs, w).complex).ravel()
        np.testing.assert_allclose(h1, h2, rtol=1e-8)


def test_the_presets_description_says_the_margins_the_design_computes():
    """pabst-pid's description (shown with the preset) names both margins: each is the code's, rounded as printed."""
    import re

    from maglev.design.loop import margins

    cfg, _, d, a = _built()
    text = " ".join(cfg.description.split())
    designed = re.search(r"([\d.]+) deg as designed on 1/s\^2", text)
    simulated = re.search(r"([\d.]+) deg as simulated", text)
    assert designed and simulated, text
    s = ct.tf("s")
    assert float(designed.group(1)) == round(margins(d.outer.controller() / s ** 2)["phase_margin_deg"], 1)
    assert float(simulated.group(1)) == round(a.outer_sampled.phase_margin_deg)


def _with_law(preset: str, source: str, output: str):
    cfg = with_overrides(load_config(preset), {"law.source": source, "law.output": output})
    p = PabstParams.from_config(cfg.plant)
    d = cascade_design(cfg, p)
    return cfg, p, d, as_built(cfg, p, d)


def test_a_from_control_law_of_the_designs_own_pid_is_the_same_loop():
    """The outer PID written as a law (maglev.law.from_control, output u): linear, and the loop as built with
    it is the built-in's: margin, crossover, the closed loop's poles."""
    from maglev import law as law_lang

    cfg, p, d, builtin = _built()
    C = ct.tf(list(d.outer_pid.num), list(d.outer_pid.den), 1.0 / cfg.sampling.f0)
    *_, a = _with_law("pabst-pid", law_lang.from_control(1.0 / cfg.sampling.f0, outer=C), "u")
    assert a.law == {"output": "u", "linear": True, "at_rest": True}
    assert a.outer_sampled.phase_margin_deg == pytest.approx(builtin.outer_sampled.phase_margin_deg, abs=1e-5)
    assert a.outer_sampled.crossover_hz == pytest.approx(builtin.outer_sampled.crossover_hz, rel=1e-6)
    np.testing.assert_allclose(sorted(a.poles_z, key=lambda z: (round(abs(z), 6), z.imag)),
                               sorted(builtin.poles_z, key=lambda z: (round(abs(z), 6), z.imag)), atol=1e-6)
    assert a.outer_continuous is None  # a law has no continuous form


def test_a_from_control_laws_margin_is_where_python_controls_loop_crosses_one():
    """Another controller (the PID at 0,7 of its gain) as a law: python-control's own loop C(z) G_u(z), joined by
    ct.interconnect from the plant sampled, eq. 36 and the inner PID, crosses |L| = 1 where the lab says, with
    the lab's phase margin."""
    from maglev import law as law_lang
    from maglev.design import as_built as ab
    from maglev.design.cascade import compensator_model

    cfg, p, d, _ = _built()
    T0 = 1.0 / cfg.sampling.f0
    C = 0.7 * ct.tf(list(d.outer_pid.num), list(d.outer_pid.den), T0)
    *_, a = _with_law("pabst-pid", law_lang.from_control(T0, outer=C), "u")
    x_e = float(cfg.reference.mean)
    P = ct.c2d(ab.plant_model(p, x_e, d.inner_gains["tau_f"], d.tau_x), T0, method="zoh")
    ax, au = ab.linearization_gains(p, x_e, *compensator_model(cfg.compensator, p))
    Ci = ct.tf2ss(ct.minreal(d.inner_pid.tf(), verbose=False), inputs="ei", outputs="v")
    lin = ct.ss([], [], [], [[ax, au]], inputs=["xs", "u"], outputs=["iref"], dt=T0)
    e_i = ct.summing_junction(inputs=["iref", "-is"], output="ei", dt=T0)
    Gu = ct.interconnect([P, Ci, lin, e_i], inplist=["u"], outlist=["xs"], check_unused=False)
    L = ct.series(Gu, ct.tf2ss(ct.minreal(C, verbose=False)))  # u = -C(z) xs: the loop L = C G_u, broken at u
    w = 2 * math.pi * a.outer_sampled.crossover_hz
    h = complex(L(np.exp(1j * w * T0)))
    assert abs(h) == pytest.approx(1.0, abs=1e-6)
    assert math.degrees(np.angle(h)) % 360 - 180 == pytest.approx(a.outer_sampled.phase_margin_deg, abs=1e-4)


def test_a_nonlinear_law_is_linearized_where_its_loop_rests_or_the_lab_says_it_found_no_rest():
    """The shipped pabst-pid law (the whole controller, eq. 36's square root in it): not linear, linearized at
    the loop's rest, its dominant pair within 2 % of the built-in controller's. The shipped pabst-pd law (a PD in
    the velocity form: no rest near x_ref from its zero states; the engine's run drifts 6 mm) gets no table,
    and says why."""
    from maglev import law as law_lang
    from maglev.design.as_built import verdict

    _, _, _, builtin = _built()
    *_, a = _with_law("pabst-pid", law_lang.example("pabst-pid"), "v")
    assert a.law == {"output": "v", "linear": False, "at_rest": True} and a.stable
    assert abs(a.outer_pair - builtin.outer_pair) / abs(builtin.outer_pair) < 0.02, (a.outer_pair, builtin.outer_pair)
    assert "linearizada" in verdict(42.5, [], a)[0]["pt"]
    *_, b = _with_law("pabst-pd", law_lang.example("pabst-pd"), "v")
    assert b.law == {"output": "v", "linear": False, "at_rest": False} and b.outer_sampled is None and not b.poles_z
    assert "sem margens" in verdict(42.5, [], b)[0]["pt"]


def test_the_projeto_tab_names_the_law_column_and_the_current_loop_row():
    """With a law the right-hand column is "com a sua lei"; a law that sets v has its one loop broken at v (no
    designed figure beside it); the current loop's sampled margin has its own row."""
    from types import SimpleNamespace

    from app.live.view import LabView
    from maglev import law as law_lang
    from maglev.report import cascade_report
    from maglev.jsonable import jsonable

    stub = SimpleNamespace(lang="pt", _L=lambda key, **kw: LabView._L(SimpleNamespace(lang="pt"), key, **kw))

    def text(cfg, p, d):
        rep = jsonable(cascade_report(cfg, p, d).to_json())
        return "\n".join(LabView._as_built_lines(stub, rep["figures"], rep["figures"]["outer_bode"], rep["poles"]))

    cfg, p, d, a = _built()
    plain = text(cfg, p, d)
    assert "margem de fase da malha de corrente (u parado)" in plain and "com a sua lei" not in plain
    cfg, p, d, a = _with_law("pabst-pid", law_lang.example("pabst-pid"), "v")
    shown = text(cfg, p, d)
    assert "com a sua lei, como simulado" in shown and "| margem de fase (malha aberta em v) | — |" in shown, shown
    assert "linearizada" in shown and "não os 42,5° do projeto" not in shown
