"""docs/authoring.md cannot rot: every ``maglev-lab`` command of its code blocks runs as
a teacher would type it, in order, in an empty folder; its generated reference lists are the code's."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

# the fast tier (`make check`) leaves this module out: ~37 s of servers, processes or long runs
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "authoring.md"
SKIP = ("serve",)  # a server does not end


def code_block_commands(text: str) -> list[str]:
    """Lines starting with ``maglev-lab`` in the guide's code blocks (indented by 4 spaces, or fenced)."""
    out, fenced = [], False
    for line in text.splitlines():
        if line.strip().startswith("```"):
            fenced = not fenced
            continue
        if fenced or line.startswith("    "):
            cmd = line.strip()
            if cmd.startswith("maglev-lab "):
                out.append(cmd)
    return out


def test_the_guide_shows_the_commands_a_teacher_needs():
    cmds = code_block_commands(DOC.read_text(encoding="utf-8"))
    assert "maglev-lab labs new meu-roteiro minha-turma" in cmds
    assert any(c.startswith("maglev-lab labs check") for c in cmds)


def test_every_command_of_the_guide_runs(tmp_path):
    cmds = [c for c in code_block_commands(DOC.read_text(encoding="utf-8"))
            if shlex.split(c)[1] not in SKIP]
    assert len(cmds) >= 4, cmds
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for cmd in cmds:
        argv = [sys.executable, "-m", "maglev.cli", *shlex.split(cmd)[1:]]
        r = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, f"{cmd}\n{r.stdout}\n{r.stderr}"
    assert (tmp_path / "minha-turma" / "meu-roteiro.md").is_file()
    assert (tmp_path / "my-class" / "my-worksheet.md").is_file()


def test_labs_new_takes_the_folder_as_an_argument_or_an_option(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def run(*args):
        return subprocess.run([sys.executable, "-m", "maglev.cli", "labs", "new", *args], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=120)

    assert run("a", "turma").returncode == 0 and (tmp_path / "turma" / "a.md").is_file()
    assert run("b", "--directory", "turma").returncode == 0 and (tmp_path / "turma" / "b.md").is_file()
    assert run("c").returncode == 0 and (tmp_path / "labs" / "c.md").is_file()
    r = run("d", "x", "--directory", "y")
    assert r.returncode == 2 and "two folders" in r.stderr


def test_the_generated_reference_is_the_codes():
    from maglev.labs.reference import BEGIN, END, reference_markdown

    text = DOC.read_text(encoding="utf-8")
    m = re.search(re.escape(BEGIN) + ".*?" + re.escape(END) + "\n", text, re.S)
    assert m, "docs/authoring.md has no generated reference section"
    assert m.group(0) == reference_markdown(), ("docs/authoring.md's reference lists differ from the code: "
                                                "paste the output of `maglev-lab labs reference`")


def test_every_header_field_is_documented():
    from maglev.labs.schema import Header, Question, Step

    text = DOC.read_text(encoding="utf-8")
    pt, en = text.split("## English", 1)
    for model in (Header, Step):
        for name in model.model_fields:
            for half in (pt, en):
                assert any(f in half for f in (f"`{name}", f"[[{name}", f".{name}]]")), f"{model.__name__}.{name} undocumented"
    for name in ("points", "explain", "hints", "tolerance", "readout", "lab"):
        assert name in Question.model_fields and f"`{name}" in pt, name
    assert "`explain.pt`" in pt


def test_section_in_both_languages_is_accepted(tmp_path):
    import io

    from maglev.labs import labs_new
    from maglev.labs.core import load_worksheet

    assert labs_new("r", tmp_path, out=io.StringIO()) == 0
    f = tmp_path / "r.md"
    f.write_text(f.read_text(encoding="utf-8").replace('section = "2.2, eq. 60"',
                                                       'section.pt = "seção 2.2"\nsection.en = "section 2.2"'),
                 encoding="utf-8")
    ws = load_worksheet(f, compute=False)
    assert ws.to_json("pt")["section"] == "seção 2.2" and ws.to_json("en")["section"] == "section 2.2"


def test_every_listed_design_path_and_paper_quantity_answers():
    """The guide's design paths and paper-check names are ones an answer can use: each resolves to a value."""
    import re

    from maglev.config import load_config
    from maglev.labs.compute import design_value, paper_value
    from maglev.labs.reference import design_paths_markdown, paper_check_markdown

    for line in design_paths_markdown().splitlines()[2:]:
        preset = re.match(r"\| `([^`]+)` \|", line).group(1)
        if preset == "elias-ts-fuzzy":
            continue  # its LMI design takes seconds; the same code lists it
        cfg = load_config(preset)
        for path in re.findall(r"`([^`]+)`", line.split("|")[2]):
            path = re.sub(r"<i> \(i = 0(\.\.\d+)?\)$", "0", path)
            assert design_value(cfg, path) is not None, (preset, path)
    cascade = next(x for x in paper_check_markdown().splitlines() if x.startswith("| cascade"))
    cfg = load_config("pabst-pid")
    names = re.findall(r"`([^`]+)`", cascade.split("|")[2])
    assert len(names) > 20
    for name in names:
        assert paper_value(cfg, name, "computed") is not None, name
