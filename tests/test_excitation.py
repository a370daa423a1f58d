"""The identification experiments of the cascade (``[excitation]``, ``reference.kind = "staircase"``): a PRBS,
multisine, chirp or step added to v, i_ref or the reference at each sample and held; the sphere held at a gap
with the coil voltage the excitation alone; a staircase of setpoints. Off, nothing of it runs: the whole
engine's bitwise check is ``benchmarks/signals_snapshot.py compare`` (docs/identification.md)."""

from __future__ import annotations

import numpy as np
import pytest

import maglev
from maglev.config import ConfigError, load_config
from maglev.engine import excitation as exc

F0 = 2000.0
ROWS_PER_SAMPLE = 5  # output at 10 kHz, controller at 2 kHz


def _run(preset, duration, **ov):
    return maglev.simulate(preset, duration=duration, overrides=ov)


def test_excitation_off_ignores_its_other_fields_bit_for_bit():
    a = _run("pabst-pid", 0.3)
    b = _run("pabst-pid", 0.3, **{"excitation.amplitude": 7.0, "excitation.target": "i_ref", "excitation.seed": 9,
                                  "excitation.held_x": 0.03, "excitation.f_max": 300.0})
    for name in a.signals:
        assert np.array_equal(a.signals[name].view(np.uint8), b.signals[name].view(np.uint8)), name


@pytest.mark.parametrize("order", [3, 7, 10, 16])
def test_prbs_register_is_a_maximum_length_sequence(order):
    taps, mask = exc.taps_mask(order), (1 << order) - 1
    reg = start = exc.initial_register(5, order)
    ones = 0
    for n in range(1, (1 << order) + 1):
        reg = exc.prbs_shift(reg, taps, mask)
        ones += reg & 1
        if reg == start:
            break
    assert n == (1 << order) - 1  # period 2^n - 1
    assert ones == 1 << (order - 1)  # one more +1 than -1 bits in a period


def test_held_sphere_voltage_is_the_prbs_sample_for_sample_and_x_stays_at_the_gap():
    ov = {"excitation.kind": "prbs", "excitation.held": True, "excitation.held_x": 0.015, "excitation.amplitude": 3.0,
          "excitation.prbs_order": 7, "excitation.prbs_bit_samples": 3, "excitation.seed": 11}
    r = _run("pabst-pid", 0.2, **ov)
    t_n, d = exc.signal(load_config("pabst-pid", overrides=ov), 0.2)
    v = r.signals["v"][::ROWS_PER_SAMPLE]
    assert np.array_equal(v, d[:len(v)])
    assert set(np.unique(d)) == {-3.0, 3.0}
    bits = np.flatnonzero(np.diff(d)) + 1
    assert np.all(bits % 3 == 0)  # a bit lasts prbs_bit_samples samples
    assert np.all(r.signals["x"] == 0.015) and np.all(r.signals["c"] == 0.0) and np.all(r.signals["e_a"] == 0.0)
    assert r.metrics["contacts"] == 0


def test_held_sphere_voltage_step_gives_the_first_order_current_of_eq_59():
    r = _run("pabst-pid", 0.5, **{"excitation.kind": "step", "excitation.held": True, "excitation.amplitude": 4.0,
                                  "excitation.start": 0.1, "initial.i": 0.0})
    t, i, v = r.signals["t"], r.signals["i"], r.signals["v"]
    assert np.all(v[t < 0.1 - 1e-9] == 0.0) and np.all(v[t >= 0.1 + 1e-9] == 4.0)
    from maglev.plant import PabstParams

    p = PabstParams()
    L, R = p.L(0.02), p.R
    sel = t >= 0.1
    expected = 4.0 / R * (1 - np.exp(-(t[sel] - 0.1) * R / L))
    assert np.max(np.abs(i[sel] - expected)) < 1e-3 * 4.0 / R  # Euler at 10 us against the exact exponential


def test_held_sphere_voltage_beyond_v_max_is_clipped_and_counted():
    r = _run("pabst-pid", 0.05, **{"excitation.kind": "step", "excitation.held": True, "excitation.amplitude": 80.0})
    assert r.signals["v"].max() == 50.0
    assert r.metrics["saturated_fraction"] == 1.0


def test_reference_target_adds_the_held_multisine_to_x_ref():
    ov = {"excitation.kind": "multisine", "excitation.target": "reference", "excitation.amplitude": 1e-3,
          "excitation.f_min": 2.0, "excitation.f_max": 200.0, "excitation.n_sines": 8, "excitation.start": 0.05}
    base = _run("pabst-pid", 0.3)
    r = _run("pabst-pid", 0.3, **ov)
    d = (r.signals["x_ref"] - base.signals["x_ref"])[::ROWS_PER_SAMPLE]
    _, expected = exc.signal(load_config("pabst-pid", overrides=ov), 0.3)
    assert np.max(np.abs(d - expected[:len(d)])) < 1e-12
    assert np.max(np.abs(expected)) <= 1e-3  # the peak never exceeds the amplitude
    held = (r.signals["x_ref"] - base.signals["x_ref"]).reshape(-1, ROWS_PER_SAMPLE)
    assert np.max(np.ptp(held, axis=1)) < 1e-15  # held between samples


def test_i_ref_target_adds_the_chirp_to_the_current_reference():
    ov = {"excitation.kind": "chirp", "excitation.target": "i_ref", "excitation.amplitude": 0.05,
          "excitation.f_min": 5.0, "excitation.f_max": 100.0, "excitation.sweep_time": 0.1}
    r = _run("pabst-inner", 0.25, **ov)  # the current loop alone: i_ref = the reference + the chirp
    base = _run("pabst-inner", 0.25)
    d = (r.signals["i_ref"] - base.signals["i_ref"])[::ROWS_PER_SAMPLE]
    _, expected = exc.signal(load_config("pabst-inner", overrides=ov), 0.25)
    assert np.max(np.abs(d - expected[:len(d)])) < 1e-12  # (i_ref + d) - i_ref: d to rounding
    # the sweep restarts every sweep_time: the signal at t and t + sweep_time agree
    n = int(0.1 * F0)
    assert np.allclose(expected[:n], expected[n:2 * n], atol=1e-9)


def test_prbs_on_v_in_closed_loop_keeps_the_sphere_levitated():
    r = _run("pabst-pid", 1.0, **{"reference.kind": "constant", "reference.mean": 0.02, "excitation.kind": "prbs",
                                  "excitation.amplitude": 5.0, "excitation.prbs_bit_samples": 4})
    quiet = _run("pabst-pid", 1.0, **{"reference.kind": "constant", "reference.mean": 0.02})
    assert r.status == "tracking" and r.metrics["contacts"] == 0
    assert np.std(r.signals["x"] - quiet.signals["x"]) > 2e-6  # it moves the sphere by microns


def test_staircase_reference_climbs_stairs_and_holds_the_last():
    r = _run("pabst-pid", 4.0, **{"reference.kind": "staircase", "reference.mean": 0.01, "reference.amplitude": 0.002,
                                  "reference.frequency": 1.0, "reference.step_time": 0.5, "reference.stairs": 3,
                                  "reference.prefilter": "none", "initial.x": "reference"})
    t, xr = r.signals["t"], r.signals["x_ref"]
    for when, level in ((0.25, 0.010), (1.0, 0.012), (2.0, 0.014), (3.0, 0.016), (3.9, 0.016)):
        assert xr[np.searchsorted(t, when)] == pytest.approx(level, abs=1e-15)
    assert r.signals["x"][np.searchsorted(t, 3.9)] == pytest.approx(0.016, abs=1e-5)


def test_simulation_update_starts_the_prbs_from_its_beginning():
    sim = maglev.Simulation(load_config("pabst-pid", overrides={"excitation.held": True}))
    sim.advance(0.05)
    sim.update({"excitation.kind": "prbs", "excitation.amplitude": 2.0, "excitation.prbs_order": 5})
    v = sim.advance(0.05).signals["v"][::ROWS_PER_SAMPLE]
    _, d = exc.signal(load_config("pabst-pid", overrides={"excitation.held": True, "excitation.kind": "prbs",
                                                          "excitation.amplitude": 2.0, "excitation.prbs_order": 5}), 0.05)
    assert np.array_equal(v, d[:len(v)])


@pytest.mark.parametrize("overrides, field", [
    ({"excitation.held": True, "excitation.target": "i_ref"}, "excitation.held"),
    ({"excitation.held": True, "excitation.held_x": 0.002}, "excitation.held_x"),
    ({"excitation.kind": "chirp", "excitation.f_max": 1500.0}, "excitation.f_max"),
    ({"excitation.kind": "multisine", "excitation.f_min": 50.0, "excitation.f_max": 10.0}, "excitation.f_max"),
    ({"excitation.prbs_order": 40}, "excitation.prbs_order"),
])
def test_a_bad_experiment_is_one_line_naming_its_field(overrides, field):
    with pytest.raises(ConfigError) as err:
        load_config("pabst-pid", overrides=overrides)
    assert len(err.value.problems) == 1 and field in err.value.problems[0]


def test_experiments_are_the_cascades():
    with pytest.raises(ConfigError, match="cascade"):
        load_config("specht-state-feedback", overrides={"excitation.kind": "prbs"})
    with pytest.raises(ConfigError, match="staircase"):
        load_config("specht-state-feedback", overrides={"reference.kind": "staircase"})


def test_amplitude_is_shown_as_a_share_of_saturation():
    cfg = load_config("pabst-pid", overrides={"excitation.kind": "prbs", "excitation.amplitude": 5.0})
    assert exc.saturation_share(cfg) == pytest.approx(0.1)  # 5 V of +-50 V
    cfg = load_config("pabst-pid", overrides={"excitation.kind": "prbs", "excitation.target": "i_ref",
                                              "excitation.amplitude": 10.0})
    assert exc.saturation_share(cfg) == pytest.approx(0.1)  # 10 A of v_max / R = 100 A
    assert exc.saturation_share(load_config("pabst-pid")) is None
