"""The sensor tone (``disturbance.tone_x``, ``tone_i``, ``tone_frequency``, ``tone_start``): a sinusoid picked up
by the measured x and i before their analog filters (the anti-aliasing filter H_f of eq. 75 on the current,
the x filter of section 3.2.2 on the position), so that aliasing can be seen in a run, not only computed.

At f0 = 2 kHz a tone of 1900 Hz is sampled as f0 - 1900 = 100 Hz. Without H_f the controller reads the
100 Hz alias and drives the coil with it; with H_f the sampled tone is smaller by |H_f(j 2 pi 1900)|."""

from __future__ import annotations

import math

import numpy as np
import pytest

import maglev
from maglev.analysis import dominant_frequency
from maglev.config import ConfigError

F0, TONE_F, ALIAS = 2000.0, 1900.0, 100.0
#: gains that hold the current loop with AND without H_f at 2 kHz (max |z| = 0.716 without, 0.954 with; the
#: designed PID needs H_f in the plant: without it a pole sits at z = -4.8)
STABLE_BOTH = {"inner.kp": 100.0, "inner.td": 2e-4}
#: a law that does nothing (v = 0, so i stays 0 whatever x does) and records what the controller samples:
#: u holds the sampled current of the last sampling instant
RECORDER = "v = 0 * x\nu = i\ni_ref = x\n"


def _alias_amplitude(t, y, f, t0):
    """Least-squares amplitude of the line at f [Hz] in y(t) from t0 on (mean removed)."""
    sel = t >= t0
    t, y = t[sel], y[sel] - np.mean(y[sel])
    A = np.column_stack([np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(np.hypot(*c))


def _samples(run):
    """The controller's samples: u of the recorder law at the sampling instants (every T0 = 5 output rows)."""
    t, u = run.signals["t"], run.signals["u"]
    step = int(round(1.0 / (F0 * (t[1] - t[0]))))
    return t[::step], u[::step]  # the row at k T0 shows the sample taken at that instant


def test_a_tone_of_zero_changes_nothing_bit_for_bit():
    for preset in ("pabst-inner", "pabst-pid"):
        base = maglev.simulate(preset, duration=0.2)
        zero = maglev.simulate(preset, duration=0.2, overrides={"disturbance.tone_frequency": 1234.0,
                                                                "disturbance.tone_start": 0.05})
        for name in base.signals:
            assert np.array_equal(base.signals[name], zero.signals[name]), (preset, name)


def test_without_hf_the_controller_samples_the_tone_at_its_alias():
    run = maglev.simulate("pabst-inner", law=RECORDER, duration=0.2,
                          overrides={"inner.anti_aliasing": False, "disturbance.tone_i": 0.05})
    t, s = _samples(run)
    assert np.max(np.abs(run.signals["i"])) == 0.0  # v = 0: the sphere's motion induces nothing without current
    assert dominant_frequency(t, s, 0.02) == pytest.approx(ALIAS, abs=2.0)
    # each sample is the tone itself at k T0: 0.05 sin(2 pi 1900 k T0) = -0.05 sin(2 pi 100 k T0)
    k_t = t[t >= 0.02]
    assert np.allclose(s[t >= 0.02], 0.05 * np.sin(2 * math.pi * TONE_F * k_t), atol=1e-12)
    assert _alias_amplitude(t, s, ALIAS, 0.02) == pytest.approx(0.05, rel=1e-3)


def test_without_hf_the_coil_voltage_and_current_carry_the_alias():
    ov = {**STABLE_BOTH, "inner.anti_aliasing": False}
    quiet = maglev.simulate("pabst-inner", duration=0.3, overrides=ov)
    toned = maglev.simulate("pabst-inner", duration=0.3, overrides={**ov, "disturbance.tone_i": 0.05})
    for name in ("v", "i"):
        sig = toned.signals[name]
        assert dominant_frequency(toned.signals["t"], sig, 0.05, f_min=20.0) == pytest.approx(ALIAS, abs=2.0), name
        assert dominant_frequency(quiet.signals["t"], quiet.signals[name], 0.05, f_min=20.0) != pytest.approx(ALIAS, abs=10.0)
    # the loop follows a current it does not have: the real current oscillates at 100 Hz
    a = {k: _alias_amplitude(r.signals["t"], r.signals["i"], ALIAS, 0.05) for k, r in (("quiet", quiet), ("toned", toned))}
    assert a["toned"] > 10 * a["quiet"] and a["toned"] > 0.01


def test_the_anti_aliasing_filter_attenuates_the_sampled_tone_by_its_gain():
    from maglev.labs.compute.computations import COMPUTATIONS

    runs = {aa: maglev.simulate("pabst-inner", law=RECORDER, duration=0.2,
                                overrides={"inner.anti_aliasing": aa, "disturbance.tone_i": 0.05})
            for aa in (False, True)}
    amp = {aa: _alias_amplitude(*_samples(r), ALIAS, 0.03) for aa, r in runs.items()}
    gain = 10 ** (COMPUTATIONS["anti_aliasing_gain_db"](runs[True].config, f=TONE_F) / 20)  # 1/sqrt(1 + (w tau_f)^2)
    assert gain == pytest.approx(0.0526, abs=5e-4)
    # 0.15 % off: the filter is exact for an input held over each 10 us step, the tone moves within it
    assert amp[True] / amp[False] == pytest.approx(gain, rel=5e-3)


def test_with_hf_the_loop_no_longer_follows_the_alias():
    ov = {**STABLE_BOTH, "disturbance.tone_i": 0.05}
    off = maglev.simulate("pabst-inner", duration=0.3, overrides={**ov, "inner.anti_aliasing": False})
    on = maglev.simulate("pabst-inner", duration=0.3, overrides={**ov, "inner.anti_aliasing": True})
    a_off = _alias_amplitude(off.signals["t"], off.signals["i"], ALIAS, 0.05)
    a_on = _alias_amplitude(on.signals["t"], on.signals["i"], ALIAS, 0.05)
    # measured 7.4 mA against 57 mA (0.13): the sampled tone falls by |H_f| = 0.053, the loop with H_f (max |z|
    # 0.954, a resonant pair) passes its 100 Hz alias about 2.5 times more than the loop without (0.716)
    assert a_on < 0.2 * a_off


def test_the_tone_on_the_position_passes_the_x_filter():
    """pabst-pid: the tone on x is sampled through the x filter; without the filter the outer loop sees more of it."""
    runs = {xf: maglev.simulate("pabst-pid", duration=0.6, overrides={"outer.x_filter": xf, "disturbance.tone_x": 2e-5,
                                                                      "disturbance.tone_frequency": 1900.0})
            for xf in (False, True)}
    amp = {xf: _alias_amplitude(r.signals["t"], r.signals["u"], ALIAS, 0.3) for xf, r in runs.items()}
    assert amp[True] < 0.5 * amp[False]
    assert not any(r.metrics["diverged"] for r in runs.values())


def test_the_tone_starts_when_it_is_told():
    run = maglev.simulate("pabst-inner", law=RECORDER, duration=0.05,
                          overrides={"inner.anti_aliasing": False, "disturbance.tone_i": 0.05,
                                     "disturbance.tone_start": 0.02})
    t, s = _samples(run)
    assert np.all(s[t < 0.02] == 0.0) and np.max(np.abs(s[t > 0.021])) > 0.04


def test_the_tone_is_refused_where_it_has_no_meaning():
    with pytest.raises(ConfigError, match="disturbance.tone_x, tone_i: the sensor tone enters before the cascade"):
        maglev.load_config("specht-state-feedback", overrides={"disturbance.tone_i": 0.01})
    with pytest.raises(ConfigError, match="disturbance.tone_x, tone_i: the sensor tone"):
        maglev.load_config("elias-ts-fuzzy", overrides={"disturbance.tone_x": 1e-4})
    with pytest.raises(ConfigError, match="fewer than 10 integration steps per period"):
        maglev.load_config("pabst-inner", overrides={"disturbance.tone_i": 0.01, "disturbance.tone_frequency": 20000.0})
    with pytest.raises(ConfigError, match="disturbance.tone_i.*allowed: >= 0"):
        maglev.load_config("pabst-inner", overrides={"disturbance.tone_i": -1.0})
    maglev.load_config("specht-state-feedback", overrides={"disturbance.tone_frequency": 500.0})  # no tone: accepted


def test_the_lab_shows_the_tone_controls_where_they_act():
    from maglev.controls import controls_for

    keys = {c.key: c for c in controls_for(maglev.load_config("pabst-inner"))}
    assert {"disturbance.tone_i", "disturbance.tone_frequency"} <= set(keys) and "disturbance.tone_x" not in keys
    assert keys["disturbance.tone_i"].tab == "disturbance" and keys["disturbance.tone_i"].unit == "mA"
    assert "disturbance.tone_x" in {c.key for c in controls_for(maglev.load_config("pabst-pid"))}
    assert not any(c.key.startswith("disturbance.tone") for c in controls_for(maglev.load_config("specht-state-feedback")))
