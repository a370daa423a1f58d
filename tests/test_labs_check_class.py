"""``labs check`` refuses a worksheet a student could not do through the lab's screen, or that shows an
answer before its question, naming file and line; the shipped worksheets pass (tests/test_labs.py)."""

from __future__ import annotations

import io
import re
import shutil

from maglev.labs import labs_check
from tests.test_labs import LABS


def _check(tmp_path, name: str, edit) -> str:
    f = tmp_path / name
    shutil.copy(LABS / name, f)
    text = f.read_text(encoding="utf-8")
    new = edit(text)
    assert new != text, "the edit did not apply"
    f.write_text(new, encoding="utf-8")
    out = io.StringIO()
    assert labs_check(f, out=out) == 1, out.getvalue()
    return out.getvalue()


def _line_of(tmp_path, name: str, needle: str) -> int:
    lines = (tmp_path / name).read_text(encoding="utf-8").splitlines()
    return next(i + 1 for i, ln in enumerate(lines) if needle in ln)


def test_a_key_without_a_control_is_refused_with_its_line(tmp_path):
    name = "pabst-1-malha-aberta.md"
    out = _check(tmp_path, name, lambda t: t.replace('open = ["initial.x"', 'open = ["integration.dt", "initial.x"', 1))
    line = _line_of(tmp_path, name, '"integration.dt"')
    assert re.search(rf"{name}:{line}: open: 'integration.dt' não tem controle no laboratório .*\[en: open:"
                     rf" 'integration.dt' has no control in the lab", out), out


def test_a_readout_the_lab_does_not_show_is_refused(tmp_path):
    name = "pabst-6-malha-externa.md"
    out = _check(tmp_path, name, lambda t: t.replace('readout = "P_ex"', 'readout = "Pex"', 1))
    line = _line_of(tmp_path, name, 'readout = "Pex"')
    assert f"{name}:{line}:" in out and "readout 'Pex' is not a line of the lab's Measurements panel" in out, out


def test_a_raw_key_in_an_instruction_is_refused(tmp_path):
    name = "pabst-6-malha-externa.md"
    out = _check(tmp_path, name, lambda t: t.replace("(Controlador de posição = PID)", "(outer.kind = pid)", 1))
    assert "names the raw key 'outer.kind'" in out and "Controlador de posição" in out, out


def test_an_answer_shown_before_its_question_is_refused(tmp_path):
    name = "pabst-5-malha-interna.md"
    out = _check(tmp_path, name, lambda t: t.replace(
        "Calcule $G_{vi}$ com os valores da Tabela 1;", "A tese dá $16{,}211/(s + 8{,}1055)$;", 1))
    line = _line_of(tmp_path, name, "::: planta pt")
    assert f"{name}:{line}: a etapa 1 'planta' mostra 16.211 antes de a pergunta 'planta/gvi'" in out, out
    assert "[en: step 'planta' shows 16.211 before question 'planta/gvi' asks for it" in out, out
