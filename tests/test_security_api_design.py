"""Answers are not obtained without the work: ``POST /api/design`` gave a student the design report and
the paper check for any overrides, so pabst-4's concealed ``z-1k`` (max |z| at 1 kHz) was one request away
(``sampling.f0 = 1000`` on pabst-inner, read the poles). These tests replay that request: while a worksheet
open to the students conceals a design value, a student gets 403 (Portuguese first, English), the teacher
gets the report; a closed or draft worksheet conceals nothing; and a student's free lab of the preset
hides its design panel as a concealing step does, the teacher's keeps it."""

from __future__ import annotations

import asyncio
import shutil
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings

# the fast tier (`make check`) leaves this module out: ~22 s of servers, processes or long runs
pytestmark = pytest.mark.slow

LABS = Path(__file__).resolve().parent.parent / "labs"
TOKEN = "professor-token-27"
ATTACK = {"preset": "pabst-inner", "overrides": {"sampling.f0": 1000}}


def _catalogue(tmp: Path, files: list[str], header_line: str | None = None) -> Path:
    """A labs folder with copies of shipped worksheets (``header_line`` added after each one's ``id``)."""
    tmp.mkdir(parents=True, exist_ok=True)
    for f in files:
        text = (LABS / f).read_text(encoding="utf-8")
        if header_line is not None:
            first, rest = text.split("\n", 2)[:2], text.split("\n", 2)[2]
            assert first[1].startswith("id = "), first
            text = "\n".join([*first, header_line, rest])
        (tmp / f).write_text(text, encoding="utf-8")
    return tmp


def _client(folder: Path) -> TestClient:
    return TestClient(create_app(Settings(labs=folder, instructor_token=TOKEN), live_lab=False))


@pytest.fixture(scope="module")
def open_folder(tmp_path_factory):
    return _catalogue(tmp_path_factory.mktemp("open"), ["pabst-4a-amostragem-plano-z.md", "pabst-5-malha-interna.md"])


def _max_z(report: dict) -> float:
    return max(abs(complex(p["re"], p["im"])) for p in report["poles"]["inner_discrete_z"])


def test_a_student_is_refused_the_design_report_while_concealing_worksheets_are_open(open_folder):
    with _client(open_folder) as c:
        r = c.post("/api/design", json=ATTACK)
        assert r.status_code == 403, r.text
        body = r.json()
        msg = body["detail"][0]["msg"]
        assert body["detail"][0]["loc"] == ["body", "preset"] and body["detail"][0]["type"] == "concealed"
        pt, en = msg.split(" / ")
        assert pt.startswith("o relatório de projeto fica com o professor enquanto o")  # o roteiro / os roteiros
        # pabst-5 conceals (its first step asks for G_vi's gain and pole); pabst-4 marks its values lab = 'read'
        assert "pabst-5-malha-interna" in pt and "token do professor" in pt
        assert "instructor's token" in en
        assert "poles" not in body and "gains" not in body
        # no override, another preset, a wrong token: refused the same
        assert c.post("/api/design", json={"preset": "pabst-pid", "overrides": {}}).status_code == 403
        assert c.post("/api/design", json=ATTACK, headers={"Authorization": "Bearer wrong"}).status_code == 403


def test_the_teacher_gets_the_poles_the_student_was_refused(open_folder):
    with _client(open_folder) as c:
        r = c.post("/api/design", json=ATTACK, headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 200, r.text
        rep = r.json()
        assert rep["poles"] and rep["gains"]
        # pabst-4a's z-1k (the largest |z| at 1 kHz, ~1,2026), read off the poles as the student would have
        from maglev.labs import load_worksheet

        ws = load_worksheet(open_folder / "pabst-4a-amostragem-plano-z.md")
        z1k = next(cq for (s, q), cq in ws.questions.items() if q == "z-1k")
        assert abs(_max_z(rep) - z1k.expected) <= 1e-6 * z1k.expected, (_max_z(rep), z1k.expected)
        assert z1k.expected > 1.1 and rep["figures"]["inner_max_abs_z"] == pytest.approx(z1k.expected)


@pytest.mark.parametrize("line", ["draft = true", "closes = 2020-01-10T23:59:00-03:00",
                                  "opens = 2099-01-10T08:00:00-03:00"])
def test_a_closed_draft_or_unopened_worksheet_conceals_nothing(tmp_path, line):
    folder = _catalogue(tmp_path / "c", ["pabst-5-malha-interna.md"], header_line=line)
    with _client(folder) as c:
        r = c.post("/api/design", json=ATTACK)
        assert r.status_code == 200, r.text
        assert r.json()["poles"]


def test_worksheets_that_conceal_nothing_leave_the_api_open(tmp_path):
    folder = _catalogue(tmp_path / "n", ["pabst-6b-faixa-e-perfis.md"])  # conceals nothing
    with _client(folder) as c:
        assert c.post("/api/design", json=ATTACK).status_code == 200
    with TestClient(create_app(Settings(labs=tmp_path / "none"), live_lab=False)) as c:  # no labs folder
        assert c.post("/api/design", json=ATTACK).status_code == 200


def _design_text(srv, headers: dict, preset: str = "pabst-inner") -> tuple[str, str, bool]:
    """A free lab's session as a probe sees it: its markdown once the design is shown or concealed."""
    from tests.live_probe import ProbeClient
    from tests.conftest import issued_lab

    sid, h = issued_lab(srv.base, preset)
    h = {**h, **headers}

    async def main():
        p = ProbeClient(srv.ws(f"/lab/{preset}/{sid}"), headers=h)
        task = asyncio.create_task(p.run(90.0))
        end = time.monotonic() + 90
        while time.monotonic() < end:
            ses = srv.labs.sessions.get(sid)
            if ses is not None and ses.design is not None:
                await asyncio.sleep(2.0)  # the view draws the panel at its next tick
                break
            await asyncio.sleep(0.1)
        p.stop()
        await asyncio.wait_for(task, 30)
        return " ".join(p.markdown.values())

    text = asyncio.run(main())
    return sid, text, srv.labs.sessions[sid].conceal_design


def test_a_students_free_lab_hides_the_design_panel_the_teachers_keeps_it(open_folder):
    from tests.conftest import LiveServer, warm_core

    warm_core()
    with LiveServer(labs=open_folder, instructor_token=TOKEN) as srv:
        sid, text, concealed = _design_text(srv, {})
        assert concealed and "os valores do projeto ficam ocultos no laboratório livre" in text, text[:2000]
        ses = srv.labs.sessions[sid]
        ses.show_design()  # a step's answers reveal a step's lab, never a free lab (it reaches every setting)
        assert ses.conceal_design
        # a preset no open worksheet conceals: its panel is shown; switched to pabst-inner in the lab: hidden
        _, _, other = _design_text(srv, {}, "pabst-pid")
        assert not other
        # the teacher's free lab of the same preset shows it
        sid, text, concealed = _design_text(srv, {"Authorization": f"Bearer {TOKEN}"})
        assert not concealed and "ocultos no laboratório livre" not in text


def test_a_free_lab_switched_to_a_concealing_preset_hides_it():
    from app.live.session import CONCEAL_KEY, LabSession
    from app.settings import Settings as S
    import maglev

    ses = LabSession("s", "pabst-pid", S(), overrides={CONCEAL_KEY: ["pabst-inner"]})
    assert not ses.conceal_design
    ses.switch_preset("pabst-inner")
    assert ses.conceal_design
    ses.switch_preset("pabst-pid")
    assert not ses.conceal_design
