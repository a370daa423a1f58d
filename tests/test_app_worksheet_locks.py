"""A worksheet step opens some controls and locks the rest, in the live session itself (not only on screen)."""

import maglev
from app.live.session import OPEN_KEY, LabSession
from app.settings import Settings


def test_locked_controls_are_refused_and_open_ones_act():
    ses = LabSession("abcdefgh", "pabst-pid", Settings(),
                     overrides={"sampling.f0": 3000.0, OPEN_KEY: ["sampling.f0", "reference.mean"]})
    assert ses.cfg.sampling.f0 == 3000.0 and ses.overrides == {"sampling.f0": 3000.0}
    assert ses.apply({"limits.v_max": 5.0}) == ["Limite de tensão v_max: travado nesta etapa do roteiro"]
    assert ses.cfg.limits.v_max == 50.0
    assert ses.apply({"sampling.f0": 4000.0}) == [] and ses.cfg.sampling.f0 == 4000.0
    ses.switch_preset("pabst-pd")
    assert ses.preset == "pabst-pid"


def test_a_session_without_a_worksheet_has_every_control_open():
    ses = LabSession("abcdefgi", "pabst-pid", Settings())
    assert ses.open_keys is None and ses.apply({"limits.v_max": 80.0}) == []
