"""Instructor commands: ``maglev-lab labs check DIR`` and ``maglev-lab labs new NAME``.

The CLI calls :func:`labs_check` and :func:`labs_new`; both print their results and return the exit
status (0 good, 1 problems found, 2 bad usage).
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path
from typing import TextIO

from maglev.labs.core import duplicate_id_problem, load_worksheet
from maglev.labs.schema import ID_RE, LabError


def check_paths(path: str | Path) -> list[Path]:
    p = Path(path)
    if p.is_file():
        return [p]
    if p.is_dir():
        return sorted(p.glob("*.md"))
    return []


def check_worksheets(path: str | Path, reproduce: bool = True, counts: dict | None = None,
                     notes: dict | None = None) -> dict[str, list[str]]:
    """Problems per file (empty list: the file passes). ``reproduce`` also runs the steps' figures/tables;
    ``counts`` (if given) receives the number of questions per file, ``notes`` its warnings
    (:meth:`Worksheet.warnings`: unmarked design values, a past deadline, unit slips): listed, not failing."""
    out: dict[str, list[str]] = {}
    ids: dict[str, str] = {}
    for f in check_paths(path):
        try:
            ws = load_worksheet(f)
        except LabError as exc:
            out[str(f)] = list(exc.problems)
            continue
        probs = list(ws.problems)
        if counts is not None:
            counts[str(f)] = len(ws.questions)
        if notes is not None:
            notes[str(f)] = ws.warnings()
        if ws.id in ids:  # the service serves the first by file name (LabLibrary._shadow): both named
            probs.append(duplicate_id_problem(ws, ids[ws.id]))
        ids.setdefault(ws.id, str(f))
        if reproduce:
            for si, s in enumerate(ws.header.steps):
                if s.reproduce:
                    try:
                        ws.reproduce(s.id)
                    except Exception as exc:  # a registered reproduction failing on this configuration
                        probs.append(f"{ws.parsed.where(('steps', si, 'reproduce'))}: step '{s.id}': reproduce"
                                     f" '{s.reproduce}' fails on this configuration: {exc}")
        out[str(f)] = probs
    return out


def labs_check(path, out: TextIO | None = None) -> int:
    """Validate every worksheet of a folder (or one file); print one line per problem. Exit status."""
    out = out or sys.stdout
    files = check_paths(path)
    if not files:
        print(f"{path}: no worksheet (*.md) found", file=out)
        return 2
    t0 = time.monotonic()
    counts: dict = {}
    notes: dict = {}
    results = check_worksheets(path, counts=counts, notes=notes)
    bad = 0
    for f, probs in results.items():
        for n in notes.get(f, []):  # "aviso:" on a Portuguese worksheet (its line reads "... [en: ...]")
            print(f"{'aviso' if '[en: ' in n else 'note'}: {n}", file=out)
        if probs:
            bad += 1
            for p in probs:
                print(p, file=out)
        else:
            print(f"{f}: ok ({counts.get(f, 0)} questions)", file=out)
    dt = time.monotonic() - t0
    if bad:
        print(f"{bad} of {len(results)} worksheet(s) with problems ({dt:.1f} s)", file=out)
        return 1
    print(f"all {len(results)} worksheet(s) pass, {sum(counts.values())} question(s) computed ({dt:.1f} s)", file=out)
    return 0


TEMPLATE = """+++
# Roteiro criado por 'maglev-lab labs new'. Edite os textos e as perguntas; depois rode
#   maglev-lab labs check {dir}
# Worksheet made by 'maglev-lab labs new'. Edit the texts and questions; then run the check above.
id = "{id}"
title.pt = "{title}"
title.en = "{title}"
source = "Pabst (2018)"
section = "2.2, eq. 60"
preset = "pabst-pid"
open = ["reference.mean", "sampling.f0"]      # controles que o aluno pode mover / controls the student may move

[set]                                          # valores iniciais / starting values
"reference.kind" = "constant"
"reference.mean" = 0.02
"initial.x" = 0.02

[[steps]]
id = "equilibrio"
title.pt = "Corrente de equilíbrio"
title.en = "Equilibrium current"
do.pt = ["Deixe a esfera levitar em 20 mm e leia a corrente i no gráfico."]
do.en = ["Let the sphere levitate at 20 mm and read the current i off the plot."]

[[steps.questions]]
id = "ie"
kind = "number"
prompt.pt = 'Calcule a corrente de equilíbrio $i_e$ para $x_e = 20$ mm (eq. 60).'
prompt.en = 'Compute the equilibrium current $i_e$ for $x_e = 20$ mm (eq. 60).'
unit = "A"
tolerance = 0.02
answer = {{ compute = "equilibrium_current", args = {{ x_e = 0.02 }} }}
hints.pt = ['$i_e = x_e \\sqrt{{(m g - f_e)/k}}$, com os valores da Tabela 1.']
hints.en = ['$i_e = x_e \\sqrt{{(m g - f_e)/k}}$, with the values of Table 1.']

[[steps.questions]]
id = "i-medida"
kind = "measure"
prompt.pt = 'Leia na aba Medições do laboratório a corrente média $i$ com a esfera parada em 20 mm.'
prompt.en = 'Read off the lab the mean current $i$ with the sphere at rest at 20 mm.'
unit = "A"
readout = "mean_i"
answer = {{ simulate = "mean(i)", window = [0.5, 1.0], duration = 1.0 }}
+++

::: intro pt
Escreva aqui a introdução. Equações em LaTeX: $i_e = x_e\\sqrt{{(mg - f_e)/k}}$ ou

$$L(x) = L_1 + \\frac{{2k}}{{x}}$$

::: intro en
Write the introduction here. LaTeX equations: $i_e = x_e\\sqrt{{(mg - f_e)/k}}$ or

$$L(x) = L_1 + \\frac{{2k}}{{x}}$$

::: equilibrio pt
Texto do passo: o que observar e por quê.

::: equilibrio en
Text of the step: what to look at and why.
"""


def labs_new(name: str, directory: str | Path = "labs", out: TextIO | None = None) -> int:
    """Write ``DIRECTORY/NAME.md``, a worksheet that passes ``labs check``; refuse to overwrite. Exit status."""
    out = out or sys.stdout
    stem = name[:-3] if name.endswith(".md") else name
    if not re.match(ID_RE, stem):
        print(f"labs new: '{name}': use lower-case letters, digits, '-' and '_' (e.g. meu-roteiro)", file=out)
        return 2
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{stem}.md"
    if path.exists():
        print(f"labs new: {path} exists; choose another name or delete it first", file=out)
        return 1
    title = stem.replace("-", " ").replace("_", " ").capitalize()
    path.write_text(TEMPLATE.format(id=stem, title=title, dir=d), encoding="utf-8")
    print(f"{path}: written; edit it, then run: maglev-lab labs check {d}", file=out)
    return 0
