"""Measurements over settled windows, and readouts that say when they do not apply.

A settling time or an overshoot is a number only where the response has settled in its window (the
window's last tenth and the tenth before it agree within 0,5 % of the step); otherwise the measurement
refuses, ``labs check`` refuses a worksheet answer built on it, and the lab's Medições panel reads "não
acomodou na janela". The first contact of a window that opens in contact reads "já em contato no início
da janela" instead of the window's own start.
"""

from __future__ import annotations

import numpy as np
import pytest

import maglev
from maglev.measurements import MeasureError, measure


def _elias(**ov):
    return maglev.simulate("elias-ts-fuzzy", duration=3.0,
                           overrides={"disturbance.vibration_amplitude": 0.0, **ov}).signals


def test_a_settling_time_over_a_window_that_has_not_settled_is_refused():
    s = _elias()
    with pytest.raises(MeasureError) as exc:
        measure(s, "settling_time(x)", (0.0, 1.0))  # Theorem 2.2 still moving at 1 s (the 0,80 s it gave)
    assert exc.value.code == "unsettled" and "longer window" in str(exc.value)
    with pytest.raises(MeasureError):
        measure(s, "overshoot(x)", (0.0, 1.0))
    assert measure(s, "settling_time(x)", (0.0, 3.0)) == pytest.approx(0.946, abs=0.005)


def test_a_step_that_settled_is_measured_as_before():
    t = np.linspace(0.0, 1.0, 10001)
    y = 1.0 - np.exp(-t / 0.05)  # settled to 1e-8 by the last tenth
    assert measure({"t": t, "y": y}, "settling_time(y)") == pytest.approx(0.05 * np.log(50), rel=0.01)
    slow = 1.0 - np.exp(-t / 0.5)  # tau = 0,5 s in a 1 s window: not settled
    with pytest.raises(MeasureError):
        measure({"t": t, "y": slow}, "settling_time(y)")


def test_labs_check_refuses_a_settling_answer_on_a_window_too_short(tmp_path):
    from pathlib import Path

    from maglev.labs.authoring import check_worksheets

    src = Path(__file__).resolve().parent.parent / "labs" / "elias-2016-fuzzy.md"
    text = open(src, encoding="utf-8").read().replace(
        'answer = { simulate = "settling_time(x)", window = [0.0, 3.0], set = { "fuzzy.theorem" = "2.2" } }',
        'answer = { simulate = "settling_time(x)", window = [0.0, 1.0], set = { "fuzzy.theorem" = "2.2" } }')
    assert "window = [0.0, 1.0]" in text
    (tmp_path / "elias-2016-fuzzy.md").write_text(text, encoding="utf-8")
    problems = [p for ps in check_worksheets(tmp_path, reproduce=False).values() for p in ps]
    assert any("ts-22" in p and "has not settled" in p for p in problems), problems


def test_the_first_contact_of_a_window_that_opens_in_contact_is_not_its_start():
    s = maglev.simulate("pabst-open-loop", duration=1.0).signals  # falls onto the coil at ~0,17 s and stays
    assert measure(s, "contact_time", (0.0, 1.0)) == pytest.approx(0.17, abs=0.01)
    with pytest.raises(MeasureError) as exc:
        measure(s, "contact_time", (0.5, 1.0))
    assert exc.value.code == "contact_before"


def test_the_panel_says_not_settled_and_no_contact_in_words():
    from app.live.i18n import t as tr
    from app.live.session import LabSession
    from app.settings import Settings

    ses = LabSession("settled1", "elias-ts-fuzzy", Settings(),
                     overrides={"disturbance.vibration_amplitude": 0.0})
    now = 1000.0
    ses.tick(now)
    for _ in range(45):  # 1,5 s of wall time at 30 frames/s: Theorem 2.2 still moving
        now += 1 / 30
        ses.tick(now)
    ses.set_measure_window(0.0, 0.6)
    m = ses.measurements()
    assert m["settling_x"] is None and m["why"]["settling_x"] == "unsettled"
    assert m["contact_time"] is None and m["why"]["contact_time"] == "no_contact"
    assert tr("why_unsettled", "pt") == "não acomodou na janela"


def test_the_open_loop_says_it_has_no_reference_and_a_resting_sphere_has_no_frequency():
    """pabst-1 in open loop: the status line said "seguindo a referência" and "x_ref = 20 mm" though nothing
    tracks anything; "Frequência dominante de c acima de 20 Hz: 20,05 Hz" was read off a sphere at rest on
    the coil."""
    from maglev.engine.base import Simulation

    sim = Simulation(maglev.load_config("pabst-open-loop", overrides={"initial.x": 0.0199}))
    first = sim.advance(0.05)
    assert sim.model.describe_status(sim.S, first.signals) == "open_loop"
    rest = sim.advance(0.5)  # on the coil from ~0,17 s
    assert sim.model.describe_status(sim.S, rest.signals) == "on_coil"
    with pytest.raises(MeasureError) as exc:
        measure(rest.signals, "dominant_frequency(c)", None, f_min=20.0)
    assert exc.value.code == "in_contact"
    from app.live.i18n import t as tr

    assert tr("open_loop", "pt").startswith("em malha aberta") and tr("no_reference", "pt") == "sem referência em malha aberta"
