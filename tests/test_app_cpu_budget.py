"""The per-session CPU budget: a costly setting slows its own session, never the others."""

from __future__ import annotations

import maglev
import pytest

from app.live.session import LabSession
from app.settings import Settings


def _run(ses: LabSession, wall_seconds: float, fps: float = 30.0) -> None:
    now = 1000.0
    ses.tick(now)  # the first tick only starts the clock
    for _ in range(int(wall_seconds * fps)):
        now += 1.0 / fps
        ses.tick(now)


def test_costly_session_is_slowed_to_its_budget():
    # 1 us steps cost ~10x the preset's: with a budget of 0.2 % of a core it cannot keep up
    ses = LabSession("costly01", "pabst-pid", Settings(session_cpu_budget=0.002),
                     overrides={"integration.dt": 1e-6})
    _run(ses, 1.0)
    st = ses.state()
    assert st["cpu_limited"] is True
    assert 0.0 < st["time"] < 0.5  # far behind the one wall second that passed
    assert 0.0 < st["speed"] < 0.5
    assert ses.status != "diverged"  # slowed, not broken
    assert "CPU" in _readout(ses)


def test_normal_session_keeps_real_time():
    ses = LabSession("normal01", "pabst-pid", Settings())
    _run(ses, 1.0)
    st = ses.state()
    assert st["cpu_limited"] is False
    assert abs(st["time"] - 1.0) < 0.05
    assert "CPU" not in _readout(ses)


def test_budget_is_measured_again_after_a_change():
    ses = LabSession("change01", "pabst-pid", Settings(session_cpu_budget=0.002),
                     overrides={"integration.dt": 1e-6})
    _run(ses, 0.5)
    assert ses.cpu_limited
    assert ses.apply({"integration.dt": 1e-5}) == []
    ses.settings = Settings(session_cpu_budget=0.1)
    t0 = ses.sim.time
    _run(ses, 1.0)
    assert ses.sim.time - t0 > 0.9  # back to real time with the cheap step


def _readout(ses: LabSession) -> str:
    from app.live.panels.readout import readout_text

    return readout_text(ses, "en")  # only the text of the readout: no viser client needed


def test_the_measurements_panels_share_a_cpu_budget():
    """With many viewed sessions a Medições panel refreshes less often, so together they keep to
    ``measure_cpu_budget`` of a core; with few, at its own period."""
    from types import SimpleNamespace

    from app.live.manager import LabManager

    m = LabManager(Settings(measure_cpu_budget=0.1, design_process=False))
    m.note_measure_cost(0.02)
    m.sessions = {f"s{k}": SimpleNamespace(viewers=[object()]) for k in range(30)}
    assert m.measure_period(2.0) == pytest.approx(30 * 0.02 / 0.1)  # 6 s: 30 x 20 ms every 6 s = 0.1 core
    m.sessions = {"s0": SimpleNamespace(viewers=[object()])}
    assert m.measure_period(2.0) == 2.0
