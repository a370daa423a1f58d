"""The engine: determinism, chunking, live changes, contained divergence."""

import numpy as np
import pytest

import maglev
from simhelp import assert_finite, run
from maglev import ConfigError, Simulation, load_config


def test_same_configuration_same_samples():
    a = run("pabst-pid", 0.2, disturbance__noise_x=1e-5, disturbance__seed=7)
    b = run("pabst-pid", 0.2, disturbance__noise_x=1e-5, disturbance__seed=7)
    c = run("pabst-pid", 0.2, disturbance__noise_x=1e-5, disturbance__seed=8)
    for name in a.signals:
        assert np.array_equal(a.signals[name], b.signals[name])
    assert not np.array_equal(a.signals["v"], c.signals["v"])


@pytest.mark.parametrize("preset", ["pabst-pid", "pabst-inner"])
def test_chunked_run_equals_whole_run(preset):
    cfg = load_config(preset)
    whole = maglev.simulate(cfg, duration=0.1)
    pieces = maglev.simulate(cfg, duration=0.1, chunk=0.0133)
    for name in whole.signals:
        assert np.array_equal(whole.signals[name], pieces.signals[name]), name
    assert whole.metrics["P_ei"] == pieces.metrics["P_ei"]


def test_signals_and_time_grid():
    r = run("pabst-pid", 0.05)
    assert {"t", "x", "x_ref", "c", "i", "i_ref", "v", "u"} <= set(r.signals)
    t = r.signals["t"]
    assert len(t) == 500 and np.allclose(np.diff(t), 1e-4)
    assert np.all(np.abs(r.signals["v"]) <= 50.0)
    assert np.all(r.signals["u"] <= 0.0)


def test_parameter_change_acts_without_restart():
    sim = Simulation(load_config("pabst-pid"))
    sim.advance(0.3)
    t_before = sim.time
    sim.update({"limits.v_max": 0.5})  # far too little voltage to hold the sphere
    chunk = sim.advance(0.2)
    assert chunk.signals["t"][0] == pytest.approx(t_before)
    assert np.all(np.abs(chunk.signals["v"]) <= 0.5)
    assert chunk.status in ("saturated", "fell", "on_coil") or sim.metrics()["fell"] == 1
    sim.update({"limits.v_max": 50.0, "sampling.f0": 4000})
    assert sim.cfg.sampling.f0 == 4000 and sim.time == pytest.approx(t_before + 0.2)


def test_bad_update_changes_nothing():
    sim = Simulation(load_config("pabst-pid"))
    sim.advance(0.01)
    S, P = sim.S.copy(), sim.P.copy()
    for bad in ({"sampling.f0": -1}, {"plant.mass": float("nan")}, {"outer.nonsense": 1}, {"integration.dt": 1.0}):
        with pytest.raises(ConfigError):
            sim.update(bad)
    assert np.array_equal(sim.S, S) and np.array_equal(sim.P, P)


def test_divergence_is_contained_and_reported():
    r = run("pabst-pid", 0.5, inner__kp=-5000.0, limits__v_max=5000.0, limits__i_diverge=50.0)
    assert r.metrics["diverged"] and r.status == "diverged"
    assert any(e["kind"] == "diverged" for e in r.events)
    assert_finite(r)
    assert r.signals["t"][-1] < 0.5
    sim = Simulation(r.config)
    sim.advance(0.5)
    assert len(sim.advance(0.1)) == 0  # a diverged run stays stopped until reset
    sim.reset()
    assert sim.time == 0 and len(sim.advance(0.01)) > 0


def test_euler_and_rk4_agree_on_the_closed_loop():
    e = run("pabst-pid", 0.3)
    k = run("pabst-pid", 0.3, integration__method="rk4")
    assert np.max(np.abs(e.signals["x"] - k.signals["x"])) < 2e-6
    late = e.signals["t"] > 0.1  # after the start-up ramp, where one step of 800 A/s is 8 mA
    assert np.max(np.abs(e.signals["i"] - k.signals["i"])[late]) < 3e-3  # 0.2 % of 1.5 A: Euler's O(h)


def test_force_pulse_pokes_the_sphere_and_the_loop_recovers():
    r = run("pabst-pid", 0.8, reference__kind="constant", disturbance__pulse_force=0.005,
            disturbance__pulse_start=0.3, disturbance__pulse_duration=0.01)
    t, x = r.signals["t"], r.signals["x"]
    before = np.abs(x[(t > 0.25) & (t < 0.3)] - 0.02).max()
    during = np.abs(x[(t > 0.3) & (t < 0.4)] - 0.02).max()
    after = np.abs(x[t > 0.7] - 0.02).max()
    assert during > 20 * before and after < during / 10


def test_mass_change_keeps_the_design_mass_in_the_compensator():
    r = run("pabst-pid", 1.0, reference__kind="constant", disturbance__mass_factor=1.3)
    t = r.signals["t"]
    # the integral action absorbs the 30 % heavier sphere: no steady-state error
    assert abs(np.mean(r.signals["e_x"][t > 0.8])) < 1e-5
    assert r.signals["i"][-1] == pytest.approx(np.sqrt(1.3) * 0.02 * np.sqrt(1.0448e-3 * 9.81 / 1.5236e-6), rel=2e-2)


@pytest.mark.parametrize("preset", ["pabst-pid", "specht-state-feedback"])
@pytest.mark.parametrize("kind", ["sine", "square", "triangle"])
def test_periodic_reference_is_the_exact_profile(preset, kind):
    """The kernels rotate the reference's sine from step to step (maglev.engine.common.reference_step):
    the profile they drive must be r(t) of the formula at every step, also after a live frequency change."""
    import math

    ov = {"reference.kind": kind, "reference.frequency": 37.3}
    dt = load_config(preset).integration.dt
    ov["output.sample_rate"] = 1.0 / dt  # a row every step
    if preset == "pabst-pid":
        ov["reference.prefilter"] = "none"  # x_ref is r(t) itself
    sim = Simulation(load_config(preset, overrides=ov))
    rc = sim.cfg.reference
    first = sim.advance(0.0917).signals
    sim.update({"reference.frequency": 11.0})  # mid-period, between two resyncs
    second = sim.advance(0.05).signals

    for sig, f in ((first, 37.3), (second, 11.0)):
        t, xr = sig["t"], sig["x_ref"]
        s = np.sin(2 * math.pi * f * t)
        shape = {"sine": s, "square": np.where(s >= 0, 1.0, -1.0),
                 "triangle": (2 / math.pi) * np.arcsin(s)}[kind]
        centre = xr - rc.amplitude * shape
        assert np.ptp(centre) < 1e-12, (kind, f, np.ptp(centre))  # one mean: the profile is exact


# ---------------------------------------------------------------- initial.filters
def _first_row(cfg):
    sim = Simulation(cfg)
    return {k: v[0] for k, v in sim.advance(1e-4).signals.items()}, sim


def test_filters_zero_start_every_filter_and_controller_state_at_zero():
    """initial.filters = "zero" (Pabst 2018, section 3): the prefilter output, the x filter, the
    anti-aliasing filter and the controllers start at 0; only the plant keeps initial.x, c, i."""
    from maglev.engine.kernels import cascade as K

    cfg = load_config("pabst-pid", overrides={"initial.filters": "zero", "initial.x": 0.004, "initial.i": 0.3})
    sim = Simulation(cfg)
    S = sim.S
    assert (S[K.S_X], S[K.S_I]) == (0.004, 0.3)
    controller = [K.S_XF, K.S_IF, K.S_PF0, K.S_PF1, K.S_XREF, K.S_V, K.S_U, K.S_IREF, K.S_IE1, K.S_IE2, K.S_IU1,
                  K.S_IU2, K.S_ISUM, K.S_OE1, K.S_OE2, K.S_OU1]
    assert all(S[j] == 0.0 for j in controller)
    row, _ = _first_row(cfg)
    assert row["x_ref"] == 0.0 and row["x_f"] == 0.0 and row["i_f"] == 0.0 and row["x"] == 0.004
    # the steady start: x_ref(0) = r(0) = 20 mm, the x filter at x(0), the anti-aliasing filter at i(0)
    row, _ = _first_row(with_filters(cfg, "steady"))
    assert row["x_ref"] == pytest.approx(0.02, abs=1e-15) and row["x_f"] == 0.004 and row["i_f"] == 0.3


def with_filters(cfg, value):
    from maglev.config import with_overrides

    return with_overrides(cfg, {"initial.filters": value})


def test_filters_zero_prefiltered_reference_rises_from_zero_with_its_time_constant():
    """With the first-order prefilter at rest at 0, x_ref(t) = r (1 - exp(-t/tau)) for a constant r."""
    cfg = load_config("pabst-pid", overrides={"initial.filters": "zero", "reference.kind": "constant",
                                              "output.sample_rate": 1e5})
    r = maglev.simulate(cfg, 0.05)
    tau = maglev.design_report(cfg).gains["prefilter"]["tau"]
    t = r.signals["t"]
    assert np.allclose(r.signals["x_ref"], 0.02 * (1 - np.exp(-t / tau)), rtol=0, atol=2e-7)


@pytest.mark.parametrize("filters", ["steady", "zero"])
def test_filters_start_keeps_chunked_run_equal_to_whole_run(filters):
    cfg = load_config("pabst-pid", overrides={"initial.filters": filters, "initial.x": 0.00317})
    whole = maglev.simulate(cfg, duration=0.1)
    pieces = maglev.simulate(cfg, duration=0.1, chunk=0.0133)
    for name in whole.signals:
        assert np.array_equal(whole.signals[name], pieces.signals[name]), name


def test_filters_zero_is_refused_where_there_are_no_filters():
    assert load_config("pabst-pid").initial.filters == "steady"
    with pytest.raises(ConfigError, match=r"^initial.filters = 'zero' .*state_feedback.*allowed: 'steady'"):
        load_config("specht-state-feedback", overrides={"initial.filters": "zero"})
    with pytest.raises(ConfigError, match=r"^initial.filters: .*'steady' or 'zero'"):
        load_config("pabst-pid", overrides={"initial.filters": "rest"})


def test_a_results_signals_are_contiguous_arrays_of_their_own():
    """A chunk's columns are strided views of its rows; a Result's signals are each contiguous (the
    bitwise snapshot's .view() failed on views, benchmarks/signals_snapshot.py)."""
    res = maglev.simulate("pabst-pd", duration=0.01)
    assert all(a.flags.c_contiguous and a.base is None for a in res.signals.values())
