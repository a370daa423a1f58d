"""A small worksheet for the hand-grading and deadline tests: one computed number (cheap) and one
free-text question, with an optional ``due`` and ``attempts``; an app on a fresh SQLite file."""

from __future__ import annotations

from pathlib import Path

from app.main import create_app
from app.settings import Settings

WS = "mini-texto"
TOKEN = "hand-grading-token"

SHEET = """+++
id = "mini-texto"
title.pt = "Roteiro curto"
title.en = "Short worksheet"
source = "Pabst (2018)"
section = "2.2, eq. 60"
preset = "pabst-pid"
{header}
[set]
"reference.kind" = "constant"
"reference.mean" = 0.02
"initial.x" = 0.02

[[steps]]
id = "equilibrio"
title.pt = "Corrente de equilíbrio"
title.en = "Equilibrium current"

[[steps.questions]]
id = "ie"
kind = "number"
prompt.pt = 'Calcule a corrente de equilíbrio $i_e$ para $x_e = 20$ mm (eq. 60).'
prompt.en = 'Compute the equilibrium current $i_e$ for $x_e = 20$ mm (eq. 60).'
unit = "A"
answer = {{ compute = "equilibrium_current", args = {{ x_e = 0.02 }} }}
{number_extra}

[[steps.questions]]
id = "explique"
kind = "text"
prompt.pt = "Explique com suas palavras por que a esfera cai sem controle."
prompt.en = "Explain in your own words why the sphere falls without control."
points = 3
max_length = 1500
{text_extra}
+++

::: intro pt
Um roteiro curto.
::: intro en
A short worksheet.
::: equilibrio pt
Texto.
::: equilibrio en
Text.
"""


def write_sheet(folder: Path, header: str = "", number_extra: str = "", text_extra: str = "") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / f"{WS}.md"
    p.write_text(SHEET.format(header=header, number_extra=number_extra, text_extra=text_extra), encoding="utf-8")
    return folder


def make_app(tmp_path: Path, **sheet):
    labs = write_sheet(tmp_path / "labs", **sheet)
    return create_app(Settings(database_url=f"sqlite:///{tmp_path / 'progress.db'}", instructor_token=TOKEN,
                               labs=labs), live_lab=False)


def expected_ie(app) -> float:
    from app.routes.worksheets import get_worksheet

    return get_worksheet(app.state.settings, WS).expected("equilibrio", "ie")


def answer(client, step: str, q: str, value, **kw):
    return client.post(f"/api/worksheets/{WS}/answers", json={"step": step, "question": q, "answer": value, **kw})


def login(client) -> None:
    r = client.post("/instructor/login", data={"token": TOKEN}, follow_redirects=False)
    assert r.status_code == 303
