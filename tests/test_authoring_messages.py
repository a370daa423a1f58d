"""``labs check`` messages a teacher understands: the instructor makes a worksheet
with ``labs new``, makes one slip, and reads one line that names the question and suggests the fix."""

from __future__ import annotations

import io

import pytest

from maglev.labs import labs_check, labs_new
from maglev.labs.core import load_worksheet
from maglev.labs.messages import did_you_mean
from maglev.labs.schema import LabError


@pytest.fixture()
def sheet(tmp_path):
    assert labs_new("roteiro", tmp_path, out=io.StringIO()) == 0
    return tmp_path / "roteiro.md"


def slip(path, old, new, count=1):
    text = path.read_text(encoding="utf-8")
    assert old in text, old
    path.write_text(text.replace(old, new, count), encoding="utf-8")


def check_lines(path) -> list[str]:
    out = io.StringIO()
    assert labs_check(path, out=out) == 1
    return [ln for ln in out.getvalue().splitlines() if ln.startswith(f"{path}:")]


def problems(path) -> list[str]:
    with pytest.raises(LabError) as exc:
        load_worksheet(path, compute=False)
    return exc.value.problems


def test_config_key_typo_is_one_line_with_did_you_mean(sheet):
    slip(sheet, '"reference.mean" = 0.02', '"sampling.fo" = 1000.0\n"reference.mean" = 0.02')
    lines = check_lines(sheet)
    assert len(lines) == 1, lines
    ln = lines[0]
    assert ln.startswith(f"{sheet}:15: ")
    assert "did you mean 'sampling.f0'?" in ln and "você quis dizer 'sampling.f0'?" in ln
    assert "unknown field" not in ln


def test_answer_source_typo_names_the_question_and_the_four_sources(sheet):
    slip(sheet, 'answer = { compute = "equilibrium_current"', 'answer = { desing = "equilibrium_current"')
    (p,) = problems(sheet)
    assert "steps.0" not in p and "question 'equilibrio/ie'" in p and "pergunta 'equilibrio/ie'" in p
    assert "did you mean 'design'?" in p
    for src in ("design", "paper_check", "simulate", "compute"):
        assert src in p


def test_unknown_computation_did_you_mean_before_computing(sheet):
    slip(sheet, 'compute = "equilibrium_current"', 'compute = "equilibrium_curent"')
    (p,) = problems(sheet)
    assert "did you mean 'equilibrium_current'?" in p and "question 'equilibrio/ie'" in p


def test_unknown_computation_far_from_all_lists_the_valid_ones(sheet):
    slip(sheet, 'compute = "equilibrium_current"', 'compute = "zzzz"')
    (p,) = problems(sheet)
    assert "valid:" in p and "equilibrium_current" in p and "weight" in p


def test_unknown_readout_refused_with_did_you_mean(sheet):
    # on a number question too: students would read "leia no laboratório: Pex"
    slip(sheet, 'tolerance = 0.02', 'tolerance = 0.02\nreadout = "Pex"')
    (p,) = problems(sheet)
    assert "readout 'Pex'" in p and "did you mean 'P_ex'?" in p and "question 'equilibrio/ie'" in p


def test_measure_readout_typo(sheet):
    slip(sheet, 'readout = "mean_i"', 'readout = "meani"')
    (p,) = problems(sheet)
    assert "did you mean 'mean_i'?" in p and "question 'equilibrio/i-medida'" in p


def test_question_field_typo(sheet):
    slip(sheet, "tolerance = 0.02", "tolerence = 0.02")
    (p,) = problems(sheet)
    assert "unknown field 'tolerence'" in p and "did you mean 'tolerance'?" in p and "steps.0" not in p


def test_kind_typo(sheet):
    slip(sheet, 'kind = "number"', 'kind = "nunber"')
    (p,) = problems(sheet)
    assert "did you mean 'number'?" in p and "Input should be" not in p


def test_broken_toml_one_line_number_plain_words(sheet):
    text = sheet.read_text(encoding="utf-8").splitlines()
    n = next(i for i, ln in enumerate(text) if ln.startswith("preset ="))
    slip(sheet, 'preset = "pabst-pid"', 'preset = "pabst-pid')
    (p,) = problems(sheet)
    assert p.startswith(f"{sheet}:{n + 1}: ")
    assert "line" not in p.split(": ", 1)[1] or "na sua linha" in p  # no second line number
    assert "column" not in p and "Illegal character" not in p
    assert "não foi fechado" in p and "is not closed" in p


def test_portuguese_first_english_alone_without_pt(sheet):
    slip(sheet, "tolerance = 0.02", "tolerence = 0.02")
    (p,) = problems(sheet)
    body = p.split(": ", 1)[1]
    assert body.startswith("pergunta 'equilibrio/ie'") and "[en: question 'equilibrio/ie'" in body
    from maglev.labs.messages import is_portuguese, say

    assert not is_portuguese({"title": {"en": "x"}, "steps": []})
    assert say("unknown", "desconhecido", False) == "unknown"


def test_did_you_mean_case_and_underscore_slips():
    assert did_you_mean("Pex", ["P_ex", "P_ei", "mean_i"])[0] == "; did you mean 'P_ex'?"
    assert did_you_mean("qqqq", ["a", "b"])[0] == "; valid: a, b"


def test_shipped_labs_still_pass():
    out = io.StringIO()
    assert labs_check("labs", out=out) == 0, out.getvalue()


# -- a broken live edit of a served worksheet: kept, logged once, shown on /instructor --------------
def test_broken_live_edit_logged_once_and_shown_on_instructor(tmp_path, caplog):
    import logging
    import os

    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    labs = tmp_path / "labs"
    assert labs_new("roteiro", labs, out=io.StringIO()) == 0
    token = "t0ken-for-the-teacher"
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'p.db'}", instructor_token=token, labs=labs),
                     live_lab=False)
    try:
        c = TestClient(app)
        auth = {"Authorization": f"Bearer {token}"}
        assert c.get("/worksheet/roteiro").status_code == 200
        page = c.get("/instructor", headers=auth)
        assert page.status_code == 200 and "lab-error" not in page.text
        sheet = labs / "roteiro.md"
        text = sheet.read_text(encoding="utf-8")
        n = next(i for i, ln in enumerate(text.splitlines()) if "tolerance = 0.02" in ln) + 1
        sheet.write_text(text.replace("tolerance = 0.02", "tolerence = 0.02", 1), encoding="utf-8")
        st = sheet.stat()
        os.utime(sheet, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
        with caplog.at_level(logging.WARNING, logger="maglev.labs"):
            assert c.get("/worksheet/roteiro").status_code == 200  # the last good version stays served
            c.get("/api/worksheets")
            page = c.get("/instructor", headers=auth).text
        warns = [r for r in caplog.records if r.levelno == logging.WARNING and "roteiro.md" in r.getMessage()]
        assert len(warns) == 1, [r.getMessage() for r in warns]  # once per change, not per request
        assert "tolerence" in warns[0].getMessage()
        assert "class='lab-error'" in page and "roteiro.md" in page
        assert f"linha / line <b>{n}</b>" in page and "tolerence" in page and "você quis dizer" in page
        assert "a última versão boa continua no ar" in page
        assert "roteiro.md" in c.get("/api/worksheets").json()["errors"]
    finally:
        app.state.progress.close()


def test_every_portuguese_answer_translation_still_matches_a_message_the_code_raises():
    """maglev.labs.messages._ANSWER_PT translates the English reasons maglev/labs raises by pattern: a
    reworded message would silently stay English on a Portuguese worksheet. Each pattern's longest fixed
    part (at least 10 characters) must still be in the source of maglev/ outside messages.py."""
    import pathlib
    import re

    from maglev.labs.messages import _ANSWER_PT

    root = pathlib.Path(__file__).resolve().parents[1] / "maglev"
    src = "\n".join(p.read_text() for p in root.rglob("*.py") if p.name != "messages.py")
    meta = r"\([^)]*\)|\\[()\[\]|.]|\[[^\]]*\]|\\S\+|\\w\+|\.\*"
    for pat, _pt in _ANSWER_PT:
        fixed = max((c.replace("\\", "") for c in re.split(meta, pat)), key=len)
        assert len(fixed) >= 10, pat
        assert fixed in src, f"no message of maglev/ says {fixed!r} any more (pattern {pat!r})"
