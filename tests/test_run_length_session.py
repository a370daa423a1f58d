"""A worksheet step's "Duração da corrida" (its ``duration``) ends the live run there.

The step's questions look at t = 0 .. duration: the live clock pauses at that time, the readout says
so, and Rodar (or Passo) starts the run again from t = 0. A lab without a step's duration runs on
(a preset's own ``duration`` is the length of its batch runs, not of the live lab).
"""

import maglev
import pytest

from app.live.session import LabSession
from app.settings import Settings

#: pabst-4-controle-discreto's step with "duration" = 0.6 (its questions' window is 0.1-0.6 s)
STEP = {"outer.kind": "pd", "reference.kind": "step", "reference.step_time": 0.1, "duration": 0.6}


def _run(ses: LabSession, wall_seconds: float, fps: float = 30.0, start: float = 1000.0) -> float:
    now = start
    ses.tick(now)  # the first tick only starts the clock
    for _ in range(int(wall_seconds * fps)):
        now += 1.0 / fps
        ses.tick(now)
    return now


def _readout(ses: LabSession, lang: str = "pt") -> str:
    from app.live.view import LabView

    view = LabView.__new__(LabView)  # only the text of the readout: no viser client needed
    view.session, view.lang = ses, lang
    view.slow = None
    return view._readout_text()


def test_the_live_clock_stops_at_the_steps_run_length():
    ses = LabSession("runlen01", "pabst-pid", Settings(), overrides=dict(STEP))
    assert ses.run_length == pytest.approx(0.6)
    now = _run(ses, 2.0)  # two wall seconds at real time: the clock went on to 2 s before
    st = ses.state()
    assert st["time"] == pytest.approx(0.6, abs=2 * ses.cfg.integration.dt)
    assert st["running"] is False and st["ended"] is True
    text = _readout(ses)
    assert "fim da corrida (0,6 s" in text and "Rodar recomeça de t = 0" in text, text
    assert "end of the run (0.6 s" in _readout(ses, "en")
    _run(ses, 1.0, start=now + 1)  # paused: the clock stays at the end
    assert ses.sim.time == pytest.approx(st["time"])
    # Rodar: the run again from t = 0, to its end again
    ses.set_running(True)
    assert ses.sim.time == 0.0 and ses.running and not ses.ended
    _run(ses, 0.3, start=now + 10)
    assert 0.05 < ses.sim.time < 0.5 and ses.running  # running again (at most real time)
    _run(ses, 1.0, start=now + 20)
    assert ses.sim.time == pytest.approx(0.6, abs=2 * ses.cfg.integration.dt) and ses.ended
    # Passo at the end: one sampling period of a new run
    ses.step_once()
    assert ses.sim.time == pytest.approx(1.0 / ses.cfg.sampling.f0, rel=0.05) and not ses.ended
    # Reiniciar clears the end as well
    ses.reset()
    assert not ses.ended and ses.sim.time == 0.0


def test_a_lab_without_a_steps_duration_runs_on():
    ses = LabSession("runlen02", "pabst-pid", Settings())
    assert ses.run_length is None  # the preset's duration (1 s) is its batch runs'
    _run(ses, 1.5)
    assert ses.sim.time > 1.2 and ses.running and not ses.ended
    assert "fim da corrida" not in _readout(ses)
