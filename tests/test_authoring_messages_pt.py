"""``labs check`` on a Portuguese worksheet speaks Portuguese first:
each typical mistake of a new teacher, made on the ``labs new`` scaffold, gives a pt-BR line that names
the step or question (never ``steps.0.questions.1...``), the line, and the likely fix, with the English
after it in brackets (docs/authoring.md §5)."""

from __future__ import annotations

import io

import pytest

from maglev.labs import labs_check, labs_new
from maglev.labs.core import load_worksheet

HEADER_END = "+++\n\n::: intro pt"

CHOICE = '''
[[steps.questions]]
id = "por-que"
kind = "choice"
prompt.pt = 'Por que o atraso desestabiliza a malha?'
prompt.en = 'Why does the delay destabilize the loop?'
choices = [ { id = "f4k", label.pt = "Perde fase", label.en = "It loses phase" },
            { id = "f8k", label.pt = "Ganha ganho", label.en = "It gains gain" } ]
answer = "{answer}"
'''

CONTROLLER = '''
[[steps.questions]]
id = "lei"
kind = "controller"
prompt.pt = 'Escreva uma lei que faça a esfera levitar.'
prompt.en = 'Write a law that makes the sphere levitate.'
output = "v"
duration = 0.1
solution = 'v = 1000'
criteria = [ { levitates = true } ]
'''

OWN_STEP = '''
[[steps]]
id = "amostragem"
title.pt = "A sua amostragem"
title.en = "Your sampling"
set = { "sampling.f0" = 1000.0 }

[[steps.questions]]
id = "tau"
kind = "number"
prompt.pt = 'Qual é a constante de tempo da malha de corrente amostrada com a sua taxa?'
prompt.en = 'What is the time constant of the sampled current loop at your rate?'
unit = "s"
own = { "sampling.f0" = [2000, 8000] }
answer = { compute = "discrete_time_constant" }
'''
OWN_TEXTS = "\n\n::: amostragem pt\nEscolha a sua taxa.\n\n::: amostragem en\nChoose your rate.\n"


def _add_question(block):
    return lambda t: t.replace(HEADER_END, block.lstrip("\n") + HEADER_END, 1)


def _replace(old, new):
    def edit(t):
        assert old in t, old
        return t.replace(old, new, 1)
    return edit


def _own(t):
    return t.replace(HEADER_END, OWN_STEP.lstrip("\n") + HEADER_END, 1) + OWN_TEXTS


# (case, edit of the scaffold, labs check's exit status, fragments of the pt-BR line, the line's anchor text)
CASES = [
    ("controle-sem-laboratorio",  # a key with no control in the preset's lab
     _replace('open = ["reference.mean", "sampling.f0"]', 'open = ["reference.mean", "sampling.f0", "integration.dt"]'),
     1, ["open: 'integration.dt' não tem controle no laboratório do preset 'pabst-pid'", "maglev-lab labs reference"],
     "integration.dt"),
    ("controle-de-outro-preset",  # "você quis dizer" among the preset's controls, the presets that have it
     lambda t: t.replace('preset = "pabst-pid"', 'preset = "pabst-inner"').replace(
         'open = ["reference.mean", "sampling.f0"]', 'open = ["reference.mean", "sampling.f0", "outer.kp"]'),
     1, ["'outer.kp' não tem controle no laboratório do preset 'pabst-inner'", "você quis dizer 'outer.kind'?",
         "pabst-pid"], "outer.kp"),
    ("preset-errado",
     _replace('preset = "pabst-pid"', 'preset = "pabst-interna"'),
     1, ["preset desconhecido 'pabst-interna'; você quis dizer 'pabst-inner'?", "maglev-lab labs reference"],
     "pabst-interna"),
    ("latex-entre-aspas-duplas",
     _replace("prompt.pt = 'Calcule a corrente de equilíbrio $i_e$ para $x_e = 20$ mm (eq. 60).'",
              'prompt.pt = "Calcule $\\frac{m g}{k}$ para $x_e = 20$ mm."'),
     1, ["pergunta 'equilibrio/ie': prompt.pt: contém um caractere de controle", "aspas simples"], "\\frac"),
    ("dolar-sem-par",  # no steps.0.questions.0.prompt.pt
     _replace("para $x_e = 20$ mm (eq. 60).'", "para $x_e = 20 mm (eq. 60).'"),
     1, ["pergunta 'equilibrio/ie': prompt.pt: tem uma equação $ ... $ sem fechamento"], "$x_e = 20 mm"),
    ("solucao-do-controlador-falha",
     _add_question(CONTROLLER),
     1, ["pergunta 'equilibrio/lei': solution: a solução não passa", "a esfera levita"], "solution = "),
    ("traducao-faltando",
     _replace("::: equilibrio en\nText of the step: what to look at and why.", ""),
     1, ["falta a tradução: não há texto '::: equilibrio en'"], "::: equilibrio pt"),
    ("resposta-nao-calculavel",
     _replace('answer = { compute = "equilibrium_current", args = { x_e = 0.02 } }',
              'answer = { compute = "discrete_time_constant", set = { "sampling.f0" = 500.0 } }'),
     1, ["pergunta 'equilibrio/ie': a resposta esperada não pode ser calculada",
         "a malha de corrente amostrada não é estável aqui"], "discrete_time_constant"),
    ("numero-sem-resposta",  # no "needs an answer" inside the Portuguese
     _replace('answer = { compute = "equilibrium_current", args = { x_e = 0.02 } }\n', ""),
     1, ["pergunta 'equilibrio/ie': uma pergunta number precisa de uma resposta: answer = { ... }"],
     "[[steps.questions]]"),
    ("tolerancia-demais",  # no "input should be" inside the Portuguese
     _replace("tolerance = 0.02", "tolerance = 1000"),
     1, ["pergunta 'equilibrio/ie': tolerance: deve ser menor ou igual a 10"], "tolerance = 1000"),
    ("limite-da-configuracao",  # a configuration's bound, in Portuguese
     _replace('"reference.mean" = 0.02', '"reference.mean" = 0.02\n"sampling.f0" = -5.0'),
     1, ["set: sampling.f0: deve ser maior que 0 (recebido -5.0); permitido: > 0 e"], '"sampling.f0" = -5.0'),
    ("traducao-de-lista",  # a validator's own message, in Portuguese, at the question
     _replace("hints.pt = ['$i_e = x_e", "hints.pt = ['Use a eq. 60.', '$i_e = x_e"),
     1, ["pergunta 'equilibrio/ie': hints: falta a tradução: 2 itens em .pt mas 1 em .en"], "hints.pt"),
    ("apostrofo",
     _replace("prompt.pt = 'Calcule a corrente de equilíbrio", "prompt.pt = 'Calcule a corrente d'água de equilíbrio"),
     1, ["um apóstrofo fechou o texto: use '''...''' ou aspas duplas", "coluna"], "d'água"),
    ("escolha-fixa-errada",  # a fixed choice that is no choice id
     _add_question(CHOICE.replace("{answer}", "f4")),
     1, ["pergunta 'equilibrio/por-que': answer: 'f4' não é o id de uma alternativa; você quis dizer 'f4k'?"],
     'answer = "f4"'),
    ("etapa-sem-controle",  # a step named by number and id
     _replace('do.en = ["Let the sphere', 'open = ["integration.dt"]\ndo.en = ["Let the sphere'),
     1, ["etapa 1 'equilibrio': open: 'integration.dt' não tem controle"], 'open = ["integration.dt"]'),
    ("own-fora-do-inicio",  # the step starts at 1000 Hz, own offers 2000-8000 Hz: no false error
     _own, 0, ["ok ("], None),
    ("prazo-passado",  # a warning, not an error
     _replace('preset = "pabst-pid"', 'preset = "pabst-pid"\ndue = 2020-03-01T23:59:00-03:00'),
     0, ["aviso:", "o prazo (due = 01/03/2020 23:59, UTC−03:00) já passou"], "due ="),
    ("ajuste-fora-do-controle",  # 2.0 meant 2 kHz
     _replace('"reference.mean" = 0.02', '"reference.mean" = 0.02\n"sampling.f0" = 2.0'),
     0, ["aviso:", "'sampling.f0' = 2 Hz está fora da faixa do controle 'Taxa de amostragem f0'", "um erro de unidade?"], '"sampling.f0" = 2.0'),
    ("unidade-sem-escala",  # an answer in A asked in mA
     _replace('unit = "A"\ntolerance = 0.02', 'unit = "mA"\ntolerance = 0.02'),
     0, ["aviso:", "pergunta 'equilibrio/ie': a resposta é calculada em A", "scale = 1000"], 'unit = "mA"'),
]


@pytest.mark.parametrize("case, edit, status, fragments, anchor", CASES, ids=[c[0] for c in CASES])
def test_a_teachers_mistake_reads_in_portuguese(tmp_path, case, edit, status, fragments, anchor):
    assert labs_new("roteiro", tmp_path, out=io.StringIO()) == 0
    sheet = tmp_path / "roteiro.md"
    text = sheet.read_text(encoding="utf-8")
    new = edit(text)
    assert new != text
    sheet.write_text(new, encoding="utf-8")
    out = io.StringIO()
    got = labs_check(sheet, out=out)
    report = out.getvalue()
    assert got == status, report
    lines = [ln for ln in report.splitlines() if all(f in ln for f in fragments)]
    assert lines, report
    ln = lines[0]
    assert "steps." not in ln and "questions." not in ln, ln
    if anchor is not None:
        n = next(i for i, t in enumerate(new.splitlines(), 1) if anchor in t)
        assert f"{sheet}:{n}: " in ln, (n, ln)
        pt, _, en = ln.partition(" [en: ")
        assert en, ln  # the English after the Portuguese
        for english in ("Input should", "input should", "needs", "has no control", "cannot be computed",
                        "missing translation", "unknown preset", "does not pass", "not stable"):
            assert english not in pt, (english, ln)


# -- a choice question with a fixed right answer --------------------------------------------
def test_a_fixed_choice_is_graded(tmp_path):
    assert labs_new("roteiro", tmp_path, out=io.StringIO()) == 0
    sheet = tmp_path / "roteiro.md"
    sheet.write_text(_add_question(CHOICE.replace("{answer}", "f4k"))(sheet.read_text(encoding="utf-8")),
                     encoding="utf-8")
    out = io.StringIO()
    assert labs_check(sheet, out=out) == 0, out.getvalue()
    ws = load_worksheet(sheet)
    assert ws.expected("equilibrio", "por-que") == "f4k"
    assert ws.check("equilibrio", "por-que", "f4k", lang="pt").correct
    fb = ws.check("equilibrio", "por-que", "f8k", lang="pt")
    assert not fb.correct and fb.valid
    assert ws.to_json("pt", answers=True)["steps"][0]["questions"][-1]["expected"] == "f4k"


def test_a_fixed_answer_on_a_number_question_is_refused_in_portuguese(tmp_path):
    assert labs_new("roteiro", tmp_path, out=io.StringIO()) == 0
    sheet = tmp_path / "roteiro.md"
    text = sheet.read_text(encoding="utf-8")
    sheet.write_text(text.replace('answer = { compute = "equilibrium_current", args = { x_e = 0.02 } }',
                                  'answer = "0.5"', 1), encoding="utf-8")
    out = io.StringIO()
    assert labs_check(sheet, out=out) == 1
    assert "uma resposta fixa (answer = \"id\") só existe numa pergunta choice" in out.getvalue(), out.getvalue()


# -- a step may close a control the header opens ---------------------------------------------
def test_a_step_closes_a_header_control(tmp_path):
    assert labs_new("roteiro", tmp_path, out=io.StringIO()) == 0
    sheet = tmp_path / "roteiro.md"
    text = sheet.read_text(encoding="utf-8")
    sheet.write_text(text.replace('do.en = ["Let the sphere', 'close = ["sampling.f0"]\ndo.en = ["Let the sphere', 1),
                     encoding="utf-8")
    ws = load_worksheet(sheet)
    assert ws.open_controls("equilibrio") == ["reference.mean"]
    assert ws.open_controls() == ["reference.mean", "sampling.f0"]
    sheet.write_text(text.replace('do.en = ["Let the sphere', 'close = ["plant.mass"]\ndo.en = ["Let the sphere', 1),
                     encoding="utf-8")
    out = io.StringIO()
    assert labs_check(sheet, out=out) == 1
    assert "etapa 1 'equilibrio': close: 'plant.mass' não está em open do cabeçalho" in out.getvalue(), out.getvalue()


def test_labs_check_help_describes_the_path(capsys):
    from maglev.cli import main

    with pytest.raises(SystemExit):
        main(["labs", "check", "--help"])
    assert "pasta de roteiros" in capsys.readouterr().out
