"""Digital implementation effects as knobs (``[digital]``): ADC and DAC resolution, a computation delay,
sampling jitter. Off by default, where every run is bitwise what it was before them
(benchmarks/signals_snapshot.py checks that across a change)."""

from __future__ import annotations

import numpy as np
import pytest

import maglev
from maglev.config import ConfigError

def test_the_adc_rounds_the_sampled_position_to_its_codes():
    law = "state n = 0\nv = 0 * x\ni_ref = x\nu = i\n"  # no control: the sphere falls through the range
    run = maglev.simulate("pabst-pid", law=law, duration=0.2, overrides={"digital.adc_bits": 8, "initial.x": 0.01})
    q_x, q_i = 0.08 / 2 ** 8, 10.0 / 2 ** 8
    seen_x, seen_i = run.signals["i_ref"], run.signals["u"]
    assert np.all(np.abs(seen_x / q_x - np.round(seen_x / q_x)) < 1e-9)  # x on its 312.5 um grid
    assert np.all(np.abs(seen_i / q_i - np.round(seen_i / q_i)) < 1e-9)
    assert np.all((seen_x >= 0) & (seen_x <= 0.08))
    ideal = maglev.simulate("pabst-pid", law=law, duration=0.2, overrides={"initial.x": 0.01})
    assert np.max(np.abs(ideal.signals["i_ref"] - run.signals["i_ref"])) <= q_x / 2 + 1e-12
    assert not np.all(np.abs(ideal.signals["i_ref"] / q_x - np.round(ideal.signals["i_ref"] / q_x)) < 1e-9)


def test_the_dac_holds_the_voltage_on_its_steps():
    run = maglev.simulate("pabst-pid", duration=0.3, overrides={"digital.dac_bits": 6})
    q = 2 * 50.0 / 2 ** 6
    v = run.signals["v"]
    assert np.all(np.abs(v / q - np.round(v / q)) < 1e-9) and np.all(np.abs(v) <= 50.0)
    assert len(np.unique(np.round(v / q))) > 3


def test_one_sample_of_delay_makes_the_inner_loop_unstable_at_2khz():
    """The design report sees it (a pole of the sampled current loop outside the unit circle, at
    about 270 Hz) and the run shows it: the current loop rings in saturation."""
    cfg = maglev.load_config("pabst-pid", overrides={"digital.delay": True})
    rep = maglev.design_report(cfg)
    zp = np.asarray(rep.poles["inner_discrete_z"])
    worst = zp[np.argmax(np.abs(zp))]
    assert abs(worst) > 1.1 and 240 < abs(np.angle(worst)) / (2 * np.pi) * 2000 < 300
    assert any("unstable at f0 = 2000 Hz" in p for p in rep.problems)
    assert maglev.design_report(maglev.load_config("pabst-pid")).figures["inner_max_abs_z"] < 1
    delayed = maglev.simulate(cfg, duration=0.5)
    assert delayed.metrics["saturated_fraction"] > 0.3
    assert maglev.simulate("pabst-pid", duration=0.5).metrics["saturated_fraction"] == 0.0


def test_the_delay_applies_each_voltage_one_period_later():
    law = "v = 10 if t > 0.0101 else 0\n"  # computed first at the sample at 10.5 ms
    runs = {d: maglev.simulate("pabst-pid", law=law, duration=0.02, overrides={"digital.delay": d})
            for d in (False, True)}
    t = runs[False].signals["t"]
    first = {d: t[np.argmax(r.signals["v"] > 0)] for d, r in runs.items()}
    assert first[False] == pytest.approx(0.0105, abs=1e-9)
    assert first[True] == pytest.approx(0.0110, abs=1e-9)  # T0 = 0.5 ms later


def test_jitter_is_seeded_and_keeps_the_sample_count():
    a = maglev.simulate("pabst-pid", duration=0.5, overrides={"digital.jitter": 0.05, "disturbance.seed": 3})
    b = maglev.simulate("pabst-pid", duration=0.5, overrides={"digital.jitter": 0.05, "disturbance.seed": 3})
    c = maglev.simulate("pabst-pid", duration=0.5, overrides={"digital.jitter": 0.05, "disturbance.seed": 4})
    ideal = maglev.simulate("pabst-pid", duration=0.5)
    assert np.array_equal(a.signals["v"], b.signals["v"]) and not np.array_equal(a.signals["v"], c.signals["v"])
    assert not np.array_equal(a.signals["v"], ideal.signals["v"])
    assert abs(a.metrics["samples"] - ideal.metrics["samples"]) <= 1  # the instants move, their number does not


def test_the_effects_are_refused_where_there_is_no_cascade():
    with pytest.raises(ConfigError, match="digital: the ADC, DAC, delay and jitter effects act on the cascade"):
        maglev.load_config("specht-state-feedback", overrides={"digital.delay": True})
    with pytest.raises(ConfigError, match="digital.adc_bits"):
        maglev.load_config("pabst-pid", overrides={"digital.adc_bits": 40})
